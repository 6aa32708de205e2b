"""Camera intrinsics: a pinhole K with OpenCV distortion; files; ChArUco calibration.

OpenCV's model: a camera-frame point (x, y, z) (x right, y down, z along the optical axis)
images at u = f_x x'/z' ... with distortion, pixel centres at integer coordinates.
"""

import dataclasses
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from ._errors import CaptureError

INTRINSICS_SCHEMA = "probeopt.intrinsics/1"


@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """`matrix` K (3, 3) px, `distortion` (n,) OpenCV coefficients (k1, k2, p1, p2[, k3...]),
    the image size `width` × `height` px, and `rms_px` when calibrated."""

    matrix: np.ndarray
    distortion: np.ndarray
    width: int
    height: int
    rms_px: float | None = None

    def as_dict(self) -> dict:
        k = self.matrix
        return {
            "schema": INTRINSICS_SCHEMA,
            "width": self.width,
            "height": self.height,
            "fx": float(k[0, 0]),
            "fy": float(k[1, 1]),
            "cx": float(k[0, 2]),
            "cy": float(k[1, 2]),
            "distortion": [float(v) for v in self.distortion],
            "rms_px": self.rms_px,
            "convention": "OpenCV pinhole: pixel centres at integer coordinates",
        }

    def scaled_to(self, width: int, height: int) -> "Intrinsics":
        """The same camera at another image size (a resized video, for instance)."""
        if (width, height) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        k = self.matrix.copy()
        k[0] *= sx
        k[1] *= sy
        # Pixel centres sit at integers: the centre of the image moves with the half pixel.
        k[0, 2] = (self.matrix[0, 2] + 0.5) * sx - 0.5
        k[1, 2] = (self.matrix[1, 2] + 0.5) * sy - 0.5
        return Intrinsics(k, self.distortion, width, height, self.rms_px)


def pinhole(width: int, height: int, *, fov_deg: float) -> Intrinsics:
    """Ideal intrinsics of a ``width`` × ``height`` pinhole with vertical field of view
    ``fov_deg`` and square pixels; the optical axis through the image centre. This is
    `probeopt.render.Camera`'s model: f = (H/2)/tan(fov/2), c = (W/2 − ½, H/2 − ½)."""
    f = 0.5 * height / math.tan(math.radians(0.5 * fov_deg))
    k = np.array([[f, 0.0, 0.5 * width - 0.5], [0.0, f, 0.5 * height - 0.5], [0.0, 0.0, 1.0]])
    return Intrinsics(k, np.zeros(5), int(width), int(height))


def load_intrinsics(path: "str | os.PathLike[str]") -> Intrinsics:
    """Read intrinsics: our JSON (schema probeopt.intrinsics/1: width, height, fx, fy, cx, cy,
    distortion), or an OpenCV FileStorage (.yml/.yaml/.xml) with ``camera_matrix`` (or ``K``),
    ``distortion_coefficients`` (or ``dist_coeffs``/``D``), ``image_width``, ``image_height``.

    **Raises:** `CaptureError` naming the file when it cannot be read or lacks an entry.
    """
    p = Path(path)
    if not p.is_file():
        raise CaptureError(f"intrinsics file {str(p)!r} does not exist")
    if p.suffix.lower() == ".json":
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
            k = np.array(
                [[doc["fx"], 0.0, doc["cx"]], [0.0, doc["fy"], doc["cy"]], [0.0, 0.0, 1.0]],
                dtype=np.float64,
            )
            dist = np.asarray(doc.get("distortion", []), dtype=np.float64).ravel()
            size = int(doc["width"]), int(doc["height"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise CaptureError(
                f"intrinsics file {str(p)!r} is not probeopt.intrinsics/1 JSON "
                f"(width, height, fx, fy, cx, cy, distortion): {e}"
            ) from None
        return _checked(k, dist, size, p, doc.get("rms_px"))
    import cv2

    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
        opened = fs.isOpened()
    except cv2.error:
        opened = False
    if not opened:
        raise CaptureError(f"cannot read intrinsics file {str(p)!r} (JSON or OpenCV YAML/XML)")

    def node(*names):
        for name in names:
            n = fs.getNode(name)
            if not n.empty():
                return n
        return None

    km = node("camera_matrix", "K", "cameraMatrix")
    dm = node("distortion_coefficients", "dist_coeffs", "D", "distCoeffs")
    w, h = node("image_width", "width"), node("image_height", "height")
    if km is None or w is None or h is None:
        raise CaptureError(
            f"intrinsics file {str(p)!r} needs camera_matrix, image_width and image_height"
        )
    k = np.asarray(km.mat(), dtype=np.float64)
    dist = np.zeros(5) if dm is None else np.asarray(dm.mat(), dtype=np.float64).ravel()
    return _checked(k, dist, (int(w.real()), int(h.real())), p, None)


def _checked(k, dist, size, path, rms) -> Intrinsics:
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise CaptureError(f"intrinsics file {str(path)!r}: the camera matrix is not valid")
    if len(dist) not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
        raise CaptureError(
            f"intrinsics file {str(path)!r}: distortion must have 4, 5, 8, 12 or 14 "
            f"coefficients, got {len(dist)}"
        )
    if size[0] < 1 or size[1] < 1:
        raise CaptureError(f"intrinsics file {str(path)!r}: image size {size} is not valid")
    return Intrinsics(k, dist if len(dist) else np.zeros(5), size[0], size[1], rms)


def save_intrinsics(intrinsics: Intrinsics, path: "str | os.PathLike[str]") -> None:
    """Write ``intrinsics`` as probeopt.intrinsics/1 JSON (atomically)."""
    from .._atomic import write_text

    write_text(path, json.dumps(intrinsics.as_dict(), indent=1) + "\n")


def calibrate_camera(
    images: Sequence[np.ndarray],
    marker: dict,
    *,
    distortion: Literal["radial", "full"] = "radial",
) -> Intrinsics:
    """Calibrate a camera from photos of the printed ChArUco board (`cv2.calibrateCamera` on
    the detected corners): K and the distortion (k1, k2, p1, p2, k3). With ``distortion``
    "radial" only k1, k2 are fitted (p1 = p2 = k3 = 0): tangential terms trade off against
    the principal point and k3 against k1, k2 over a few views, so fitting them moves
    (c_x, c_y) by percents on a well-corrected lens (phones, most cameras); "full" fits all
    five, for strong wide-angle distortion and many views.

    Corners are screened twice, as a corner beside the probe's silhouette can sit pixels
    off: per view by a RANSAC homography (the board is a plane; 3 px admits ordinary lens
    distortion), then after a first calibration every corner reprojecting further than
    τ = max(4 σ, 0.3 px) (σ = 1.4826 · median residual) is dropped and the camera
    calibrated again.

    **Arguments:** `images`: at least 3 views of the board, (H, W[, 3]) uint8 RGB, all one
    size, from varied angles (tilted by 20–60°, so that the focal length and the principal
    point separate); `marker`: the tables.json ``marker`` entry of the board.

    **Raises:** `CaptureError` when fewer than 3 images show enough of the board, or for an
    unknown ``distortion``.
    """
    import cv2

    from ._board import MIN_CORNERS, charuco_board, detect_board

    models = {"radial": cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3, "full": 0}
    if distortion not in models:
        raise CaptureError(f"`distortion` must be 'radial' or 'full', got {distortion!r}")
    flags = models[distortion]
    board = charuco_board(marker)
    objects, points, size = [], [], None
    for image in images:
        shape = (image.shape[1], image.shape[0])
        if size is None:
            size = shape
        elif shape != size:
            raise CaptureError(f"calibration images differ in size: {size} and {shape}")
        found = detect_board(image, board)
        if len(found.ids) < MIN_CORNERS:
            continue
        obj, img = found.object_points, found.image_points
        _, inliers = cv2.findHomography(obj[:, :2], img, cv2.RANSAC, 3.0)
        if inliers is None or inliers.sum() < MIN_CORNERS:
            continue
        keep = inliers.ravel().astype(bool)
        objects.append(obj[keep].astype(np.float32))
        points.append(img[keep].astype(np.float32).reshape(-1, 1, 2))
    if len(objects) < 3:
        raise CaptureError(
            f"camera calibration needs at least 3 views of the board with >= {MIN_CORNERS} "
            f"corners, found {len(objects)} of {len(images)}"
        )
    rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(objects, points, size, None, None, flags=flags)
    residuals = []
    for obj, img, rvec, tvec in zip(objects, points, rvecs, tvecs, strict=True):
        projected, _ = cv2.projectPoints(obj, rvec, tvec, k, dist)
        residuals.append(np.linalg.norm((projected - img).reshape(-1, 2), axis=1))
    tau = max(4.0 * 1.4826 * float(np.median(np.concatenate(residuals))), 0.3)
    kept = [(o[r <= tau], p[r <= tau]) for o, p, r in zip(objects, points, residuals, strict=True)]
    kept = [(o, p) for o, p in kept if len(o) >= MIN_CORNERS]
    if len(kept) >= 3 and sum(len(o) for o, _ in kept) < sum(len(o) for o in objects):
        objects, points = [o for o, _ in kept], [p for _, p in kept]
        rms, k, dist, _, _ = cv2.calibrateCamera(objects, points, size, None, None, flags=flags)
    return Intrinsics(np.asarray(k), np.asarray(dist).ravel(), size[0], size[1], float(rms))
