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


def _as_table(rows: tuple) -> np.ndarray:
    return np.asarray(rows, dtype=np.float64)


# All 195 Earth terms stacked, with a (195, 13) matrix scattering each amplitude A into the
# column of its series L0..L5, B0..B1, R0..R4. The term sums are then one matrix product.
_EARTH_TABLES = tuple(
    _as_table(getattr(_tables, name))
    for name in ("L0", "L1", "L2", "L3", "L4", "L5", "B0", "B1", "R0", "R1", "R2", "R3", "R4")
)
_EARTH = np.concatenate(_EARTH_TABLES)
_EARTH_W = np.zeros((len(_EARTH), len(_EARTH_TABLES)))
_EARTH_W[np.arange(len(_EARTH)), np.repeat(np.arange(len(_EARTH_TABLES)), [len(t) for t in _EARTH_TABLES])] = _EARTH[:, 0]
_NUT_Y = np.asarray(_tables.NUTATION_Y, dtype=np.float64)
_NUT_ABCD = _as_table(_tables.NUTATION_ABCD)
#: Instants per block: bounds the (block, 195) matrix of cosines to 25 MB.
_BLOCK = 16384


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
    # Earth, Eqs. 9-11: X_k = Σ_i A_i cos(B_i + C_i τ) for the 13 series, as cos-matrix @ W.
    # (A matrix product rather than 13 fused reductions: XLA's CPU fusion of many sibling
    # reductions of this size loses vectorisation and runs several times slower.)
    tau = jme[:, None]
    cos_terms = fast_cos(jnp.asarray(_EARTH[:, 1])[None, :] + jnp.asarray(_EARTH[:, 2])[None, :] * tau)
    sums = cos_terms @ jnp.asarray(_EARTH_W)
    cols = [sums[:, k] for k in range(len(_EARTH_TABLES))]
    l_rad = _horner(cols[0:6], jme) / 1e8
    b_rad = _horner(cols[6:8], jme) / 1e8
    r = _horner(cols[8:13], jme) / 1e8
    # Nutation, Eqs. 20-23, with T = JCE = 10 JME.
    jce = 10.0 * jme
    xs = jnp.stack(delaunay_arguments(jce), axis=-1)
    arg = (xs @ jnp.asarray(_NUT_Y.T)) * (math.pi / 180.0)
    psi = fast_sin(arg) @ jnp.asarray(_NUT_ABCD[:, 0:2])
    eps = fast_cos(arg) @ jnp.asarray(_NUT_ABCD[:, 2:4])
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
