"""The capture command: photos or videos of the printed probe → coefficients.json."""

import argparse
import sys

from ._activity import Activity
from ._common import UsageError, _configure_jax, _output_folder, _print_json


def _add_capture_options(p: argparse.ArgumentParser) -> None:
    from ._common import _integer, _number, _path

    p.add_argument("design_dir", type=_path, help="the folder `probeopt export` wrote")
    p.add_argument("inputs", type=_path, nargs="+", help="photos and/or videos of the probe")
    p.add_argument(
        "--intrinsics",
        type=_path,
        help="camera intrinsics (probeopt JSON or OpenCV YAML); default: calibrate from the "
        "frames' views of the board",
    )
    p.add_argument(
        "--gamma",
        default=None,
        help="camera transfer: srgb, a gamma such as 2.2, or a response-curve file "
        "(default: the tables' conversion, else srgb)",
    )
    p.add_argument(
        "--exposure", type=_number(above=0), default=1.0, help="scale k to radiance (1: relative)"
    )
    p.add_argument(
        "--albedo",
        type=_number(above=0, at_most=1),
        default=None,
        help="patch albedo (default: tables')",
    )
    p.add_argument("--no-calibration", action="store_true", help="do not apply response Q")
    p.add_argument(
        "--placement",
        choices=("estimate", "nominal"),
        default="estimate",
        help="where the probe stands on its board: estimate it from the patches (default; "
        "refused beyond probeopt.capture.CaptureSettings' max_offset_mm / max_yaw_deg) or "
        "take it exactly on the printed footprint",
    )
    p.add_argument("--every", type=_integer(1), default=1, help="use every N-th video frame")
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="print coefficients.json")
    p.add_argument("--quiet", action="store_true", help="no progress and no messages on stderr")
    from ._reconstruct import _add_sun_options

    _add_sun_options(
        p,
        site_help=" (default with --lat/--lon: the photos' EXIF DateTimeOriginal with its "
        "OffsetTimeOriginal)",
    )


def _lighting_wanted(args: argparse.Namespace) -> bool:
    """Whether lighting.json is written: always when OpenEXR can write its sky map; without
    OpenEXR only a request for it (sun or reconstruction options) makes a missing one an error."""
    from probeopt.lighting.images import check_format_available

    from ._reconstruct import _sun_known

    try:
        check_format_available(args.output / "lighting.sky.exr")
    except (ValueError, OSError):
        if _sun_known(args) or args.reconstruction is not None:
            raise
        return False
    return True


def _check_views(args: argparse.Namespace) -> None:
    """Without --intrinsics the camera is calibrated from the photos' views of the board, which
    needs several: refuse fewer before reading them (a video may hold enough frames)."""
    from probeopt.capture import VIDEO_SUFFIXES

    if args.intrinsics is not None or any(p.suffix.lower() in VIDEO_SUFFIXES for p in args.inputs):
        return
    if len(args.inputs) < 3:
        raise UsageError(
            f"{len(args.inputs)} photo(s) and no --intrinsics: give the camera's intrinsics "
            "(--intrinsics FILE, from calibrate_camera or a pinhole model), or at least 3 "
            "photos showing the board, from which capture calibrates the camera itself"
        )


def _cmd_capture(args: argparse.Namespace) -> int:
    from probeopt.capture import lighting_summary

    from ._reconstruct import _check_sun_options

    _configure_jax()
    if args.every < 1:
        raise UsageError(f"--every must be >= 1, got {args.every}")
    if not args.exposure > 0:
        raise UsageError(f"--exposure must be > 0, got {args.exposure}")
    reconstruction = _check_sun_options(args, time_from_photos=True)
    _check_views(args)
    _output_folder(args.output, force=args.force)
    lit = _lighting_wanted(args)
    with Activity(args) as activity:
        result, lit, files = _capture_job(args, reconstruction, lit, activity)
    if not args.quiet:
        if result.placement.estimated:
            spread, _ = result.placement.spread()
            sys.stderr.write(
                f"probeopt: the probe stands {result.placement.placement.describe()} off its "
                "printed footprint; the patches were read there"
                + ("" if spread is None else f" (per-frame spread {spread:.2f} mm)")
                + "\n"
            )
        for message in result.messages:
            sys.stderr.write(f"probeopt: {message}\n")
        if not lit:
            sys.stderr.write(
                "probeopt: lighting.json not written: its sky map needs OpenEXR "
                "(pip install 'probeopt[hdr]')\n"
            )
    seen = int(result.seen.sum())
    if args.json:
        _print_json(result.to_json())
    else:
        if lit:
            import json

            document = json.loads((args.output / "lighting.json").read_text(encoding="utf-8"))
            sys.stdout.write(lighting_summary(document) + "\n")
        sys.stdout.write(
            f"{seen} of {result.probe.k} patches measured from "
            f"{sum(r.pose is not None for r in result.frames)} of {len(result.frames)} frames; "
            f"wrote {', '.join(str(f) for f in files.values())}\n"
        )
    return 0


def _capture_job(args: argparse.Namespace, reconstruction, lit: bool, activity: Activity):
    """Read the frames, reconstruct the lighting and write the outputs: (result, lit, files)."""
    from probeopt.capture import (
        VIDEO_SUFFIXES,
        CaptureError,
        Placement,
        capture,
        fit_probe_estimator,
        load_probe,
        photos_time,
        read_frames,
        readings_reconstruction,
        reconstruct_readings,
    )
    from probeopt.model import save_estimator
    from probeopt.solar import parse_time

    from ._common import _key
    from ._options import _with_flags
    from ._reconstruct import _estimator_plan, _probe_sun, _sun_known, _sun_line

    try:
        probe = load_probe(args.design_dir)
        time, time_note = None if args.time is None else parse_time(args.time), None
        if time is None and args.lat is not None:
            time, time_note = photos_time(args.inputs)
        design = probe.export.design
        sun = _probe_sun(args, time)
        estimator, prior, train, prior_line = (
            _estimator_plan(
                args, args.design_dir, design, reconstruction, time, args.output / "lighting.json"
            )
            if lit
            else (None, None, None, None)
        )
        photos = [p for p in args.inputs if p.suffix.lower() not in VIDEO_SUFFIXES]
        videos = len(args.inputs) - len(photos)
        activity.say(
            f"reading {len(photos)} photo(s)"
            + (f" and {videos} video(s), 1 in {args.every} of their frames" if videos else "")
            + ("" if args.intrinsics else ", calibrating the camera from them")
        )
        with activity.counter("frames", None if videos else len(photos)) as advance:
            result = capture(
                probe,
                read_frames(args.inputs, every=args.every),
                intrinsics=args.intrinsics,
                transfer=args.gamma,
                exposure=args.exposure,
                albedo=args.albedo,
                calibrated=not args.no_calibration,
                placement="estimate" if args.placement == "estimate" else Placement(),
                sun=None if sun is None else sun.direction,
                progress=lambda index: advance(1),
            )
        lighting, extra = None, {}
        if lit and args.reconstruction is None and not result.seen.all():
            # Patches no frame saw: the prior's estimate fills them (flagged as estimated).
            reconstruction = readings_reconstruction(_sun_known(args), all_seen=False)
            estimator, prior, train, prior_line = _estimator_plan(
                args, args.design_dir, design, reconstruction, time, args.output / "lighting.json"
            )
        if lit and (
            _sun_known(args) or args.reconstruction is not None or reconstruction.prior is not None
        ):
            # After the frames were read (their errors are one line of their own), before
            # any training.
            activity.note(
                f"understood: --reconstruction {reconstruction.name}; {_sun_line(sun, time_note)}"
                + (f"; {prior_line}" if prior_line else "")
            )
        if lit:
            if prior is not None:
                activity.say(f"training the {reconstruction.name} estimate on the prior")
                estimator = fit_probe_estimator(design, prior, reconstruction, key=_key(args.seed))
                extra[train.name] = lambda path: save_estimator(
                    path,
                    estimator,
                    design,
                    reconstruction=reconstruction.describe(),
                    prior=prior.describe(),
                )
            activity.say("reconstructing the lighting and writing the outputs")
            lighting = reconstruct_readings(
                design,
                result.readings(),
                reconstruction=reconstruction,
                sun=sun,
                response=probe.response if not args.no_calibration else None,
                estimator=estimator,
            )
        files = result.write(args.output, force=args.force, lighting=lighting, sun=sun, extra=extra)
    except CaptureError as e:
        raise UsageError(f"probeopt: capture: {_with_flags(' '.join(str(e).split()))}") from None
    return result, lit, files
