"""Angle arithmetic in degrees, GeographicLib style: exact argument reduction, exact
normalisation, and NaN-free gradients at the degenerate points of atan2 and hypot.

Why: the SPA works in degrees, and angles such as the hour angle pass through values like
``360.98564736629 * d`` with d in the 10^5 range. Converting a large degree value to radians
first multiplies its rounding error by pi/180 *and* makes sin(90°) come out as 1 - 1e-17 instead
of 1. Reducing exactly in degrees first (``fmod`` is exact in IEEE arithmetic) keeps
sin/cos of exact quadrant angles exact and bounds the error by one rounding of the reduced
argument (|r| <= 45°): |error| <= 1.2e-16 (absolute, relative to 1).
"""

import math

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

_DEG = jnp.pi / 180.0
_SIN = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(9))
_COS = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(10))


def _horner(coef: tuple[float, ...], x: Float[Array, "*b"]) -> Float[Array, "*b"]:
    acc = coef[-1]
    for c in coef[-2::-1]:
        acc = acc * x + c
    return acc


def sincosd(x: Float[ArrayLike, "*batch"]) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"]]:
    """(sin x, cos x) of an angle ``x`` in degrees, with exact argument reduction.

    r = fmod(x, 360) is exact; q = round(r / 90) and r - 90 q ∈ [-45°, 45°] are exact too, so the
    only rounding is the conversion of the reduced angle to radians. sincosd(90 k) is exact
    (e.g. cos 90° = 0, not 6e-17). Error <= 1 ulp of the result plus 1e-16 absolute.
    Differentiable: d/dx = (cos x, -sin x) · pi/180 everywhere.
    """
    x = jnp.asarray(x, dtype=jnp.float64)
    r = jnp.fmod(x, 360.0)
    q = jnp.round(r / 90.0)
    r = (r - 90.0 * q) * _DEG
    # Taylor polynomials on |r| <= pi/4 (first omitted terms 3e-20 and 2e-18): unlike libm
    # calls they vectorise inside XLA's fused loops.
    r2 = r * r
    s = r * _horner(_SIN, r2)
    c = _horner(_COS, r2)
    # Quadrant rotation: (sin, cos) of r + 90° q.
    n = jnp.mod(q, 4.0)
    sin_x = jnp.where(n == 0, s, jnp.where(n == 1, c, jnp.where(n == 2, -s, -c)))
    cos_x = jnp.where(n == 0, c, jnp.where(n == 1, -s, jnp.where(n == 2, -c, s)))
    # +0.0 turns the -0.0 of an exact zero into +0.0 (GeographicLib convention).
    return sin_x + 0.0, cos_x + 0.0


def angnormalize(x: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """Reduce an angle in degrees to (-180°, 180°], exactly.

    fmod(x, 360) is exact and the single ±360 correction is exact by Sterbenz's lemma
    (the operands are within a factor 2 of each other), so the result is the exact
    representative of x modulo 360.
    """
    x = jnp.asarray(x, dtype=jnp.float64)
    y = jnp.fmod(x, 360.0)
    y = jnp.where(y > 180.0, y - 360.0, y)
    return jnp.where(y <= -180.0, y + 360.0, y)


def angdiff(x: Float[ArrayLike, "*batch"], y: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """y - x in degrees, reduced to (-180°, 180°].

    Each angle is first reduced exactly with fmod, so only the one subtraction of two numbers
    below 360 in magnitude rounds: error <= 0.5 ulp(720) = 5.7e-14°, independent of how large
    x and y are.
    """
    d = jnp.fmod(jnp.asarray(y, jnp.float64), 360.0) - jnp.fmod(jnp.asarray(x, jnp.float64), 360.0)
    return angnormalize(d)


def atan2d(y: Float[ArrayLike, "*batch"], x: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """atan2(y, x) in degrees, in (-180°, 180°], with a finite gradient at (0, 0).

    atan2's derivative (x dy - y dx)/(x² + y²) is 0/0 at the origin; the double-where swaps the
    origin for (0, 1) before the call so both value (0°) and gradient (0) are finite there.
    """
    y = jnp.asarray(y, dtype=jnp.float64)
    x = jnp.asarray(x, dtype=jnp.float64)
    origin = (x == 0.0) & (y == 0.0)
    xs = jnp.where(origin, 1.0, x)
    ys = jnp.where(origin, 0.0, y)
    return jnp.where(origin, 0.0, jnp.arctan2(ys, xs) / _DEG)


def safe_hypot(
    x: Float[ArrayLike, "*batch"], y: Float[ArrayLike, "*batch"]
) -> Float[Array, "*batch"]:
    """sqrt(x² + y²) with gradient 0 (a valid subgradient) instead of NaN at the origin."""
    r2 = jnp.square(x) + jnp.square(y)
    pos = r2 > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1.0)), 0.0)
