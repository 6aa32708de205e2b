"""The registration board: ChArUco detection (OpenCV `aruco`) and the camera pose (solvePnP).

Board frame (OpenCV's, as `probeopt.fabricate` prints it): origin at the board's top-left
outer corner, x right, y down the page, z into the page, mm. A pose (R, t) maps board points
to the camera frame, X_cam = R X_board + t (OpenCV: x right, y down, z along the optical axis).
"""

import dataclasses

import numpy as np

from ._errors import CaptureError
from ._intrinsics import Intrinsics

#: Fewest ChArUco corners accepted for a pose: four determine it; eight keep the patch
#: registration within a pixel when the probe hides the middle of the board.
MIN_CORNERS = 8


def charuco_board(marker: dict):
    """The `cv2.aruco.CharucoBoard` of a tables.json ``marker`` entry (type, dictionary,
    squares, square_mm, marker_mm)."""
    import cv2

    if marker.get("type", "charuco") != "charuco":
        raise CaptureError(f"the marker board is {marker.get('type')!r}; only 'charuco' is read")
    name = str(marker.get("dictionary", ""))
    if not hasattr(cv2.aruco, name):
        raise CaptureError(f"unknown ArUco dictionary {name!r} in the design's marker entry")
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    squares = tuple(int(v) for v in marker["squares"])
    return cv2.aruco.CharucoBoard(
        squares, float(marker["square_mm"]), float(marker["marker_mm"]), dictionary
    )


@dataclasses.dataclass(frozen=True)
class Detection:
    """ChArUco corners found in one image: `image_points` (n, 2) px (OpenCV pixel centres at
    integer coordinates), `object_points` (n, 3) mm in the board frame, `ids` (n,), and
    `markers` (the ArUco markers seen, for a message when too few corners are found)."""

    image_points: np.ndarray
    object_points: np.ndarray
    ids: np.ndarray
    markers: int


@dataclasses.dataclass(frozen=True)
class Pose:
    """Board → camera: `rotation` R (3, 3), `translation` t (3,) mm, with `rvec` (Rodrigues)
    and `rms_px`, the RMS reprojection error of the corners used."""

    rotation: np.ndarray
    translation: np.ndarray
    rvec: np.ndarray
    rms_px: float
    corners: int

    def compose(self, to_board: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) of probe → camera for a (4, 4) probe → board transform."""
        r = self.rotation @ to_board[:3, :3]
        return r, self.rotation @ to_board[:3, 3] + self.translation


def _gray(image: np.ndarray) -> np.ndarray:
    import cv2

    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return image


def detect_board(image: np.ndarray, board, *, intrinsics: Intrinsics | None = None) -> Detection:
    """The ChArUco corners of ``board`` in ``image`` ((H, W) or (H, W, 3) RGB, uint8).

    Markers are found with sub-pixel corner refinement and a second pass for markers missed
    the first time (`refineDetectedMarkers`); a corner is interpolated next to a single
    marker as well, and with ``intrinsics`` from the approximate pose (better at grazing
    views). OpenCV's board-layout check is off: the probe hides the middle of the board,
    which trips it; `estimate_pose` rejects inconsistent corners instead.
    """
    import cv2

    charuco = cv2.aruco.CharucoParameters()
    charuco.minMarkers = 1
    charuco.checkMarkers = False
    charuco.tryRefineMarkers = True
    if intrinsics is not None:
        charuco.cameraMatrix = intrinsics.matrix
        charuco.distCoeffs = intrinsics.distortion
    aruco = cv2.aruco.DetectorParameters()
    aruco.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.CharucoDetector(board, charuco, aruco)
    corners, ids, _markers, marker_ids = detector.detectBoard(_gray(image))
    markers = 0 if marker_ids is None else len(marker_ids)
    if ids is None or len(ids) == 0:
        empty = np.zeros((0, 2))
        return Detection(empty, np.zeros((0, 3)), np.zeros(0, np.int64), markers)
    ids = np.asarray(ids, dtype=np.int64).ravel()
    image_points = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    object_points = np.asarray(board.getChessboardCorners(), dtype=np.float64)[ids]
    return Detection(image_points, object_points, ids, markers)


def _solve(obj, img, k, dist):
    """IPPE on all points (the planar-target solver: exact for a noise-free plane, no
    minimal-sample degeneracy), then Levenberg–Marquardt; (rvec, tvec, residuals px)."""
    import cv2

    ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, dist, rvec, tvec)
    projected, _ = cv2.projectPoints(obj, rvec, tvec, k, dist)
    return rvec, tvec, np.linalg.norm(projected.reshape(-1, 2) - img, axis=1)


def estimate_pose(
    detection: Detection,
    intrinsics: Intrinsics,
    *,
    max_error_px: float = 2.0,
    min_error_px: float = 0.3,
) -> Pose | None:
    """The board pose from its corners: IPPE (the board is planar) on all corners, refined
    by Levenberg–Marquardt (`solvePnPRefineLM`) on the reprojection error. While the worst
    corner reprojects further than τ = clip(4 σ, ``min_error_px``, ``max_error_px``), with
    σ = 1.4826 · median residual (a robust noise level), it is dropped and the pose solved
    again. None when fewer than `MIN_CORNERS` corners remain or they are collinear."""
    n = len(detection.ids)
    if n < MIN_CORNERS:
        return None
    obj = detection.object_points.astype(np.float64)
    img = detection.image_points.astype(np.float64)
    if _collinear(obj):
        return None
    k, dist = intrinsics.matrix, intrinsics.distortion
    # A corner next to the probe's silhouette, or interpolated from one marker, can sit
    # pixels off; dropping the worst one at a time removes the few a frame has (OpenCV 5's
    # solvePnPRansac refuses these small planar sets outright).
    keep = np.arange(n)
    while True:
        solved = _solve(obj[keep], img[keep], k, dist)
        if solved is None:
            return None
        rvec, tvec, residual = solved
        tau = np.clip(4.0 * 1.4826 * np.median(residual), min_error_px, max_error_px)
        worst = int(np.argmax(residual))
        if residual[worst] <= tau:
            break
        keep = np.delete(keep, worst)
        if len(keep) < MIN_CORNERS or _collinear(obj[keep]):
            return None
    rms = float(np.sqrt(np.mean(residual**2)))
    if not (np.isfinite(rms) and np.all(np.isfinite(tvec)) and tvec.ravel()[2] > 0):
        return None
    import cv2

    rotation, _ = cv2.Rodrigues(rvec)
    return Pose(rotation, tvec.ravel().astype(np.float64), rvec.ravel(), rms, len(keep))


def _collinear(obj: np.ndarray) -> bool:
    """Corners on one line leave the pose's rotation about that line free."""
    centred = obj[:, :2] - obj[:, :2].mean(axis=0)
    return bool(
        np.linalg.svd(centred, compute_uv=False)[-1] < 1e-6 * max(1.0, np.abs(centred).max())
    )
