"""The checks every generated probe must pass before a file is written."""

import dataclasses
import math

import numpy as np

from ._cells import Cells, clip_polygon
from ._errors import FabricationError
from ._sizing import Limits
from ._solids import Solids

# Relative volume that counts as "no overlap": manifold3d works in float64 with a tolerance of
# about 1e-12 of the bounding box; hull booleans of ~1e6 mm³ tunnels leave ~1e-9 mm³.
_OVERLAP_RTOL = 1e-7
_EXACT_TUNNEL_CHECK_MAX_K = 40


@dataclasses.dataclass(frozen=True)
class PartCheck:
    """One printed part: manifold3d status, connected components, trimesh's watertightness and
    volume tests, its volume (mm³) and triangle count."""

    name: str
    manifold_status: str
    components: int
    watertight: bool
    is_volume: bool
    volume_mm3: float
    triangles: int

    @property
    def ok(self) -> bool:
        return (
            self.manifold_status == "NoError"
            and self.components == 1
            and self.watertight
            and self.is_volume
        )


def to_trimesh(solid):
    """The manifold's triangle mesh as a trimesh.Trimesh (float64 vertices, as built)."""
    import trimesh

    mesh = solid.to_mesh64()
    return trimesh.Trimesh(
        mesh.vert_properties[:, :3], mesh.tri_verts.astype(np.int64), process=False
    )


def check_part(name: str, solid) -> tuple[object, PartCheck]:
    mesh = to_trimesh(solid)
    check = PartCheck(
        name=name,
        manifold_status=solid.status().name,
        components=len(solid.decompose()),
        watertight=bool(mesh.is_watertight),
        is_volume=bool(mesh.is_volume),
        volume_mm3=float(solid.volume()),
        triangles=int(solid.num_tri()),
    )
    return mesh, check


def patch_sample_points(centre, frame, radius, count):
    """``count`` equal-area points of the disk (a sunflower): radius a√((s + ½)/count), angle
    s × the golden angle. Each stands for area πa²/count."""
    s = np.arange(count)
    rho = radius * np.sqrt((s + 0.5) / count)
    t = s * math.pi * (3.0 - math.sqrt(5.0))
    return centre + rho[:, None] * (np.cos(t)[:, None] * frame[0] + np.sin(t)[:, None] * frame[1])


def rim_points(centre, frame, radius, count):
    t = 2 * np.pi * np.arange(count) / count
    return centre + radius * (np.cos(t)[:, None] * frame[0] + np.sin(t)[:, None] * frame[1])


def cell_directions(cells: Cells, i: int, *, inset: float = 1e-3, per_edge: int = 4) -> np.ndarray:
    """Directions inside P_i ∩ {n_i·ω ≥ 0}: the centre, and points along each edge of the
    clipped cell pulled towards the centre by ``inset`` (as a fraction of the chord)."""
    cone = clip_polygon(cells.polygons[i], cells.normals[i])
    centre = cone.sum(axis=0)
    centre /= np.linalg.norm(centre)
    t = np.arange(per_edge)[:, None] / per_edge
    edge = [(1 - t) * u + t * v for u, v in zip(cone, np.roll(cone, -1, axis=0), strict=True)]
    points = np.concatenate([centre[None], *edge])
    points = (1 - inset) * points + inset * centre
    return points / np.linalg.norm(points, axis=1, keepdims=True)


def open_fraction(intersector, cells: Cells, solids: Solids, a: float, *, min_cos: float = 0.05):
    """For each patch, the fraction of rays from points of its disk (centre and a ring at
    0.999·a) along directions of its cell (with n_i·ω > min_cos) that no shell part blocks."""
    fractions = np.empty(cells.k)
    for i in range(cells.k):
        n = cells.normals[i]
        points = (
            np.concatenate(
                [
                    solids.patch_centres[i][None],
                    rim_points(solids.patch_centres[i], solids.patch_frames[i], 0.999 * a, 12),
                ]
            )
            + 1e-3 * n
        )
        dirs = cell_directions(cells, i)
        dirs = dirs[dirs @ n > min_cos]
        if len(dirs) == 0:
            fractions[i] = 1.0
            continue
        o = np.repeat(points, len(dirs), axis=0)
        d = np.tile(dirs, (len(points), 1))
        fractions[i] = 1.0 - intersector.intersects_any(o, d).mean()
    return fractions


def verify(cells: Cells, lim: Limits, solids: Solids, parameters, meshes: dict) -> dict:
    """Run every check; raise `FabricationError` on the first failure. Returns the report."""
    import manifold3d

    from ._rays import ray_intersector

    report: dict = {}
    parts = {}
    for name in ("kernel", "shell_top", "shell_bottom", "base"):
        mesh, check = check_part(name, getattr(solids, name))
        meshes[name] = mesh
        parts[name] = dataclasses.asdict(check)
        if not check.ok:
            raise FabricationError(
                f"part {name} is not a single watertight manifold volume ({check}); this is a "
                "bug or a degenerate design: perturb the directions slightly"
            )
    report["parts"] = parts

    # The seated probe and its base share no material (the socket's and the keys' clearance).
    seated = sum(
        (solids.base ^ getattr(solids, part)).volume() for part in ("shell_top", "shell_bottom")
    )
    report["base_overlap_mm3"] = float(seated)
    if seated > _OVERLAP_RTOL * solids.base.volume():
        raise FabricationError(
            f"the base meets the seated probe ({seated:.3g} mm³); this is a bug or a "
            "degenerate design: perturb the directions slightly"
        )

    total = sum(t.volume() for t in solids.tunnels)
    overlap = max(total - solids.tunnel_union.volume(), 0.0)
    report["tunnel_overlap_mm3"] = overlap
    if overlap > _OVERLAP_RTOL * total:
        raise FabricationError(f"tunnels overlap by {overlap:.3g} mm³; lower `patch_radius_mm`")

    t_min = parameters.min_wall_mm
    gaps = [solids.tunnels[i].min_gap(solids.tunnels[j], 2.0 * t_min) for i, j in cells.neighbours]
    report["min_wall_between_tunnels_mm"] = float(min(gaps))
    report["wall_between_tunnels_bound_mm"] = lim.wall_between_tunnels(
        parameters.kernel_radius_mm, parameters.patch_radius_mm
    )
    if min(gaps) < t_min * (1 - 1e-6):
        i, j = cells.neighbours[int(np.argmin(gaps))]
        raise FabricationError(
            f"the wall between the tunnels of cells {i} and {j} is {min(gaps):.3g} mm < "
            f"`min_wall_mm` {t_min}; lower `patch_radius_mm`"
        )
    report["min_shell_wall_mm"] = lim.shell_wall(parameters.kernel_radius_mm)
    if report["min_shell_wall_mm"] < t_min:
        raise FabricationError(
            f"the shell is {report['min_shell_wall_mm']:.3g} mm thick at the kernel's corners "
            f"< `min_wall_mm` {t_min}; lower `kernel_radius_mm`"
        )

    # The exact test (shell ∩ ∪T_i = ∅) costs seconds per boolean beyond a few dozen tunnels;
    # there the ray test below (every ray of every patch along its cell escapes) stands alone.
    if cells.k <= _EXACT_TUNNEL_CHECK_MAX_K:
        shell = manifold3d.Manifold.batch_boolean(
            [solids.shell_top, solids.shell_bottom], manifold3d.OpType.Add
        )
        blocked = (shell ^ solids.tunnel_union).volume()
        report["shell_in_tunnels_mm3"] = float(blocked)
        if blocked > _OVERLAP_RTOL * total:
            raise FabricationError(f"shell material ({blocked:.3g} mm³) lies inside the tunnels")

    fractions = open_fraction(
        ray_intersector([meshes["shell_top"], meshes["shell_bottom"]]),
        cells,
        solids,
        parameters.patch_radius_mm,
    )
    report["patch_open_fraction_min"] = float(fractions.min())
    if fractions.min() < 1.0:
        raise FabricationError(
            f"patch {int(np.argmin(fractions))} is obstructed: only {fractions.min():.1%} of the "
            "rays from its disk along its cell escape"
        )
    return report
