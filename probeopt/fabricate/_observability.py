"""Which patches of the printed probe a camera can photograph, by rays through its shell.

The ideal probe's view sets V_i are `probeopt.design.observable_solid_angles`. The printed one
sees less: the whole sample disk must show through the tunnel, so a view counts only when the
rays from the patch centre and a ring at its rim toward the camera all escape the shell parts.
"""

import math

import numpy as np

from ..design import MAX_VIEW_DEG, observability_report, view_mask
from ._checks import rim_points
from ._rays import fibonacci_directions, ray_intersector

#: View directions tried per sphere (4π / 2^15 = 3.8e-4 sr each).
_VIEW_DIRECTIONS = 2**15
#: Rim points of each patch whose rays must escape with the centre's.
_RIM_POINTS = 12


def printed_view_solid_angles(probe, camera_elevation_deg) -> np.ndarray:
    """|V_i| in sr for the printed `Probe` (`build_probe`): the solid angle of the camera
    directions within `camera_elevation_deg` and `MAX_VIEW_DEG` of patch i's normal from
    which its centre and a ring at 0.999 of its radius all see out of the shell."""
    cells, solids = probe.cells, probe.solids
    a = probe.parameters.patch_radius_mm
    intersector = ray_intersector([probe.meshes["shell_top"], probe.meshes["shell_bottom"]])
    omega = fibonacci_directions(_VIEW_DIRECTIONS)
    omega = omega[view_mask(omega, camera_elevation_deg)]
    weight = 4.0 * math.pi / _VIEW_DIRECTIONS
    cos_view = math.cos(math.radians(MAX_VIEW_DEG))
    # A patch sees its cell and at most the margin beyond it: try only those views.
    near = omega @ np.asarray(cells.directions).T
    slack = math.cos(math.radians(90.0 - probe.margin_bound_deg))
    out = np.zeros(cells.k)
    for i in range(cells.k):
        n = np.asarray(cells.normals[i])
        best_other = np.max(np.delete(near, i, axis=1), axis=1)
        views = omega[(omega @ n >= cos_view) & (near[:, i] >= best_other - slack)]
        if len(views) == 0:
            continue
        centre = solids.patch_centres[i]
        points = np.concatenate(
            [centre[None], rim_points(centre, solids.patch_frames[i], 0.999 * a, _RIM_POINTS)]
        )
        points = points + 1e-3 * n
        origins = np.repeat(points, len(views), axis=0)
        rays = np.tile(views, (len(points), 1))
        blocked = intersector.intersects_any(origins, rays).reshape(len(points), len(views))
        out[i] = weight * np.count_nonzero(~blocked.any(axis=0))
    return out


def printed_observability(probe, camera_elevation_deg) -> dict:
    """tables.json's `observability`: `observability_report` of the printed probe's view
    sets, with the ideal probe's beside them (`ideal_view_solid_angle_sr` per cell)."""
    views = printed_view_solid_angles(probe, camera_elevation_deg)
    cells = probe.cells
    report = observability_report(
        cells.directions, cells.normals, camera_elevation_deg, view_solid_angles_sr=views
    )
    ideal = observability_report(cells.directions, cells.normals, camera_elevation_deg)
    for printed, alone in zip(report["cells"], ideal["cells"], strict=True):
        printed["ideal_view_solid_angle_sr"] = alone["view_solid_angle_sr"]
    return report
