"""Voronoi vertices (circumcentres of the Delaunay triangles) and the topology's validity."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..sphere import dot, safe_normalize
from ._checks import as_directions
from ._topology import CellIndex, Topology, compiled_per_shape


def vertices_impl(d: Float[Array, "k 3"], topology: Topology | CellIndex) -> Float[Array, "f 3"]:
    tri = topology.triangles
    a, b, c = d[tri[:, 0]], d[tri[:, 1]], d[tri[:, 2]]
    return safe_normalize(jnp.cross(b - a, c - a))


@compiled_per_shape
def voronoi_vertices(
    directions: Float[ArrayLike, "k 3"], topology: Topology | CellIndex
) -> Float[Array, "f 3"]:
    """The Voronoi vertices: v_t = normalize((b − a) × (c − a)) for Delaunay triangle t = (a, b, c).

    (b − a) × (c − a) is normal to the plane through the three directions, so v_t is equidistant
    from them (the spherical circumcentre). The triangles are counter-clockwise seen from outside,
    so this normal points out of the sphere on the triangle's side: v_t is the circumcentre of
    the triangle, not its antipode.

    **Arguments:**

    - `directions`: (k, 3) unit generator directions d_i, ENU frame.
    - `topology`: their `Topology` (from `voronoi_topology`).

    **Returns:** (F, 3) unit vectors, F = 2k − 4, row t for `topology.triangles[t]`.
    """
    return vertices_impl(as_directions("directions", directions, topology), topology)


@compiled_per_shape
def topology_margin(
    directions: Float[ArrayLike, "k 3"], topology: Topology | CellIndex
) -> Float[Array, ""]:
    """How far ``topology`` is from changing for ``directions`` (the Delaunay empty-circle test).

    margin = min_t [ d_{t0} · v_t − max_{j ∉ t} d_j · v_t ], in units of the dot product: the
    circumcircle of each triangle t must contain no other direction. A positive margin means the
    topology is the Voronoi topology of ``directions`` and every cell formula is exact; about 0
    (to ~1e-15) means some four directions are cocircular (still exact: the cell then has a
    zero-length edge); negative means the topology is stale and must be recomputed with
    `voronoi_topology`. Traceable and cheap (F × k dot products), so an optimizer can watch it.

    **Arguments:** as `voronoi_vertices`. **Returns:** a scalar.
    """
    d = as_directions("directions", directions, topology)
    v = vertices_impl(d, topology)
    tri = topology.triangles
    own = dot(v, d[tri[:, 0]])
    others = v @ d.T  # (F, k)
    member = (
        jnp.zeros(others.shape, dtype=bool).at[jnp.arange(tri.shape[0])[:, None], tri].set(True)
    )
    others = jnp.where(member, -jnp.inf, others)
    return jnp.min(own - jnp.max(others, axis=1))
