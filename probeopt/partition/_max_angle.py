"""The largest angle between a patch normal and the points of its cell."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..sphere import angle_between, dot, safe_norm, safe_normalize
from ._cells import edges_of
from ._checks import as_directions
from ._topology import CellIndex, Topology, compiled_per_shape

# Edges shorter than this (radians, as sin θ) are treated as points: their interior cannot
# exceed their endpoints' angle by more than O(θ²), and their plane normal is roundoff.
_SHORT_EDGE = 1e-9
# Slack of the test "−n lies inside the cell", in units of sin(edge length) × distance.
_INSIDE_SLACK = 1e-12


def max_angle_impl(
    a: Float[Array, "k m 3"], b: Float[Array, "k m 3"], normals: Float[Array, "k 3"]
) -> Float[Array, " k"]:
    """The max angle for the cell edges a → b (counter-clockwise, see `cell_edges`)."""
    n = safe_normalize(normals)[:, None, :]
    at_vertices = jnp.max(angle_between(n, a), axis=1)
    # Along the great circle of an edge the angle to n peaks at the point farthest from n,
    # f = −(n − (n·m̂) m̂) / |…|, at angle π − atan2(|n·m̂|, |n − (n·m̂) m̂|).
    m = jnp.cross(a, b)
    m_hat = safe_normalize(m)
    along = dot(n, m_hat)
    proj = n - along[..., None] * m_hat
    far = -safe_normalize(proj)
    in_edge = (
        (safe_norm(m) > _SHORT_EDGE)
        & (dot(jnp.cross(a, far), m) > 0)
        & (dot(jnp.cross(far, b), m) > 0)
    )
    far_angle = jnp.pi - jnp.arctan2(jnp.abs(along), safe_norm(proj))
    on_edges = jnp.max(jnp.where(in_edge, far_angle, 0.0), axis=1)
    # The only interior maximum of the angle to n on the sphere is −n itself.
    antipode_inside = jnp.all(dot(m, -n) >= -_INSIDE_SLACK, axis=1)
    return jnp.where(antipode_inside, jnp.pi, jnp.maximum(at_vertices, on_edges))


@compiled_per_shape
def max_angle_to_normal(
    directions: Float[ArrayLike, "k 3"],
    normals: Float[ArrayLike, "k 3"],
    topology: Topology | CellIndex,
) -> Float[Array, " k"]:
    """The largest angle between n_i and a point of cell P_i, max_{ω ∈ P_i} ∠(n_i, ω), in radians.

    Exact for any normal. The angle to n has a single local maximum on the sphere, at −n, so
    over the convex cell it peaks at −n (if inside: π), on an edge's interior (the point of the
    edge's great circle farthest from n, if it lies within the edge) or at a vertex. When the
    cell lies within the open hemisphere around n_i (the usual case: n_i the mean direction and
    the answer below 90°) only the vertices matter. A value above π/2 means part of the cell is
    below the patch's horizon and goes unmeasured.

    **Arguments:**

    - `directions`: (k, 3) unit generator directions d_i, ENU frame.
    - `normals`: (k, 3) patch normals n_i (normalised internally), ENU frame.
    - `topology`: the directions' `Topology`.

    **Returns:** (k,) angles in radians, in [0, π].
    """
    d = as_directions("directions", directions, topology)
    n = as_directions("normals", normals, topology)
    return max_angle_impl(*edges_of(d, topology), n)
