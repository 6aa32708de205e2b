"""Patch projection and visibility from one camera pose.

For patch i (centre c_i, normal n_i, disk radius a, probe frame, mm) and the camera centre C:

- the view angle θ_i: cos θ_i = n_i·(C − c_i)/|C − c_i|; refused beyond ``max_view_deg``
  (grazing views foreshorten the disk to a sliver and see the opening's edge);
- the sample disk: radius a_s = a · min(0.8, 1 − margin_px / r_px) with r_px the projected
  disk's smallest radius, so that every sampled pixel lies wholly on the white disk;
- visibility, as the paper decides it: rays from the centre and two rings of the sample disk
  to C, cast against the exported shell meshes; the patch counts only when all escape.
"""

import dataclasses
import math

import numpy as np

from ._intrinsics import Intrinsics
from ._probe import ProbeFiles
from ._virtual import VirtualProbe


@dataclasses.dataclass(frozen=True)
class PatchView:
    """Patch `cell` seen from one pose. `status`: "visible", or why not: "facing away",
    "grazing", "occluded", "outside the image", "too small". `centre_px` (2,) the projected
    centre; `cos_view` cos θ; `footprint` (n, 2) px, the projected sample disk; `ring` the
    (inner, outer) polygons of the annulus just outside the disk (the black shell);
    `outline` the projected full disk."""

    cell: int
    status: str
    centre_px: np.ndarray
    cos_view: float
    footprint: np.ndarray
    ring: tuple
    outline: np.ndarray


def _circle(probe: ProbeFiles, i: int, radius: float, count: int) -> np.ndarray:
    t = 2.0 * np.pi * np.arange(count) / count
    e1, e2 = probe.patch_frames[i]
    return (
        probe.patch_centres[i] + radius * np.cos(t)[:, None] * e1 + radius * np.sin(t)[:, None] * e2
    )


def _project(points, rotation, translation, intrinsics: Intrinsics) -> np.ndarray:
    import cv2

    rvec, _ = cv2.Rodrigues(rotation)
    out, _ = cv2.projectPoints(
        np.asarray(points, dtype=np.float64).reshape(-1, 1, 3),
        rvec,
        translation.astype(np.float64),
        intrinsics.matrix,
        intrinsics.distortion,
    )
    return out.reshape(-1, 2)


def project_centres(
    probe: ProbeFiles, rotation: np.ndarray, translation: np.ndarray, intrinsics: Intrinsics
) -> np.ndarray:
    """(k, 2) px: the patch centres imaged by the probe → camera pose (R, t) (mm)."""
    return _project(probe.patch_centres, rotation, translation, intrinsics)


def view_patches(
    probe: ProbeFiles,
    virtual: VirtualProbe,
    rotation: np.ndarray,
    translation: np.ndarray,
    intrinsics: Intrinsics,
    *,
    max_view_deg: float = 65.0,
    margin_px: float = 1.0,
    min_radius_px: float = 1.2,
) -> list[PatchView]:
    """Every patch's `PatchView` for the probe → camera pose ``rotation`` (3, 3),
    ``translation`` (3,) mm (X_cam = R X_probe + t) and ``intrinsics``."""
    centre = -rotation.T @ translation
    a = probe.patch_radius_mm
    views = []
    cos_limit = math.cos(math.radians(max_view_deg))
    for i in range(probe.k):
        c, n = probe.patch_centres[i], probe.normals[i]
        to_cam = centre - c
        cos = float(n @ to_cam / np.linalg.norm(to_cam))
        rim = _project(np.vstack([c, _circle(probe, i, a, 32)]), rotation, translation, intrinsics)
        centre_px, outline = rim[0], rim[1:]
        ring = (
            _project(_circle(probe, i, 1.4 * a, 32), rotation, translation, intrinsics),
            _project(_circle(probe, i, 2.4 * a, 32), rotation, translation, intrinsics),
        )

        def view(status, footprint=None, i=i, centre_px=centre_px, cos=cos, ring=ring, rim=outline):
            footprint = rim if footprint is None else footprint
            return PatchView(i, status, centre_px, cos, footprint, ring, rim)

        if cos <= 0.0:
            views.append(view("facing away"))
            continue
        if cos < cos_limit:
            views.append(view("grazing"))
            continue
        h, w = intrinsics.height, intrinsics.width
        if (
            np.any(outline < -0.5)
            or np.any(outline[:, 0] > w - 0.5)
            or np.any(outline[:, 1] > h - 0.5)
        ):
            views.append(view("outside the image"))
            continue
        r_px = float(np.min(np.linalg.norm(outline - centre_px, axis=1)))
        fraction = min(0.8, 1.0 - margin_px / r_px) if r_px > 0 else 0.0
        if fraction * r_px < min_radius_px:
            views.append(view("too small"))
            continue
        radius = fraction * a
        tests = np.vstack([c, _circle(probe, i, radius, 12), _circle(probe, i, radius / 2, 6)])
        directions = centre - tests
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        normals = np.broadcast_to(n, tests.shape)
        if not virtual.unoccluded(tests, normals, directions).all():
            views.append(view("occluded"))
            continue
        footprint = _project(_circle(probe, i, radius, 32), rotation, translation, intrinsics)
        views.append(view("visible", footprint))
    return views
