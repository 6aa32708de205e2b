"""Shared pieces of the command line: errors, argument types, output helpers."""

import argparse
import json
import os
import pathlib
import sys
from typing import Any

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: reported on one line, exit code 2."""


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _configure_jax() -> None:
    """float64, and the persistent compilation cache in `compilation_cache_dir()` (unless
    turned off), so that a second run starts with its programs compiled."""
    import jax

    from probeopt._jax_cache import MIN_COMPILE_SECONDS, compilation_cache_dir

    jax.config.update("jax_enable_x64", True)
    folder = compilation_cache_dir()
    if folder is not None and jax.config.jax_compilation_cache_dir is None:
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)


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
    # The folder is staged beside itself: its nearest existing ancestor must take new entries.
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise UsageError(f"output {str(path)!r}: cannot write in {str(ancestor)!r}")
    return path


def _hours(text: str) -> tuple[float, float]:
    from probeopt.solar import parse_hours

    return parse_hours(text)


def _zone(args: argparse.Namespace) -> str:
    """The time zone of --dates/--hours: --tz, or UTC. Clock hours need the zone said out loud:
    "14-18" means different instants in every zone, so --hours without --tz is refused."""
    if args.hours is not None and args.tz is None:
        raise UsageError(
            f"--hours {args.hours} needs --tz ZONE, the IANA zone of those clock hours "
            "(e.g. Europe/Berlin, or UTC)"
        )
    return "UTC" if args.tz is None else args.tz


def _latitude(value: str) -> float:
    x = _finite(value)
    if not -90.0 <= x <= 90.0:
        raise argparse.ArgumentTypeError(f"latitude must be within [-90, 90] degrees, got {value}")
    return x


def _longitude(value: str) -> float:
    x = _finite(value)
    if not -180.0 <= x <= 180.0:
        raise argparse.ArgumentTypeError(
            f"longitude must be within [-180, 180] degrees east, got {value}"
        )
    return x


def _finite(value: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {value!r}")
    return x


def _key(seed: int):
    import jax

    return jax.random.key(seed)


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


def _path(value: str) -> pathlib.Path:
    return pathlib.Path(value)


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


def _progress(args: argparse.Namespace):
    if getattr(args, "quiet", False) or args.json:
        return None
    return lambda message: sys.stderr.write(f"probeopt: {message}\n")
