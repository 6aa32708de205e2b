"""Public entry point ``sun_position``: input conversion, validation, and the jitted SPA."""

import datetime as _dt

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Real, Shaped

from ._spa import check_x64, spa_intermediates
from ._time import JulianDay, is_concrete, julian_day_to_datetime64, to_julian_day

# Validity range of the SPA (paper §1): years -2000..6000, as days since J2000.0 (proleptic
# Gregorian, start of -2000-01-01 to the end of 6000-12-31).
_DAY_MIN = (
    float((np.datetime64("-2000-01-01", "D") - np.datetime64("2000-01-01", "D")).astype(int)) - 0.5
)
_DAY_MAX = (
    float((np.datetime64("6001-01-01", "D") - np.datetime64("2000-01-01", "D")).astype(int)) - 0.5
)

TimeLike = JulianDay | str | _dt.datetime | np.datetime64 | Shaped[np.ndarray, "..."] | list | tuple


class SolarPosition(eqx.Module):
    """Topocentric position of the sun (NREL SPA). All angles in degrees; ``*batch`` is the
    broadcast shape of the inputs.

    - ``apparent_zenith``, ``apparent_elevation``: with atmospheric refraction (paper Eq. 43).
    - ``zenith``, ``elevation``: geometric, without refraction (Eq. 41).
    - ``azimuth``: clockwise from North (0 = N, 90 = E), in [0, 360) (Eq. 46).
    - ``equation_of_time``: apparent minus mean solar time, minutes (§A.1).
    - ``declination``: topocentric δ' (Eq. 39); ``hour_angle``: topocentric H' in (-180, 180]
      (Eq. 40, positive west of the meridian, i.e. after transit).
    - ``direction``: unit vector towards the apparent sun in the ENU frame (x East, y North,
      z Up), (sin az cos e, cos az cos e, sin e) with e the apparent elevation.
    """

    apparent_zenith: Float[Array, "*batch"]
    zenith: Float[Array, "*batch"]
    apparent_elevation: Float[Array, "*batch"]
    elevation: Float[Array, "*batch"]
    azimuth: Float[Array, "*batch"]
    equation_of_time: Float[Array, "*batch"]
    declination: Float[Array, "*batch"]
    hour_angle: Float[Array, "*batch"]
    direction: Float[Array, "*batch 3"]


def _check(name: str, x: Array, bad: ArrayLike, requirement: str, show=None) -> Array:
    """Raise ValueError naming ``name`` and the first offending value when ``x`` is concrete;
    under jit/vmap/grad, attach a run-time ``eqx.error_if`` instead."""
    if is_concrete(bad):
        bad_np = np.asarray(bad)
        if bad_np.any():
            if show is not None:
                value = show(bad_np)
            else:
                value = np.broadcast_to(np.asarray(x), bad_np.shape)[bad_np].ravel()[0]
            raise ValueError(f"`{name}` must be {requirement}, got {value}")
        return x
    return eqx.error_if(x, bad, f"`{name}` must be {requirement}")


def _first_bad_instant(t: JulianDay):
    def show(bad):
        day = np.broadcast_to(np.asarray(t.day), bad.shape)[bad].ravel()[:1]
        frac = np.broadcast_to(np.asarray(t.frac), bad.shape)[bad].ravel()[:1]
        return julian_day_to_datetime64(JulianDay(jnp.asarray(day), jnp.asarray(frac)), "us")[0]

    return show


def _validate_time(t: JulianDay) -> JulianDay:
    # Concrete instants are checked in NumPy: eagerly, each jnp operation would compile a
    # program of its own for every new shape.
    concrete = is_concrete(t)
    days = np.asarray(t.day) + np.asarray(t.frac) if concrete else t.day + t.frac
    bad = ~((days >= _DAY_MIN) & (days < _DAY_MAX))
    show = _first_bad_instant(t) if concrete else None
    day = _check("time", t.day, bad, "within years -2000..6000 (the SPA's validity range)", show)
    return JulianDay(day, t.frac)


def _as_f64(name: str, x) -> Array:
    if x is None:
        raise ValueError(f"`{name}` must be a number or array, got None")
    return jnp.asarray(x, dtype=jnp.float64)


@eqx.filter_jit
def _sun_position_jit(t, lat, lon, elev, pres, temp, delta_t, delta_ut1, refr) -> SolarPosition:
    o = spa_intermediates(t, lat, lon, elev, pres, temp, delta_t, delta_ut1, refr)
    shape = o["e"].shape
    return SolarPosition(
        apparent_zenith=o["theta"],
        zenith=o["theta0"],
        apparent_elevation=o["e"],
        elevation=o["e0"],
        azimuth=o["Phi"],
        equation_of_time=jnp.broadcast_to(o["E"], shape),
        declination=o["delta_prime"],
        hour_angle=o["H_prime"],
        direction=o["direction"],
    )


#: Concrete instants are evaluated in batches of a power of two (at least this many), so that
#: time grids of different lengths share one compiled SPA (in a process and in the persistent
#: compilation cache): a sun path of another date range or step starts warm.
MIN_BATCH = 64


def batch_size(n: int) -> int:
    """The batch `n` concrete instants are evaluated in (`MIN_BATCH`, or the next power of
    two)."""
    return max(MIN_BATCH, 1 << (n - 1).bit_length())


def evaluate_sun_position(t: JulianDay, *args, minimum_batch: int = MIN_BATCH) -> SolarPosition:
    """`_sun_position_jit` on `prepare_inputs`' outputs. With concrete instants and scalar
    site arguments, the instants are flattened and padded (with the last of them) to
    `batch_size`, or to `minimum_batch` where that is larger (a power of two: to reuse the
    program of a larger batch), and the result is cut back to their shape: the SPA is
    elementwise, so the padding changes no value. Traced arguments (under jit, vmap or grad)
    are left as they are."""
    site = [a for a in args if a is not None]
    if not (is_concrete((t, site)) and t.day.size > 0 and all(jnp.ndim(a) == 0 for a in site)):
        return _sun_position_jit(t, *args)
    shape, n = t.day.shape, t.day.size
    size = max(batch_size(n), minimum_batch)
    # On the host, and back by `device_put`: eager padding and slicing (and `jnp.asarray` of a
    # NumPy array) would each compile a program of their own for every new shape.
    pad = lambda x: jax.device_put(np.pad(np.asarray(x).reshape(-1), (0, size - n), mode="edge"))
    out = _sun_position_jit(JulianDay(pad(t.day), pad(t.frac)), *args)
    cut = lambda x: jax.device_put(np.asarray(x)[:n].reshape(shape + x.shape[1:]))
    return jax.tree.map(cut, out)


def prepare_inputs(
    time, latitude, longitude, elevation, pressure, temperature, delta_t, delta_ut1, atmos_refract
):
    """Convert and validate the arguments of ``sun_position`` (shared with the intermediates
    helper used by the tests)."""
    check_x64()
    t = to_julian_day(time)
    t = JulianDay(_as_f64("time", t.day), _as_f64("time", t.frac))
    try:
        t_shape = jnp.broadcast_shapes(t.day.shape, t.frac.shape)
    except ValueError:
        raise ValueError(
            f"JulianDay `day` and `frac` must broadcast, got {t.day.shape} and {t.frac.shape}"
        ) from None
    t = JulianDay(jnp.broadcast_to(t.day, t_shape), jnp.broadcast_to(t.frac, t_shape))
    lat = _as_f64("latitude", latitude)
    lon = _as_f64("longitude", longitude)
    elev = _as_f64("elevation", elevation)
    pres = _as_f64("pressure", pressure)
    temp = _as_f64("temperature", temperature)
    dt = None if delta_t is None else _as_f64("delta_t", delta_t)
    dut1 = _as_f64("delta_ut1", delta_ut1)
    refr = _as_f64("atmos_refract", atmos_refract)
    args = (t.day, lat, lon, elev, pres, temp, dut1, refr) + (() if dt is None else (dt,))
    try:
        jnp.broadcast_shapes(*(jnp.shape(a) for a in args))
    except ValueError:
        raise ValueError(
            "`time`, `latitude`, `longitude`, `elevation`, `pressure`, `temperature`, `delta_t`, "
            "`delta_ut1` and `atmos_refract` must broadcast together, got shapes "
            f"{[jnp.shape(a) for a in args]}"
        ) from None
    t = _validate_time(t)
    lat = _check("latitude", lat, ~(jnp.abs(lat) <= 90.0), "within [-90, 90] degrees")
    lon = _check("longitude", lon, ~jnp.isfinite(lon), "finite")
    pres = _check("pressure", pres, ~(pres > 0.0), "> 0 hPa")
    temp = _check("temperature", temp, ~(temp > -273.15), "> -273.15 °C")
    return t, lat, lon, elev, pres, temp, dt, dut1, refr


def sun_position(
    time: TimeLike,
    latitude: Real[ArrayLike, "..."],
    longitude: Real[ArrayLike, "..."],
    *,
    elevation: Real[ArrayLike, "..."] = 0.0,
    pressure: Real[ArrayLike, "..."] = 1013.25,
    temperature: Real[ArrayLike, "..."] = 12.0,
    delta_t: Real[ArrayLike, "..."] | None = None,
    delta_ut1: Real[ArrayLike, "..."] = 0.0,
    atmos_refract: Real[ArrayLike, "..."] = 0.5667,
) -> SolarPosition:
    """Topocentric solar position by the NREL SPA (Reda & Andreas 2004, rev. 2008), float64.

    Arguments broadcast together (``*batch``):

    - ``time``: UTC instants: numpy datetime64, ISO-8601 strings ending in ``Z`` or an offset,
      timezone-aware datetimes (lists/arrays of these), or a ``JulianDay`` (from
      ``julian_day_from_unix`` / ``julian_day_from_jd``) for traced, vmapped or differentiated
      time. Naive times are refused.
    - ``latitude`` (deg, north positive, [-90, 90]), ``longitude`` (deg, east positive),
      ``elevation`` (m above the ellipsoid), ``pressure`` (hPa, > 0), ``temperature`` (°C):
      pressure and temperature only enter the refraction correction.
    - ``delta_t``: ΔT = TT - UT1 in seconds; None uses the Espenak-Meeus polynomials
      (``delta_t_espenak_meeus``). ``delta_ut1``: UT1 - UTC in seconds (IERS Bulletin A).
    - ``atmos_refract``: refraction at sunrise/sunset (deg); refraction is applied while the
      geometric elevation is >= -(0.26667 + atmos_refract), i.e. the upper limb is up.

    Accuracy: the SPA's stated ±0.0003° (years -2000..6000); this float64 implementation
    reproduces the reference algorithm to < 1e-7° in zenith and < 1e-6° in azimuth away from
    the zenith (against pvlib over 1e4 random cases), given exact UT1. A 1 s error in UT1
    moves the sun by ~0.004°, so sub-0.001° agreement with an ephemeris needs ``delta_ut1``.

    Values are checked eagerly when concrete (ValueError naming the argument and value) and
    with ``eqx.error_if`` under jit. Differentiable in ``time`` (as a ``JulianDay``) and in the
    location; gradients are finite everywhere, including at the refraction switch and with the
    sun exactly overhead (where the azimuth, undefined, has gradient 0).
    """
    args = prepare_inputs(
        time,
        latitude,
        longitude,
        elevation,
        pressure,
        temperature,
        delta_t,
        delta_ut1,
        atmos_refract,
    )
    return evaluate_sun_position(*args)
