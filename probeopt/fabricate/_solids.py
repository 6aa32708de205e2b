"""The solids of a probe (manifold3d): kernel, tunnels, shell halves with cavity and stem, and
the base it stands in (`probeopt.fabricate._mount`)."""

import dataclasses
import math

import numpy as np

from ._cells import Cells, clip_polygon
from ._errors import FabricationError
from ._kernel import UnitKernel
from ._mount import Mount, build_mount
from ._parameters import ProbeParameters

# The stem must point at least this far below the horizon (sin of 30°), so the foot's cut is a
# bounded ellipse and the probe stands over its footprint.
_STEM_MAX_Z = -0.5


@dataclasses.dataclass(frozen=True)
class Solids:
    """Everything built for one probe, in the probe frame (mm, ENU axes, origin at the centre).

    - `kernel`, `shell_top`, `shell_bottom`, `base`: the printed parts (manifold3d.Manifold);
      the stem's foot carries the grooves of the base's keys (`mount`, a `Mount`).
    - `tunnels`: k convex solids T_i = D_i ⊕ cone(P_i ∩ {n_i·ω ≥ 0}), truncated beyond `reach`.
    - `patch_centres`: (k, 3) r·n_i; `patch_frames`: (k, 2, 3) in-plane unit axes (e1, e2).
    - `split_z`: height of the split plane; `stem_direction`: unit axis of the stem;
      `foot`: (3,) the centre of the foot's flat bottom, which stands on the board.
    - `cavity_gap_mm3`: the volume the vertical assembly sweeps add to the kernel cavity.
    """

    kernel: object
    shell_top: object
    shell_bottom: object
    base: object
    mount: Mount
    tunnels: tuple
    tunnel_union: object
    stem: object
    patch_centres: np.ndarray
    patch_frames: np.ndarray
    split_z: float
    stem_direction: np.ndarray
    foot: np.ndarray
    reach: float
    cavity_gap_mm3: float


def in_plane_frame(n: np.ndarray) -> np.ndarray:
    """Two unit axes (e1, e2) with (e1, e2, n) right-handed."""
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(n, e1)])


def _circle(centre, frame, radius, segments):
    t = 2 * np.pi * (np.arange(segments) + 0.5) / segments
    return centre + radius * (np.cos(t)[:, None] * frame[0] + np.sin(t)[:, None] * frame[1])


def tunnel(cells: Cells, i: int, p: ProbeParameters, reach: float):
    """T_i: the convex hull of the patch N-gon (circumscribing the disk of radius a) and its
    translates by L·u_j along the clipped cell's vertex directions u_j, which is the Minkowski
    sum D_i ⊕ {t·ω : ω ∈ P_i, n_i·ω ≥ 0, 0 ≤ t ≤ L}; every point of its far end lies beyond
    ``reach`` from the centre because L·cos ρ_i − |p| ≥ reach (ρ_i the clipped cell's angular
    radius about its centre)."""
    import manifold3d

    n = cells.normals[i]
    cone = clip_polygon(cells.polygons[i], n)
    if len(cone) < 3:
        raise FabricationError(f"cell {i} lies entirely behind its patch normal")
    # The tunnel's axis: of the patch normal, the cell's generator and the vertex mean, the one
    # that keeps the clipped cell in the narrowest cone (the vertex mean alone is a poor axis
    # for lune-like cells, whose vertices can lie on opposite sides of it).
    mean = cone.sum(axis=0)
    axes = [n, cells.directions[i], mean / max(np.linalg.norm(mean), 1e-300)]
    cos_rho = max(float((cone @ axis).min()) for axis in axes)
    if cos_rho < 0.05:
        raise FabricationError(
            f"cell {i} spans {math.degrees(2 * math.acos(max(cos_rho, -1))):.0f}° (a tunnel "
            "needs a cell within a hemisphere): use more, better spread directions"
        )
    a_p = p.patch_radius_mm / math.cos(math.pi / p.circle_segments)
    patch = _circle(p.kernel_radius_mm * n, in_plane_frame(n), a_p, p.circle_segments)
    length = (reach + math.hypot(p.kernel_radius_mm, a_p)) / cos_rho
    points = np.concatenate([patch] + [patch + length * u for u in cone])
    return manifold3d.Manifold.hull_points(points)


def _cylinder(start, end, radius, segments):
    import manifold3d

    axis = (end - start) / np.linalg.norm(end - start)
    frame = in_plane_frame(axis)
    ring = _circle(np.zeros(3), frame, radius, segments)
    return manifold3d.Manifold.hull_points(np.concatenate([start + ring, end + ring]))


def _sweep(cavity, split_z: float, *, up: bool):
    """The cavity half on one side of the split, swept vertically to the split plane (and 1 mm
    past it), so that its part slides on along z: a hull of the half's vertices and their
    projections, which is exact because the half is convex."""
    import manifold3d

    half = cavity.trim_by_plane((0.0, 0.0, -1.0 if up else 1.0), -split_z if up else split_z)
    v = half.to_mesh64().vert_properties[:, :3]
    lifted = v.copy()
    lifted[:, 2] = split_z + (1.0 if up else -1.0)
    return manifold3d.Manifold.hull_points(np.concatenate([v, lifted]))


def _split_height(cavity, r: float) -> tuple[float, float]:
    """The split plane height among a few candidates that adds the least swept volume."""
    best = (math.inf, 0.0)
    for z in np.linspace(-0.4 * r, 0.4 * r, 9):
        below = _sweep(cavity, z, up=True).trim_by_plane((0.0, 0.0, -1.0), -z)
        above = _sweep(cavity, z, up=False).trim_by_plane((0.0, 0.0, 1.0), z)
        gap = below.volume() + above.volume() - cavity.volume()
        best = min(best, (gap + 1e-9 * abs(z), float(z)))
    return best[1], best[0]


def build_solids(cells: Cells, kernel: UnitKernel, p: ProbeParameters) -> Solids:
    """Build the kernel, tunnels and the two shell halves (see the package docstring)."""
    import manifold3d

    from ._marker import dark_diagonal

    r, R, c = p.kernel_radius_mm, p.shell_radius_mm, p.clearance_mm
    lowest = int(np.argmin(cells.vertices[:, 2]))
    v = cells.vertices[lowest]
    if v[2] > _STEM_MAX_Z:
        raise FabricationError(
            f"the lowest Voronoi vertex is only {math.degrees(math.asin(-v[2])):.0f}° below the "
            "horizon; the stem needs one at least 30° below (add a direction near the nadir)"
        )
    # The stem's cylinder runs past the foot plane far enough to be cut by it everywhere.
    s_end = R + p.stem_length_mm + p.stem_radius_mm * math.sqrt(1 - v[2] ** 2) / -v[2] + 1.0
    reach = math.hypot(s_end, p.stem_radius_mm) + 1.0
    foot = (R + p.stem_length_mm) * v

    kernel_solid = manifold3d.Manifold.hull_points(r * kernel.vertices)
    cavity = manifold3d.Manifold.hull_points((r + c) * kernel.vertices)
    tunnels = tuple(tunnel(cells, i, p, reach) for i in range(cells.k))
    union = manifold3d.Manifold.batch_boolean(list(tunnels), manifold3d.OpType.Add)

    s_start = math.sqrt(R**2 - p.stem_radius_mm**2) - 2.0
    stem = _cylinder(s_start * v, s_end * v, p.stem_radius_mm, p.circle_segments)
    stem = stem.trim_by_plane((0.0, 0.0, 1.0), float(foot[2]))
    ball = manifold3d.Manifold.sphere(R, p.sphere_segments)
    body = (ball + stem) - union

    split_z, gap = _split_height(cavity, r)
    outside = (stem - ball).trim_by_plane((0.0, 0.0, 1.0), split_z)
    if outside.volume() > 0:
        raise FabricationError(
            "the stem reaches above the split plane; lower `stem_radius_mm` or raise "
            "`shell_radius_mm`"
        )
    top, bottom = body.split_by_plane((0.0, 0.0, 1.0), split_z)
    top = top - _sweep(cavity, split_z, up=False)
    mount = build_mount(foot, v, p, dark_diagonal())
    bottom = bottom - _sweep(cavity, split_z, up=True) - mount.grooves
    return Solids(
        kernel=kernel_solid,
        shell_top=top,
        shell_bottom=bottom,
        base=mount.base,
        mount=mount,
        tunnels=tunnels,
        tunnel_union=union,
        stem=stem - union - mount.grooves,
        patch_centres=r * cells.normals,
        patch_frames=np.stack([in_plane_frame(n) for n in cells.normals]),
        split_z=split_z,
        stem_direction=v,
        foot=foot,
        reach=reach,
        cavity_gap_mm3=float(gap),
    )
