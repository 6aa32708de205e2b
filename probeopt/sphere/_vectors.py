"""NaN-safe vector primitives on 3-vectors: dot product, norm, normalisation, angle.

Every function here has a finite (zero) gradient at its degenerate inputs: the zero vector and
parallel or antiparallel pairs. They use the double-where trick, so the branch not taken never
sees the singular input: a NaN in an unselected branch of `jnp.where` still poisons the gradient.

Each is a compiled function (`jax.jit`): called eagerly on a new shape it compiles one program,
not one per operation; inside a compiled caller it is traced into the caller's program.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


@jax.jit
def dot(a: Float[Array, "*#batch 3"], b: Float[Array, "*#batch 3"]) -> Float[Array, "*#batch"]:
    """The dot product a · b = Σ_c a_c b_c over the last axis.

    **Arguments:**

    - `a`, `b`: vectors, shape `(*batch, 3)` (broadcast against each other).

    **Returns:** a · b, shape `(*batch)`.
    """
    return jnp.sum(a * b, axis=-1)


@jax.jit
def safe_norm(x: Float[Array, "*#batch 3"]) -> Float[Array, "*#batch"]:
    """The Euclidean norm |x| = √(x · x), with value 0 and a zero (not NaN) gradient at x = 0.

    (The true derivative x / |x| has no limit at 0; 0 is its subgradient of least norm.)

    **Arguments:**

    - `x`: vectors, shape `(*batch, 3)`.

    **Returns:** |x|, shape `(*batch)`, in the units of `x`.
    """
    sq = dot(x, x)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


@jax.jit
def safe_normalize(x: Float[Array, "*#batch 3"]) -> Float[Array, "*#batch 3"]:
    """The unit vector x / |x|, and 0 with a zero gradient at x = 0.

    A zero vector has no direction, so the result there is the zero vector rather than an
    arbitrary unit vector; a caller that needs a fallback direction chooses it explicitly, e.g.
    `jnp.where(safe_norm(x)[..., None] > 0, safe_normalize(x), up)`.

    **Arguments:**

    - `x`: vectors, shape `(*batch, 3)`, any length.

    **Returns:** unit vectors (or 0), shape `(*batch, 3)`, in the frame of `x`.
    """
    norm = safe_norm(x)[..., None]
    nonzero = norm > 0
    return jnp.where(nonzero, x / jnp.where(nonzero, norm, 1.0), 0.0)


@jax.jit
def angle_between(
    a: Float[Array, "*#batch 3"], b: Float[Array, "*#batch 3"]
) -> Float[Array, "*#batch"]:
    """The angle between unit vectors, θ = atan2(|a × b|, a · b), radians in [0, π].

    The atan2 form is accurate near 0 and π, where arccos(a · b) loses half the digits and has
    an infinite derivative. At parallel and antiparallel pairs (a × b = 0) the value is 0 or π
    with a zero gradient (θ has a cone point there; 0 is its subgradient of least norm), and a
    zero vector gives θ = 0 with a zero gradient.

    **Arguments:**

    - `a`, `b`: unit vectors, shape `(*batch, 3)` (broadcast against each other).

    **Returns:** θ, shape `(*batch)`, radians.
    """
    sine = safe_norm(jnp.cross(a, b))
    cosine = dot(a, b)
    # atan2(0, 0) has a NaN gradient; it is only reached when a or b is the zero vector.
    zero = (sine == 0) & (cosine == 0)
    return jnp.where(zero, 0.0, jnp.arctan2(sine, jnp.where(zero, 1.0, cosine)))
