"""A coloured, numbered preview of the equirect cell-index map (cells_preview.png).

The index PNGs are lookup tables (pixel value = cell index 0..k−1), which look black in an image
viewer. This preview paints each cell a distinct colour and writes its number at the cell's
direction d_i, so a user can see the partition; it is for eyes only, never for lookup.
"""

import math

import numpy as np

# The preview is at least this many pixels high (the index map is scaled up by whole factors).
PREVIEW_MIN_HEIGHT = 512
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _palette(k: int) -> np.ndarray:
    """k distinct colours (k, 3) uint8 BGR: hues stepped by the golden ratio, in three
    alternating saturation and lightness levels."""
    import cv2

    i = np.arange(k)
    hsv = np.stack(
        [
            np.round(179 * ((i * _GOLDEN) % 1.0)),
            np.array([150, 110, 190])[i % 3],
            np.array([235, 200, 170])[(i // 3) % 3],
        ],
        axis=-1,
    ).astype(np.uint8)
    return cv2.cvtColor(hsv[None], cv2.COLOR_HSV2BGR)[0]


def _neighbours(index: np.ndarray, k: int) -> list[set[int]]:
    """The cells that touch each cell in an equirect index map (the ±180° seam included)."""
    pairs = [
        (index[:, :-1], index[:, 1:]),
        (index[:-1, :], index[1:, :]),
        (index[:, -1], index[:, 0]),
    ]
    out: list[set[int]] = [set() for _ in range(k)]
    for a, b in pairs:
        differ = a != b
        for i, j in set(zip(a[differ].tolist(), b[differ].tolist(), strict=True)):
            out[i].add(j)
            out[j].add(i)
    return out


def cell_colours(k: int, index: np.ndarray | None = None) -> np.ndarray:
    """k distinct colours (k, 3) uint8 BGR, one per cell. With the equirect cell-index map
    ``index`` (H, 2H), neighbouring cells get colours far apart: the cells, most neighbours
    first, each take the unused palette colour farthest (in BGR) from their coloured
    neighbours'. (An ordered palette alone fails for spiral designs such as 110d, whose
    neighbours differ by Fibonacci numbers and so by nearly whole turns of the golden ratio.)"""
    palette = _palette(k)
    if index is None or k > 256:
        return palette
    neighbours = _neighbours(np.asarray(index), k)
    colours = np.zeros((k, 3), np.uint8)
    free = np.ones(k, bool)
    values = palette.astype(np.float64)
    assigned = np.zeros(k, bool)
    for cell in sorted(range(k), key=lambda c: -len(neighbours[c])):
        near = [n for n in neighbours[cell] if assigned[n]]
        candidates = np.flatnonzero(free)
        if near:
            taken = colours[near].astype(np.float64)
            gap = np.linalg.norm(values[candidates, None] - taken[None], axis=-1).min(axis=1)
            choice = candidates[int(np.argmax(gap))]
        else:
            choice = candidates[0]
        colours[cell], free[choice], assigned[cell] = palette[choice], False, True
    return colours


def cell_preview(index: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The coloured preview (H', 2H', 3) uint8 BGR of an equirect cell-index map ``index``
    (H, 2H) in the project's layout (row 0 zenith, centre column North, East at 3W/4), for cells
    with unit ENU ``directions`` (k, 3): each cell in its colour (`cell_colours`, neighbours
    far apart), boundaries dark grey, and the number i at d_i (white on a dark disk; a label
    across the ±180° seam is drawn on both edges)."""
    import cv2

    index = np.asarray(index)
    k = len(directions)
    scale = max(1, math.ceil(PREVIEW_MIN_HEIGHT / index.shape[0]))
    big = np.repeat(np.repeat(index, scale, axis=0), scale, axis=1)
    image = cell_colours(k, index)[big]
    edge = np.zeros(big.shape, bool)
    edge[:, 1:] |= big[:, 1:] != big[:, :-1]
    edge[1:, :] |= big[1:, :] != big[:-1, :]
    image[edge] = 60
    h, w = big.shape
    d = np.asarray(directions, dtype=np.float64)
    azimuth = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    elevation = np.degrees(np.arcsin(np.clip(d[:, 2], -1.0, 1.0)))
    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.45 * h / 512
    thick = max(1, round(h / 512))
    for i in range(k):
        x = int((azimuth[i] + 180.0) / 360.0 * w) % w
        y = min(int((90.0 - elevation[i]) / 180.0 * h), h - 1)
        (tw, th), _ = cv2.getTextSize(str(i), font, size, thick)
        for cx in (x - w, x, x + w):  # cv2 clips what falls outside
            disk = int(0.6 * max(tw, th)) + 3
            cv2.circle(image, (cx, y), disk, (40, 40, 40), -1, cv2.LINE_AA)
            origin = (cx - tw // 2, y + th // 2)
            cv2.putText(image, str(i), origin, font, size, (255, 255, 255), thick, cv2.LINE_AA)
    return image
