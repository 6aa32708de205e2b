"""The combinatorics of a spherical Voronoi partition: Delaunay triangles and cell fans."""

import functools
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Int

#: Directions must be unit vectors to this tolerance (on |d| - 1).
UNIT_TOL = 1e-6
#: Two generators closer than this angle (radians) are refused as coincident.
MIN_SEPARATION_RAD = 1e-6
#: The origin must lie at least this far inside every hull facet (the facet plane's distance
#: from the origin). Facets through the origin mean all directions lie in one closed hemisphere.
_ORIGIN_DEPTH_TOL = 1e-9


class Topology(eqx.Module):
    """The fixed combinatorics of the spherical Voronoi partition of k unit directions.

    Everything is static numpy data; the geometry functions of `probeopt.partition` are
    differentiable in the directions and normals *for this topology*, which stays correct while
    the triangles remain Delaunay (see `topology_margin`).

    Hashing: the data are stored as nested tuples of Python ints (fields `_triangles` and
    `_cells`, both `eqx.field(static=True)`), so a `Topology` hashes and compares by value and can
    be passed straight to `jax.jit` / `eqx.filter_jit` functions as a static argument (it has no
    array leaves). The numpy views below are built on access.

    **Properties:**

    - `triangles`: (F, 3) int, the convex-hull facets of the directions (the Delaunay
      triangles on the sphere), each oriented counter-clockwise seen from outside the sphere.
      Triangle t's circumcentre is Voronoi vertex t.
    - `cell_vertices`: (k, max_degree) int, for cell i the indices of its Voronoi vertices (=
      triangles around direction i) in counter-clockwise order seen from outside, padded by
      repeating the last valid index (a padded edge has length zero and contributes nothing).
    - `cell_mask`: (k, max_degree) bool, True at the valid (unpadded) entries.
    - `degree`: (k,) int, the number of vertices of each cell.
    - `k`, `n_vertices` (= F = 2k - 4), `max_degree`.

    Coplanar hull facets (e.g. the 8 cube corners, whose hull faces are squares) are triangulated
    by Qhull; both triangles of a square give the same Voronoi vertex, so the cells then repeat a
    vertex (a zero-length edge). All cell formulas are exact and NaN-safe for such edges.
    """

    _triangles: tuple[tuple[int, int, int], ...] = eqx.field(static=True)
    _cells: tuple[tuple[int, ...], ...] = eqx.field(static=True)

    def __init__(self, triangles: Int[ArrayLike, "f 3"], cells: Sequence[Sequence[int]]):
        """**Arguments:**

        - `triangles`: (F, 3) vertex indices of the oriented Delaunay triangles.
        - `cells`: k sequences of triangle indices, counter-clockwise around each direction.
        """
        self._triangles = tuple(tuple(int(i) for i in t) for t in np.asarray(triangles))
        self._cells = tuple(tuple(int(t) for t in cell) for cell in cells)

    def __check_init__(self):
        n_tri = len(self._triangles)
        k = len(self._cells)
        if n_tri != 2 * k - 4:
            raise ValueError(
                f"a sphere triangulation of k={k} points has {2 * k - 4} triangles, got {n_tri}"
            )
        for i, cell in enumerate(self._cells):
            if len(cell) < 3 or not all(0 <= t < n_tri for t in cell):
                raise ValueError(
                    f"cell {i} must list >= 3 triangle indices in [0, {n_tri}), got {cell}"
                )
        for t in self._triangles:
            if len(t) != 3 or not all(0 <= i < k for i in t):
                raise ValueError(f"triangle {t} must hold 3 direction indices in [0, {k})")

    @property
    def k(self) -> int:
        return len(self._cells)

    @property
    def n_vertices(self) -> int:
        return len(self._triangles)

    @property
    def max_degree(self) -> int:
        return max(len(cell) for cell in self._cells)

    @property
    def triangles(self) -> Int[np.ndarray, "f 3"]:
        return np.asarray(self._triangles, dtype=np.int64).reshape(-1, 3)

    @property
    def degree(self) -> Int[np.ndarray, " k"]:
        return np.asarray([len(cell) for cell in self._cells], dtype=np.int64)

    @property
    def cell_vertices(self) -> Int[np.ndarray, "k d"]:
        return self._padded(self.max_degree)

    def _padded(self, width: int) -> Int[np.ndarray, "k w"]:
        rows = [list(cell) + [cell[-1]] * (width - len(cell)) for cell in self._cells]
        return np.asarray(rows, dtype=np.int64)

    @property
    def cell_mask(self) -> Bool[np.ndarray, "k d"]:
        return np.arange(self.max_degree)[None, :] < self.degree[:, None]

    def index(self) -> "CellIndex":
        """The index arrays as a `CellIndex`, the cells padded to a width of a multiple of
        `INDEX_WIDTH_STEP` (at least `max_degree`) by repeating their last vertex."""
        width = max(INDEX_WIDTH_STEP, -(-self.max_degree // INDEX_WIDTH_STEP) * INDEX_WIDTH_STEP)
        return CellIndex(jnp.asarray(self.triangles), jnp.asarray(self._padded(width)))


#: `Topology.index` pads every cell to a multiple of this many vertices, so that partitions of
#: k directions share a few array shapes (Voronoi cells of well-spread directions have 4–8).
INDEX_WIDTH_STEP = 8


class CellIndex(eqx.Module):
    """A `Topology`'s index arrays as array leaves (`triangles` (F, 3), `cell_vertices` (k, w)),
    the form in which the compiled partition functions receive it: their programs then depend on
    the shapes only, not on which topology it is, and one compilation serves every partition of
    k directions. Padded entries repeat a cell's last vertex (zero-length edges, which every cell
    formula treats as contributing nothing)."""

    triangles: Int[Array, "f 3"]
    cell_vertices: Int[Array, "k w"]

    @property
    def k(self) -> int:
        return self.cell_vertices.shape[0]


def compiled_per_shape(fn: Callable) -> Callable:
    """`eqx.filter_jit(fn)`, with every `Topology` argument passed on as its `CellIndex`:
    compiled once per (k, width) rather than once per topology (a static argument)."""
    jitted = eqx.filter_jit(fn)

    def as_index(x):
        return x.index() if isinstance(x, Topology) else x

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        return jitted(*map(as_index, args), **{k: as_index(v) for k, v in kwargs.items()})

    return wrapper


def voronoi_topology(directions: ArrayLike) -> Topology:
    """The topology of the spherical Voronoi partition of ``directions``, from their convex hull.

    The Delaunay triangulation of points on the sphere is their convex hull (Qhull, through
    `scipy.spatial.ConvexHull`); cell i is the fan of triangles around direction i. Runs in numpy
    on concrete values (not traceable).

    **Arguments:**

    - `directions`: (k, 3) unit vectors, ENU frame, k >= 4.

    **Raises:** `ValueError` when the shape is not (k, 3) with k >= 4, a value is not finite, a
    row is not a unit vector to 1e-6, two directions are within 1e-6 rad of each other, or all
    directions lie in one closed hemisphere (the origin is not strictly inside their hull, so
    some cells would be unbounded or degenerate). Antipodal pairs are fine.
    """
    from scipy.spatial import ConvexHull, QhullError, cKDTree

    try:
        d = np.asarray(directions, dtype=np.float64)
    except (TypeError, ValueError, jax.errors.TracerArrayConversionError) as e:
        raise ValueError(
            "`directions` must be a concrete (k, 3) array: the topology is computed in numpy, so "
            f"compute it outside jit/vmap/grad and pass it in ({type(e).__name__})"
        ) from None
    if d.ndim != 2 or d.shape[1] != 3 or d.shape[0] < 4:
        raise ValueError(f"`directions` must have shape (k, 3) with k >= 4, got {d.shape}")
    bad = np.flatnonzero(~np.isfinite(d).all(axis=1))
    if bad.size:
        raise ValueError(f"`directions` must be finite, row {bad[0]} is {d[bad[0]].tolist()}")
    norms = np.linalg.norm(d, axis=1)
    worst = int(np.argmax(np.abs(norms - 1.0)))
    if abs(norms[worst] - 1.0) > UNIT_TOL:
        raise ValueError(
            f"`directions` must be unit vectors (to {UNIT_TOL:g}), row {worst} has norm "
            f"{float(norms[worst])!r}"
        )
    k = d.shape[0]
    chord = 2.0 * np.sin(MIN_SEPARATION_RAD / 2.0)
    pairs = cKDTree(d).query_pairs(chord, output_type="ndarray")
    if len(pairs):
        gaps = 2.0 * np.arcsin(
            np.minimum(np.linalg.norm(d[pairs[:, 0]] - d[pairs[:, 1]], axis=1) / 2, 1)
        )
        i, j = (int(x) for x in pairs[np.argmin(gaps)])
        raise ValueError(
            f"`directions` {i} and {j} are {gaps.min():.3g} rad apart; directions must be at least "
            f"{MIN_SEPARATION_RAD:g} rad apart (coincident generators share no proper Voronoi cell)"
        )
    hemisphere = (
        "all `directions` lie in one closed hemisphere: the origin is not strictly inside their "
        "convex hull, so the Voronoi cells would be unbounded or degenerate"
    )
    try:
        hull = ConvexHull(d)
    except QhullError:
        # Qhull fails only for a flat point set: here all directions on one great circle.
        raise ValueError(f"{hemisphere} (they all lie on one great circle)") from None
    offsets = hull.equations[:, 3]  # interior: n · x + offset <= 0, |n| = 1
    worst = int(np.argmax(offsets))
    if offsets[worst] > -_ORIGIN_DEPTH_TOL:
        a, b, c = (int(x) for x in hull.simplices[worst])
        where = (
            f"{offsets[worst]:.3g} outside"
            if offsets[worst] > 0
            else f"only {-offsets[worst]:.3g} inside"
        )
        raise ValueError(
            f"{hemisphere} (the origin lies {where} the hull facet through directions {a}, {b}, "
            f"{c}; it must be more than {_ORIGIN_DEPTH_TOL:g} inside every facet)"
        )
    missing = sorted(set(range(k)) - {int(v) for v in hull.vertices})
    if missing:
        raise ValueError(
            f"`directions` {missing[:5]} are not vertices of their convex hull (numerically "
            "coplanar with a hull facet): perturb them slightly"
        )
    triangles = np.array(hull.simplices, dtype=np.int64)
    p = d[triangles]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flip = np.einsum("fi,fi->f", normal, hull.equations[:, :3]) < 0
    triangles[flip] = triangles[flip][:, [0, 2, 1]]
    return Topology(triangles, _cell_fans(triangles, k))


def _cell_fans(triangles: np.ndarray, k: int) -> list[list[int]]:
    """The triangles around each direction, counter-clockwise seen from outside.

    In a counter-clockwise triangle (i, j, l) the corner at i spans the sector from j to l, so
    the next triangle counter-clockwise around i is the one that reads (i, l, m).
    """
    after: list[dict[int, tuple[int, int]]] = [{} for _ in range(k)]
    for t, (a, b, c) in enumerate(triangles.tolist()):
        for i, j, nxt in ((a, b, c), (b, c, a), (c, a, b)):
            if j in after[i]:
                raise ValueError(
                    f"the hull of `directions` is not a closed oriented surface at edge ({i}, {j})"
                )
            after[i][j] = (t, nxt)
    cells = []
    for i in range(k):
        j = next(iter(after[i]))
        fan = []
        for _ in range(len(after[i])):
            t, j = after[i][j]
            fan.append(t)
        if len(set(fan)) != len(after[i]):
            raise ValueError(f"the triangles around direction {i} do not form a single fan")
        cells.append(fan)
    return cells
