"""Angle arithmetic in degrees, GeographicLib style: exact argument reduction, exact
normalisation, and NaN-free gradients at the degenerate points of atan2 and hypot.

Why: the SPA works in degrees, and angles such as the hour angle pass through values like
``360.98564736629 * d`` with d in the 10^5 range. Converting a large degree value to radians
first multiplies its rounding error by pi/180 *and* makes sin(90°) come out as 1 - 1e-17 instead
of 1. Reducing exactly in degrees first (``fmod`` is exact in IEEE arithmetic) keeps
sin/cos of exact quadrant angles exact and bounds the error by one rounding of the reduced
argument (|r| <= 45°): |error| <= 1.2e-16 (absolute, relative to 1).

Speed: on CPU, XLA lowers float64 ``fmod``, ``mod`` and ``arctan2`` to scalar libm calls
(~15 ns an element, 10x a vectorised polynomial). The public helpers keep ``fmod`` so that they
are exact for any finite angle; the ``*_bounded`` variants, used inside the SPA where every
angle is bounded by construction, drop it and are just as exact for |x| < 2^52, and
``atan2_rad`` is a vectorisable atan2.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

_DEG = jnp.pi / 180.0
_SIN = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(9))
_COS = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(10))


def _horner(coef: tuple[float, ...], x: Float[Array, "*b"]) -> Float[Array, "*b"]:
    acc = coef[-1]
    for c in coef[-2::-1]:
        acc = acc * x + c
    return acc


def _sincosd_reduced(
    r: Float[Array, "*batch"],
) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"]]:
    """(sin r, cos r) in degrees for |r| < 2^52 without fmod (see ``sincosd_bounded``)."""
    q = jnp.round(r * (1.0 / 90.0))
    # 90 q is exact for |q| < 2^47, and x - 90 q is then exact: its true value is a multiple of
    # ulp(x) below |x| in magnitude. A q off by one (x / 90 rounded) only widens [-45, 45] by
    # an ulp, which the polynomials cover.
    r = (r - 90.0 * q) * _DEG
    # Taylor polynomials on |r| <= pi/4 (first omitted terms 3e-20 and 2e-18): unlike libm
    # calls they vectorise inside XLA's fused loops.
    r2 = r * r
    s = r * _horner(_SIN, r2)
    c = _horner(_COS, r2)
    # Quadrant rotation: (sin, cos) of r + 90° q, with n = q mod 4 by floor (jnp.mod is a
    # scalar libm fmod call on CPU).
    n = q - 4.0 * jnp.floor(q * 0.25)
    sin_x = jnp.where(n == 0, s, jnp.where(n == 1, c, jnp.where(n == 2, -s, -c)))
    cos_x = jnp.where(n == 0, c, jnp.where(n == 1, -s, jnp.where(n == 2, -c, s)))
    # +0.0 turns the -0.0 of an exact zero into +0.0 (GeographicLib convention).
    return sin_x + 0.0, cos_x + 0.0


def sincosd(x: Float[ArrayLike, "*batch"]) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"]]:
    """(sin x, cos x) of an angle ``x`` in degrees, with exact argument reduction.

    r = fmod(x, 360) is exact; q = round(r / 90) and r - 90 q ∈ [-45°, 45°] are exact too, so the
    only rounding is the conversion of the reduced angle to radians. sincosd(90 k) is exact
    (e.g. cos 90° = 0, not 6e-17). Error <= 1 ulp of the result plus 1e-16 absolute.
    Differentiable: d/dx = (cos x, -sin x) · pi/180 everywhere.
    """
    return _sincosd_reduced(jnp.fmod(jnp.asarray(x, dtype=jnp.float64), 360.0))


def sincosd_bounded(
    x: Float[ArrayLike, "*batch"],
) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"]]:
    """``sincosd`` without the fmod, for angles known to satisfy |x| < 2^52 (4.5e15°).

    Same accuracy in that range: x - 90 round(x / 90) is already exact there, so fmod's first
    reduction adds nothing but a scalar libm call (it does not vectorise on CPU,
    and costs ~15 ns per element, 10x the polynomials). Beyond 2^52 the error grows to
    ~ulp(x), as with a plain radian conversion. Used inside the SPA, whose angles are bounded
    by construction.
    """
    return _sincosd_reduced(jnp.asarray(x, dtype=jnp.float64))


def angnormalize_bounded(x: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """``angnormalize`` without fmod, exact for |x| < 2^52 (see ``sincosd_bounded``):
    y = x - 360 round(x / 360) is exact (360 q is exact for |q| < 2^47 and the difference is a
    multiple of ulp(x) smaller than |x|), then one exact ±360 fold into (-180°, 180°]."""
    x = jnp.asarray(x, dtype=jnp.float64)
    y = x - 360.0 * jnp.round(x * (1.0 / 360.0))
    y = jnp.where(y > 180.0, y - 360.0, y)
    return jnp.where(y <= -180.0, y + 360.0, y)


def mod360_bounded(x: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """x modulo 360 in [0°, 360°) for |x| < 2^52, as ``jnp.mod(x, 360)`` but vectorised, and
    exact (360 floor(x / 360) is exact as in ``angnormalize_bounded``) except for a tiny negative
    x, whose x + 360 rounds to 360 and is returned as 0 (``jnp.mod`` returns 360 there)."""
    x = jnp.asarray(x, dtype=jnp.float64)
    y = x - 360.0 * jnp.floor(x * (1.0 / 360.0))
    y = jnp.where(y < 0.0, y + 360.0, y)
    return jnp.where(y >= 360.0, y - 360.0, y)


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


# atan on [0, 1] by t = k/8 + (t - k/8): atan t = atan(k/8) + atan u with
# u = (t - k/8) / (1 + t k/8), |u| <= 1/16, where the Taylor series to u^13 leaves 6e-20.
_ATAN_K = tuple(float(v) for v in np.arctan(np.arange(9) / 8.0))
_ATAN_U = tuple((-1.0) ** k / (2 * k + 1) for k in range(7))
# pi/2 and pi as hi + lo, so that pi/2 - r and pi - r round once.
_PIO2_HI, _PIO2_LO = 1.5707963267948966, 6.123233995736766e-17


@jax.custom_jvp
def atan2_rad(y: Float[Array, "*batch"], x: Float[Array, "*batch"]) -> Float[Array, "*batch"]:
    """atan2(y, x) in radians, in (-pi, pi] (a signed zero y counts as positive), vectorisable.

    XLA on CPU lowers float64 ``arctan2`` to a scalar libm call (~15 ns an element); this
    version is selects and polynomials: octant reduction to t = min(|x|, |y|) / max(|x|, |y|)
    ∈ [0, 1], then atan t = atan(k/8) + atan((t - k/8) / (1 + t k/8)) with k = round(8t).
    Error <= 3 ulp (4.4e-16) against ``numpy.arctan2`` (tests/test_solar.py). Returns 0 at the
    origin; its custom JVP is the exact (x dy - y dx) / (x² + y²), so wrap the origin as
    ``atan2d`` does where a gradient there is needed.
    """
    ax, ay = jnp.abs(x), jnp.abs(y)
    swap = ay > ax
    num = jnp.where(swap, ax, ay)
    den = jnp.where(swap, ay, ax)
    t = num / jnp.where(den > 0.0, den, 1.0)
    k = jnp.round(8.0 * t)
    c = 0.125 * k
    u = (t - c) / (1.0 + t * c)  # t - c is exact (Sterbenz)
    base = _ATAN_K[8]
    for i in range(7, -1, -1):
        base = jnp.where(k == i, _ATAN_K[i], base)
    r = base + u * _horner(_ATAN_U, u * u)
    r = jnp.where(swap, (_PIO2_HI - r) + _PIO2_LO, r)
    r = jnp.where(x < 0.0, (2.0 * _PIO2_HI - r) + 2.0 * _PIO2_LO, r)
    return jnp.where(y < 0.0, -r, r)


@atan2_rad.defjvp
def _atan2_rad_jvp(primals, tangents):
    y, x = primals
    dy, dx = tangents
    return atan2_rad(y, x), (x * dy - y * dx) / (x * x + y * y)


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
    return jnp.where(origin, 0.0, atan2_rad(ys, xs) / _DEG)


def safe_hypot(
    x: Float[ArrayLike, "*batch"], y: Float[ArrayLike, "*batch"]
) -> Float[Array, "*batch"]:
    """sqrt(x² + y²) with gradient 0 (a valid subgradient) instead of NaN at the origin."""
    r2 = jnp.square(x) + jnp.square(y)
    pos = r2 > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1.0)), 0.0)
