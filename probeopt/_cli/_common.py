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


def _one_line(e: BaseException | str) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _configure_jax() -> None:
    """float64 and the persistent compilation cache in `compilation_cache_dir()` (unless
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


def _output_folder(path: pathlib.Path, *, force: bool, flag: str = "-o") -> pathlib.Path:
    """The command line's one rule for a folder it writes, checked before any work: an existing
    file or non-empty folder is refused unless --force, and the folder that holds it must exist
    (it is never created). The folder is staged beside itself, so that parent must be writable."""
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {str(path)!r} exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UsageError(f"output folder {str(path)!r} is not empty; pass --force to overwrite")
    _parent_exists(path, flag)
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


def _integer(minimum: int, what: str = "", *, maximum: int | None = None):
    """An argparse type: a whole number >= `minimum` (and <= `maximum`; `what` says why, e.g.
    " (patches)"), so that a bad count is refused while the arguments are parsed, before any
    work."""
    expected = (
        f"a whole number >= {minimum}"
        if maximum is None
        else f"a whole number {minimum}..{maximum}"
    )

    def parse(value: str) -> int:
        try:
            n = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}{what}, got {value!r}") from None
        if n < minimum or (maximum is not None and n > maximum):
            raise argparse.ArgumentTypeError(f"expected {expected}{what}, got {value}")
        return n

    parse.__name__ = "integer"
    parse.out_of_range = str(minimum - 1)  # for the contract test: a value this type refuses
    return parse


def _number(
    *,
    above: int | float | None = None,
    at_least: int | float | None = None,
    below: int | float | None = None,
    at_most: int | float | None = None,
):
    """An argparse type: a finite number in the given range (`above`/`below` open bounds,
    `at_least`/`at_most` closed ones), refused while the arguments are parsed."""

    def parse(value: str) -> float:
        x = _finite(value)
        if (
            (above is not None and not x > above)
            or (at_least is not None and not x >= at_least)
            or (below is not None and not x < below)
            or (at_most is not None and not x <= at_most)
        ):
            raise argparse.ArgumentTypeError(f"expected a number {_range_text()}, got {value}")
        return x

    def _range_text() -> str:
        parts = []
        if above is not None:
            parts.append(f"> {above:g}")
        if at_least is not None:
            parts.append(f">= {at_least:g}")
        if below is not None:
            parts.append(f"< {below:g}")
        if at_most is not None:
            parts.append(f"<= {at_most:g}")
        return " and ".join(parts)

    parse.__name__ = "number"
    low = above if above is not None else at_least
    high = below if below is not None else at_most
    parse.out_of_range = f"{low - 1:g}" if low is not None else f"{high + 1:g}"
    return parse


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


def _output_file(path: pathlib.Path, *, force: bool, flag: str = "-o") -> pathlib.Path:
    """The command line's one rule for a file it writes, checked before any work: an existing
    file is refused unless --force, and its folder must exist (it is never created)."""
    if path.is_dir():
        raise UsageError(f"{flag} {str(path)!r} is a folder; give a file name")
    if path.exists() and not force:
        raise UsageError(f"{flag} {str(path)!r} exists; pass --force to overwrite it")
    _parent_exists(path, flag)
    return path


def _parent_exists(path: pathlib.Path, flag: str) -> None:
    parent = path.absolute().parent
    if not parent.is_dir():
        raise UsageError(
            f"{flag} {str(path)!r}: the folder {str(path.parent)!r} does not exist (create it "
            "first)"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {str(path)!r}: cannot write in {str(path.parent)!r}")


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
