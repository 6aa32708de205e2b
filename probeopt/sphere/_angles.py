"""Azimuth/elevation <-> unit directions in the ENU frame (x = East, y = North, z = Up)."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._checks import check_directions


@eqx.filter_jit
def azel_to_direction(
    azimuth: Float[Array, "*b"], elevation: Float[Array, "*b"]
) -> Float[Array, "*b 3"]:
    """Unit ENU direction of a geographic azimuth and elevation.

    d = (sin az · cos el, cos az · cos el, sin el).

    **Arguments:**

    - `azimuth`: radians, clockwise from North (0 = N, π/2 = E), shape `(*b)`.
    - `elevation`: radians above the horizon (π/2 = zenith), shape `(*b)`.

    **Returns:** unit directions, shape `(*b, 3)`, ENU frame.
    """
    azimuth, elevation = jnp.broadcast_arrays(jnp.asarray(azimuth), jnp.asarray(elevation))
    cos_el = jnp.cos(elevation)
    return jnp.stack(
        [jnp.sin(azimuth) * cos_el, jnp.cos(azimuth) * cos_el, jnp.sin(elevation)], axis=-1
    )


@eqx.filter_jit
def direction_to_azel(
    d: Float[Array, "*b 3"],
) -> tuple[Float[Array, "*b"], Float[Array, "*b"]]:
    """Geographic azimuth and elevation of ENU directions.

    az = atan2(x, y) ∈ (−π, π] (clockwise from North), el = atan2(z, √(x² + y²)) ∈ [−π/2, π/2].
    The length of `d` does not matter. At the poles (x = y = 0) the azimuth is defined as 0 and
    all gradients are finite (the double-where trick keeps `sqrt` and `atan2` off their singular
    points, where they would otherwise produce NaN cotangents).

    **Arguments:**

    - `d`: directions, shape `(*b, 3)`, ENU frame.

    **Returns:** `(azimuth, elevation)`, radians, each of shape `(*b)`.
    """
    check_directions("d", d)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    rho2 = x * x + y * y
    pole = rho2 == 0
    rho = jnp.where(pole, 0.0, jnp.sqrt(jnp.where(pole, 1.0, rho2)))
    # atan2(0, 0) has a NaN gradient: only reachable for d = 0, which has no direction at all.
    zero = pole & (z == 0)
    elevation = jnp.where(zero, 0.0, jnp.arctan2(jnp.where(zero, 1.0, z), rho))
    azimuth = jnp.where(pole, 0.0, jnp.arctan2(jnp.where(pole, 0.0, x), jnp.where(pole, 1.0, y)))
    # atan2(-0.0, -1) = -π; fold it onto +π so the range is (−π, π] as documented.
    azimuth = jnp.where(azimuth == -jnp.pi, jnp.pi, azimuth)
    return azimuth, elevation
