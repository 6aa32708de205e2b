"""Real orthonormal spherical harmonics in the ENU frame (docs/conventions.md).

Order: l-major, m = −l..l, index l² + l + m. Phase: built from the complex Y_l^m with the
Condon–Shortley phase, Y_lm = √2 (−1)^m Re Y_l^m (m > 0), Y_l0, √2 (−1)^m Im Y_l^|m| (m < 0),
so Y_1,−1 = √(3/4π) y, Y_10 = √(3/4π) z, Y_11 = √(3/4π) x with x = East, y = North, z = Up.

Evaluation is polynomial in Cartesian (x, y, z): with ρ^m e^{imφ} = (x + iy)^m,

    Y_lm = √2 N_l^|m| P̄_l^|m|(z) · {Re (x + iy)^m for m > 0, Im (x + iy)^|m| for m < 0},

where P̄_l^m(z) = P_l^m(z) / ρ^m is a polynomial (no Condon–Shortley sign), so no sqrt, atan2 or
division appears: values and gradients are finite everywhere, the poles included.
"""

import functools
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._checks import check_directions, check_lmax
from ._grid import SphereGrid


def sh_count(lmax: int) -> int:
    """Number of real SH basis functions with l <= `lmax`: (lmax + 1)²."""
    lmax = check_lmax(lmax)
    return (lmax + 1) ** 2


def sh_index(l: int, m: int) -> int:  # noqa: E741
    """Position of Y_lm in the l-major order: l² + l + m, for l >= 0 and −l <= m <= l."""
    if l < 0 or abs(m) > l:
        raise ValueError(f"`l`, `m` must satisfy l >= 0 and |m| <= l, got l={l}, m={m}")
    return l * l + l + m


@functools.cache
def _sh_tables(lmax: int) -> tuple[np.ndarray, ...]:
    """Float64 constants of the normalised Legendre recurrence, and the gather indices.

    With Q_l^m = N_l^m P̄_l^m, N_l^m = √((2l + 1)/(4π) · (l − m)!/(l + m)!), the recurrences

      Q_m^m = Q_{m−1}^{m−1} √((2m + 1)/(2m)),   Q_0^0 = 1/√(4π),
      Q_{m+1}^m = √(2m + 3) z Q_m^m,
      Q_l^m = a_lm (z Q_{l−1}^m − b_lm Q_{l−2}^m),
      a_lm = √((4l² − 1)/(l² − m²)),  b_lm = √(((l − 1)² − m²)/(4(l − 1)² − 1)),

    are the standard fully normalised form: stable upward in l and free of the overflowing
    double factorials. All three are one vector update in m per degree l,
    Q_l = A_l ⊙ z Q_{l−1} − B_l ⊙ Q_{l−2} + D_l, which keeps the traced graph small (it is
    compiled for every batch shape a caller uses).
    """
    size = lmax + 1
    a_coef = np.zeros((size, size))
    b_coef = np.zeros((size, size))
    d_coef = np.zeros((size, size))
    d_coef[0, 0] = 1.0 / math.sqrt(4.0 * math.pi)
    for l in range(1, size):  # noqa: E741
        d_coef[l, l] = d_coef[l - 1, l - 1] * math.sqrt((2 * l + 1) / (2 * l))
        a_coef[l, l - 1] = math.sqrt(2 * l + 1)
        for m in range(l - 1):
            a = math.sqrt((4 * l * l - 1) / (l * l - m * m))
            a_coef[l, m] = a
            b_coef[l, m] = a * math.sqrt(((l - 1) ** 2 - m * m) / (4 * (l - 1) ** 2 - 1))
    degrees = np.array([l for l in range(size) for _ in range(-l, l + 1)])  # noqa: E741
    orders = np.array([m for l in range(size) for m in range(-l, l + 1)])  # noqa: E741
    # Q is gathered at (l, |m|); the azimuthal factor from [S_0..S_lmax, C_0..C_lmax].
    q_index = degrees * size + np.abs(orders)
    cs_index = np.where(orders < 0, -orders, size + orders)
    factor = np.where(orders == 0, 1.0, math.sqrt(2.0))
    return a_coef, b_coef, d_coef, q_index, cs_index, factor


def _lead(constant: np.ndarray, ndim: int, dtype) -> Array:
    """A float64 constant vector in `dtype` with explicit leading unit axes (implicit rank
    promotion is an error in the tests, and a float64 constant must not promote float32 input).
    """
    return jnp.asarray(constant.reshape((1,) * ndim + constant.shape), dtype=dtype)


@eqx.filter_jit
def sh_basis(d: Float[Array, "*b 3"], lmax: int) -> Float[Array, "*b n_sh"]:
    """Real orthonormal spherical harmonics Y_lm(d) for all l <= `lmax`.

    ∫_{S²} Y_lm Y_l'm' dω = δ_ll' δ_mm'. The last axis is ordered l-major, m = −l..l (index
    l² + l + m), n_sh = (lmax + 1)². Phase as in docs/conventions.md (Y_11 = √(3/4π) x, …).

    `d` should be unit length: the basis is evaluated as a polynomial in (x, y, z), so its
    values off the sphere are that polynomial's (and its gradient is the polynomial's, whose
    tangential part is the true surface gradient).

    **Arguments:**

    - `d`: directions, shape `(*b, 3)`, ENU frame (x = East, y = North, z = Up).
    - `lmax`: largest degree, an integer >= 0.

    **Returns:** basis values, shape `(*b, (lmax + 1)²)`, in sr^-1/2.
    """
    check_directions("d", d)
    lmax = check_lmax(lmax)
    a_coef, b_coef, d_coef, q_index, cs_index, factor = _sh_tables(lmax)
    batch = d.ndim - 1
    x, y, z = d[..., 0:1], d[..., 1:2], d[..., 2:3]

    # Rows Q_l[m], m = 0..lmax (zero for m > l), one vector update per degree.
    q_prev2 = jnp.zeros((*d.shape[:-1], lmax + 1), dtype=d.dtype)
    q_prev = q_prev2 + _lead(d_coef[0], batch, d.dtype)
    rows = [q_prev]
    for l in range(1, lmax + 1):  # noqa: E741
        q_l = (
            _lead(a_coef[l], batch, d.dtype) * (z * q_prev)
            - _lead(b_coef[l], batch, d.dtype) * q_prev2
            + _lead(d_coef[l], batch, d.dtype)
        )
        rows.append(q_l)
        q_prev2, q_prev = q_prev, q_l
    q = jnp.concatenate(rows, axis=-1)

    # (x + iy)^m = C_m + i S_m by complex multiplication: ρ^m cos mφ and ρ^m sin mφ.
    cos_m = [jnp.ones_like(x)]
    sin_m = [jnp.zeros_like(x)]
    for _ in range(lmax):
        c, s = cos_m[-1], sin_m[-1]
        cos_m.append(x * c - y * s)
        sin_m.append(x * s + y * c)
    cs = jnp.concatenate(sin_m + cos_m, axis=-1)

    return (
        _lead(factor, batch, d.dtype)
        * jnp.take(q, jnp.asarray(q_index), axis=-1)
        * jnp.take(cs, jnp.asarray(cs_index), axis=-1)
    )


def _lmax_from_count(n_sh: int) -> int:
    lmax = math.isqrt(n_sh) - 1
    if n_sh < 1 or (lmax + 1) ** 2 != n_sh:
        raise ValueError(
            f"`coefficients` must have a leading axis of length (lmax + 1)² for some lmax >= 0, "
            f"got {n_sh}"
        )
    return lmax


@eqx.filter_jit
def sh_project(
    values: Float[Array, " n *c"], grid: SphereGrid, lmax: int
) -> Float[Array, " n_sh *c"]:
    """Real SH coefficients of a function sampled on a quadrature grid.

    f_lm = Σ_j w_j f(ω_j) Y_lm(ω_j) ≈ ∫ f(ω) Y_lm(ω) dω.

    **Arguments:**

    - `values`: samples f(ω_j), shape `(n, *c)`, in the order of `grid.directions`.
    - `grid`: the quadrature grid (n nodes, weights in sr).
    - `lmax`: largest degree, an integer >= 0.

    **Returns:** coefficients, shape `((lmax + 1)², *c)`, units of `values` times √sr.
    """
    lmax = check_lmax(lmax)
    if values.ndim < 1 or values.shape[0] != grid.size:
        raise ValueError(
            f"`values` must have shape ({grid.size}, ...) to match `grid`, "
            f"got {tuple(values.shape)}"
        )
    weighted_basis = grid.weights[:, None] * sh_basis(grid.directions, lmax)
    return jnp.tensordot(weighted_basis, values, axes=((0,), (0,)))


@eqx.filter_jit
def sh_evaluate(
    coefficients: Float[Array, " n_sh *c"], d: Float[Array, "*b 3"]
) -> Float[Array, "*bc"]:
    """Evaluate a real SH expansion: f(d) = Σ_lm f_lm Y_lm(d).

    **Arguments:**

    - `coefficients`: f_lm, shape `((lmax + 1)², *c)`, l-major; lmax is inferred.
    - `d`: directions, shape `(*b, 3)`, ENU frame.

    **Returns:** values, shape `(*b, *c)`.
    """
    if coefficients.ndim < 1:
        raise ValueError(
            f"`coefficients` must have shape (n_sh, ...), got {tuple(coefficients.shape)}"
        )
    lmax = _lmax_from_count(coefficients.shape[0])
    check_directions("d", d)
    basis = sh_basis(d, lmax)
    return jnp.tensordot(basis, coefficients, axes=((basis.ndim - 1,), (0,)))
