"""The probe's placement on its board, from the patches themselves (`Placement`).

The patches are small white disks (a ≈ 0.8 mm for the presets) at the bottom of tunnels
through a black shell, so each one is a sharp, bright blob whose image position moves with
the probe; the shell's silhouette, by contrast, runs about half its length over black squares
of the board (31–66 % in 8 views of 14d), and a near-spherical shell says nothing about yaw.
Per frame f (board pose from the ChArUco corners) and a current placement p = (Δx, Δy, ψ):

1. Cast rays from the camera centre through a 2 × 2 sub-pixel grid of a window around each
   patch that faces the camera (`VirtualProbe.cast`), giving its predicted image T_i: the
   fraction of each pixel that sees patch i's part of the white kernel (0 on the shell).
   Windows that see past the probe (the page) are left out.
2. Find the shift δu_i (px) that best aligns T_i with the linearised luminance of the photo:
   the peak of the normalised cross-correlation (`cv2.matchTemplate`, TM_CCOEFF_NORMED:
   invariant to the patch's unknown brightness and the shell's level) over ±s px, refined
   to sub-pixel by a parabola through the peak and its neighbours on each axis. Peaks below
   `min_ncc` or on the window's border are dropped.
3. With J_i = ∂u_i/∂p (2 × 3, by central differences of the projected centroid X_i of the
   patch's visible kernel points), solve the weighted least squares
       δp = argmin Σ_i w_i |J_i δp − δu_i|²,   w_i the peak correlation,
   dropping residuals above max(1 px, 3 robust σ) and solving again; p ← p + δp, and repeat
   (fresh casts, a window of ±3 px) until |δp| < 0.005 mm and 0.01°.

The iteration runs jointly over all frames' patches, from the printed footprint (p = 0) with
a first window of ±`search_mm`: through its narrow tunnels a patch shows in few views (one
per frame, typically, for 14d), so a single frame rarely fixes all three parameters. Per
frame, one more step from the joint estimate gives that frame's own estimate: all three with
two or more patches, else its offset at the joint yaw (one patch, two equations).
"""

import dataclasses

import numpy as np

from ..partition import nearest_cell
from ._board import Pose
from ._intrinsics import Intrinsics
from ._patches import _project
from ._placement import Placement
from ._probe import ProbeFiles
from ._transfer import Transfer
from ._virtual import VirtualProbe

#: Sub-pixel rays per axis of the predicted patch image (a sensor integrates its pixel).
_SUBSAMPLE = 2
#: Central-difference steps of the Jacobian: mm, mm, degrees.
_STEP = np.array([0.01, 0.01, 0.02])


@dataclasses.dataclass(frozen=True)
class View:
    """One registered frame: the `image` (H, W, 3) uint8, its board `pose` and `intrinsics`
    (scaled to the image)."""

    label: str
    image: np.ndarray
    pose: Pose
    intrinsics: Intrinsics


@dataclasses.dataclass(frozen=True)
class _Match:
    shift: np.ndarray  # (2,) px
    jacobian: np.ndarray  # (2, 3) px per (mm, mm, °)
    weight: float


def _pose(probe: ProbeFiles, view: View, p: np.ndarray):
    to_board = Placement.from_vector(p).probe_to_board(probe.probe_to_board, probe.foot_on_board)
    return view.pose.compose(to_board)


def _rays(pixels: np.ndarray, rotation: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Unit probe-frame directions (n, 3) through ``pixels`` (n, 2) (lens distortion undone)."""
    import cv2

    normalised = cv2.undistortPoints(
        pixels.reshape(-1, 1, 2).astype(np.float64), intrinsics.matrix, intrinsics.distortion
    ).reshape(-1, 2)
    d = np.hstack([normalised, np.ones((len(normalised), 1))]) @ rotation
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _luminance(image: np.ndarray, x0: int, y0: int, x1: int, y1: int, transfer: Transfer):
    return transfer.linear(image[y0:y1, x0:x1].astype(np.float64)).mean(axis=2).astype(np.float32)


def _peak(score: np.ndarray) -> np.ndarray | None:
    """Sub-pixel (x, y) of the maximum of ``score``, None on its border."""
    y, x = np.unravel_index(int(np.argmax(score)), score.shape)
    if not (0 < x < score.shape[1] - 1 and 0 < y < score.shape[0] - 1):
        return None

    def vertex(a, b, c):
        denom = a - 2.0 * b + c
        return 0.0 if denom >= 0 else float(np.clip(0.5 * (a - c) / denom, -0.5, 0.5))

    return np.array(
        [
            x + vertex(*score[y, x - 1 : x + 2].astype(np.float64)),
            y + vertex(*score[y - 1 : y + 2, x].astype(np.float64)),
        ]
    )


def _matches(
    probe: ProbeFiles,
    virtual: VirtualProbe,
    view: View,
    p: np.ndarray,
    transfer: Transfer,
    *,
    search_mm: float | None,
    search_px: int,
    min_ncc: float,
) -> tuple[list[_Match], int]:
    """The matched patches of ``view`` at placement ``p``, and how many were tried."""
    import cv2

    rotation, translation = _pose(probe, view, p)
    cam = view.intrinsics
    centre = -rotation.T @ translation
    a = probe.patch_radius_mm
    h, w = view.image.shape[:2]
    out, tried = [], 0
    for i in range(probe.k):
        c, n = probe.patch_centres[i], probe.normals[i]
        to_cam = centre - c
        if n @ to_cam < 0.25 * np.linalg.norm(to_cam):  # beyond ~75° the blob is a sliver
            continue
        depth = (rotation @ c + translation)[2]
        scale = cam.matrix[0, 0] / depth  # px per mm at the patch
        u = _project(c, rotation, translation, cam)[0]
        half = int(np.ceil(2.4 * a * scale)) + 1
        s = search_px if search_mm is None else int(np.ceil(search_mm * scale)) + 1
        ux, uy = round(float(u[0])), round(float(u[1]))
        x0, y0, x1, y1 = ux - half - s, uy - half - s, ux + half + s + 1, uy + half + s + 1
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            continue
        offsets = (np.arange(_SUBSAMPLE) + 0.5) / _SUBSAMPLE - 0.5
        gx, gy = np.meshgrid(
            np.arange(ux - half, ux + half + 1), np.arange(uy - half, uy + half + 1)
        )
        ox, oy = np.meshgrid(offsets, offsets)
        pixels = np.stack(
            [(gx[..., None] + ox.ravel()).ravel(), (gy[..., None] + oy.ravel()).ravel()], axis=1
        )
        dirs = _rays(pixels, rotation, cam)
        best, part, face = virtual.cast(centre, dirs)
        if np.any(part < 0):
            continue  # the window sees past the probe: the page would need predicting too
        mine = np.zeros(len(dirs))
        kern = np.flatnonzero(part == 0)
        if len(kern):
            cells = nearest_cell(virtual.kernel.face_normals[face[kern]], probe.normals)
            mine[kern[np.asarray(cells) == i]] = 1.0
        if mine.sum() < 3.0 * _SUBSAMPLE**2:
            continue  # less than three pixels of the patch show
        tried += 1
        template = mine.reshape((*gx.shape, _SUBSAMPLE**2)).mean(axis=2).astype(np.float32)
        points = centre + best[mine > 0, None] * dirs[mine > 0]
        centroid = points.mean(axis=0)
        window = _luminance(view.image, x0, y0, x1, y1, transfer)
        score = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
        peak = _peak(score)
        if peak is None or not score.max() >= min_ncc:
            continue
        jac = np.zeros((2, 3))
        for k in range(3):
            step = np.zeros(3)
            step[k] = _STEP[k]
            plus = _project(centroid, *_pose(probe, view, p + step), cam)[0]
            minus = _project(centroid, *_pose(probe, view, p - step), cam)[0]
            jac[:, k] = (plus - minus) / (2.0 * _STEP[k])
        out.append(_Match(peak - s, jac, float(score.max())))
    return out, tried


def _solve(matches: list[_Match], free: slice = slice(0, 3)) -> tuple[np.ndarray, float] | None:
    """δp of the robust weighted least squares (module docstring) over the ``free``
    parameters (the others held), and its RMS residual px; None when too few patches remain
    (two equations each) or the normal matrix is singular."""
    keep = np.arange(len(matches))
    jac = np.array([m.jacobian[:, free] for m in matches])
    shift = np.array([m.shift for m in matches])
    weight = np.array([m.weight for m in matches])
    unknowns = jac.shape[2] if len(matches) else 3
    for _ in range(4):
        if 2 * len(keep) < unknowns or len(keep) == 0:
            return None
        a = np.einsum("n,nij,nik->jk", weight[keep], jac[keep], jac[keep])
        b = np.einsum("n,nij,ni->j", weight[keep], jac[keep], shift[keep])
        eig = np.linalg.eigvalsh(a)
        if not eig[0] > 1e-6 * eig[-1]:
            return None
        dp = np.linalg.solve(a, b)
        residual = np.linalg.norm(np.einsum("nij,j->ni", jac, dp) - shift, axis=1)
        limit = max(1.0, 3.0 * 1.4826 * float(np.median(residual[keep])))
        inliers = keep[residual[keep] <= limit]
        if len(inliers) == len(keep) or 2 * len(inliers) < unknowns:
            break
        keep = inliers
    out = np.zeros(3)
    out[free] = dp
    return out, float(np.sqrt(np.mean(residual[keep] ** 2)))


@dataclasses.dataclass(frozen=True)
class Located:
    """`locate`'s answer: `joint` (Δx mm, Δy mm, ψ °) or None when the frames did not
    determine it; `rms_px` the joint fit's RMS patch residual; `matched`/`tried` the patches
    of the last joint pass; per view, `per_frame` its own estimate (None without a match),
    `yaw_free` whether that frame determined the yaw itself (two or more patches; else its
    yaw is the joint one and only its offset is its own) and `frame_matches`."""

    joint: np.ndarray | None
    rms_px: float | None
    matched: int
    tried: int
    per_frame: tuple = ()
    yaw_free: tuple = ()
    frame_matches: tuple = ()


def locate(
    probe: ProbeFiles,
    virtual: VirtualProbe,
    views: list[View],
    transfer: Transfer,
    *,
    search_mm: float,
    min_ncc: float,
    iterations: int = 6,
) -> Located:
    """The placement of the module docstring: the joint iteration over all ``views`` from the
    printed footprint, then one step per view from the joint estimate."""

    def one_pass(p, search):
        per_view = [
            _matches(
                probe,
                virtual,
                view,
                p,
                transfer,
                search_mm=search,
                search_px=3,
                min_ncc=min_ncc,
            )
            for view in views
        ]
        return [m for m, _ in per_view], sum(n for _, n in per_view)

    p = np.zeros(3)
    rms, matched, tried = None, 0, 0
    for iteration in range(iterations):
        found, tried = one_pass(p, search_mm if iteration == 0 else None)
        flat = [m for got in found for m in got]
        matched = len(flat)
        solved = _solve(flat)
        if solved is None:
            return Located(None, None, matched, tried)
        dp, rms = solved
        p = p + dp
        if np.hypot(dp[0], dp[1]) < 0.005 and abs(dp[2]) < 0.01:
            break
    found, tried = one_pass(p, None)
    per_frame, free = [], []
    for got in found:
        # Two patches fix all three; one patch still fixes the offset, at the joint yaw.
        full = _solve(got)
        step = full if full is not None else _solve(got, slice(0, 2))
        per_frame.append(None if step is None else p + step[0])
        free.append(full is not None)
    return Located(
        p, rms, matched, tried, tuple(per_frame), tuple(free), tuple(len(g) for g in found)
    )
