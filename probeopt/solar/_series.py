"""The periodic series of the SPA: Earth heliocentric L, B, R (paper §3.2) and the nutation
Δψ, Δε (§3.4), evaluated with a vectorisable sine.

Why a custom sine: the series take ~320 sines and cosines per instant, which is the whole cost
of the algorithm. XLA on CPU lowers float64 ``cos`` to a scalar libm call inside fused loops;
the polynomial below vectorises and is ~5x faster, with the same accuracy (max error 2.2e-16
against ``numpy.cos`` for |x| <= 1e5 rad; the series' arguments stay below 7e5 rad for
years -2000..6000).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _tables

# pi split for Cody-Waite reduction: _PI_HI has 32 significant bits, so m * _PI_HI is exact for
# half-integers |m| < 2^20 (|x| < 3.3e6 rad); _PI_LO carries the next 53 bits (rest: 7e-27).
_PI_HI = 3.1415926534682512
_PI_LO = 1.2154201013012384e-10
# Taylor coefficients of sin r / r on |r| <= pi/2: the first omitted term is
# (pi/2)^23 / 23! = 1.2e-18.
_SIN_COEF = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(11))


def _sin_reduced(r: Float[Array, "*b"]) -> Float[Array, "*b"]:
    r2 = r * r
    p = _SIN_COEF[-1]
    for c in _SIN_COEF[-2::-1]:
        p = p * r2 + c
    return r * p


def _parity_sign(q: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """(-1)^q for integer-valued q."""
    return 1.0 - 2.0 * (q - 2.0 * jnp.floor(0.5 * q))


def fast_sin(x: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """sin x (radians): r = x - q pi ∈ [-pi/2, pi/2], sin x = (-1)^q sin r."""
    q = jnp.round(x * (1.0 / math.pi))
    r = (x - q * _PI_HI) - q * _PI_LO
    return _parity_sign(q) * _sin_reduced(r)


def fast_cos(x: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """cos x (radians): r = x - (q + 1/2) pi ∈ [-pi/2, pi/2], cos x = (-1)^(q+1) sin r."""
    q = jnp.floor(x * (1.0 / math.pi))
    m = q + 0.5
    r = (x - m * _PI_HI) - m * _PI_LO
    return -_parity_sign(q) * _sin_reduced(r)


# pi/2 split likewise: q * _PIO2_HI is exact for integers |q| < 2^21.
_PIO2_HI = 0.5 * _PI_HI
_PIO2_LO = 0.5 * _PI_LO
_SIN4 = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(9))
_COS4 = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(10))


def fast_sincos(x: Float[Array, "*b"]) -> tuple[Float[Array, "*b"], Float[Array, "*b"]]:
    """(sin x, cos x), radians: one reduction r = x - q pi/2 ∈ [-pi/4, pi/4], Taylor polynomials
    (first omitted terms 3e-20, 2e-18), and the quadrant q mod 4 rotates (sin r, cos r)."""
    q = jnp.round(x * (2.0 / math.pi))
    r = (x - q * _PIO2_HI) - q * _PIO2_LO
    r2 = r * r
    s = _SIN4[-1]
    for c in _SIN4[-2::-1]:
        s = s * r2 + c
    s = s * r
    c = _COS4[-1]
    for k in _COS4[-2::-1]:
        c = c * r2 + k
    n = q - 4.0 * jnp.floor(0.25 * q)
    swap = (n == 1.0) | (n == 3.0)
    sin_x = jnp.where(swap, c, s) * jnp.where(n >= 2.0, -1.0, 1.0)
    cos_x = jnp.where(swap, s, c) * jnp.where((n == 1.0) | (n == 2.0), -1.0, 1.0)
    return sin_x, cos_x


def _as_table(rows: tuple) -> np.ndarray:
    return np.asarray(rows, dtype=np.float64)


# The 195 Earth terms use only 98 distinct frequencies C. With
# cos(B + C τ) = cos B cos Cτ - sin B sin Cτ, the 13 term sums become
# cos(C τ) @ W_cos + sin(C τ) @ W_sin over the distinct C, with W_cos[u, k] = Σ A cos B and
# W_sin[u, k] = -Σ A sin B over the terms of series k (L0..L5, B0..B1, R0..R4) at frequency u:
# half the sines and cosines, and the sums become matrix products.
_EARTH_TABLES = tuple(
    _as_table(getattr(_tables, name))
    for name in ("L0", "L1", "L2", "L3", "L4", "L5", "B0", "B1", "R0", "R1", "R2", "R3", "R4")
)
_EARTH = np.concatenate(_EARTH_TABLES)
_SERIES_OF_TERM = np.repeat(np.arange(len(_EARTH_TABLES)), [len(t) for t in _EARTH_TABLES])
_FREQ, _FREQ_OF_TERM = np.unique(_EARTH[:, 2], return_inverse=True)
_W_COS = np.zeros((len(_FREQ), len(_EARTH_TABLES)))
_W_SIN = np.zeros((len(_FREQ), len(_EARTH_TABLES)))
np.add.at(_W_COS, (_FREQ_OF_TERM, _SERIES_OF_TERM), _EARTH[:, 0] * np.cos(_EARTH[:, 1]))
np.add.at(_W_SIN, (_FREQ_OF_TERM, _SERIES_OF_TERM), -_EARTH[:, 0] * np.sin(_EARTH[:, 1]))
_NUT_Y = np.asarray(_tables.NUTATION_Y, dtype=np.float64)
_NUT_ABCD = _as_table(_tables.NUTATION_ABCD)
#: Instants per block: keeps the (block, 98) sine and cosine matrices in cache (~1.6 MB).
_BLOCK = 1024


def _horner(columns: list, tau: Float[Array, " n"]) -> Float[Array, " n"]:
    acc = columns[-1]
    for col in columns[-2::-1]:
        acc = acc * tau + col
    return acc


def _poly(coef: tuple[float, ...], t: Float[Array, "*b"]) -> Float[Array, "*b"]:
    acc = jnp.zeros_like(t) + coef[-1]
    for c in coef[-2::-1]:
        acc = acc * t + c
    return acc


def delaunay_arguments(jce: Float[Array, "*b"]) -> tuple[Float[Array, "*b"], ...]:
    """X0..X4 (degrees) of paper Eqs. 15-19: mean elongation of the Moon from the Sun, mean
    anomaly of the Sun, of the Moon, the Moon's argument of latitude, and the longitude of the
    ascending node of the Moon's mean orbit, at Julian ephemeris century ``jce``."""
    return (
        _poly((297.85036, 445267.111480, -0.0019142, 1.0 / 189474.0), jce),
        _poly((357.52772, 35999.050340, -0.0001603, -1.0 / 300000.0), jce),
        _poly((134.96298, 477198.867398, 0.0086972, 1.0 / 56250.0), jce),
        _poly((93.27191, 483202.017538, -0.0036825, 1.0 / 327270.0), jce),
        _poly((125.04452, -1934.136261, 0.0020708, 1.0 / 450000.0), jce),
    )


def _series_block(jme: Float[Array, " n"]) -> tuple[Float[Array, " n"], ...]:
    # Earth, Eqs. 9-11: X_k = Σ_i A_i cos(B_i + C_i τ) for the 13 series. (Matrix products
    # rather than 13 fused reductions: XLA's CPU fusion of many sibling reductions of this size
    # loses vectorisation and runs several times slower.)
    sin_ct, cos_ct = fast_sincos(jme[:, None] * jnp.asarray(_FREQ)[None, :])
    sums = cos_ct @ jnp.asarray(_W_COS) + sin_ct @ jnp.asarray(_W_SIN)
    cols = [sums[:, k] for k in range(len(_EARTH_TABLES))]
    l_rad = _horner(cols[0:6], jme) / 1e8
    b_rad = _horner(cols[6:8], jme) / 1e8
    r = _horner(cols[8:13], jme) / 1e8
    # Nutation, Eqs. 20-23, with T = JCE = 10 JME.
    jce = 10.0 * jme
    xs = jnp.stack(delaunay_arguments(jce), axis=-1)
    sin_arg, cos_arg = fast_sincos((xs @ jnp.asarray(_NUT_Y.T)) * (math.pi / 180.0))
    psi = sin_arg @ jnp.asarray(_NUT_ABCD[:, 0:2])
    eps = cos_arg @ jnp.asarray(_NUT_ABCD[:, 2:4])
    dpsi = (psi[:, 0] + jce * psi[:, 1]) / 36e6
    deps = (eps[:, 0] + jce * eps[:, 1]) / 36e6
    return l_rad, b_rad, r, dpsi, deps


def earth_and_nutation(jme: Float[Array, "*b"]) -> tuple[Float[Array, "*b"], ...]:
    """Earth heliocentric longitude L (rad, unreduced), latitude B (rad), radius R (AU)
    (paper Eqs. 9-11, Table A4.2) and the nutation in longitude Δψ and obliquity Δε (degrees,
    Eqs. 20-23: Δψ = Σ (a_i + b_i T) sin(Σ_j X_j Y_ij) / 36e6, Δε = Σ (c_i + d_i T) cos(...) / 36e6,
    Table A4.3) at Julian ephemeris millennium ``jme`` (T = 10 jme).

    Evaluated in blocks of ``_BLOCK`` instants (``lax.map``) to bound memory.
    """
    shape = jme.shape
    flat = jme.reshape(-1)
    n = flat.shape[0]
    if n <= _BLOCK:
        out = _series_block(flat)
    else:
        m = -(-n // _BLOCK)
        padded = jnp.concatenate([flat, jnp.zeros((m * _BLOCK - n,), flat.dtype)])
        out = jax.lax.map(_series_block, padded.reshape(m, _BLOCK))
        out = tuple(o.reshape(-1)[:n] for o in out)
    return tuple(o.reshape(shape) for o in out)
