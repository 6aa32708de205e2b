"""The great-circle arc moment of the cell formulas, smooth through zero-length edges.

The generic vector primitives (`dot`, `safe_norm`, `safe_normalize`, `angle_between`) live in
`probeopt.sphere`; this is the one term only the cell formulas use. It uses the double-where
trick so that the branch not taken never sees the singular input, because a NaN in an
unselected branch still poisons the gradient through `jnp.where`.
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..sphere import dot, safe_norm

# Below this |a × b| (the sine of the arc angle) the arc moment uses its limit 1/(a·b): the
# relative error of that limit is (|a × b| / (a·b))² / 3 ≤ 4e-17, below float64 resolution.
_SMALL_SINE = 1e-8


def arc_moment(
    a: Float[Array, "*#batch 3"], b: Float[Array, "*#batch 3"]
) -> Float[Array, "*#batch 3"]:
    """½ θ_ab m̂_ab: one great-circle arc's term of Lambert's vector irradiance formula.

    θ_ab is the angle of the shorter arc from unit vector a to unit vector b and m̂_ab the unit
    normal of its plane, a × b / |a × b|. Written as ½ g(|a × b|, a · b) (a × b) with
    g(r, c) = atan2(r, c) / r, which is smooth in (a, b) through coincident endpoints, where it
    tends to 1 / (a · b): a zero-length edge contributes exactly 0 with the correct derivative.
    Arcs must be shorter than π (a ≠ −b), which holds for every edge of a Voronoi cell.
    """
    m = jnp.cross(a, b)
    r = safe_norm(m)
    c = dot(a, b)
    long_arc = r > _SMALL_SINE
    r_safe = jnp.where(long_arc, r, 1.0)
    c_safe = jnp.where(long_arc, 1.0, jnp.where(c == 0, 1.0, c))
    g = jnp.where(long_arc, jnp.arctan2(r_safe, c) / r_safe, 1.0 / c_safe)
    return 0.5 * g[..., None] * m
