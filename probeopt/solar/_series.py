"""The periodic series of the SPA: Earth heliocentric L, B, R (paper §3.2) and the nutation
Δψ, Δε (§3.4), evaluated with a vectorisable sine.

Why a custom sine: the series take ~310 sines and cosines per instant (186 Earth terms, 63
nutation terms each as a sine and a cosine), which is most of the cost of the algorithm. XLA on
CPU lowers float64 ``cos`` to a scalar libm call inside fused loops; the polynomial below
vectorises and is ~10x faster, with the same accuracy (max error 2.2e-16 against
``numpy.cos`` for |x| <= 1e5 rad; the series' arguments stay below 7e5 rad for years
-2000..6000).
"""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _tables
from ._angles import mod360_bounded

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


# One row per Earth term, series after series (L0..L5, B0..B1, R0..R4): A (1e-8 rad or AU),
# B (rad), C (rad per millennium).
_EARTH_TABLES = tuple(
    _as_table(getattr(_tables, name))
    for name in ("L0", "L1", "L2", "L3", "L4", "L5", "B0", "B1", "R0", "R1", "R2", "R3", "R4")
)
_EARTH = np.concatenate(_EARTH_TABLES)
# Output (0 = L, 1 = B, 2 = R) and power of τ of each term.
_OUT = np.repeat([0] * 6 + [1] * 2 + [2] * 5, [len(t) for t in _EARTH_TABLES])
_POW = np.repeat([0, 1, 2, 3, 4, 5, 0, 1, 0, 1, 2, 3, 4], [len(t) for t in _EARTH_TABLES])
# The nine terms with C = 0 (L0's 1.75347046 rad, L1's 6283.3 rad per millennium, R0's 1.0001 AU,
# ...) are a polynomial in τ, kept out of the periodic sums so that these sums stay small
# (|Σ| < 0.05) and round at 1e-17: _SECULAR[o, k] = Σ A cos B over them, 1e-8 units.
_SECULAR = np.zeros((3, 6))
_IS_SEC = _EARTH[:, 2] == 0.0
np.add.at(_SECULAR, (_OUT[_IS_SEC], _POW[_IS_SEC]), _EARTH[_IS_SEC, 0] * np.cos(_EARTH[_IS_SEC, 1]))
# The 186 periodic terms sorted by power of τ (rows b_k..b_k+1 have power k), and for each
# power k the (3, terms) weights A / 1e8 that sum its cosines into (L_k, B_k, R_k).
_ORDER = np.argsort(_POW, kind="stable")
_ORDER = _ORDER[~_IS_SEC[_ORDER]]
_PERIODIC = _EARTH[_ORDER]
_POW_BOUNDS = np.searchsorted(_POW[_ORDER], np.arange(7))


def _power_weights(a: int, b: int) -> np.ndarray:
    w = np.zeros((3, b - a))
    w[_OUT[_ORDER[a:b]], np.arange(b - a)] = _PERIODIC[a:b, 0] / 1e8
    return w


_POW_WEIGHTS = [_power_weights(int(a), int(b)) for a, b in itertools.pairwise(_POW_BOUNDS)]
_NUT_Y = np.asarray(_tables.NUTATION_Y, dtype=np.float64)
_NUT_ABCD = _as_table(_tables.NUTATION_ABCD)
#: Instants per block: keeps the (186, block) and (63, block) term matrices in cache (~2.5 MB).
_BLOCK = 1024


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
    # Layout: terms along the rows and instants along the columns, so that each sum over terms
    # is a (3, terms) @ (terms, n) product (XLA's CPU reductions across rows are several times
    # slower), and each cosine is one single-output polynomial: XLA's CPU backend does not fuse
    # sibling outputs, so a shared sin/cos reduction would be computed twice anyway, and 186
    # cosines of B + C τ cost less than 98 sines and cosines of C τ recombined by a dense
    # 13-column product.
    # Earth, Eqs. 9-11: X_k = Σ_i A_i cos(B_i + C_i τ), then L = Σ_k L_k τ^k (Horner), etc.
    terms = fast_cos(jnp.asarray(_PERIODIC[:, 1:2]) + jnp.asarray(_PERIODIC[:, 2:3]) * jme[None, :])
    acc = None
    for k in range(5, -1, -1):
        a, b = _POW_BOUNDS[k], _POW_BOUNDS[k + 1]
        col = jnp.asarray(_SECULAR[:, k : k + 1] / 1e8)
        if b > a:
            col = col + jnp.asarray(_POW_WEIGHTS[k]) @ terms[a:b]
        acc = col if acc is None else acc * jme[None, :] + col
    # Nutation, Eqs. 20-23, with T = JCE = 10 JME. The Delaunay arguments are reduced mod 360°
    # first (exactly), so that Σ_j Y_ij X_j stays below 5400° and converts to radians with a
    # rounding error of ~1e-13° at any year. The barrier keeps XLA from fusing the five
    # polynomials into the (63, 5) product, which then recomputes them for each of the 63 rows
    # (measured: twice the cost of the whole nutation).
    jce = 10.0 * jme
    xs = jax.lax.optimization_barrier(
        jnp.stack([mod360_bounded(x) for x in delaunay_arguments(jce)])
    )
    arg = (jnp.asarray(_NUT_Y) @ xs) * (math.pi / 180.0)
    psi = jnp.asarray(_NUT_ABCD[:, 0:2].T) @ fast_sin(arg)  # (Σ a_i sin, Σ b_i sin)
    eps = jnp.asarray(_NUT_ABCD[:, 2:4].T) @ fast_cos(arg)  # (Σ c_i cos, Σ d_i cos)
    dpsi = (psi[0] + jce * psi[1]) / 36e6
    deps = (eps[0] + jce * eps[1]) / 36e6
    return acc[0], acc[1], acc[2], dpsi, deps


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
