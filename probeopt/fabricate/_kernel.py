"""The kernel polyhedron ∩_i {x : n_i·x ≤ r} and its face polygons, at unit inradius."""

import dataclasses

import numpy as np

from ._errors import FabricationError

# A vertex lies on face i when n_i·v = 1 to this (unit inradius).
_ON_FACE = 1e-9


@dataclasses.dataclass(frozen=True)
class UnitKernel:
    """The kernel at r = 1 (everything scales linearly with r).

    - `vertices`: (V, 3) the polyhedron's distinct vertices.
    - `faces`: k arrays (m_i, 3), face i's polygon counter-clockwise seen along +n_i.
    - `inradius`: (k,) the largest disk centred at n_i (the tangent point of the inscribed unit
      ball) that lies within face i: min over the face's edges of the in-plane distance from
      n_i to the edge's line.
    - `circumradius`: max |v| over vertices.
    """

    vertices: np.ndarray
    faces: tuple
    inradius: np.ndarray
    circumradius: float


def unit_kernel(normals: np.ndarray) -> UnitKernel:
    """The kernel of patch normals ``normals`` (k, 3) at unit inradius.

    Bounded only when the origin is strictly inside the hull of the normals (they positively
    span space); every plane n_i·x = 1 touches the unit ball at n_i, which is therefore a point
    of face i, so each face is non-empty and the patch fits when `inradius` > a/r.
    """
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    k = normals.shape[0]
    try:
        offsets = ConvexHull(normals).equations[:, 3]
    except QhullError:
        offsets = np.zeros(1)
    if offsets.max() > -1e-6:
        raise FabricationError(
            "the patch normals lie in one closed hemisphere, so the kernel ∩{n_i·x ≤ r} is "
            "unbounded; give normals that surround the centre (e.g. the cells' mean directions)"
        )
    halfspaces = np.concatenate([normals, -np.ones((k, 1))], axis=1)
    points = HalfspaceIntersection(halfspaces, np.zeros(3)).intersections
    vertices = _unique_rows(points)
    faces, inradius = [], np.empty(k)
    for i, n in enumerate(normals):
        on = vertices[np.abs(vertices @ n - 1.0) < _ON_FACE]
        if len(on) < 3:
            raise FabricationError(f"face {i} of the kernel is degenerate ({len(on)} vertices)")
        e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        rel = on - n
        polygon = on[np.argsort(np.arctan2(rel @ e2, rel @ e1))]
        faces.append(polygon)
        inradius[i] = _polygon_inradius(polygon - n)
    return UnitKernel(
        vertices=vertices,
        faces=tuple(faces),
        inradius=inradius,
        circumradius=float(np.linalg.norm(vertices, axis=1).max()),
    )


def _unique_rows(points: np.ndarray) -> np.ndarray:
    # Qhull repeats a vertex where more than three planes meet; merge to 1e-9.
    keys = np.round(points / 1e-9).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


def _polygon_inradius(rel: np.ndarray) -> float:
    """Distance from the origin (inside, in the polygon's plane) to the nearest edge line."""
    best = np.inf
    for j in range(len(rel)):
        u, v = rel[j], rel[(j + 1) % len(rel)]
        edge = v - u
        length = np.linalg.norm(edge)
        if length < 1e-12:
            continue
        best = min(best, np.linalg.norm(np.cross(edge, u)) / length)
    return float(best)
