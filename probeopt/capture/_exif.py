"""The capture's instant from the photos' EXIF: `DateTimeOriginal` with `OffsetTimeOriginal`.

EXIF records the camera's local clock ("YYYY:MM:DD HH:MM:SS") and, since EXIF 2.31, its UTC
offset ("+02:00"). The sun needs UTC, so a photo without the offset gives no instant: a local
time guessed as UTC would move the sun by 15° an hour of offset. Read with Pillow.
"""

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._errors import CaptureError
from ._frames import VIDEO_SUFFIXES

#: EXIF tags: the Exif sub-IFD, its DateTimeOriginal and OffsetTimeOriginal.
_EXIF_IFD = 0x8769
_DATETIME_ORIGINAL = 36867
_OFFSET_TIME_ORIGINAL = 36881
_STAMP = re.compile(r"^\s*(\d{4}):(\d{2}):(\d{2})[ T](\d{2}):(\d{2}):(\d{2})")
_OFFSET = re.compile(r"^\s*([+-])(\d{2}):?(\d{2})\s*$")


def _text(value) -> str | None:
    if isinstance(value, bytes):
        value = value.decode("ascii", "replace")
    return None if value is None else str(value).strip("\x00 ")


def exif_time(path: str | os.PathLike) -> tuple[str | None, str | None]:
    """(DateTimeOriginal, OffsetTimeOriginal) of the image `path` as written, None where absent."""
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow is a dependency
        raise CaptureError(
            "reading the photos' EXIF time needs Pillow (pip install pillow); or give --time"
        ) from None
    try:
        with Image.open(path) as image:
            ifd = image.getexif().get_ifd(_EXIF_IFD)
    except (OSError, ValueError):
        return None, None
    return _text(ifd.get(_DATETIME_ORIGINAL)), _text(ifd.get(_OFFSET_TIME_ORIGINAL))


def _instant(path: Path, stamp: str, offset: str) -> np.datetime64:
    m, o = _STAMP.match(stamp), _OFFSET.match(offset)
    if m is None or o is None:
        raise CaptureError(
            f"{str(path)!r}: EXIF DateTimeOriginal {stamp!r} / OffsetTimeOriginal {offset!r} "
            "is not 'YYYY:MM:DD HH:MM:SS' / '+HH:MM'; give --time"
        )
    y, mo, d, h, mi, s = m.groups()
    local = np.datetime64(f"{y}-{mo}-{d}T{h}:{mi}:{s}", "us")
    sign = 1 if o[1] == "+" else -1
    minutes = sign * (int(o[2]) * 60 + int(o[3]))
    return local - np.timedelta64(minutes, "m")


def photos_time(paths: Sequence[str | os.PathLike]) -> tuple[np.datetime64, str]:
    """The UTC instant of the photos among `paths` (videos are skipped): the median of their
    EXIF `DateTimeOriginal` − `OffsetTimeOriginal`, and a line saying where it came from.

    **Raises:** `CaptureError` when no photo carries `DateTimeOriginal`, or one carries it
    without `OffsetTimeOriginal` (its UTC offset unknown).
    """
    instants = []
    for path in (Path(p) for p in paths):
        if path.suffix.lower() in VIDEO_SUFFIXES:
            continue
        stamp, offset = exif_time(path)
        if stamp is None:
            continue
        if offset is None:
            raise CaptureError(
                f"{str(path)!r} has EXIF DateTimeOriginal {stamp!r} but no OffsetTimeOriginal, "
                "so its UTC instant is unknown: give --time ISO (with Z or an offset)"
            )
        instants.append(_instant(path, stamp, offset))
    if not instants:
        raise CaptureError(
            "no photo carries an EXIF DateTimeOriginal: give --time ISO (with Z or an offset) "
            "for the sun at --lat/--lon"
        )
    ordered = np.sort(np.asarray(instants, "datetime64[us]"))
    middle = ordered[len(ordered) // 2]
    stamps = [str(np.datetime_as_string(t, unit="s")) + "Z" for t in (ordered[0], ordered[-1])]
    span = stamps[0] if stamps[0] == stamps[1] else f"{stamps[0]} .. {stamps[1]}"
    return middle, f"from the EXIF time of {len(ordered)} photo(s): {span}"
