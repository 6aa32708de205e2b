"""Commands on the sun and the lighting: sun, sky, prior preview."""

import argparse
import sys

from ._activity import Activity
from ._common import UsageError, _configure_jax, _key, _output_file, _print_json
from ._options import _prior_from_args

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

    _configure_jax()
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


def _cmd_sky(args: argparse.Namespace) -> int:
    from probeopt.lighting import save_envmap
    from probeopt.lighting.outdoor import TURBIDITY_RANGE, sky_envmap
    from probeopt.solar import parse_time

    _configure_jax()
    if args.output.suffix.lower() not in {".exr", ".hdr"}:
        raise UsageError(f"output {str(args.output)!r} must end in .exr or .hdr")
    _output_file(args.output, force=args.force)
    from probeopt.lighting.images import check_format_available

    check_format_available(args.output)
    lo, hi = TURBIDITY_RANGE  # the sky model's own range, checked before any work
    if not lo <= args.turbidity <= hi:
        raise UsageError(f"--turbidity must be within [{lo}, {hi}], got {args.turbidity}")
    if not 0.0 <= args.ground_albedo <= 1.0:
        raise UsageError(f"--ground-albedo must be within [0, 1], got {args.ground_albedo}")
    if args.height < 2:
        raise UsageError(f"--height must be >= 2 pixels, got {args.height}")
    time = parse_time(args.time)
    with Activity(args) as activity:
        activity.say(f"computing the clear sky and the sun at {2 * args.height}x{args.height}")
        env = sky_envmap(
            args.lat,
            args.lon,
            time,
            turbidity=args.turbidity,
            ground_albedo=args.ground_albedo,
            height=args.height,
        )
    save_envmap(args.output, env)
    return 0


def _cmd_prior_preview(args: argparse.Namespace) -> int:
    from probeopt.plot import prior_gallery, save_figure

    _configure_jax()
    if args.n < 1:
        raise UsageError(f"-n must be >= 1, got {args.n}")
    if args.output.suffix.lower() not in {".png", ".pdf", ".svg"}:
        raise UsageError(f"output {str(args.output)!r} must end in .png, .pdf or .svg")
    _output_file(args.output, force=args.force)
    prior = _prior_from_args(args)
    with Activity(args) as activity:
        kind, plural = prior.describe()["kind"], "s" if args.n != 1 else ""
        activity.say(f"sampling {args.n} environment{plural} of the {kind} prior")
        figure = prior_gallery(prior, _key(args.seed), args.n, height=args.height)
    save_figure(figure, args.output)
    return 0
