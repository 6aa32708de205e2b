"""The ``probeopt`` command line: a thin face over the library.

Each command parses its arguments, calls the library and prints a result. Bad input exits with
code 2 and one line on stderr that names the value and what was expected; no traceback, and no
output file is left behind (every file is written atomically, after all checks pass).
"""

import argparse
import json
import pathlib
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: reported on one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message} (see --help)")


def _enable_float64() -> None:
    import jax

    jax.config.update("jax_enable_x64", True)


def _write_json(path: pathlib.Path, obj: Any) -> None:
    from probeopt._atomic import write_text

    write_text(path, json.dumps(obj, indent=1) + "\n")


def _print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=1) + "\n")


def _output_folder(path: pathlib.Path, *, force: bool) -> pathlib.Path:
    if path.exists() and not path.is_dir():
        raise UsageError(f"output {str(path)!r} exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UsageError(f"output folder {str(path)!r} is not empty; pass --force to overwrite")
    return path


# --- commands -------------------------------------------------------------------------------


def _cmd_preset(args: argparse.Namespace) -> int:
    from probeopt.design import outdoor_preset, preset, save_design

    _enable_float64()
    place = {"--lat": args.lat, "--lon": args.lon, "--date": args.date}
    if args.name == "14d-outdoor":
        missing = [flag for flag, value in place.items() if value is None]
        if missing:
            raise UsageError(f"preset 14d-outdoor needs {', '.join(missing)} (the sun path's day)")
        hours = None if args.hours is None else _hours(args.hours)
        design = outdoor_preset(args.lat, args.lon, args.date, hours=hours, tz=args.tz)
    else:
        given = [flag for flag, value in place.items() if value is not None]
        if given or args.hours is not None:
            raise UsageError(f"{', '.join(given or ['--hours'])} only applies to 14d-outdoor")
        design = preset(args.name)
    save_design(design, args.output)
    return 0


def _hours(text: str) -> tuple[float, float]:
    from probeopt.solar import parse_hours

    return parse_hours(text)


def _latitude(value: str) -> float:
    x = _finite(value)
    if not -90.0 <= x <= 90.0:
        raise argparse.ArgumentTypeError(f"latitude must be within [-90, 90] degrees, got {value}")
    return x


def _finite(value: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {value!r}")
    return x


_SUN_FIELDS = (
    "apparent_zenith",
    "zenith",
    "apparent_elevation",
    "elevation",
    "azimuth",
    "equation_of_time",
    "declination",
    "hour_angle",
)


def _cmd_sun(args: argparse.Namespace) -> int:
    import numpy as np

    from probeopt.solar import day_times, parse_time, sun_position

    _enable_float64()
    if args.time and args.date:
        raise UsageError("give either --time or --date, not both")
    if not args.time and not args.date:
        raise UsageError("give --time ISO (one or more) or --date YYYY-MM-DD")
    if args.step is not None and not args.date:
        raise UsageError("--step only applies with --date")
    if args.time:
        times = np.array([parse_time(t) for t in args.time])
    else:
        times = day_times(args.date, 60.0 if args.step is None else args.step)
    pos = sun_position(
        times,
        args.lat,
        args.lon,
        elevation=args.elevation,
        pressure=args.pressure,
        temperature=args.temperature,
        delta_t=args.delta_t,
        delta_ut1=args.delta_ut1,
    )
    columns = {f: np.asarray(getattr(pos, f)) for f in _SUN_FIELDS}
    direction = np.asarray(pos.direction)
    whole = bool(np.all(times.astype("datetime64[us]") == times.astype("datetime64[s]")))
    stamps = [s + "Z" for s in np.datetime_as_string(times, unit="s" if whole else "us")]
    if args.json:
        rows = [
            {"time": stamps[i], **{f: float(columns[f][i]) for f in _SUN_FIELDS},
             "direction": direction[i].tolist()}
            for i in range(len(times))
        ]  # fmt: skip
        _print_json(rows)
        return 0
    head = (
        f"{'time (UTC)':<27} {'app.zenith°':>12} {'azimuth°':>11} {'app.elev°':>10} {'EoT min':>8}"
    )
    out = [head]
    for i, stamp in enumerate(stamps):
        out.append(
            f"{stamp:<27} {columns['apparent_zenith'][i]:12.6f} {columns['azimuth'][i]:11.6f} "
            f"{columns['apparent_elevation'][i]:10.5f} {columns['equation_of_time'][i]:8.3f}"
        )
    sys.stdout.write("\n".join(out) + "\n")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from probeopt.design import cell_summary, load_design

    _enable_float64()
    summary = cell_summary(load_design(args.design))
    if args.json:
        _print_json(summary)
        return 0
    out = [
        f"{summary['name']}: k = {summary['k']}, "
        f"total solid angle = {summary['total_solid_angle_sr']:.12f} sr",
        f"{'cell':>4}  {'az°':>7} {'el°':>6}  {'|P_i| sr':>9}  {'C_i sr':>9}  {'max∠n°':>7}",
    ]
    import numpy as np

    for i, cell in enumerate(summary["cells"]):
        x, y, z = cell["direction"]
        az = np.degrees(np.arctan2(x, y)) % 360.0
        el = np.degrees(np.arcsin(np.clip(z, -1.0, 1.0)))
        out.append(
            f"{i:>4}  {az:7.2f} {el:6.2f}  {cell['solid_angle_sr']:9.5f}  "
            f"{cell['cosine_integral_sr']:9.5f}  {cell['max_angle_to_normal_deg']:7.2f}"
        )
    sys.stdout.write("\n".join(out) + "\n")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from probeopt.design import load_design
    from probeopt.plot import partition_figure, save_figure

    _enable_float64()
    if args.output.suffix.lower() not in {".png", ".pdf", ".svg"}:
        raise UsageError(f"output {str(args.output)!r} must end in .png, .pdf or .svg")
    design = load_design(args.design)
    save_figure(partition_figure(design, sun_path=_prior_sun_path(design)), args.output)
    return 0


def _prior_sun_path(design):
    """The sun path of a design's sun-path prior (ENU directions), or None."""
    prior = design.prior
    if prior is None or prior.get("kind") != "sunpath":
        return None
    from probeopt.solar import local_sun_path

    hours = prior.get("hours")
    path = local_sun_path(
        prior["latitude"],
        prior["longitude"],
        list(prior["dates"]),
        hours=None if hours is None else tuple(hours),
        tz=prior.get("tz", "UTC"),
    )
    return path.directions


def _parameters(args: argparse.Namespace):
    from probeopt.fabricate import ProbeParameters

    given = {
        "shell_radius_mm": args.radius_mm,
        "kernel_radius_mm": args.kernel_radius_mm,
        "patch_radius_mm": args.patch_radius_mm,
        "min_wall_mm": args.min_wall_mm,
        "clearance_mm": args.clearance_mm,
    }
    return ProbeParameters(**{k: v for k, v in given.items() if v is not None})


def _progress(args: argparse.Namespace):
    if getattr(args, "quiet", False) or args.json:
        return None
    return lambda message: sys.stderr.write(f"probeopt: {message}\n")


def _export_summary(result) -> dict:
    response = result.response
    summary = {"files": sorted(result.files), "seconds": result.seconds}
    if response is not None:
        summary["response"] = response["summary"]
    return summary


def _cmd_export(args: argparse.Namespace) -> int:
    from probeopt.design import load_design
    from probeopt.fabricate import export_probe

    _enable_float64()
    parameters = _parameters(args)
    design = load_design(args.design)
    result = export_probe(
        design, args.output, parameters=parameters, force=args.force, progress=_progress(args)
    )
    summary = {"output": str(args.output), "design": design.name, **_export_summary(result)}
    if args.json:
        _print_json(summary)
    else:
        sys.stdout.write(
            f"wrote {design.name} probe to {args.output}/: {', '.join(summary['files'])}\n"
        )
    return 0


def _loss(name: str):
    from probeopt.model import RadianceLoss, ShadingLoss

    return ShadingLoss() if name == "shading" else RadianceLoss()


def _run_optimize(args: argparse.Namespace, prior):
    from probeopt.optimize import design

    if args.k < 4:
        raise UsageError(f"--k must be >= 4 (a probe needs at least 4 patches), got {args.k}")
    if args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    return design(
        prior,
        args.k,
        key=_key(args.seed),
        loss=_loss(args.loss),
        steps=args.steps,
        n_train=args.n_train,
        progress=not (args.quiet or args.json),
    )


def _cmd_optimize(args: argparse.Namespace) -> int:
    from probeopt.design import save_design

    _enable_float64()
    prior = _prior_from_args(args)
    solution = _run_optimize(args, prior)
    save_design(solution.design, args.output)
    summary = {
        "output": str(args.output),
        "k": solution.design.k,
        "outcome": solution.message,
        "train": solution.train_metrics,
        "test": solution.test_metrics,
    }
    if args.json:
        _print_json(summary)
    else:
        t = solution.test_metrics
        sys.stdout.write(
            f"wrote {args.output}: k = {solution.design.k}; held-out errors: shading "
            f"{100 * t['shading']:.2f} %, shadow {100 * t['shadow']:.2f} %, radiance "
            f"{100 * t['radiance']:.2f} %\n"
        )
    return 0


def _sh_list(text: str) -> list[int]:
    lmax = []
    for part in text.split(","):
        try:
            n = int(part)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--sh takes counts like 25 or 9,25, got {text!r}"
            ) from None
        root = round(n**0.5)
        if n != 0 and (root * root != n or root < 1):
            raise argparse.ArgumentTypeError(f"--sh counts must be squares (9, 16, 25), got {n}")
        if n:
            lmax.append(root - 1)
    return lmax


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from probeopt.design import load_design
    from probeopt.lighting import prior_from_json
    from probeopt.optimize import compare_designs, table_markdown

    _enable_float64()
    designs = {}
    for path in args.designs:
        design = load_design(path)
        designs[design.name if design.name not in designs else f"{design.name} ({path})"] = design
    if args.prior is not None:
        prior = _prior_from_args(args)
    else:
        recorded = [d.prior for d in designs.values() if d.prior is not None]
        if not recorded:
            raise UsageError("give --prior: none of the designs records the prior it was made for")
        prior = prior_from_json(recorded[0].to_json())
    rows = compare_designs(designs, prior, key=_key(args.seed), n=args.n, sh_lmax=args.sh)
    if args.json:
        _print_json({"prior": prior.describe(), "rows": rows})
    else:
        sys.stdout.write(table_markdown(rows) + "\n")
    return 0


def _comparison_presets(prior_args: argparse.Namespace, k: int) -> dict:
    """The presets the main job compares its optimized design with."""
    from probeopt.design import outdoor_preset, preset

    names = {14: ["14d", "14d-indoor"], 6: ["6d"], 110: ["110d"]}.get(k, [])
    out = {name: preset(name) for name in names}
    if k == 14 and prior_args.prior == "sunpath" and prior_args.date:
        out["14d-outdoor"] = outdoor_preset(
            prior_args.lat, prior_args.lon, prior_args.date[0], tz=prior_args.tz
        )
    out.setdefault("14d", preset("14d"))
    return out


def _cmd_design(args: argparse.Namespace) -> int:
    from probeopt._atomic import atomic_folder, write_text
    from probeopt.design import save_design
    from probeopt.fabricate import export_probe
    from probeopt.optimize import compare_designs, table_markdown
    from probeopt.plot import partition_figure, plot_loss_history, save_figure

    _enable_float64()
    parameters = _parameters(args)
    prior = _prior_from_args(args)
    say = _progress(args) or (lambda message: None)
    # Refuse a non-empty folder before minutes of work; atomic_folder checks again at the end.
    _output_folder(args.output, force=args.force)
    say(f"optimizing a k = {args.k} design for the {prior.describe()['kind']} prior")
    solution = _run_optimize(args, prior)
    design = solution.design
    say("evaluating against the presets and SH-25 on held-out samples")
    methods = {"optimized": design, **_comparison_presets(args, args.k)}
    rows = compare_designs(methods, prior, key=_key(args.seed + 1), n=args.n_test)
    with atomic_folder(args.output, force=args.force) as staging:
        save_design(design, staging / "design.json")
        _write_json(staging / "evaluation.json", {"prior": prior.describe(), "rows": rows})
        write_text(staging / "evaluation.md", table_markdown(rows) + "\n")
        save_figure(
            partition_figure(design, sun_path=_prior_sun_path(design)), staging / "partition.png"
        )
        save_figure(plot_loss_history(solution.history).figure, staging / "loss_history.png")
        say("exporting the printable probe")
        exported = export_probe(design, staging / "export", parameters=parameters, progress=say)
    files = [
        "design.json",
        "evaluation.json",
        "evaluation.md",
        "partition.png",
        "loss_history.png",
        *(f"export/{f}" for f in sorted(exported.files)),
    ]
    if args.json:
        _print_json({"output": str(args.output), "outcome": solution.message, "rows": rows,
                     "files": files})  # fmt: skip
    else:
        sys.stdout.write(table_markdown(rows) + "\n")
        sys.stdout.write(f"wrote the optimized design and its printable probe to {args.output}/\n")
    return 0


# --- lighting priors (shared by prior preview, optimize, evaluate, render, design) ---------


def _add_prior_options(
    p: argparse.ArgumentParser, *, default: str | None = None, required: bool = True
) -> None:
    g = p.add_argument_group("lighting prior")
    g.add_argument(
        "--prior",
        choices=("indoor", "sunpath", "hdri"),
        default=default,
        required=required and default is None,
        help=f"the prior (default {default})" if default else "the prior",
    )
    g.add_argument("--lat", type=_latitude, help="sunpath: latitude, degrees north")
    g.add_argument("--lon", type=_finite, help="sunpath: longitude, degrees east")
    g.add_argument("--date", action="append", help="sunpath: a day YYYY-MM-DD (repeatable)")
    g.add_argument("--dates", help="sunpath: a date range FIRST..LAST (both included)")
    g.add_argument("--hours", help="sunpath: clock hours H0-H1 in --tz (default: all daylight)")
    g.add_argument("--tz", default="UTC", help="sunpath: IANA time zone of the dates and hours")
    g.add_argument("--hdri", type=_path, action="append", help="hdri: a folder or file of maps")


def _prior_from_args(args: argparse.Namespace):
    from probeopt.lighting import HDRIPrior, IndoorPrior, SunPathPrior

    sun_options = {
        "--lat": args.lat,
        "--lon": args.lon,
        "--date": args.date,
        "--dates": args.dates,
        "--hours": args.hours,
    }
    given_sun = [flag for flag, value in sun_options.items() if value is not None]
    if args.prior != "sunpath" and given_sun:
        raise UsageError(f"{given_sun[0]} only applies to --prior sunpath")
    if args.prior != "hdri" and args.hdri:
        raise UsageError("--hdri only applies to --prior hdri")
    if args.prior == "indoor":
        return IndoorPrior()
    if args.prior == "hdri":
        if not args.hdri:
            raise UsageError("--prior hdri needs --hdri DIR (a folder of .hdr/.exr maps)")
        return HDRIPrior([str(p) for p in args.hdri])
    missing = [flag for flag in ("--lat", "--lon") if sun_options[flag] is None]
    if missing:
        raise UsageError(f"--prior sunpath needs {' and '.join(missing)}")
    if args.date and args.dates:
        raise UsageError("give --date or --dates, not both")
    if not args.date and not args.dates:
        raise UsageError("--prior sunpath needs --date YYYY-MM-DD or --dates FIRST..LAST")
    date_range = None
    if args.dates:
        first, sep, last = args.dates.partition("..")
        if not sep:
            raise UsageError(f"--dates must look like FIRST..LAST, got {args.dates!r}")
        date_range = (first, last)
    hours = None if args.hours is None else _hours(args.hours)
    return SunPathPrior(
        args.lat, args.lon, dates=args.date, date_range=date_range, hours=hours, tz=args.tz
    )


def _key(seed: int):
    import jax

    return jax.random.key(seed)


def _cmd_sky(args: argparse.Namespace) -> int:
    from probeopt.lighting import save_envmap, sky_envmap
    from probeopt.solar import parse_time

    _enable_float64()
    if args.output.suffix.lower() not in {".exr", ".hdr"}:
        raise UsageError(f"output {str(args.output)!r} must end in .exr or .hdr")
    env = sky_envmap(
        args.lat,
        args.lon,
        parse_time(args.time),
        turbidity=args.turbidity,
        ground_albedo=args.ground_albedo,
        height=args.height,
    )
    save_envmap(args.output, env)
    return 0


def _cmd_prior_preview(args: argparse.Namespace) -> int:
    from probeopt.plot import prior_gallery, save_figure

    _enable_float64()
    if args.n < 1:
        raise UsageError(f"-n must be >= 1, got {args.n}")
    if args.output.suffix.lower() not in {".png", ".pdf", ".svg"}:
        raise UsageError(f"output {str(args.output)!r} must end in .png, .pdf or .svg")
    prior = _prior_from_args(args)
    save_figure(prior_gallery(prior, _key(args.seed), args.n, height=args.height), args.output)
    return 0


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size must look like WxH, e.g. 256x256, got {text!r}"
        ) from None
    if not (8 <= w <= 8192 and 8 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size must be within 8..8192 pixels a side, got {text}")
    return w, h


def _cmd_render(args: argparse.Namespace) -> int:
    import jax

    from probeopt._atomic import atomic_folder
    from probeopt.design import load_design
    from probeopt.lighting import load_envmap
    from probeopt.render import render_comparison

    _enable_float64()
    if args.env is not None and args.prior is not None:
        raise UsageError("give --env FILE or --prior ..., not both")
    if args.env is None and args.prior is None:
        raise UsageError("give --env FILE (an .exr/.hdr map) or --prior ... --sample N")
    designs = {}
    for path in args.designs:
        design = load_design(path)
        name = design.name if design.name not in designs else f"{design.name} ({path.stem})"
        designs[name] = design
    key = _key(args.seed)
    grid = None
    if args.env is not None:
        environment = load_envmap(args.env)
    else:
        from probeopt.sphere import fibonacci_grid

        prior = _prior_from_args(args)
        grid = fibonacci_grid(2**14)
        batch = prior.sample(jax.random.fold_in(key, args.sample), 1, grid, split="test")
        environment = batch
    result = render_comparison(
        designs,
        args.scene,
        environment,
        spp=args.spp,
        size=args.size,
        key=key,
        grid=grid,
        progress=None if args.quiet else True,
    )
    with atomic_folder(args.output, force=args.force) as staging:
        result.write(staging)
    if args.json:
        _print_json({"output": str(args.output), "metrics": result.metrics})
    else:
        sys.stdout.write(result.markdown() + "\n")
    return 0


# --- parser ---------------------------------------------------------------------------------


def _path(value: str) -> pathlib.Path:
    return pathlib.Path(value)


def _build_parser() -> _Parser:
    from probeopt import __version__

    parser = _Parser(
        prog="probeopt",
        description="Design, optimize and export 3D-printable shading probes.",
    )
    parser.add_argument("--version", action="version", version=f"probeopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name: str, handler: Callable[[argparse.Namespace], int], help: str) -> _Parser:
        p = sub.add_parser(name, help=help, description=help)
        p.set_defaults(handler=handler)
        return p

    from probeopt.design import PRESET_NAMES

    p = command("preset", _cmd_preset, "Write one of the paper's preset designs to a file.")
    p.add_argument("name", choices=PRESET_NAMES, help="the preset")
    p.add_argument("-o", "--output", type=_path, required=True, help="design file to write")
    p.add_argument("--lat", type=_latitude, help="14d-outdoor: latitude, degrees north")
    p.add_argument("--lon", type=_finite, help="14d-outdoor: longitude, degrees east")
    p.add_argument("--date", help="14d-outdoor: the day, YYYY-MM-DD")
    p.add_argument(
        "--hours", help="14d-outdoor: clock hours H0-H1 in --tz (default: the whole daylight)"
    )
    p.add_argument("--tz", default="UTC", help="IANA time zone of --hours (default UTC)")

    p = command("sun", _cmd_sun, "Solar position by the NREL SPA (degrees; azimuth from North).")
    p.add_argument("--lat", type=_latitude, required=True, help="latitude, degrees north")
    p.add_argument("--lon", type=_finite, required=True, help="longitude, degrees east")
    p.add_argument("--elevation", type=_finite, default=0.0, help="site elevation, m")
    p.add_argument("--pressure", type=_finite, default=1013.25, help="pressure, hPa")
    p.add_argument("--temperature", type=_finite, default=12.0, help="temperature, °C")
    p.add_argument(
        "--delta-t", type=_finite, default=None, help="ΔT = TT − UT1, s (default: model)"
    )
    p.add_argument("--delta-ut1", type=_finite, default=0.0, help="ΔUT1 = UT1 − UTC, s")
    p.add_argument("--time", action="append", help="an instant, ISO-8601 with Z or offset")
    p.add_argument("--date", help="every --step minutes over this UTC day, YYYY-MM-DD")
    p.add_argument("--step", type=_finite, default=None, help="minutes between --date samples")
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("info", _cmd_info, "Print the partition geometry of a design file.")
    p.add_argument("design", type=_path, help="a probeopt.design/1 JSON file")
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("plot", _cmd_plot, "Plot a design's partition: an equirect map and a 3D view.")
    p.add_argument("design", type=_path, help="a probeopt.design/1 JSON file")
    p.add_argument("-o", "--output", type=_path, required=True, help="image to write (.png)")

    p = command(
        "design",
        _cmd_design,
        "The main job: make a probe design for a lighting prior and export it to a folder.",
    )
    p.add_argument(
        "-o", "--output", type=_path, default=pathlib.Path("probe-design"), help="output folder"
    )
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    _add_prior_options(p, default="indoor")
    _optimize_options(p, default_k=14)
    p.add_argument("--n-test", type=int, default=128, help="held-out samples for the table")
    _fabrication_options(p)

    p = command("optimize", _cmd_optimize, "Optimize a design's partition for a lighting prior.")
    _add_prior_options(p)
    _optimize_options(p, default_k=None)
    p.add_argument("-o", "--output", type=_path, required=True, help="design file to write")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = command(
        "evaluate",
        _cmd_evaluate,
        "Compare designs and SH on held-out prior samples (radiance, shading, shadow errors).",
    )
    p.add_argument("designs", type=_path, nargs="+", help="probeopt.design/1 JSON files")
    _add_prior_options(p, required=False)
    p.add_argument("--sh", type=_sh_list, default=[4], help="SH baselines by count (default 25)")
    p.add_argument("-n", type=int, default=256, help="held-out samples (default 256)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the held-out samples")
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("sky", _cmd_sky, "Write a clear-sky environment map (Preetham sky, SPA sun).")
    p.add_argument("--lat", type=_latitude, required=True, help="latitude, degrees north")
    p.add_argument("--lon", type=_finite, required=True, help="longitude, degrees east")
    p.add_argument("--time", required=True, help="the instant, ISO-8601 with Z or an offset")
    p.add_argument("--turbidity", type=_finite, default=3.0, help="Preetham turbidity (1.7-10)")
    p.add_argument("--ground-albedo", type=_finite, default=0.2, help="ground albedo (0-1)")
    p.add_argument("--height", type=int, default=256, help="map height in pixels (width 2x)")
    p.add_argument("-o", "--output", type=_path, required=True, help="map to write (.exr/.hdr)")

    p = command("prior", None, "Lighting priors.")
    prior_sub = p.add_subparsers(dest="prior_command", required=True, parser_class=_Parser)
    q = prior_sub.add_parser(
        "preview", help="a gallery of samples", description="Write a gallery of prior samples."
    )
    q.set_defaults(handler=_cmd_prior_preview)
    _add_prior_options(q)
    q.add_argument("-n", type=int, default=16, help="number of samples (default 16)")
    q.add_argument("--seed", type=int, default=0, help="PRNG seed")
    q.add_argument("--height", type=int, default=64, help="height of each sample image")
    q.add_argument("-o", "--output", type=_path, required=True, help="gallery image (.png)")

    p = command(
        "render",
        _cmd_render,
        "Render a scene with Monte Carlo ground truth and PRT from designs and SH-25.",
    )
    p.add_argument("designs", type=_path, nargs="+", help="probeopt.design/1 JSON files")
    p.add_argument("--scene", default="poles", help="poles, blob, or a mesh file")
    p.add_argument("--env", type=_path, help="an environment map (.exr/.hdr/.npy)")
    _add_prior_options(p, required=False)
    p.add_argument("--sample", type=int, default=0, help="which held-out prior sample")
    p.add_argument("--spp", type=int, default=64, help="Monte Carlo samples per pixel")
    p.add_argument("--size", type=_size, default=(256, 256), help="image size WxH")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed")
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="machine-readable metrics")
    p.add_argument("--quiet", action="store_true", help="no progress bars")

    p = command(
        "export",
        _cmd_export,
        "Export a design as a printable probe: STL/3MF parts, tables, marker board, response.",
    )
    p.add_argument("design", type=_path, help="a probeopt.design/1 JSON file")
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    _fabrication_options(p)
    return parser


def _optimize_options(p: argparse.ArgumentParser, *, default_k: int | None) -> None:
    g = p.add_argument_group("optimizer")
    if default_k is None:
        g.add_argument("--k", type=int, required=True, help="number of patches (>= 4)")
    else:
        g.add_argument("--k", type=int, default=default_k, help=f"patches (default {default_k})")
    g.add_argument("--loss", choices=("shading", "radiance"), default="shading", help="objective")
    g.add_argument("--seed", type=int, default=0, help="PRNG seed (same seed, same design)")
    g.add_argument("--steps", type=int, default=300, help="optimizer steps per start")
    g.add_argument("--n-train", type=int, default=256, help="training environments")


def _fabrication_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("printed probe (millimetres; unset sizes are chosen automatically)")
    g.add_argument("--radius-mm", type=_finite, help="outer radius R of the shell (default 30)")
    g.add_argument("--kernel-radius-mm", type=_finite, help="inradius r of the white kernel")
    g.add_argument("--patch-radius-mm", type=_finite, help="radius a of each patch disk")
    g.add_argument("--min-wall-mm", type=_finite, help="thinnest shell wall (default 1.2)")
    g.add_argument("--clearance-mm", type=_finite, help="kernel-to-shell gap (default 0.2)")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``probeopt`` script. Returns the exit code."""
    try:
        args = _build_parser().parse_args(argv)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            code = args.handler(args)
        for w in caught:
            sys.stderr.write(f"probeopt: warning: {w.message}\n")
        return code
    except UsageError as e:
        sys.stderr.write(f"{e}\n")
        return EXIT_USAGE
    except (ValueError, OSError) as e:
        sys.stderr.write(f"probeopt: error: {_one_line(e)}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("probeopt: interrupted\n")
        return 130


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


if __name__ == "__main__":
    sys.exit(main())
