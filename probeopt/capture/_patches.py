"""Patch projection and visibility from one camera pose.

For patch i (centre c_i, normal n_i, disk radius a, probe frame, mm) and the camera centre C:

- the view angle θ_i: cos θ_i = n_i·(C − c_i)/|C − c_i|; refused beyond ``max_view_deg``
  (grazing views foreshorten the disk to a sliver and see the opening's edge);
- the sample disk: radius a_s = a · min(`READ_FRACTION`, 1 − margin_px / r_px) with r_px the
  projected disk's smallest radius, so that every sampled pixel lies wholly on the white disk
  (the printed sun's response averages the disk of `READ_FRACTION` · a, the sample disk of
  any patch wider than margin_px / (1 − `READ_FRACTION`) = 5 px);
- visibility, as the paper decides it: rays from the centre and two rings of the sample disk
  to C, cast against the exported shell meshes; the patch counts only when all escape.

Under a known sun, `penumbra_patches` finds the patches whose read disk the tunnel's shadow
edge crosses: rays from the centre and three rings of the disk toward the sun, and toward 4
directions `PENUMBRA_SLACK_DEG` off it (the sun's direction in the probe frame is as good as the
heading and placement), some escaping and some not. Their pixels are half lit and half not, so
capture reduces them to the untrimmed mean: a trimmed mean would drop the rarer part as outliers.
"""

import dataclasses
import math

import numpy as np
from jaxtyping import Bool, Float

from ..fabricate import READ_FRACTION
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


#: How far from the given sun direction `penumbra_patches` looks for the shadow edge, degrees.
PENUMBRA_SLACK_DEG = 1.0


def penumbra_patches(
    probe: ProbeFiles, sun: Float[np.ndarray, "*b 3"], *, virtual: VirtualProbe | None = None
) -> Bool[np.ndarray, "*b k"]:
    """The patches whose read disk (radius `READ_FRACTION` · a) is partly lit by the sun at
    each unit direction of ``sun`` (the probe frame), or by a sun `PENUMBRA_SLACK_DEG` off it
    (module docstring; ``virtual``: the probe's `VirtualProbe`, made when None). None is when
    the sun is below the horizon (the page under the probe shades every tunnel)."""
    virtual = VirtualProbe(probe) if virtual is None else virtual
    given = np.asarray(sun, dtype=np.float64)
    flat = given.reshape(-1, 3)
    flat = flat / np.linalg.norm(flat, axis=1, keepdims=True)
    read = READ_FRACTION * probe.patch_radius_mm
    disks = [
        np.vstack(
            [probe.patch_centres[i], *(_circle(probe, i, f * read, 12) for f in (1 / 3, 2 / 3, 1))]
        )
        for i in range(probe.k)
    ]
    t = math.radians(PENUMBRA_SLACK_DEG)
    out = np.zeros((len(flat), probe.k), dtype=bool)
    for row, s in enumerate(flat):
        if s[2] <= 0.0:
            continue
        # 4 directions PENUMBRA_SLACK_DEG off s, in the plane normal to it
        u = np.cross(s, [1.0, 0.0, 0.0] if abs(s[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(s, u)
        suns = np.stack([s, *(math.cos(t) * s + math.sin(t) * w for w in (u, -u, v, -v))])
        for i, points in enumerate(disks):
            n = probe.normals[i]
            if not np.any(suns @ n > 0):
                continue
            o = np.repeat(points, len(suns), axis=0)
            d = np.tile(suns, (len(points), 1))
            lit = virtual.unoccluded(o, np.broadcast_to(n, o.shape), d) & (d @ n > 0)
            out[row, i] = bool(lit.any() and not lit.all())
    return out.reshape(*given.shape[:-1], probe.k)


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
        fraction = min(READ_FRACTION, 1.0 - margin_px / r_px) if r_px > 0 else 0.0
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
