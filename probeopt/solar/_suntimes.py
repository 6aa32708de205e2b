"""Sunrise, sun transit and sunset by SPA Appendix A.2 (Reda & Andreas 2004, Eqs. A.2.1-A.2.14)."""

import datetime as _dt

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Real, Shaped

from ._angles import angnormalize, sincosd
from ._deltat import decimal_year, delta_t_espenak_meeus
from ._spa import check_x64, geocentric, sidereal_time
from ._time import parse_date

_RAD = 180.0 / jnp.pi
#: The standard altitude of the sun's centre at sunrise/sunset: -(refraction 0.5667° +
#: semi-diameter 0.26667°), paper §A.2.
H0_STANDARD_DEG = -0.8333
#: Apparent dip of the sea horizon per √metre of observer height (1.76'·√h, refraction included).
DIP_DEG_PER_SQRT_M = 1.76 / 60.0


class SunTimes(eqx.Module):
    """Sunrise, transit and sunset on UTC calendar dates (``datetime64[us]``, UTC).

    ``sunrise`` and ``sunset`` are NaT when the sun does not cross the horizon that day:
    ``polar_day`` (always above) or ``polar_night`` (always below). The transit is always given.
    Each event is the one associated with that date's transit, so a sunrise can fall on the
    previous UTC date and a sunset on the next (far from Greenwich), as in pvlib.
    """

    sunrise: Shaped[np.ndarray, "*batch"]
    transit: Shaped[np.ndarray, "*batch"]
    sunset: Shaped[np.ndarray, "*batch"]
    polar_day: Bool[np.ndarray, "*batch"]
    polar_night: Bool[np.ndarray, "*batch"]


def _interp(v_m1, v0, v_p1, n):
    """Eq. A.2.10: three-point interpolation, with the paper's limit of a, b to [0, 1) when
    |a|, |b| > 2 (the wrap of α through 360°)."""
    a = v0 - v_m1
    b = v_p1 - v0
    a = jnp.where(jnp.abs(a) > 2.0, jnp.mod(a, 1.0), a)
    b = jnp.where(jnp.abs(b) > 2.0, jnp.mod(b, 1.0), b)
    c = b - a
    return v0 + n * (a + b + c * n) / 2.0


@eqx.filter_jit
def _rise_transit_set(day, lat, lon, delta_t, h0) -> dict[str, Array]:
    """Fractions of the day (UT1, relative to 0h of the date) of transit, sunrise and sunset.
    ``day``: integer days since J2000.0 of the date's noon (0h UT is day - 0.5)."""
    if delta_t is None:
        delta_t = delta_t_espenak_meeus(decimal_year(day - 0.5))
    delta_t = jnp.broadcast_to(delta_t, day.shape)
    g_ut = geocentric(day - 0.5 + delta_t / 86400.0)
    _, nu = sidereal_time(
        day, jnp.full_like(day, -0.5), g_ut["delta_psi"], g_ut["epsilon"]
    )  # A.2.1
    # A.2.2: α, δ at 0 TT of the day before, the day, and the day after.
    g = geocentric(jnp.stack([day - 1.5, day - 0.5, day + 0.5]))
    alpha, delta = g["alpha"], g["delta"]
    s_lat, c_lat = sincosd(lat)
    s_d0, c_d0 = sincosd(delta[1])
    m0 = (alpha[1] - lon - nu) / 360.0  # A.2.3
    cos_h0 = (jnp.sin(h0 / _RAD) - s_lat * s_d0) / (c_lat * c_d0)  # A.2.4
    polar_night = cos_h0 > 1.0
    polar_day = cos_h0 < -1.0
    ha0 = jnp.arccos(jnp.clip(cos_h0, -1.0, 1.0)) * _RAD
    m_t = jnp.mod(m0, 1.0)  # A.2.5-A.2.7
    m_r = m_t - ha0 / 360.0
    m_s = m_t + ha0 / 360.0
    # Keep rise and set tied to this transit: remember the day they spill into (pvlib's rule).
    shift_r = jnp.where(m_r < 0.0, -1.0, 0.0)
    shift_s = jnp.where(m_s >= 1.0, 1.0, 0.0)
    m = jnp.stack([m_t, jnp.mod(m_r, 1.0), jnp.mod(m_s, 1.0)])
    nu_i = nu[None] + 360.985647 * m  # A.2.8
    n = m + delta_t[None] / 86400.0  # A.2.9
    alpha_i = _interp(alpha[0][None], alpha[1][None], alpha[2][None], n)  # A.2.10
    delta_i = _interp(delta[0][None], delta[1][None], delta[2][None], n)
    h_i = angnormalize(nu_i + lon[None] - alpha_i)  # A.2.11, in (-180, 180]
    s_di, c_di = sincosd(delta_i)
    s_hi, c_hi = sincosd(h_i)
    alt = (
        jnp.arcsin(jnp.clip(s_lat[None] * s_di + c_lat[None] * c_di * c_hi, -1.0, 1.0)) * _RAD
    )  # A.2.12
    transit = m[0] - h_i[0] / 360.0  # A.2.13
    rise = m[1] + (alt[1] - h0) / (360.0 * c_di[1] * c_lat * s_hi[1]) + shift_r  # A.2.14
    sett = m[2] + (alt[2] - h0) / (360.0 * c_di[2] * c_lat * s_hi[2]) + shift_s
    return dict(
        transit=transit, sunrise=rise, sunset=sett, polar_day=polar_day, polar_night=polar_night
    )


def _to_datetime64(date_us, frac, valid) -> np.ndarray:
    date_us, frac, valid = np.asarray(date_us), np.asarray(frac), np.asarray(valid)
    us = np.where(valid, np.round(np.where(valid, frac, 0.0) * 86_400e6), 0.0).astype(np.int64)
    out = (date_us + us).astype("datetime64[us]")
    return np.where(valid, out, np.datetime64("NaT", "us"))


def sun_times(
    date: str | np.datetime64 | _dt.date | Shaped[np.ndarray, "..."] | list | tuple,
    latitude: Real[ArrayLike, "..."],
    longitude: Real[ArrayLike, "..."],
    *,
    elevation: Real[ArrayLike, "..."] = 0.0,
    delta_t: Real[ArrayLike, "..."] | None = None,
    delta_ut1: Real[ArrayLike, "..."] = 0.0,
) -> SunTimes:
    """Sunrise, sun transit and sunset on UTC date(s) by SPA Appendix A.2.

    The sun rises/sets when its centre's apparent altitude is h0' = -0.8333° (refraction 0.5667°
    plus semi-diameter), lowered for ``elevation`` h > 0 (m) by the dip of the sea horizon
    1.76'·√h (elevation 0, the default, is the paper's and pvlib's definition). A.2 computes
    m0 = (α0 - σ - ν)/360 from the geocentric α, δ at 0 TT of the dates D-1, D, D+1 and the
    sidereal time ν at 0 UT, then corrects each event once by the interpolated altitude
    (A.2.14); it is accurate to a few seconds. ``date``: 'YYYY-MM-DD' strings, datetime64
    (truncated to the day) or ``datetime.date``; broadcast with ``latitude``, ``longitude``
    (deg, east positive). ``delta_t`` (s, None: Espenak-Meeus), ``delta_ut1`` = UT1 - UTC (s).
    """
    check_x64()
    d = parse_date(date)
    lat = np.asarray(latitude, dtype=np.float64)
    lon = np.asarray(longitude, dtype=np.float64)
    elev = np.asarray(elevation, dtype=np.float64)
    dut1 = np.asarray(delta_ut1, dtype=np.float64)
    dt = None if delta_t is None else np.asarray(delta_t, dtype=np.float64)
    if np.any(~(np.abs(lat) <= 90.0)):
        raise ValueError(
            "`latitude` must be within [-90, 90] degrees, got "
            f"{lat[~(np.abs(lat) <= 90.0)].ravel()[0]}"
        )
    if np.any(~(elev >= 0.0)):
        raise ValueError(
            f"`elevation` must be >= 0 m for the horizon dip, got {elev[~(elev >= 0.0)].ravel()[0]}"
        )
    years = d.astype("datetime64[Y]").astype(np.int64) + 1970
    if np.any((years < -2000) | (years > 6000)):
        raise ValueError(
            "`date` must be within years -2000..6000, got "
            f"{d[(years < -2000) | (years > 6000)].ravel()[0]}"
        )
    shapes = [np.shape(x) for x in (d, lat, lon, elev, dut1) + (() if dt is None else (dt,))]
    try:
        shape = np.broadcast_shapes(*shapes)
    except ValueError:
        raise ValueError(
            "`date`, `latitude`, `longitude`, `elevation`, `delta_t`, `delta_ut1` must "
            f"broadcast, got {shapes}"
        ) from None
    d = np.broadcast_to(d, shape)
    unix_day = d.astype(np.int64)
    h0 = H0_STANDARD_DEG - DIP_DEG_PER_SQRT_M * np.sqrt(np.broadcast_to(elev, shape))
    out = _rise_transit_set(
        jnp.asarray(unix_day - 10957, dtype=jnp.float64),
        jnp.asarray(np.broadcast_to(lat, shape)),
        jnp.asarray(np.broadcast_to(lon, shape)),
        None if dt is None else jnp.asarray(np.broadcast_to(dt, shape)),
        jnp.asarray(h0),
    )
    out = {k: np.asarray(v) for k, v in out.items()}
    date_us = d.astype("datetime64[us]").astype(np.int64) - np.round(
        np.broadcast_to(dut1, shape) * 1e6
    ).astype(np.int64)
    ok = ~(out["polar_day"] | out["polar_night"])
    return SunTimes(
        sunrise=_to_datetime64(date_us, out["sunrise"], ok),
        transit=_to_datetime64(date_us, out["transit"], np.ones(shape, bool)),
        sunset=_to_datetime64(date_us, out["sunset"], ok),
        polar_day=out["polar_day"],
        polar_night=out["polar_night"],
    )
