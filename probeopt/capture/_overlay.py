"""The overlay of the paper's Figure 3: board corners and each patch's footprint and state."""

import numpy as np

# RGB colours of the states.
_COLOURS = {
    "ok": (40, 220, 60),
    "saturated": (255, 200, 0),
    "not found": (255, 40, 40),
    "occluded": (150, 150, 150),
    "too small": (150, 150, 150),
    "grazing": (120, 120, 255),
}


def draw_overlay(image: np.ndarray, views, statuses, detection, k: int) -> np.ndarray:
    """A copy of ``image`` (H, W, 3) RGB uint8 with the detected ChArUco corners (cyan
    crosses), each patch in view outlined and labelled with its index (green: sampled,
    yellow: saturated, red: not found where expected, grey: occluded or too small, blue:
    grazing), and the sample footprint filled lightly for the sampled ones."""
    import cv2

    out = image.copy()
    for x, y in detection.image_points:
        cv2.drawMarker(out, (round(x), round(y)), (0, 220, 255), cv2.MARKER_CROSS, 9, 1)
    scale = 16
    for view, status in zip(views, statuses, strict=True):
        if status in ("facing away", "outside the image") or not np.all(np.isfinite(view.outline)):
            continue
        colour = _COLOURS.get(status, (200, 200, 200))
        outline = np.round(view.outline * scale).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [outline], True, colour, 1, cv2.LINE_AA, shift=4)
        if status == "ok":
            inner = np.round(view.footprint * scale).astype(np.int32).reshape(-1, 1, 2)
            layer = out.copy()
            cv2.fillPoly(layer, [inner], colour, cv2.LINE_AA, shift=4)
            out = cv2.addWeighted(layer, 0.35, out, 0.65, 0)
        x, y = view.centre_px
        radius = float(np.max(np.linalg.norm(view.outline - view.centre_px, axis=1)))
        cv2.putText(
            out,
            str(view.cell),
            (round(x + radius + 3), round(y - radius - 3)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            colour,
            1,
            cv2.LINE_AA,
        )
    return out
