"""The view command: a static web page that shows a probe lighting a mesh (three.js)."""

import argparse
import sys

from ._activity import Activity
from ._common import (
    UsageError,
    _configure_jax,
    _integer,
    _key,
    _number,
    _output_folder,
    _path,
    _print_json,
    _size,
)
from ._options import _add_prior_options, _prior_from_args, _reconstruction_named
from ._render import _add_camera_options, _camera


def _add_view_options(p: argparse.ArgumentParser) -> None:
    """The arguments of ``probeopt view`` (registered in `probeopt._cli`)."""
    p.add_argument("probe", type=_path, help="a probeopt.design/1 file or an export folder")
    g = p.add_argument_group("lighting (one of)")
    g.add_argument("--lighting", type=_path,
                   help="a probeopt.lighting/1 file (probeopt reconstruct / capture)")  # fmt: skip
    g.add_argument("--env", type=_path, help="an environment map (.exr/.hdr): the probe reads it")
    _add_prior_options(p, required=False)
    p.add_argument("--sample", type=_integer(0), default=0, help="--prior: which held-out sample")
    p.add_argument("--reconstruction",
                   help="--env/--prior: how the readings become lighting (default: sun when the "
                   "environment has a sun, else piecewise)")  # fmt: skip
    p.add_argument("--mesh", default="blob",
                   help="poles, blob (default) or a mesh file (ENU z-up, scaled to "
                   "size 2)")  # fmt: skip
    p.add_argument("--albedo", type=_number(above=0, below=1), default=0.7,
                   help="the albedo of the mesh and its ground (default 0.7)")  # fmt: skip
    p.add_argument("--size", type=_size, default=(512, 384), help="view size WxH (default 512x384)")
    p.add_argument(
        "--rays", type=_integer(1), help="visibility rays per vertex (default the library's, 256)"
    )
    p.add_argument("--spp", type=_integer(1), default=16,
                   help="--env/--prior: Monte Carlo samples per pixel of the ground "
                   "truth")  # fmt: skip
    p.add_argument("--seed", type=_integer(0), default=0, help="PRNG seed")
    _add_camera_options(p)
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--serve", action="store_true",
                   help="then serve it on http://127.0.0.1:PORT/ until Ctrl-C")  # fmt: skip
    p.add_argument(
        "--port",
        type=_integer(1, maximum=65535),
        default=8000,
        help="--serve: the port (default 8000)",
    )
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _scene(args: argparse.Namespace):
    from probeopt.render import blob_scene, poles_scene, scene_from_mesh

    a = args.albedo
    if not 0.0 < a < 1.0:
        raise UsageError(f"--albedo must lie in (0, 1), got {a}")
    if args.mesh == "poles":
        return poles_scene(albedo=a, ground_albedo=a)
    if args.mesh == "blob":
        return blob_scene(albedo=a, ground_albedo=a)
    path = _path(args.mesh)
    if not path.is_file():
        raise UsageError(f"--mesh {args.mesh!r} is neither poles, blob nor a mesh file")
    return scene_from_mesh(path, albedo=a, ground_albedo=a)


def _check(args: argparse.Namespace) -> None:
    given = [f for f, v in (("--lighting", args.lighting), ("--env", args.env),
                            ("--prior", args.prior)) if v is not None]  # fmt: skip
    if len(given) != 1:
        raise UsageError(
            "give one lighting: --lighting FILE (probeopt.lighting/1), --env FILE or --prior ..."
            + (f"; got {' and '.join(given)}" if given else "")
        )
    if args.reconstruction is not None and args.lighting is not None:
        raise UsageError("--reconstruction applies to --env/--prior; a --lighting file has one")
    for flag, path in (("--lighting", args.lighting), ("--env", args.env)):
        if path is not None and not path.is_file():
            raise UsageError(f"{flag} {str(path)!r} does not exist")
    if args.reconstruction is not None and _needs_estimate(args.reconstruction):
        raise UsageError(
            f"--reconstruction {args.reconstruction} needs a trained estimate: reconstruct "
            "the lighting with probeopt reconstruct and give it as --lighting"
        )
    if not args.probe.exists():
        raise UsageError(f"probe {str(args.probe)!r} does not exist (a design file or an export)")
    if args.rays is not None and not 1 <= args.rays <= 65536:
        raise UsageError(f"--rays must be within 1..65536, got {args.rays}")
    if not 1 <= args.spp <= 65536:
        raise UsageError(f"--spp must be within 1..65536, got {args.spp}")
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be within 0..65535, got {args.port}")


def _truth(args: argparse.Namespace, key, activity: Activity):
    """The true lighting of --env or --prior (a `probeopt.render.Lighting`), or None."""
    import jax

    from probeopt.render import as_lighting

    if args.env is not None:
        from probeopt.lighting.images import check_format_available

        check_format_available(args.env)
        return as_lighting(args.env)
    if args.prior is None:
        return None
    from probeopt.sphere import fibonacci_grid

    grid = fibonacci_grid(2**14)
    activity.say(f"sampling held-out environment {args.sample} of the prior")
    batch = _prior_from_args(args).sample(jax.random.fold_in(key, args.sample), 1, grid,
                                          split="test")  # fmt: skip
    return as_lighting(batch, grid=grid)


def _cmd_view(args: argparse.Namespace) -> int:

    from probeopt.capture import load_probe_design
    from probeopt.view import (
        HOST,
        viewer_server,
    )

    _configure_jax()
    _check(args)
    _output_folder(args.output, force=args.force)
    design, response = load_probe_design(args.probe)
    scene = _scene(args)
    camera = _camera(args, scene) or scene.camera
    camera = camera.resized(*args.size)
    key = _key(args.seed)
    with Activity(args) as activity:
        result = _write(args, design, response, scene, camera, key, activity)
    summary = {
        "output": str(result.folder),
        "design": design.name,
        "files": sorted(result.files),
        "exposure": result.exposure,
        "camera": result.camera.describe(),
    }
    if args.json:
        _print_json(summary)
    else:
        sys.stdout.write(f"wrote the viewer of {design.name} to {result.folder}/ (index.html)\n")
    if args.serve:
        try:
            server = viewer_server(result.folder, port=args.port)
        except OSError as error:
            raise UsageError(f"--port {args.port}: cannot listen on {HOST}: {error}") from None
        sys.stderr.write(
            f"probeopt: serving http://{HOST}:{server.server_address[1]}/ (Ctrl-C stops)\n"
        )
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            server.server_close()
    return 0


def _write(args: argparse.Namespace, design, response, scene, camera, key, activity: Activity):
    """The lighting as the page shows it, and the page written (`write_viewer`)."""
    import shutil

    from probeopt.capture import readings_reconstruction, save_lighting
    from probeopt.view import (
        VIEWER_RAYS,
        environment_reconstruction,
        load_lighting_document,
        write_viewer,
    )

    truth = _truth(args, key, activity)
    if args.lighting is not None:
        try:
            document = load_lighting_document(args.lighting, k=design.k)
        except ValueError as error:
            raise UsageError(f"--lighting: {error}") from None

        def write_lighting(staging):
            shutil.copyfile(args.lighting, staging / "lighting.json")
            sky = document.get("sky_map")
            if sky and (args.lighting.parent / sky).is_file():
                shutil.copyfile(args.lighting.parent / sky, staging / sky)
            return document
    else:
        reconstruction = (
            readings_reconstruction(truth.has_sun)
            if args.reconstruction is None
            else _reconstruction_named(args.reconstruction)
        )
        made, sun = environment_reconstruction(design, truth, reconstruction, response=response)

        def write_lighting(staging):
            return save_lighting(staging / "lighting.json", design, made, sun=sun)

    activity.say(
        f"writing the viewer: transport of the mesh ({len(scene.mesh.vertices)} vertices, "
        f"{VIEWER_RAYS if args.rays is None else args.rays} rays per vertex)"
        + ("" if truth is None else f", the ground truth at {camera.width}x{camera.height}, "
           f"{args.spp} samples per pixel")
    )  # fmt: skip
    return write_viewer(
        args.output,
        design,
        scene,
        write_lighting,
        export=args.probe if args.probe.is_dir() else None,
        camera=camera,
        truth=truth,
        spp=args.spp,
        rays=VIEWER_RAYS if args.rays is None else args.rays,
        key=key,
        force=args.force,
        progress=activity.bars,
    )


def _needs_estimate(name: str) -> bool:
    return _reconstruction_named(name).prior is not None
