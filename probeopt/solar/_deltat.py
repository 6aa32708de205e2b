"""ΔT = TT - UT: the Espenak & Meeus (2006) polynomial model (NASA Five Millennium Canon of
Solar Eclipses, NASA/TP-2006-214141, eclipse.gsfc.nasa.gov/SEcat5/deltatpoly.html).

Piecewise polynomials in the decimal year y, switched on y itself, so ΔT is a smooth function of
time inside each piece (differentiable, vectorised). The published pieces join with small jumps
(< 1 s). pvlib's ``spa.calculate_deltat(year, month)`` evaluates the same polynomials at
y = year + (month - 0.5)/12; this module takes y continuous (see ``decimal_year``).
The model's own uncertainty grows from ~0.1 s today to minutes before 1600 and after 2100;
an error of 1 s in ΔT moves the Sun by only ~1.2e-5° (its ecliptic motion), unlike an error of
1 s in UT, which moves it by ~0.004° (the Earth's rotation).
"""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

# (start year, centre year, scale, coefficients in u = (y - centre) / scale), start inclusive.
_PIECES = (
    (
        -500.0,
        0.0,
        100.0,
        (10583.6, -1014.41, 33.78311, -5.952053, -0.1798452, 0.022174192, 0.0090316521),
    ),
    (
        500.0,
        1000.0,
        100.0,
        (1574.2, -556.01, 71.23472, 0.319781, -0.8503463, -0.005050998, 0.0083572073),
    ),
    (1600.0, 1600.0, 1.0, (120.0, -0.9808, -0.01532, 1.0 / 7129.0)),
    (1700.0, 1700.0, 1.0, (8.83, 0.1603, -0.0059285, 0.00013336, -1.0 / 1174000.0)),
    (
        1800.0,
        1800.0,
        1.0,
        (
            13.72,
            -0.332447,
            0.0068612,
            0.0041116,
            -0.00037436,
            0.0000121272,
            -0.0000001699,
            0.000000000875,
        ),
    ),
    (1860.0, 1860.0, 1.0, (7.62, 0.5737, -0.251754, 0.01680668, -0.0004473624, 1.0 / 233174.0)),
    (1900.0, 1900.0, 1.0, (-2.79, 1.494119, -0.0598939, 0.0061966, -0.000197)),
    (1920.0, 1920.0, 1.0, (21.20, 0.84493, -0.076100, 0.0020936)),
    (1941.0, 1950.0, 1.0, (29.07, 0.407, -1.0 / 233.0, 1.0 / 2547.0)),
    (1961.0, 1975.0, 1.0, (45.45, 1.067, -1.0 / 260.0, -1.0 / 718.0)),
    (1986.0, 2000.0, 1.0, (63.86, 0.3345, -0.060374, 0.0017275, 0.000651814, 0.00002373599)),
    (2005.0, 2000.0, 1.0, (62.92, 0.32217, 0.005589)),
)


def _horner(coef: tuple[float, ...], u: Float[Array, "*b"]) -> Float[Array, "*b"]:
    acc = jnp.zeros_like(u) + coef[-1]
    for c in coef[-2::-1]:
        acc = acc * u + c
    return acc


def delta_t_espenak_meeus(decimal_year: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """ΔT = TT - UT in seconds for a decimal year y (astronomical numbering, proleptic Gregorian).

    Outside -500 <= y < 2050 and for y >= 2150 the long-term parabola
    ΔT = -20 + 32 ((y - 1820)/100)² applies; for 2050 <= y < 2150 the parabola minus
    0.5628 (2150 - y). Pieces in between are the Espenak-Meeus fits to historical ΔT.
    """
    y = jnp.asarray(decimal_year, dtype=jnp.float64)
    parabola = -20.0 + 32.0 * jnp.square((y - 1820.0) / 100.0)
    # Select the piece whose interval contains y: each `where` overrides earlier ones.
    out = jnp.where(y < 2150.0, parabola - 0.5628 * (2150.0 - y), parabola)
    bounds = [p[0] for p in _PIECES] + [2050.0]
    for (start, centre, scale, coef), end in zip(_PIECES, bounds[1:], strict=True):
        out = jnp.where((y >= start) & (y < end), _horner(coef, (y - centre) / scale), out)
    return jnp.where(y < -500.0, parabola, out)


def decimal_year(days_since_j2000: Float[ArrayLike, "*batch"]) -> Float[Array, "*batch"]:
    """Decimal year of an instant given in days since 2000-01-01T12:00 UTC (J2000.0):
    y = 2000 + (d + 0.5) / 365.2425, the mean Gregorian year counted from 2000-01-01T00:00.
    Continuous and differentiable; within 0.02 of the calendar-based year + day/365."""
    d = jnp.asarray(days_since_j2000, dtype=jnp.float64)
    return 2000.0 + (d + 0.5) / 365.2425
