"""The transport command: PRT transport of a user mesh for a probe design (and SH)."""

import argparse
import sys

from ._activity import Activity
from ._common import UsageError, _configure_jax, _key, _output_folder, _print_json


def _add_transport_options(p: argparse.ArgumentParser) -> None:
    """The arguments of ``probeopt transport`` (registered in `probeopt._cli`)."""
    from ._common import _finite, _integer, _number, _path, _sh_list

    p.add_argument("design", type=_path, help="a probeopt.design/1 JSON file")
    p.add_argument("mesh", type=_path, help="a mesh file (OBJ, PLY, GLB/glTF, STL, ...), ENU z-up")
    p.add_argument("--ground", type=_finite, help="a black ground plane at this height z")
    p.add_argument("--bounces", type=_integer(0, maximum=16), default=0,
                   help="interreflection bounces (needs a manifold mesh)")  # fmt: skip
    p.add_argument("--scene-albedo", type=_number(at_least=0, below=1), default=0.5,
                   help="scene albedo ρ_s packed into the glTF (default 0.5)")  # fmt: skip
    p.add_argument("--rays", type=_integer(1, maximum=65536), default=256,
                   help="visibility rays per point (default 256)")  # fmt: skip
    p.add_argument("--sh", type=_sh_list, default=[], help="also SH transport, e.g. 25 or 9,25")
    p.add_argument("--texels", type=_integer(1, maximum=8192),
                   help="also per-texel transport at RES x RES (the mesh needs UVs)")  # fmt: skip
    p.add_argument("--up", choices=("z", "y"), default="z",
                   help="the glTF's axes: z keeps the mesh's ENU (default), y writes glTF's "
                   "y-up (x East, y Up, z South) for y-up engines such as three.js")  # fmt: skip
    p.add_argument("--unshadowed", action="store_true", help="no visibility rays (closed form)")
    p.add_argument("--seed", type=_integer(0), default=0, help="PRNG seed of the rays")
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _basis_name(label: str, design) -> str:
    return f"probe's {design.k}-cell" if label == "probe" else label.replace("sh", "SH-")


def _cmd_transport(args: argparse.Namespace) -> int:
    import jax

    from probeopt._atomic import atomic_folder
    from probeopt.design import load_design
    from probeopt.model import CellBasis, SHBasis
    from probeopt.prt import (
        check_manifold,
        load_mesh,
        precompute_transport,
        save_texel_npz,
        save_transport_gltf,
        save_transport_npz,
        texel_transport,
    )

    _configure_jax()
    if not 0.0 <= args.scene_albedo < 1.0:
        raise UsageError(f"--scene-albedo must lie in [0, 1), got {args.scene_albedo}")
    if args.bounces and args.unshadowed:
        raise UsageError("--bounces needs visibility rays; drop --unshadowed")
    _output_folder(args.output, force=args.force)
    design = load_design(args.design)
    mesh = load_mesh(args.mesh)
    if args.bounces:
        check_manifold(mesh, name=f"mesh {str(args.mesh)!r}")
    has_uv = getattr(mesh.visual, "uv", None) is not None
    if args.texels and not has_uv:
        raise UsageError(f"--texels needs a mesh with UV coordinates; {str(args.mesh)!r} has none")
    bases = {"probe": CellBasis(design)}
    bases.update({f"sh{(lmax + 1) ** 2}": SHBasis(lmax) for lmax in args.sh})
    options = {"ground": args.ground, "shadowed": not args.unshadowed, "n_directions": args.rays}
    key = _key(args.seed)
    files = []
    rays = "closed form, no visibility rays" if args.unshadowed else f"{args.rays} rays per vertex"
    bounced = f", {args.bounces} bounce(s)" if args.bounces else ""
    with Activity(args) as activity, atomic_folder(args.output, force=args.force) as staging:
        for i, (label, basis) in enumerate(bases.items()):
            stem = "transport" if label == "probe" else f"transport-{label}"
            k = jax.random.fold_in(key, i)
            activity.say(
                f"transport in the {_basis_name(label, design)} basis: {len(mesh.vertices)} "
                f"vertices, {rays}{bounced}"
            )
            transport = precompute_transport(
                mesh, basis, bounces=args.bounces, key=k, progress=activity.bars, **options
            )
            save_transport_npz(transport, staging / f"{stem}.npz", basis=basis)
            save_transport_gltf(mesh, transport, staging / f"{stem}.glb",
                                scene_albedo=args.scene_albedo, basis=basis,
                                up=args.up)  # fmt: skip
            files += [f"{stem}.npz", f"{stem}.glb"]
            if args.texels:
                activity.say(
                    f"texel transport in the {_basis_name(label, design)} basis at "
                    f"{args.texels}x{args.texels}"
                )
                texel = texel_transport(
                    mesh, basis, args.texels, key=k, progress=activity.bars, **options
                )
                name = "texels.npz" if label == "probe" else f"texels-{label}.npz"
                save_texel_npz(texel, staging / name)
                files.append(name)
    summary = {
        "output": str(args.output),
        "design": design.name,
        "mesh": str(args.mesh),
        "vertices": len(mesh.vertices),
        "faces": len(mesh.faces),
        "rays": 0 if args.unshadowed else args.rays,
        "bounces": args.bounces,
        "files": sorted(files),
    }
    if args.json:
        _print_json(summary)
    else:
        sys.stdout.write(
            f"wrote transport of {design.name} on {summary['vertices']} vertices to "
            f"{args.output}/: {', '.join(summary['files'])}\n"
        )
    return 0
