"""The cosine integrals C_i = ∫_{P_i} (n_i·ω)⁺ dω, by clipping each cell at its horizon."""

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..sphere import dot, safe_norm, safe_normalize
from ._cells import edges_of
from ._checks import as_directions
from ._spherical import arc_moment
from ._topology import CellIndex, Topology, compiled_per_shape


def cosine_integrals_impl(
    a: Float[Array, "k m 3"], b: Float[Array, "k m 3"], normals: Float[Array, "k 3"]
) -> Float[Array, " k"]:
    """C_i for the cell edges a → b (counter-clockwise, see `cell_edges`)."""
    m = a.shape[1]
    scale = safe_norm(normals)
    n = safe_normalize(normals)[:, None, :]
    # Sutherland–Hodgman against the hemisphere n·ω >= 0, edge by edge with fixed shapes. A
    # vertex exactly on the horizon counts as inside; the crossing points then coincide with
    # it and the formulas below stay continuous.
    sa = dot(a, n)
    sb = jnp.roll(sa, -1, axis=1)
    a_in, b_in = sa >= 0, sb >= 0
    exits, entries = a_in & ~b_in, ~a_in & b_in
    # The crossing point of the great circle through a and b with the horizon:
    # p ∝ s_a b − s_b a (n·p = 0), signed so that it lies on the short arc between them. The
    # signed (not |s|) form keeps p smooth in the inside vertex's height through s = 0.
    sign = jnp.where(exits, 1.0, -1.0)[..., None]
    crossing = (exits | entries)[..., None]
    p = safe_normalize(jnp.where(crossing, sign * (sa[..., None] * b - sb[..., None] * a), a))
    # The clipped part of each edge: a → b (both in), a → p (exit), p → b (entry), or nothing.
    start = jnp.where(a_in[..., None], a, p)
    end = jnp.where(b_in[..., None], b, p)
    # Edges wholly below contribute exactly 0 (the degenerate arc's a × a is only ~1e-35 under
    # fused multiply-adds), so a cell below its horizon has C_i = 0 exactly.
    moments = jnp.where((a_in | b_in)[..., None], arc_moment(start, end), 0.0)
    edge_terms = dot(jnp.sum(moments, axis=1), n[:, 0, :])
    # The horizon arcs, from each exit point counter-clockwise to the next entry point. A convex
    # cell crosses the horizon at most once each way, but pairing every exit with the next entry
    # keeps near-degenerate sign patterns (roundoff at vertices on the horizon) consistent.
    offset = (np.arange(m)[None, :] - np.arange(m)[:, None]) % m  # offset[j, l] = l − j mod m
    rank = jnp.where(entries[:, None, :], offset[None, :, :], m)
    q = jnp.take_along_axis(p, jnp.argmin(rank, axis=-1)[..., None], axis=1)
    # p and q lie on the horizon, so p × q = sin θ_h n with θ_h ∈ [0, π): the signed atan2 is
    # smooth where p = q (a vertex touching the horizon).
    sin_h = jnp.where(exits, dot(jnp.cross(p, q), n), 0.0)
    cos_h = jnp.where(exits, dot(p, q), 1.0)
    # Lambert on the clipped polygon: n · ½ Σ θ_e m̂_e, where a horizon arc has m̂ = n.
    horizon_terms = 0.5 * jnp.sum(jnp.arctan2(sin_h, cos_h), axis=1)
    return scale * (edge_terms + horizon_terms)


@compiled_per_shape
def cell_cosine_integrals(
    directions: Float[ArrayLike, "k 3"],
    normals: Float[ArrayLike, "k 3"],
    topology: Topology | CellIndex,
) -> Float[Array, " k"]:
    """The cosine integrals C_i = ∫_{P_i} (n_i·ω)⁺ dω of each cell, in sr (no sampling).

    The cell is clipped at the horizon great circle of n_i (Sutherland–Hodgman on the sphere;
    the cell is convex, so the clipped polygon is a convex polygon with at most one horizon arc
    and at most degree + 1 vertices), and Lambert's formula C_i = n_i · ½ Σ_e θ_e m̂_e is applied
    to the clipped polygon's edges, the horizon arc (for which m̂_e = n_i) included. C_i = n_i·Φ_i
    when the whole cell is above the horizon and 0 when it is entirely below.

    Differentiable in directions and normals; C is C¹ across the configurations where a vertex
    crosses the horizon, and the gradient is finite exactly there.

    **Arguments:**

    - `directions`: (k, 3) unit generator directions d_i, ENU frame.
    - `normals`: (k, 3) patch normals n_i, ENU frame; unit vectors (C_i scales with |n_i|).
    - `topology`: the directions' `Topology`.

    **Returns:** (k,) cosine integrals in sr.
    """
    d = as_directions("directions", directions, topology)
    n = as_directions("normals", normals, topology)
    return cosine_integrals_impl(*edges_of(d, topology), n)
