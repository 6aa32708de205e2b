"""The render command."""

import argparse
import math
import sys

from ._activity import Activity
from ._common import UsageError, _configure_jax, _finite, _key, _output_folder, _print_json
from ._options import _prior_from_args


def _vector(text: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:  # not numbers, or not three of them
        x = y = z = math.nan
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise argparse.ArgumentTypeError(f"expected three finite numbers X,Y,Z (ENU), got {text!r}")
    return x, y, z


def _reconstruction_names(text: str) -> tuple[str, ...]:
    from probeopt.model import RECONSTRUCTIONS

    names = tuple(n.strip() for n in text.split(","))
    bad = [n for n in names if n not in RECONSTRUCTIONS]
    if bad:
        raise argparse.ArgumentTypeError(
            f"expected {', '.join(RECONSTRUCTIONS)} (comma-separated), got {bad[0]!r}"
        )
    return names


def _reconstructions(args: argparse.Namespace):
    """The reconstructions of --reconstruction (None: not given, every design piecewise); one
    with a prior needs --prior (its estimate is trained on the prior's samples)."""
    from probeopt.model import reconstruction_from_name

    if not args.reconstruction:
        return None
    names = list(dict.fromkeys(n for group in args.reconstruction for n in group))
    chosen = [reconstruction_from_name(n) for n in names]
    needs = [n for n, r in zip(names, chosen, strict=True) if r.prior is not None]
    if needs and args.prior is None:
        raise UsageError(
            f"--reconstruction {needs[0]} needs --prior ... (the prior its estimate is trained "
            "on) and --sample N rather than --env"
        )
    return chosen


def _fov(text: str) -> float:
    fov = _finite(text)
    if not 0.0 < fov < 180.0:
        raise argparse.ArgumentTypeError(f"expected degrees in (0, 180), got {text}")
    return fov


def _add_camera_options(p: argparse.ArgumentParser) -> None:
    """The pinhole camera (`probeopt.render.Camera`); each flag replaces one field of the
    scene's default camera and `metrics.json` records the camera used (`info.camera`)."""
    g = p.add_argument_group(
        "camera",
        "ENU (x East, y North, z Up), scene units (metres for the built-in scenes; a MESH is "
        "scaled to size 2 and stood on z = 0). Default for every scene: looking at the objects' "
        "centre (MESH: (0, 0, h/2), h its scaled height) from azimuth 160 deg (SSE), "
        "elevation 30 deg, at 3.43 x the object's size (MESH: 6.87, i.e. from "
        "(2.03, -5.59, h/2 + 3.43)), up +z, vertical field of view 40 deg. Each flag replaces "
        "one of these; metrics.json records the camera used (info.camera).",
    )
    g.add_argument("--camera-position", type=_vector, metavar="X,Y,Z", help="the eye")
    g.add_argument(
        "--camera-target", type=_vector, metavar="X,Y,Z", help="the point the view is centred on"
    )
    g.add_argument(
        "--camera-up",
        type=_vector,
        metavar="X,Y,Z",
        help="the direction up in the image (default 0,0,1)",
    )
    g.add_argument(
        "--fov", type=_fov, metavar="DEG", help="vertical field of view, degrees (default 40)"
    )


def _camera(args: argparse.Namespace, scene):
    """The scene's default camera with the flags given replaced (None: none given)."""
    flags = {
        "--camera-position": args.camera_position,
        "--camera-target": args.camera_target,
        "--camera-up": args.camera_up,
        "--fov": args.fov,
    }
    if all(v is None for v in flags.values()):
        return None
    try:
        return scene.camera.replace(
            position=args.camera_position,
            look_at=args.camera_target,
            up=args.camera_up,
            fov_deg=args.fov,
        )
    except ValueError as error:
        given = ", ".join(
            f"{flag} {v:g}" if isinstance(v, float) else f"{flag} {','.join(f'{x:g}' for x in v)}"
            for flag, v in flags.items()
            if v is not None
        )
        raise UsageError(
            f"probeopt: {given} (the rest from the scene's default camera) do not make a camera: "
            f"{error}"
        ) from None


def _cmd_render(args: argparse.Namespace) -> int:
    import jax

    from probeopt._atomic import atomic_folder
    from probeopt.design import load_design
    from probeopt.lighting import load_envmap
    from probeopt.render import as_scene, render_comparison

    _configure_jax()
    if args.env is not None and args.prior is not None:
        raise UsageError("give --env FILE or --prior ..., not both")
    if args.env is None and args.prior is None:
        raise UsageError("give --env FILE (an .exr/.hdr map) or --prior ... --sample N")
    if args.env is not None:
        # Of the map options, only the layout applies to --env.
        given = {"--hdri": args.hdri, "--keep-orientation": args.keep_orientation or None,
                 "--hdri-units": args.hdri_units}  # fmt: skip
        stray = [flag for flag, value in given.items() if value is not None]
        if stray:
            raise UsageError(f"{stray[0]} only applies to --prior hdri, not to --env")
    from probeopt.lighting.images import check_format_available

    _output_folder(args.output, force=args.force)
    # The renders are written as linear EXR: refuse now, not after minutes of rendering.
    check_format_available(args.output / "render.exr")
    if args.env is not None:
        check_format_available(args.env)
    reconstructions = _reconstructions(args)
    scene = as_scene(args.scene)
    camera = _camera(args, scene)
    designs = {}
    for path in args.designs:
        design = load_design(path)
        name = design.name if design.name not in designs else f"{design.name} ({path.stem})"
        designs[name] = design
    key = _key(args.seed)
    grid, prior = None, None
    with Activity(args) as activity:
        if args.env is not None:
            given = {} if args.convention is None else {"convention": args.convention}
            environment = load_envmap(args.env, **given)
        else:
            from probeopt.sphere import fibonacci_grid

            prior = _prior_from_args(args)
            activity.say(f"sampling held-out environment {args.sample} of the prior")
            grid = fibonacci_grid(2**14)
            batch = prior.sample(jax.random.fold_in(key, args.sample), 1, grid, split="test")
            environment = batch
        activity.say(
            f"rendering {args.scene} at {args.size[0]}x{args.size[1]}: {args.spp} samples per "
            f"pixel, {args.rays} visibility rays per pixel for PRT"
        )
        result = render_comparison(
            designs,
            scene,
            environment,
            spp=args.spp,
            size=args.size,
            key=key,
            grid=grid,
            n_directions=args.rays,
            progress=activity.bars,
            camera=camera,
            reconstructions=reconstructions,
            prior=prior,
        )
    with atomic_folder(args.output, force=args.force) as staging:
        result.write(staging)
    if args.json:
        _print_json({"output": str(args.output), "metrics": result.metrics})
    else:
        sys.stdout.write(result.markdown() + "\n")
    return 0
