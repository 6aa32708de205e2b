"""Frames from photos and videos (OpenCV codecs), as RGB uint8 arrays."""

import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from ._errors import CaptureError

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")


def _to_rgb8(image: np.ndarray, label: str) -> np.ndarray:
    import cv2

    if image.dtype == np.uint16:
        # 16-bit frames keep their top byte: the transfer is defined on the 8-bit scale.
        image = (image >> 8).astype(np.uint8)
    if image.dtype != np.uint8:
        raise CaptureError(f"{label}: expected 8- or 16-bit pixels, got {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_frames(
    paths: Sequence["str | os.PathLike[str]"], *, every: int = 1
) -> Iterator[tuple[str, np.ndarray]]:
    """Yield (label, RGB uint8 image (H, W, 3)) for each photo, and each ``every``-th frame of
    each video (by suffix: .mp4, .mov, .avi, ...), in the order given.

    **Raises:** `CaptureError` naming a file that does not exist or cannot be decoded.
    """
    import cv2

    if not isinstance(every, int) or every < 1:
        raise CaptureError(f"`every` must be an integer >= 1, got {every!r}")
    for path in paths:
        p = Path(path)
        if not p.is_file():
            raise CaptureError(f"image or video {str(p)!r} does not exist")
        if p.suffix.lower() in VIDEO_SUFFIXES:
            video = cv2.VideoCapture(str(p))
            if not video.isOpened():
                raise CaptureError(f"cannot open video {str(p)!r} (no codec for it in OpenCV)")
            index = 0
            try:
                while True:
                    ok, frame = video.read()
                    if not ok:
                        break
                    if index % every == 0:
                        yield f"{p.name}#{index}", _to_rgb8(frame, str(p))
                    index += 1
            finally:
                video.release()
            if index == 0:
                raise CaptureError(f"video {str(p)!r} has no readable frames")
            continue
        image = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise CaptureError(f"cannot read image {str(p)!r} (not an image OpenCV decodes)")
        yield p.name, _to_rgb8(image, str(p))
