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


def cell_colours(k: int) -> np.ndarray:
    """k distinct colours (k, 3) uint8 BGR: hues stepped by the golden ratio (neighbouring
    indices far apart on the colour wheel), in three alternating lightness levels."""
    import cv2

    i = np.arange(k)
    hue = (i * _GOLDEN) % 1.0
    hsv = np.stack(
        [
            np.round(179 * hue),
            np.array([150, 110, 190])[i % 3],
            np.array([235, 200, 170])[(i // 3) % 3],
        ],
        axis=-1,
    ).astype(np.uint8)
    return cv2.cvtColor(hsv[None], cv2.COLOR_HSV2BGR)[0]


def cell_preview(index: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The coloured preview (H', 2H', 3) uint8 BGR of an equirect cell-index map ``index``
    (H, 2H) in the project's layout (row 0 zenith, centre column North, East at 3W/4), for cells
    with unit ENU ``directions`` (k, 3): each cell in its colour (`cell_colours`), boundaries
    dark grey, and the number i at d_i (white on a dark disk)."""
    import cv2

    index = np.asarray(index)
    k = len(directions)
    scale = max(1, math.ceil(PREVIEW_MIN_HEIGHT / index.shape[0]))
    big = np.repeat(np.repeat(index, scale, axis=0), scale, axis=1)
    image = cell_colours(k)[big]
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
        cv2.circle(image, (x, y), int(0.6 * max(tw, th)) + 3, (40, 40, 40), -1, cv2.LINE_AA)
        origin = (x - tw // 2, y + th // 2)
        cv2.putText(image, str(i), origin, font, size, (255, 255, 255), thick, cv2.LINE_AA)
    return image
