"""Per-cell stratified samples of a Voronoi partition (the probe basis's visibility rays).

Each Voronoi cell P_i (convex, containing its generator d_i) is fanned from d_i into spherical
triangles T; triangle T gets r_T = max(1, round(s·|T| / 2π)) samples (about s over a hemisphere
at uniform density, so a cell near the horizon gets as many as one at the zenith, and at least
one per triangle however small the cell), laid out as a 2-D Fibonacci lattice that every point x
shifts by its own uniform random offset (a Cranley–Patterson rotation) and maps into T with
Arvo's area-preserving map. Each sample is thus uniform on its triangle, while the samples of a
cell are stratified over it.

The shadowed transport t_i(x) = (1/π) ∫_{P_i} V(x, ω)(n·ω)⁺ dω is estimated with the exact
unshadowed C_i(n) = ∫_{P_i}(n·ω)⁺dω as a control variate:

    t̂_i = (1/π) [C_i(n) − Σ_{T ⊂ P_i} (|T|/r_T) Σ_{j ∈ T} (1 − V(x, ω_j)) (n·ω_j)⁺],

unbiased (E Σ (|T|/r_T) f(ω_j) = ∫_T f), exact when the cell is unoccluded (V ≡ 1), and only
the occluded part carries sampling noise. Samples with (n·ω) <= 0 weigh nothing and are not cast.
"""

import dataclasses
import functools
import math

import numpy as np

from ..sphere import fibonacci_lattice, spherical_triangle_points, triangle_constants
from ._geometry import partition_geometry
from ._topology import voronoi_topology


def cell_polygons(directions: np.ndarray) -> tuple[list[np.ndarray], object]:
    """The Voronoi cells of unit ``directions`` (k, 3) as counter-clockwise (seen from
    outside) loops of distinct unit vertices, and the `PartitionGeometry`."""
    topology = voronoi_topology(directions)
    geometry = partition_geometry(directions, topology=topology)
    vertices = np.asarray(geometry.vertices, dtype=np.float64)
    loops = []
    for row, valid in zip(topology.cell_vertices, topology.cell_mask, strict=True):
        loop = vertices[row[valid]]
        # Cocircular generators repeat a Voronoi vertex (a zero-length edge): drop repeats.
        keep = np.linalg.norm(loop - np.roll(loop, 1, axis=0), axis=1) > 1e-12
        loops.append(loop[keep] if keep.any() else loop[:1])
    return loops, geometry


@dataclasses.dataclass(frozen=True)
class CellLayout:
    """The sample columns of one partition at one density (module docstring).

    - `cell`: (R,) int, the cell of each column, ascending; `starts`: (k,) first column of
      each cell (every cell has at least one column).
    - `weight`: (R,) |T|/r_T, sr; `lattice`: (R, 2) the unshifted lattice point in [0, 1)².
    - `triangle`: Arvo constants of each column's triangle (`triangle_constants`).
    """

    cell: np.ndarray
    starts: np.ndarray
    weight: np.ndarray
    lattice: np.ndarray
    triangle: dict

    @property
    def size(self) -> int:
        """The number of columns R."""
        return len(self.cell)

    def directions(self, shifts: np.ndarray) -> np.ndarray:
        """(v, R, 3) sample directions for per-point uniform shifts (v, 2) in [0, 1)."""
        u1 = np.mod(self.lattice[None, :, 0] + shifts[:, :1], 1.0)
        u2 = np.mod(self.lattice[None, :, 1] + shifts[:, 1:2], 1.0)
        return spherical_triangle_points(self.triangle, u1, u2)

    def estimate(
        self,
        normals: np.ndarray,
        directions: np.ndarray,
        visible: np.ndarray,
        unshadowed: np.ndarray,
    ) -> np.ndarray:
        """t̂_i (v, k) from the samples (v, R, 3), their visibility (v, R) and the exact
        C_i(n)/π (v, k) (module docstring)."""
        cos = np.maximum(np.einsum("vrx,vx->vr", directions, normals), 0.0)
        lost = np.where(visible, 0.0, cos) * self.weight[None, :]
        return unshadowed - np.add.reduceat(lost, self.starts, axis=1) / math.pi


@functools.lru_cache(maxsize=16)
def _layout(key: bytes, k: int, count: int) -> CellLayout:
    d = np.frombuffer(key, dtype=np.float64).reshape(k, 3)
    loops, _ = cell_polygons(d)
    a, b, c, owner = [], [], [], []
    for i, loop in enumerate(loops):
        a.append(np.broadcast_to(d[i], loop.shape))
        b.append(loop)
        c.append(np.roll(loop, -1, axis=0))
        owner.append(np.full(len(loop), i))
    tri = triangle_constants(*(np.concatenate(x) for x in (a, b, c)))
    owner = np.concatenate(owner)
    keep = tri["area"] > 1e-14  # a repeated vertex makes a zero-area sliver: no samples
    per = np.where(keep, np.maximum(1, np.rint(count * tri["area"] / (2.0 * math.pi))), 0)
    per = per.astype(np.int64)
    column_tri = np.repeat(np.arange(len(per)), per)
    lattice = np.concatenate([fibonacci_lattice(int(r)) for r in per if r > 0])
    cell = owner[column_tri]
    if len(np.unique(cell)) != k:
        raise ValueError("every probe cell must have a non-degenerate triangle to sample")
    return CellLayout(
        cell=cell,
        starts=np.searchsorted(cell, np.arange(k)),
        weight=(tri["area"] / np.maximum(per, 1))[column_tri],
        lattice=lattice,
        triangle={name: value[column_tri] for name, value in tri.items()},
    )


def cell_layout(directions: np.ndarray, count: int) -> CellLayout:
    """The `CellLayout` of the Voronoi cells of unit `directions` (k, 3) for about `count`
    samples per hemisphere (cached)."""
    d = np.ascontiguousarray(directions, dtype=np.float64)
    return _layout(d.tobytes(), d.shape[0], int(count))
