"""The partition of a design as plain float64 numpy data, the input of every solid."""

import dataclasses

import numpy as np

from ._errors import FabricationError

# Two Voronoi vertices closer than this (unit vectors) are one: a zero-length cell edge, which
# appears where four or more generators are cocircular (the cube's 8 corners, for instance).
_SAME_VERTEX = 1e-9


@dataclasses.dataclass(frozen=True)
class Cells:
    """Cell geometry of a design (unit-sphere quantities, ENU frame, float64 numpy).

    - `directions`, `normals`: (k, 3) generators d_i and patch normals n_i.
    - `polygons`: k arrays (m_i, 3), the distinct Voronoi vertices of cell i, counter-clockwise
      seen from outside.
    - `neighbours`: (E, 2) index pairs i < j of cells that share an edge.
    - `solid_angles`, `cosine_integrals`: (k,) |P_i| and C_i = ∫_{P_i}(n_i·ω)⁺dω in sr.
    - `vertices`: (F, 3) all Voronoi vertices.
    """

    directions: np.ndarray
    normals: np.ndarray
    polygons: tuple
    neighbours: np.ndarray
    solid_angles: np.ndarray
    cosine_integrals: np.ndarray
    vertices: np.ndarray

    @property
    def k(self) -> int:
        return self.directions.shape[0]


def design_cells(design) -> Cells:
    """The `Cells` of a `ProbeDesign` (exact geometry from `probeopt.partition`)."""
    from ..partition import partition_geometry, voronoi_topology

    d = np.asarray(design.directions, dtype=np.float64)
    n = np.asarray(design.normals, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3 or n.shape != d.shape:
        raise FabricationError(
            f"`design` must have (k, 3) directions and normals, got {d.shape} and {n.shape}"
        )
    try:
        topology = voronoi_topology(d)
    except ValueError as e:
        raise FabricationError(f"the design has no valid partition: {e}") from None
    geometry = partition_geometry(d, n, topology=topology)
    vertices = np.asarray(geometry.vertices, dtype=np.float64)
    polygons = []
    for row, valid in zip(topology.cell_vertices, topology.cell_mask, strict=True):
        loop = vertices[row[valid]]
        keep = np.linalg.norm(loop - np.roll(loop, 1, axis=0), axis=1) > _SAME_VERTEX
        polygons.append(loop[keep] if keep.any() else loop[:1])
    tri = topology.triangles
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    return Cells(
        directions=d,
        normals=n / np.linalg.norm(n, axis=1, keepdims=True),
        polygons=tuple(polygons),
        neighbours=np.unique(edges, axis=0),
        solid_angles=np.asarray(geometry.solid_angles, dtype=np.float64),
        cosine_integrals=np.asarray(geometry.cosine_integrals, dtype=np.float64),
        vertices=vertices,
    )


def clip_polygon(polygon: np.ndarray, normal: np.ndarray, *, eps: float = 0.0) -> np.ndarray:
    """The spherical polygon ``polygon`` clipped to the hemisphere {ω : normal·ω ≥ eps}.

    Sutherland–Hodgman on great-circle arcs: an arc from u to v crosses the plane normal·x = eps
    at the normalised point of the chord where normal·x = eps (the chord and the arc cross the
    plane at the same ray when eps = 0, and at a point just inside it otherwise).
    """
    out = []
    m = len(polygon)
    for j in range(m):
        u, v = polygon[j], polygon[(j + 1) % m]
        su, sv = normal @ u - eps, normal @ v - eps
        if su >= 0:
            out.append(u)
        if (su >= 0) != (sv >= 0):
            x = u + (v - u) * (su / (su - sv))
            out.append(x / np.linalg.norm(x))
    return np.asarray(out).reshape(-1, 3)


def distance_outside_cell(
    omega: np.ndarray, polygon: np.ndarray, generator: np.ndarray, others: np.ndarray
) -> np.ndarray:
    """Angular distance (radians) from unit directions ``omega`` (n, 3) to the cell P_i.

    0 inside the cell (ω·d_i ≥ ω·d_j for all j, tested against ``generator`` d_i and ``others``
    d_j); outside, the geodesic distance to the nearest point of the cell's boundary: an arc's
    interior (when the foot of the perpendicular falls within it) or one of its end vertices.
    """
    inside = (
        omega @ generator >= (omega @ others.T).max(axis=1)
        if len(others)
        else np.ones(len(omega), bool)
    )
    best = np.arccos(np.clip(omega @ polygon.T, -1.0, 1.0)).min(axis=1)
    m = len(polygon)
    for j in range(m):
        u, v = polygon[j], polygon[(j + 1) % m]
        g = np.cross(u, v)
        length = np.linalg.norm(g)
        if length < _SAME_VERTEX:
            continue
        g = g / length
        foot = omega - (omega @ g)[:, None] * g
        # the foot projects within the arc when it lies between u and v (both cross products
        # agree with g), i.e. on the arc side of both end planes
        within = (np.cross(u, foot) @ g >= 0) & (np.cross(foot, v) @ g >= 0)
        d = np.arcsin(np.clip(np.abs(omega @ g), 0.0, 1.0))
        best = np.where(within & (d < best), d, best)
    return np.where(inside, 0.0, best)
