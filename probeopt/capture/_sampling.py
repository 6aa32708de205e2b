"""The patch statistic: pixels of a projected footprint, linearised, reduced robustly.

Per channel, the trimmed mean of the linear values u = EOTF(v/255) of the unsaturated pixels
of the footprint: with sorted values u_(1) ≤ … ≤ u_(m) and t = ⌊trim · m⌋,

    S = (1 / (m − 2t)) Σ_{j=t+1}^{m−t} u_(j),

which drops specular glints (the top) and dust or edge pixels (the bottom). Averaging happens
after linearisation, as radiance adds linearly and code values do not.
"""

import dataclasses

import numpy as np

from ._transfer import Transfer

# fillPoly's fixed-point shift: vertex coordinates with 8 fractional bits (1/256 px).
_SHIFT = 8


def polygon_pixels(image: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """The values (m, c) of the pixels of ``image`` (H, W[, c]) whose centres lie inside
    ``polygon`` (n, 2) px (OpenCV coordinates: pixel centres at integers)."""
    import cv2

    h, w = image.shape[:2]
    lo = np.floor(polygon.min(axis=0)).astype(int)
    hi = np.ceil(polygon.max(axis=0)).astype(int) + 1
    x0, y0 = max(lo[0], 0), max(lo[1], 0)
    x1, y1 = min(hi[0], w), min(hi[1], h)
    channels = 1 if image.ndim == 2 else image.shape[2]
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, channels), dtype=image.dtype)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    shifted = np.round((polygon - [x0, y0]) * (1 << _SHIFT)).astype(np.int32)
    cv2.fillPoly(mask, [shifted.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return image[y0:y1, x0:x1][mask.astype(bool)].reshape(-1, channels)


def ring_pixels(image: np.ndarray, inner: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """The pixels inside ``outer`` and outside ``inner`` (both (n, 2) px polygons)."""
    import cv2

    h, w = image.shape[:2]
    lo = np.maximum(np.floor(outer.min(axis=0)).astype(int), 0)
    hi = np.minimum(np.ceil(outer.max(axis=0)).astype(int) + 1, [w, h])
    channels = 1 if image.ndim == 2 else image.shape[2]
    if np.any(hi <= lo):
        return np.zeros((0, channels), dtype=image.dtype)
    mask = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
    for poly, value in ((outer, 1), (inner, 0)):
        shifted = np.round((poly - lo) * (1 << _SHIFT)).astype(np.int32)
        cv2.fillPoly(mask, [shifted.reshape(-1, 1, 2)], value, shift=_SHIFT)
    return image[lo[1] : hi[1], lo[0] : hi[0]][mask.astype(bool)].reshape(-1, channels)


@dataclasses.dataclass(frozen=True)
class Sample:
    """One footprint reduced: `value` (c,) the trimmed linear mean (None when every pixel
    is saturated), `pixels` m, `saturated` the count with a channel at or above the
    saturation level, `spread` the relative median absolute deviation of the luminance."""

    value: np.ndarray | None
    pixels: int
    saturated: int
    spread: float

    @property
    def saturated_fraction(self) -> float:
        return self.saturated / self.pixels if self.pixels else 0.0


def robust_sample(
    codes: np.ndarray,
    transfer: Transfer,
    *,
    trim: float = 0.2,
    saturation: float = 250.0,
    maximum: float = 255.0,
) -> Sample:
    """The statistic of the module docstring for pixel code values ``codes`` (m, c).

    Pixels with any channel at or above ``saturation`` are left out (their radiance is only
    bounded below); ``trim`` ∈ [0, 0.5) is the fraction dropped at each end per channel.
    """
    v = np.asarray(codes, dtype=np.float64).reshape(len(codes), -1)
    m = len(v)
    clipped = np.any(v >= saturation, axis=1)
    good = v[~clipped]
    if len(good) == 0:
        return Sample(None, m, int(clipped.sum()), 0.0)
    u = np.sort(transfer.linear(good, maximum), axis=0)
    t = int(trim * len(u))
    kept = u[t : len(u) - t] if len(u) - 2 * t > 0 else u
    lum = u.mean(axis=1)
    median = float(np.median(lum))
    spread = float(np.median(np.abs(lum - median)) / median) if median > 0 else 0.0
    return Sample(kept.mean(axis=0), m, int(clipped.sum()), spread)
