"""The reconstruct command, and the sun and reconstruction options it shares with capture:
a probe's readings → lighting.json (probeopt.lighting/1) with its sky map."""

import argparse
import pathlib
import sys

from ._activity import Activity
from ._common import (
    UsageError,
    _configure_jax,
    _finite,
    _integer,
    _key,
    _latitude,
    _longitude,
    _number,
    _output_file,
    _path,
)
from ._options import _reconstruction_named


def _add_sun_options(p: argparse.ArgumentParser, *, site_help: str = "") -> None:
    g = p.add_argument_group(
        "sun and reconstruction (the probe frame: x East, y the probe's north mark, z Up)"
    )
    g.add_argument("--time", help=f"the capture's instant, ISO-8601 with Z or an offset{site_help}")
    g.add_argument("--lat", type=_latitude, help="the site's latitude, degrees north")
    g.add_argument("--lon", type=_longitude, help="the site's longitude, degrees east")
    g.add_argument(
        "--sun-azimuth",
        type=_finite,
        help="the sun's azimuth in the probe frame, degrees from the north mark through East "
        "(instead of --time/--lat/--lon)",
    )
    g.add_argument(
        "--sun-elevation",
        type=_number(at_least=-90, at_most=90),
        help="the sun's elevation in the probe frame, degrees",
    )
    g.add_argument(
        "--heading",
        type=_finite,
        help="where the probe's north mark points, degrees east of true North: a true "
        "azimuth A is A - heading in the probe frame (needed with --time for the sun)",
    )
    g.add_argument(
        "--reconstruction",
        help="piecewise, sun, prior or sun+prior (default: probeopt.capture."
        "readings_reconstruction: sun when the sun is known, else piecewise; with the prior's "
        "estimate when some patch is unread)",
    )
    g.add_argument(
        "--estimator",
        type=_path,
        help="prior and sun+prior: a probeopt.estimator/2 file; default: train one (saved as "
        "<output stem>.estimator.json)",
    )
    g.add_argument(
        "--seed", type=_integer(0), default=0, help="PRNG seed of the estimator's training"
    )


def _sun_known(args: argparse.Namespace) -> bool:
    return args.sun_azimuth is not None or args.time is not None or args.lat is not None


def _check_sun_options(args: argparse.Namespace, *, time_from_photos: bool = False):
    """Check the sun and reconstruction options before any work; returns the reconstruction.

    `time_from_photos`: a missing --time with --lat/--lon is read from the photos later."""
    given = {
        "--sun-azimuth": args.sun_azimuth,
        "--sun-elevation": args.sun_elevation,
    }
    if (args.sun_azimuth is None) != (args.sun_elevation is None):
        missing = [flag for flag, v in given.items() if v is None]
        raise UsageError(f"give --sun-azimuth and --sun-elevation together ({missing[0]} missing)")
    site = {"--lat": args.lat, "--lon": args.lon}
    if args.time is not None and None in site.values():
        missing = [flag for flag, v in site.items() if v is None]
        raise UsageError(
            f"--time {args.time} needs the site: {' and '.join(missing)} (the sun's position "
            "depends on where it was seen from)"
        )
    if (args.lat is None) != (args.lon is None):
        raise UsageError("give --lat and --lon together")
    if args.lat is not None and args.time is None and not time_from_photos:
        raise UsageError("--lat/--lon need --time ISO, the capture's instant (with Z or an offset)")
    if args.sun_azimuth is not None and (args.time is not None or args.lat is not None):
        raise UsageError(
            "give the sun either by --sun-azimuth/--sun-elevation (probe frame) or by "
            "--time/--lat/--lon, not both"
        )
    if args.sun_elevation is not None and not -90 <= args.sun_elevation <= 90:
        raise UsageError(
            f"--sun-elevation must be within [-90, 90] degrees, got {args.sun_elevation}"
        )
    if args.heading is not None and args.sun_azimuth is not None:
        raise UsageError(
            "--heading applies to a sun from --time/--lat/--lon; --sun-azimuth is already in "
            "the probe frame"
        )
    if args.time is not None:
        from probeopt.solar import parse_time

        parse_time(args.time)  # its ValueError names `time`, shown as --time
    if args.reconstruction is None:
        from probeopt.capture import readings_reconstruction

        reconstruction = readings_reconstruction(_sun_known(args))
    else:
        reconstruction = _reconstruction_named(args.reconstruction)
    name = reconstruction.name
    if reconstruction.uses_sun:
        if not _sun_known(args):
            raise UsageError(
                f"--reconstruction {name} needs the sun: --time ISO --lat --lon --heading, or "
                "--sun-azimuth/--sun-elevation in the probe frame"
            )
        if args.sun_azimuth is None and args.heading is None:
            raise UsageError(
                f"a heading missing for a sun-aware request (--reconstruction {name} with "
                "--time/--lat/--lon): give --heading DEG, where the probe's north mark points "
                "in degrees east of true North"
            )
    if args.estimator is not None and reconstruction.prior is None:
        raise UsageError("--estimator only applies to --reconstruction prior or sun+prior")
    if args.estimator is not None and not args.estimator.is_file():
        raise UsageError(f"--estimator {str(args.estimator)!r} does not exist")
    return reconstruction


def _probe_sun(args: argparse.Namespace, time=None):
    """The sun in the probe frame (`probeopt.capture.ProbeSun`), or None when it is not known
    (no sun options, or --time without --heading for a reconstruction that does not use it)."""
    from probeopt.capture import given_sun, probe_sun
    from probeopt.solar import parse_time

    if args.sun_azimuth is not None:
        return given_sun(args.sun_azimuth, args.sun_elevation)
    if time is None and args.time is not None:
        time = parse_time(args.time)
    if time is None or args.lat is None or args.heading is None:
        return None
    return probe_sun(time, args.lat, args.lon, heading_deg=args.heading)


def _sun_line(sun, time_note: str | None) -> str:
    if sun is None:
        return "no sun"
    where = f"azimuth {sun.azimuth_deg:.2f}°, elevation {sun.elevation_deg:.2f}° in the probe frame"
    s = sun.source
    if s["from"] != "spa":
        return f"sun at {where} (given)"
    note = f", {time_note}" if time_note else ""
    return (
        f"sun at {where} (SPA at {s['time']}{note}, {s['latitude']:g}° N {s['longitude']:g}° E; "
        f"true azimuth {s['true_azimuth_deg']:.2f}° turned by heading {s['heading_deg']:g}°)"
    )


def _estimator_prior(args: argparse.Namespace, design, time):
    """The prior the estimator is trained for, and where it came from: a sun path at the site
    on the capture's UTC day, else the prior the design records, else the indoor prior."""
    from probeopt.lighting import IndoorPrior

    from ._options import _prior_from_args

    if time is not None and args.lat is not None:
        import numpy as np

        day = str(np.datetime64(time, "D"))
        site = argparse.Namespace(
            prior="sunpath", lat=args.lat, lon=args.lon, date=[day], dates=None, hours=None,
            tz=None, hdri=None, keep_orientation=False, convention=None,
            hdri_units=None, test_files=None, test_fraction=None,
        )  # fmt: skip
        return _prior_from_args(site), "the site and day of the capture"
    if design.prior is not None:
        from probeopt.lighting.priors import prior_from_json

        return prior_from_json(design.prior.to_json()), "the prior the design records"
    return IndoorPrior(), "no site or recorded prior: the indoor prior"


def _estimator_plan(args, probe: pathlib.Path, design, reconstruction, time, out: pathlib.Path):
    """For a reconstruction with a prior: (the estimator of --estimator, checked against the
    design and the reconstruction, or None; else the prior to train one for; the file to
    save a trained one to; a line for the "understood" echo). All None without a prior.
    `probe`: the design file or export folder (an export's estimator.json is used)."""
    from probeopt.model import load_estimator
    from probeopt.optimize import ESTIMATOR_GRID_SIZE, ESTIMATOR_TRAIN

    from ._optimize import _prior_line

    if reconstruction.prior is None:
        return None, None, None, None
    given = args.estimator
    folder = probe / "estimator.json"
    if given is None and probe.is_dir() and folder.is_file():
        # An export folder carries the estimate fitted with the design: use it when it is for
        # this reconstruction.
        fitted = (load_estimator(folder, design)[1].get("reconstruction") or {}).get("name")
        if fitted == reconstruction.name:
            given = folder
    if given is not None:
        args.estimator = given
        estimator, header = load_estimator(args.estimator, design)
        fitted = (header.get("reconstruction") or {}).get("name")
        if fitted is not None and fitted != reconstruction.name:
            raise UsageError(
                f"--estimator {str(args.estimator)!r} was fitted for --reconstruction {fitted}, "
                f"not {reconstruction.name}"
            )
        return estimator, None, None, f"estimator from {str(args.estimator)!r}"
    prior, source = _estimator_prior(args, design, time)
    line = (
        f"{_prior_line(prior)} ({source}); the estimate trained on {ESTIMATOR_TRAIN} "
        f"samples on a {ESTIMATOR_GRID_SIZE}-node grid"
    )
    return None, prior, out.with_name(out.stem + ".estimator.json"), line


def _check_output(path: pathlib.Path, *, force: bool) -> None:
    from probeopt.capture import sky_map_name
    from probeopt.lighting.images import check_format_available

    if path.suffix.lower() != ".json":
        raise UsageError(f"-o {str(path)!r} must end in .json")
    _output_file(path, force=force)
    _output_file(path.with_name(sky_map_name(path)), force=force, flag="-o's sky map")
    check_format_available(path.with_suffix(".exr"))


def _add_reconstruct_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "probe", type=_path, help="a probeopt.design/1 file, or the folder `probeopt export` wrote"
    )
    p.add_argument(
        "--readings", type=_path, required=True, help="a probeopt.readings/1 file (readings.json)"
    )
    p.add_argument("-o", "--output", type=_path, required=True, help="lighting file (.json)")
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite existing output files (the .json, its sky map)",
    )
    p.add_argument("--json", action="store_true", help="print the lighting document")
    p.add_argument("--quiet", action="store_true", help="no progress and no messages on stderr")
    _add_sun_options(p)


def _cmd_reconstruct(args: argparse.Namespace) -> int:
    from probeopt.capture import (
        lighting_summary,
        load_probe_design,
        load_readings,
        reconstruct_readings,
        save_lighting,
    )
    from probeopt.model import save_estimator
    from probeopt.solar import parse_time

    from ._common import _print_json

    _configure_jax()
    reconstruction = _check_sun_options(args)
    _check_output(args.output, force=args.force)
    if not args.probe.exists():
        raise UsageError(
            f"probe {str(args.probe)!r} does not exist (a design file or an export folder)"
        )
    design, response = load_probe_design(args.probe)
    readings = load_readings(args.readings, k=design.k)
    if args.reconstruction is None and not readings.seen.all():
        from probeopt.capture import readings_reconstruction

        reconstruction = readings_reconstruction(_sun_known(args), all_seen=False)
    time = None if args.time is None else parse_time(args.time)
    sun = _probe_sun(args, time)
    estimator, prior, save_to, prior_line = _estimator_plan(
        args, args.probe, design, reconstruction, time, args.output
    )
    if save_to is not None:
        _output_file(save_to, force=args.force, flag="-o's estimator")
    probe = "printed probe (its simulated response)" if response is not None else "ideal probe"
    with Activity(args) as activity:
        activity.note(
            f"understood: {design.name} (k = {design.k}, {probe}), {int(readings.seen.sum())} "
            f"of {readings.k} patches read, --reconstruction {reconstruction.name}; "
            f"{_sun_line(sun, None)}" + (f"; {prior_line}" if prior_line else "")
        )
        if prior is not None:
            from probeopt.capture import fit_probe_estimator

            activity.say(f"training the {reconstruction.name} estimate on the prior")
            estimator = fit_probe_estimator(design, prior, reconstruction, key=_key(args.seed))
        activity.say("reconstructing the lighting")
        lighting = reconstruct_readings(
            design,
            readings,
            reconstruction=reconstruction,
            sun=sun,
            response=response,
            estimator=estimator,
        )
    extra = {"readings": str(args.readings), "probe": str(args.probe)}
    if save_to is not None:
        # The estimator first and the lighting last: an error leaves neither.
        save_estimator(
            save_to,
            estimator,
            design,
            reconstruction=reconstruction.describe(),
            prior=prior.describe(),
        )
        extra["estimator"] = save_to.name
    try:
        document = save_lighting(args.output, design, lighting, sun=sun, extra=extra)
    except BaseException:
        if save_to is not None:
            save_to.unlink(missing_ok=True)
        raise
    if args.json:
        _print_json(document)
        return 0
    wrote = [str(args.output), str(args.output.with_name(document["sky_map"]))]
    if save_to is not None:
        wrote.append(str(save_to))
    sys.stdout.write(lighting_summary(document) + f"\nwrote {', '.join(wrote)}\n")
    return 0
