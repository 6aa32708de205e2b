"""`wider_float`: the float dtype that standard promotion gives, stated explicitly."""

import jax.numpy as jnp
from jaxtyping import DTypeLike


def wider_float(*dtypes: DTypeLike) -> jnp.dtype:
    """The float dtype with the most bits among `dtypes` (e.g. float32 and float64 give
    float64): what JAX's standard promotion gives for floats, stated explicitly.

    The library mixes float32 data (environment maps, training rows) with float64 geometry
    under x64; the tests run with strict promotion, where the two do not mix implicitly, so
    each mixing site casts its operands to `wider_float(a.dtype, b.dtype)` (the same bits
    standard promotion produces).

    **Arguments:** one or more float dtypes (or anything `jnp.dtype` accepts).

    **Returns:** the widest of them, as a `jnp.dtype`.
    """
    if not dtypes:
        raise ValueError("`wider_float` needs at least one dtype, got none")
    found = [jnp.dtype(d) for d in dtypes]
    for d in found:
        if not jnp.issubdtype(d, jnp.floating):
            raise ValueError(f"`wider_float` takes float dtypes, got {d}")
    return max(found, key=lambda d: jnp.finfo(d).bits)
