"""Option groups shared by several commands, and the library objects they build."""

import argparse

from ._common import (
    UsageError,
    _hours,
    _integer,
    _latitude,
    _longitude,
    _number,
    _path,
    _zone,
)


def _add_prior_options(
    p: argparse.ArgumentParser, *, default: str | None = None, required: bool = True
) -> None:
    from probeopt.lighting.images import CONVENTIONS
    from probeopt.lighting.priors import HDRI_UNITS

    g = p.add_argument_group("lighting prior")
    g.add_argument(
        "--prior",
        choices=("indoor", "sunpath", "hdri"),
        default=default,
        required=required and default is None,
        help=f"the prior (default {default})" if default else "the prior",
    )
    g.add_argument("--lat", type=_latitude, help="sunpath: latitude, degrees north")
    g.add_argument("--lon", type=_longitude, help="sunpath: longitude, degrees east")
    g.add_argument("--date", action="append", help="sunpath: a day YYYY-MM-DD (repeatable)")
    g.add_argument("--dates", help="sunpath: a date range FIRST..LAST (both included)")
    g.add_argument("--hours", help="sunpath: clock hours H0-H1 in --tz (default: all daylight)")
    g.add_argument(
        "--tz",
        help="sunpath: IANA time zone of the dates and hours (needed with --hours; else UTC)",
    )
    g.add_argument("--hdri", type=_path, action="append", help="hdri: a folder or file of maps")
    g.add_argument(
        "--keep-orientation",
        action="store_true",
        help="hdri: keep each map's own orientation (North-aligned maps of the site) instead of "
        "turning every sample by a random yaw and tilt",
    )
    g.add_argument(
        "--test-files",
        help="hdri: the maps held out for the held-out errors: a count N (ranked by a hash of "
        "the name) or names a.exr,b.hdr (default: --test-fraction)",
    )
    g.add_argument(
        "--test-fraction",
        type=_number(at_least=0, below=1),
        help="hdri: share of the maps held out, in [0, 1); 0 trains on every map and reports "
        "no held-out error (default: the library's, 0.25)",
    )
    g.add_argument(
        "--convention",
        choices=CONVENTIONS,
        help="hdri (and render's --env): the maps' lat-long layout, the engine they were made "
        "for (default probeopt: centre column North, ENU; docs/lighting.md)",
    )
    g.add_argument(
        "--hdri-units",
        choices=HDRI_UNITS,
        help="hdri: what the maps' values are: relative (the default; any scale) or absolute "
        "(calibrated radiance, W/(m²·sr))",
    )


def _prior_from_args(args: argparse.Namespace):
    from probeopt.lighting import IndoorPrior, SunPathPrior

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
    hdri_options = {
        "--hdri": args.hdri,
        "--keep-orientation": args.keep_orientation or None,
        "--convention": args.convention,
        "--hdri-units": args.hdri_units,
        "--test-files": args.test_files,
        "--test-fraction": args.test_fraction,
    }
    given_hdri = [flag for flag, value in hdri_options.items() if value is not None]
    if args.prior != "hdri" and given_hdri:
        also = " (or render's --env)" if given_hdri[0] == "--convention" else ""
        raise UsageError(f"{given_hdri[0]} only applies to --prior hdri{also}")
    if args.prior == "indoor":
        return IndoorPrior()
    if args.prior == "hdri":
        if not args.hdri:
            raise UsageError("--prior hdri needs --hdri DIR (a folder of .hdr/.exr maps)")
        return _hdri_prior(args)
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
        args.lat, args.lon, dates=args.date, date_range=date_range, hours=hours, tz=_zone(args)
    )


def _hdri_prior(args: argparse.Namespace):
    """The HDRI prior of --hdri, --keep-orientation, --test-files and --test-fraction; a bad
    split is one line naming its flag."""
    from probeopt.lighting import HDRIPrior
    from probeopt.lighting.priors import Augmentation

    split = {}
    if args.test_files is not None and args.test_fraction is not None:
        raise UsageError("give --test-files or --test-fraction, not both")
    if args.test_fraction is not None:
        if not 0.0 <= args.test_fraction < 1.0:
            raise UsageError(f"--test-fraction must lie in [0, 1), got {args.test_fraction:g}")
        split["test_fraction"] = args.test_fraction
    if args.test_files is not None:
        text = args.test_files.strip()
        split["test_files"] = (
            int(text) if text.isdigit() else [n.strip() for n in text.split(",") if n.strip()]
        )
    options = {"random_yaw": not args.keep_orientation}
    # Unset options stay the library's (`HDRIPrior`'s defaults), never copied here.
    given = {"convention": args.convention, "units": args.hdri_units}
    options.update({k: v for k, v in given.items() if v is not None})
    if args.keep_orientation:
        # Maps aligned to the site keep their horizon too: no tilt (exposure and white balance
        # still vary).
        options["augmentation"] = Augmentation(tilt_deg=0.0)
    try:
        return HDRIPrior([str(p) for p in args.hdri], **options, **split)
    except ValueError as e:
        message = _with_flags(" ".join(str(e).split()))
        if "--test-files" in message or "--test-fraction" in message:
            raise UsageError(message) from None
        raise


#: The argparse types of --k and of the printed probe's sizes (mm): refused while parsing.
_K = _integer(4, " (a probe needs at least 4 patches)")
_MM = _number(above=0)


def _optimize_options(p: argparse.ArgumentParser, *, default_k: int | None) -> None:
    g = p.add_argument_group("optimizer")
    if default_k is None:
        g.add_argument("--k", type=_K, required=True, help="number of patches (>= 4)")
    else:
        g.add_argument("--k", type=_K, default=default_k, help=f"patches (default {default_k})")
    g.add_argument("--loss", choices=("shading", "radiance"), default="shading", help="objective")
    _reconstruction_option(g)
    g.add_argument("--seed", type=_integer(0), default=0, help="PRNG seed (same seed, same design)")
    g.add_argument(
        "--camera-elevation",
        metavar="LO[,HI]",
        help="camera elevations in degrees above the board the probe will be photographed "
        "from, recorded in the design (default: the library's, 15 to 90; a lower LO needs a "
        "stand that raises the probe)",
    )
    g.add_argument(
        "--observable",
        action="store_true",
        help="require every patch to be observable from --camera-elevation (costs some error)",
    )
    # Unset sizes are the library's (`probeopt.optimize.design`), never copied here.
    g.add_argument(
        "--steps", type=_integer(1), help="optimizer steps per start (default: the library's)"
    )
    g.add_argument(
        "--n-train",
        type=_integer(1),
        help="training environments (default: the library's for the prior, "
        "probeopt.optimize.default_n_train; more for the varied indoor rooms)",
    )
    g.add_argument(
        "--n-val",
        type=_integer(1),
        help="validation environments, which choose the winner (default: the library's)",
    )
    g.add_argument(
        "--anchor",
        type=_number(at_least=0),
        metavar="LAMBDA",
        help="pull each start's directions toward the start itself (a preset start: the "
        "preset), λ (k/4π) mean |d − d0|²: λ in loss units per squared mean cell spacing; 0 "
        "turns it off (default: the library's for the prior, "
        "probeopt.optimize.default_anchor)",
    )


def _camera_options(args: argparse.Namespace) -> dict:
    """design()'s `camera_elevation_deg` and `observable` from --camera-elevation and
    --observable (checked); unset, the library's defaults."""
    out: dict = {"observable": bool(getattr(args, "observable", False))}
    text = getattr(args, "camera_elevation", None)
    if text is None:
        return out
    from probeopt.design import check_camera_elevation

    parts = text.split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        values = []
    if len(values) == 1:
        values.append(90.0)
    try:
        if len(values) != 2:
            raise ValueError
        out["camera_elevation_deg"] = check_camera_elevation(values)
    except ValueError:
        raise UsageError(
            f"--camera-elevation must be LO or LO,HI in degrees with -90 <= LO < HI <= 90, "
            f"got {text!r}"
        ) from None
    return out


def _design_anchor(args: argparse.Namespace) -> dict[str, float]:
    """design()'s `anchor` from --anchor (checked while parsing); unset, the library's."""
    value = getattr(args, "anchor", None)
    return {} if value is None else {"anchor": value}


def _design_sizes(args: argparse.Namespace) -> dict[str, int]:
    """The optimizer sizes given on the command line (checked); the rest stay the library's."""
    given = {"steps": args.steps, "n_train": args.n_train, "n_val": args.n_val}
    for name, value in given.items():
        if value is not None and value < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    return {name: value for name, value in given.items() if value is not None}


def _fabrication_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("printed probe (millimetres; unset sizes are chosen automatically)")
    g.add_argument("--radius-mm", type=_MM, help="outer radius R of the shell (default 30)")
    g.add_argument("--kernel-radius-mm", type=_MM, help="inradius r of the white kernel")
    g.add_argument("--patch-radius-mm", type=_MM, help="radius a of each patch disk")
    g.add_argument("--min-wall-mm", type=_MM, help="thinnest shell wall (default 1.2)")
    g.add_argument(
        "--clearance-mm", type=_number(at_least=0), help="kernel-to-shell gap (default 0.2)"
    )
    g.add_argument(
        "--kernel-albedo",
        type=_number(above=0, at_most=1),
        help="diffuse albedo of the white kernel's material, recorded in tables.json and used by "
        "capture (default 0.8, matte white PLA)",
    )
    g.add_argument(
        "--page-albedo",
        type=_number(at_least=0, at_most=1),
        help="diffuse albedo of the page the probe stands on, modelled in the simulated "
        "response (default 0.85, white office paper)",
    )
    g.add_argument(
        "--camera-pixels",
        type=_number(above=0),
        help="the camera: pixels across the probe's diameter in your photos; the patches are "
        "kept large enough to read (3 px in radius) when the geometry is chosen by the simulated "
        "response (default: the library's, 1000)",
    )
    g.add_argument(
        "--calibration",
        choices=("prior", "white"),
        default="prior",
        help="the calibration Q: fitted on 256 samples of each of the design's priors (the "
        "Zürich sun path and rooms when the design records none; 1-2.5 min), or the white-noise "
        "fit (default prior)",
    )
    g.add_argument(
        "--margin-deg",
        type=_number(above=0, below=45),
        help="how far outside its cell a patch may see when sizes are chosen (default 4.5)",
    )


#: The printed probe's flags and the `ProbeParameters` fields they set: the library's messages
#: name the fields, and the command line shows the flags instead.
_PARAMETER_FLAGS = {
    "shell_radius_mm": "--radius-mm",
    "kernel_radius_mm": "--kernel-radius-mm",
    "patch_radius_mm": "--patch-radius-mm",
    "min_wall_mm": "--min-wall-mm",
    "clearance_mm": "--clearance-mm",
    "target_margin_deg": "--margin-deg",
    "kernel_albedo": "--kernel-albedo",
    "camera_pixels": "--camera-pixels",
    "page_albedo": "--page-albedo",
}


#: The library's argument names that the command line spells as another flag.
_ARGUMENT_FLAGS = {
    **_PARAMETER_FLAGS,
    "latitude": "--lat",
    "longitude": "--lon",
    "dates": "--date",
    "date_range": "--dates",
    "step_minutes": "--step",
    "force=True": "--force",
    "n": "-n",
    "n_train": "--n-train",
    "n_val": "--n-val",
    "n_test": "--n-test",
    "k": "--k",
}
#: Library argument names that are flags of the same name (`time` is --time).
_SAME_FLAGS = (
    "time", "date", "hours", "tz", "turbidity", "ground_albedo", "albedo", "exposure",
    "test_files", "test_fraction", "steps", "bounces", "pressure", "temperature",
    "intrinsics", "every",
)  # fmt: skip


def _with_flags(message: str) -> str:
    """``message`` with each library argument name it quotes in backticks (`ProbeParameters`
    fields, `time`, `tz`, ...) replaced by the flag a user types."""
    for name, flag in _ARGUMENT_FLAGS.items():
        message = message.replace(f"`{name}`", flag)
    for name in _SAME_FLAGS:
        message = message.replace(f"`{name}`", "--" + name.replace("_", "-"))
    return message


def _parameters(args: argparse.Namespace):
    from probeopt.fabricate import ProbeParameters

    given = {
        field: getattr(args, flag.removeprefix("--").replace("-", "_"))
        for field, flag in _PARAMETER_FLAGS.items()
    }
    # Without --radius-mm, a design too big for the default shell gets the smallest R that fits.
    chosen = {k: v for k, v in given.items() if v is not None}
    return ProbeParameters(**chosen, auto_shell_radius="shell_radius_mm" not in chosen)


def _reconstruction_option(p) -> None:
    p.add_argument(
        "--reconstruction",
        help="how the probe's readings become lighting: piecewise (the paper's), sun (the sun "
        "as a light from the SPA), prior (the prior's linear estimate) or sun+prior (default: "
        "the library's for the prior, probeopt.optimize.default_reconstruction)",
    )


def _reconstruction_named(name: str):
    """The library's reconstruction called `name`, or one line naming --reconstruction."""
    from probeopt.model import RECONSTRUCTIONS, reconstruction_from_name

    try:
        return reconstruction_from_name(name)
    except ValueError:
        raise UsageError(
            f"--reconstruction must be one of {', '.join(RECONSTRUCTIONS)}, got {name!r}"
        ) from None


def _reconstruction(args: argparse.Namespace, prior):
    """(the --reconstruction as a library object, a phrase for the echo)."""
    from probeopt.optimize import default_reconstruction

    if args.reconstruction is None:
        r = default_reconstruction(prior)
        return r, f"reconstruction {r.name} (the default for this prior)"
    r = _reconstruction_named(args.reconstruction)
    return r, f"reconstruction {r.name}"


def _loss(args: argparse.Namespace, reconstruction):
    """The --loss objective with the reconstruction it scores; None (the library's default
    loss) when neither is given."""
    from probeopt.model import RadianceLoss, ShadingLoss

    if args.loss == "shading":
        return None if args.reconstruction is None else ShadingLoss(reconstruction=reconstruction)
    # The radiance error scores the sky (a sun-aware reconstruction's sun is scored by shading).
    return RadianceLoss(reconstruction=reconstruction)
