"""The NREL Solar Position Algorithm (Reda & Andreas 2004, Solar Energy 76(5) 577-589, with the
2007 corrigendum and the January 2008 revision of NREL/TP-560-34302) in JAX float64.

Equation numbers below are the paper's (§3.1-3.15). The geocentric part depends on time only and
is evaluated at the time's shape; the topocentric part at the full broadcast shape.

Stated accuracy: ±0.0003° in zenith and azimuth for years -2000..6000 (the paper's bound, set by
its truncated VSOP87 series). The implementation itself matches pvlib's float64 reference to
< 1e-7° in zenith (tests/test_solar.py; the residual is pvlib's single-float Julian day, 20 µs),
with a Julian-day resolution of 10 ps here (see ``_time``).

Time scales: the hour angle follows UT1 = UTC + ΔUT1 at 360.9856°/day, so a 1 s error in UT1
moves the sun by ~0.004°; agreement with an ephemeris to better than 0.001° therefore needs ΔUT1
(|ΔUT1| < 0.9 s, published by the IERS). ΔT = TT - UT1 only shifts the ephemeris time: 1 s of ΔT
moves the sun by ~1.2e-5°.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._angles import (
    angnormalize_bounded,
    atan2_rad,
    atan2d,
    mod360_bounded,
    safe_hypot,
    sincosd_bounded,
)
from ._deltat import decimal_year, delta_t_espenak_meeus
from ._series import delaunay_arguments, earth_and_nutation
from ._time import JulianDay

_X64_MESSAGE = "probeopt.solar needs float64: jax.config.update('jax_enable_x64', True)"
_RAD = 180.0 / jnp.pi
#: Sun's angular radius (deg) in the refraction switch (paper §3.14, spa.c's SUN_RADIUS).
SUN_RADIUS_DEG = 0.26667


def check_x64() -> None:
    """Refuse to run in float32: the SPA's stated accuracy needs float64 throughout."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(_X64_MESSAGE)


def _poly(coef: tuple[float, ...], t: Float[Array, "*b"]) -> Float[Array, "*b"]:
    acc = jnp.zeros_like(t) + coef[-1]
    for c in coef[-2::-1]:
        acc = acc * t + c
    return acc


def geocentric(jde_days: Float[Array, "*b"]) -> dict[str, Float[Array, "*b"]]:
    """Geocentric apparent sun from ephemeris time, days since J2000.0 TT (paper §3.1-3.9).

    Returns JCE, JME, L, B (deg), R (AU), Θ, β, Δψ, Δε, ε0 (arc-seconds), ε, Δτ, λ, α, δ (deg).
    """
    jce = jde_days / 36525.0  # Eq. 6
    jme = jce / 10.0  # Eq. 7
    l_rad, b_rad, r, dpsi, deps = earth_and_nutation(jme)  # Eqs. 9-11, 20-23
    l_deg = mod360_bounded(l_rad * _RAD)
    b_deg = b_rad * _RAD
    theta = mod360_bounded(l_deg + 180.0)  # Eq. 13
    beta = -b_deg  # Eq. 14
    xs = delaunay_arguments(jce)  # Eqs. 15-19 (exposed; the series recompute them)
    u = jme / 10.0
    eps0 = _poly(
        (84381.448, -4680.93, -1.55, 1999.25, -51.38, -249.67, -39.05, 7.12, 27.87, 5.79, 2.45), u
    )  # Eq. 24, arc-seconds
    eps = eps0 / 3600.0 + deps  # Eq. 25
    dtau = -20.4898 / (3600.0 * r)  # Eq. 26
    lam = theta + dpsi + dtau  # Eq. 27
    s_lam, c_lam = sincosd_bounded(lam)
    s_eps, c_eps = sincosd_bounded(eps)
    s_beta, c_beta = sincosd_bounded(beta)
    # Eqs. 28 and 30 through the geocentric equatorial unit vector (cos δ cos α, cos δ sin α,
    # sin δ): α = atan2(sin λ cos ε - tan β sin ε, cos λ) scaled by cos β > 0, and δ = arcsin
    # of the third component written as an atan2, so that both use the vectorised atan2.
    ex = c_beta * c_lam
    ey = c_beta * s_lam * c_eps - s_beta * s_eps
    ez = c_beta * s_lam * s_eps + s_beta * c_eps
    alpha = mod360_bounded(atan2d(ey, ex))  # Eq. 28
    delta = atan2d(ez, safe_hypot(ex, ey))  # Eq. 30
    return dict(
        JCE=jce, JME=jme, L=l_deg, B=b_deg, R=r, Theta=theta, beta=beta, delta_psi=dpsi,
        delta_epsilon=deps, epsilon0=eps0, epsilon=eps, delta_tau=dtau, lambda_=lam, alpha=alpha,
        delta=delta, X0=xs[0], X1=xs[1], X2=xs[2], X3=xs[3], X4=xs[4],
    )  # fmt: skip


def sidereal_time(
    day: Float[Array, "*b"],
    frac: Float[Array, "*b"],
    dpsi: Float[Array, "*b"],
    eps: Float[Array, "*b"],
) -> tuple[Float[Array, "*b"], Float[Array, "*b"]]:
    """Mean and apparent sidereal time at Greenwich, ν0 and ν (deg), paper Eqs. 12-13, at UT1
    instant JD = 2451545 + day + frac.

    360.98564736629 d is split as 360 day (≡ 0) + 0.98564736629 day + 360.98564736629 frac so that
    no product exceeds ~1.5e6°, keeping the rounding below 3e-10° at year 6000.
    """
    jc = (day + frac) / 36525.0
    nu0 = (
        280.46061837
        + mod360_bounded(0.98564736629 * day)
        + 360.98564736629 * frac
        + jc * jc * (0.000387933 - jc / 38710000.0)
    )
    nu0 = mod360_bounded(nu0)
    _, c_eps = sincosd_bounded(eps)
    return nu0, nu0 + dpsi * c_eps


def spa_intermediates(
    time: JulianDay,
    latitude: Float[Array, "..."],
    longitude: Float[Array, "..."],
    elevation: Float[Array, "..."],
    pressure: Float[Array, "..."],
    temperature: Float[Array, "..."],
    delta_t: Float[Array, "..."] | None,
    delta_ut1: Float[Array, "..."],
    atmos_refract: Float[Array, "..."],
) -> dict[str, Float[Array, "..."]]:
    """Every SPA intermediate, named as in the paper (JD, JDE, JC, JCE, JME, L, B, R, Theta,
    beta, delta_psi, delta_epsilon, epsilon, lambda_, nu0, nu, alpha, delta, H, xi, delta_alpha,
    alpha_prime, delta_prime, H_prime, e0, delta_e, e, theta (zenith), theta0, Phi (azimuth),
    M, E (minutes)) plus the apparent ENU direction. Time-only values have the shape of the
    time inputs; the rest the full broadcast shape. Inputs must already be float64 and
    broadcastable; ``sun_position`` is the checked public entry point."""
    t_shape = jnp.broadcast_shapes(
        time.shape, jnp.shape(delta_ut1), jnp.shape(delta_t) if delta_t is not None else ()
    )
    day = jnp.broadcast_to(time.day, t_shape)
    frac = jnp.broadcast_to(time.frac + delta_ut1 / 86400.0, t_shape)  # UT1 = UTC + ΔUT1
    if delta_t is None:
        delta_t = delta_t_espenak_meeus(decimal_year(day + frac))
    delta_t = jnp.broadcast_to(delta_t, t_shape)
    jde_days = (day + frac) + delta_t / 86400.0  # Eq. 5
    out = geocentric(jde_days)
    nu0, nu = sidereal_time(day, frac, out["delta_psi"], out["epsilon"])
    out.update(
        JD=(day + 2451545.0) + frac, JDE=(day + 2451545.0) + (frac + delta_t / 86400.0),
        JC=(day + frac) / 36525.0, delta_t=delta_t, nu0=nu0, nu=nu,
    )  # fmt: skip

    shape = jnp.broadcast_shapes(t_shape, latitude.shape, longitude.shape, elevation.shape,
                           pressure.shape, temperature.shape, atmos_refract.shape)  # fmt: skip

    def b(x):
        return jnp.broadcast_to(x, shape)

    lat, lon, elev = b(latitude), b(longitude), b(elevation)
    alpha, delta, r = b(out["alpha"]), b(out["delta"]), b(out["R"])
    # Eq. 29, observer local hour angle. The longitude is reduced first (exactly), so that a
    # large |longitude| does not round the sum.
    h = angnormalize_bounded(b(nu) + angnormalize_bounded(lon) - alpha)
    xi = 8.794 / (3600.0 * r)  # Eq. 33, equatorial horizontal parallax
    s_lat, c_lat = sincosd_bounded(lat)
    # Eqs. 34-36: geocentric position of the observer on the reference ellipsoid, with
    # u = atan(0.99664719 tan φ) as atan2 so that φ = ±90° has finite gradients. cos u and
    # sin u come from normalising (cos φ, 0.99664719 sin φ) (norm >= 0.9966, so no degenerate
    # point) rather than from cos(u) and sin(u); ``u`` itself (radians) is only reported.
    s_u = 0.99664719 * s_lat
    norm_u = jnp.sqrt(s_u * s_u + c_lat * c_lat)
    u = atan2_rad(s_u, c_lat)
    x = c_lat / norm_u + elev / 6378140.0 * c_lat
    y = 0.99664719 * (s_u / norm_u) + elev / 6378140.0 * s_lat
    s_xi, _ = sincosd_bounded(xi)
    s_h, c_h = sincosd_bounded(h)
    s_d, c_d = sincosd_bounded(delta)
    den = c_d - x * s_xi * c_h
    dalpha = atan2d(-x * s_xi * s_h, den)  # Eq. 37, parallax in right ascension
    _, c_da = sincosd_bounded(dalpha)
    delta_p = atan2d((s_d - y * s_xi) * c_da, den)  # Eq. 39, topocentric declination
    h_p = angnormalize_bounded(h - dalpha)  # Eq. 40, topocentric local hour angle
    # Eqs. 41-46 through the topocentric ENU unit vector: elevation = atan2(up, horizontal)
    # (equal to Eq. 41's arcsin, but with a finite gradient at the zenith) and azimuth =
    # atan2(east, north) (Eq. 45's atan2 (sin H', cos H' sin φ - tan δ' cos φ) + 180°, times
    # cos δ' > 0).
    s_dp, c_dp = sincosd_bounded(delta_p)
    s_hp, c_hp = sincosd_bounded(h_p)
    east = -c_dp * s_hp
    north = s_dp * c_lat - c_dp * c_hp * s_lat
    up = s_dp * s_lat + c_dp * c_hp * c_lat
    horiz = safe_hypot(east, north)
    e0 = atan2d(up, horiz)  # Eq. 41
    # Eq. 42 (refraction) with the 2007 switch: zero once the sun's upper limb is below the
    # refracted horizon. Double-where keeps the unused branch's cot finite for gradients.
    refr = b(atmos_refract)
    above = e0 >= -(SUN_RADIUS_DEG + refr)
    e0s = jnp.where(above, e0, 10.0)
    s_a, c_a = sincosd_bounded(e0s + 10.3 / (e0s + 5.11))
    de = jnp.where(
        above,
        (b(pressure) / 1010.0) * (283.0 / (273.0 + b(temperature))) * 1.02 * c_a / (60.0 * s_a),
        0.0,
    )
    e = e0 + de  # Eq. 43
    az = atan2d(east, north)
    az = jnp.where(az < 0.0, az + 360.0, az) + 0.0  # Eq. 46, [0, 360)
    # Apparent direction: same azimuth, refracted elevation. The horizontal unit vector is
    # (east, north) / horiz, undefined only at the exact zenith, where cos e = 0 anyway.
    s_e, c_e = sincosd_bounded(e)
    safe = horiz > 0.0
    inv = jnp.where(safe, 1.0 / jnp.where(safe, horiz, 1.0), 0.0)
    direction = jnp.stack([c_e * east * inv, c_e * north * inv, s_e], axis=-1)
    # §A.1 equation of time, minutes, folded into (-720, 720] (in practice |E| < 17 min).
    jme = out["JME"]
    m = _poly(
        (280.4664567, 360007.6982779, 0.03032028, 1.0 / 49931.0, -1.0 / 15300.0, -1.0 / 2000000.0),
        jme,
    )
    _, c_eps = sincosd_bounded(out["epsilon"])
    eot = 4.0 * angnormalize_bounded(m - 0.0057183 - out["alpha"] + out["delta_psi"] * c_eps)
    out.update(
        H=h, xi=xi, u=u, x=x, y=y, delta_alpha=dalpha, alpha_prime=alpha + dalpha,
        delta_prime=delta_p,
        H_prime=h_p, e0=e0, delta_e=de, e=e, theta=90.0 - e, theta0=90.0 - e0, Phi=az,
        Gamma=mod360_bounded(az - 180.0), M=m, E=eot, direction=direction,
    )  # fmt: skip
    return out
