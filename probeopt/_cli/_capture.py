"""The capture command: photos or videos of the printed probe → coefficients.json."""

import argparse
import sys

from ._common import UsageError, _enable_float64, _output_folder, _print_json


def _add_capture_options(p: argparse.ArgumentParser) -> None:
    from ._common import _path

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
    p.add_argument("--exposure", type=float, default=1.0, help="scale k to radiance (1: relative)")
    p.add_argument("--albedo", type=float, default=None, help="patch albedo (default: tables')")
    p.add_argument("--no-calibration", action="store_true", help="do not apply response Q")
    p.add_argument("--every", type=int, default=1, help="use every N-th video frame")
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="print coefficients.json")
    p.add_argument("--quiet", action="store_true", help="no messages")


def _cmd_capture(args: argparse.Namespace) -> int:
    from probeopt.capture import CaptureError, capture, read_frames

    _enable_float64()
    if args.every < 1:
        raise UsageError(f"--every must be >= 1, got {args.every}")
    if not args.exposure > 0:
        raise UsageError(f"--exposure must be > 0, got {args.exposure}")
    _output_folder(args.output, force=args.force)
    try:
        result = capture(
            args.design_dir,
            read_frames(args.inputs, every=args.every),
            intrinsics=args.intrinsics,
            transfer=args.gamma,
            exposure=args.exposure,
            albedo=args.albedo,
            calibrated=not args.no_calibration,
        )
        result.write(args.output, force=args.force)
    except CaptureError as e:
        raise UsageError(f"probeopt capture: {' '.join(str(e).split())}") from None
    if not args.quiet:
        for message in result.messages:
            sys.stderr.write(f"probeopt: {message}\n")
    seen = int(result.seen.sum())
    if args.json:
        _print_json(result.to_json())
    else:
        sys.stdout.write(
            f"{seen} of {result.probe.k} patches measured from "
            f"{sum(r.pose is not None for r in result.frames)} of {len(result.frames)} frames; "
            f"wrote {args.output / 'coefficients.json'}\n"
        )
    return 0
