"""Sun paths: the sun's apparent direction sampled over a time span, with daylight time weights.

The span is cut into steps; each step is represented by the sun at its midpoint and weighted by
the hours of that step during which the sun's centre is above the horizon *with refraction*
(apparent elevation > 0). In a step with one sunrise or sunset the crossing is found by
bisection on the SPA (to 2^-48 of a step), so the weights sum to the daylight duration
whatever the step; a step whose ends are on the same side but whose midpoint is not (the sun
grazing the horizon) uses the piecewise-linear interpolant through start, midpoint and end.
Note this daylight (centre above the refracted horizon) is a few minutes
shorter per day than the one between ``sun_times``' sunrise and sunset (upper limb at -0.8333°).
Steps with zero weight are dropped. A partial step at sunrise/sunset can keep its midpoint
slightly below the horizon (with a small weight).
"""

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, Float, Shaped

from ._position import batch_size, evaluate_sun_position, prepare_inputs, sun_position
from ._time import JulianDay, as_datetime64, julian_day_from_datetime64, parse_date

_NS_PER_HOUR = 3_600_000_000_000


class SunPath(eqx.Module):
    """Sampled apparent sun directions with daylight weights; the input of a sun-path prior.

    - ``directions``: (n, 3) unit vectors to the apparent sun, ENU (x East, y North, z Up).
    - ``weights``: (n,) hours of daylight each sample stands for; they sum to
      ``daylight_hours``. Normalise by the sum for a probability distribution over directions.
    - ``times``: (n,) sample instants, ``datetime64[ns]`` UTC (numpy).
    - ``elevation_deg``, ``azimuth_deg``: apparent elevation and azimuth (clockwise from North).
    - ``has_daylight``: False when the sun never rises over the span (polar night); then the
      arrays are empty (n = 0), ``daylight_hours`` is 0 and ``message`` says so.
    """

    directions: Float[Array, "n 3"]
    weights: Float[Array, " n"]
    times: Shaped[np.ndarray, " n"]
    elevation_deg: Float[Array, " n"]
    azimuth_deg: Float[Array, " n"]
    daylight_hours: Float[Array, ""]
    has_daylight: bool = eqx.field(static=True)
    message: str = eqx.field(static=True)


def _positive_fraction(y0: np.ndarray, y1: np.ndarray) -> np.ndarray:
    """Fraction of [0, 1] on which the line from y0 to y1 is > 0."""
    cross = y0 / np.where(y0 == y1, 1.0, y0 - y1)
    return np.where(
        (y0 > 0) & (y1 > 0),
        1.0,
        np.where((y0 > 0) & (y1 <= 0), cross, np.where((y0 <= 0) & (y1 > 0), 1.0 - cross, 0.0)),
    )


def _scalar(name: str, x) -> float:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 0:
        raise ValueError(
            f"`{name}` must be a scalar for a sun path (one site), got shape {arr.shape}"
        )
    return float(arr)


def _step_ns(step_minutes: float) -> int:
    if not (np.isfinite(step_minutes) and step_minutes > 0):
        raise ValueError(f"`step_minutes` must be positive and finite, got {step_minutes!r}")
    return max(1, round(step_minutes * 60e9))


def _to_ns(t: np.ndarray, name: str) -> np.ndarray:
    lo, hi = np.datetime64("1678-01-01", "us"), np.datetime64("2262-01-01", "us")
    t = np.asarray(t)
    if np.any((t.astype("datetime64[us]") < lo) | (t.astype("datetime64[us]") >= hi)):
        raise ValueError(
            f"`{name}` must lie within 1678..2261 for a sun path (times are datetime64[ns]), "
            f"got {t}"
        )
    return t.astype("datetime64[ns]").astype(np.int64)


def sun_path_windows(
    latitude,
    longitude,
    starts,
    ends,
    step_minutes,
    *,
    elevation=0.0,
    pressure=1013.25,
    temperature=12.0,
    delta_t=None,
    delta_ut1=0.0,
    atmos_refract=0.5667,
) -> SunPath:
    """The sun path over the UTC windows [starts[i], ends[i]) (datetime64 arrays, one site),
    concatenated, in steps of ``step_minutes`` from each window's start; the keywords are those
    of ``sun_position``."""
    kw = _kwargs(elevation, pressure, temperature, delta_t, delta_ut1, atmos_refract)
    starts_ns, ends_ns = _to_ns(starts, "start"), _to_ns(ends, "end")
    return _path_from_windows(latitude, longitude, starts_ns, ends_ns, step_minutes, kw)


def _crossing(t0_ns, t1_ns, lat, lon, spa_kwargs, size: int) -> np.ndarray:
    """Fraction s ∈ (0, 1) of each step [t0, t1] at which the apparent elevation changes sign
    (48 bisections: 2^-48 of a step). Each bisection evaluates the SPA in a batch of `size`
    instants, so it reuses the compiled SPA of the path itself instead of compiling one."""
    m = len(t0_ns)
    start = julian_day_from_datetime64(t0_ns.astype("datetime64[ns]"))
    dfrac = np.asarray((t1_ns - t0_ns) / 86_400e9)
    kw = spa_kwargs
    t, *args = prepare_inputs(
        start, lat, lon, kw["elevation"], kw["pressure"], kw["temperature"], kw["delta_t"],
        kw["delta_ut1"], kw["atmos_refract"],
    )  # fmt: skip
    day, frac0 = t.day, np.asarray(t.frac)

    def above(s):
        t = JulianDay(day, jax.device_put(frac0 + s * dfrac))
        position = evaluate_sun_position(t, *args, minimum_batch=size)
        return np.asarray(position.apparent_elevation) > 0.0

    start_up = above(np.zeros(m))
    lo, hi = np.zeros(m), np.ones(m)
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        same = above(mid) == start_up
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    return 0.5 * (lo + hi)


def _path_from_windows(
    latitude, longitude, starts_ns, ends_ns, step_minutes, spa_kwargs
) -> SunPath:
    lat, lon = _scalar("latitude", latitude), _scalar("longitude", longitude)
    step = _step_ns(step_minutes)
    counts = -(-(ends_ns - starts_ns) // step)
    if np.any(counts <= 0):
        raise ValueError("every time window must have its end after its start")
    win = np.repeat(np.arange(len(starts_ns)), counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    t0 = starts_ns[win] + k * step
    t1 = np.minimum(t0 + step, ends_ns[win])
    tm = t0 + (t1 - t0) // 2
    instants = np.concatenate([t0, tm, t1]).astype("datetime64[ns]")
    pos = sun_position(instants, lat, lon, **spa_kwargs)  # one batch of `batch_size` instants
    size = batch_size(len(instants))
    n = len(t0)
    e = np.asarray(pos.apparent_elevation)[: 3 * n]
    e0, em, e1 = e[:n], e[n : 2 * n], e[2 * n :]
    frac = 0.5 * (_positive_fraction(e0, em) + _positive_fraction(em, e1))
    # Steps containing one sunrise or sunset: locate the crossing by bisection on the SPA itself,
    # so the weights sum to the daylight duration to ~1e-9 h whatever the step.
    single = (e0 > 0) != (e1 > 0)
    if single.any():
        rows = np.flatnonzero(single)
        s_cross = _crossing(t0[rows], t1[rows], lat, lon, spa_kwargs, size)
        frac[rows] = np.where(e0[rows] > 0, s_cross, 1.0 - s_cross)
    w = frac * (t1 - t0) / _NS_PER_HOUR
    keep = w > 0.0
    idx = n + np.flatnonzero(keep)
    hours = float(w.sum())
    has = bool(keep.any())
    if has:
        message = f"{hours:.4f} h of daylight (apparent elevation > 0) in {int(keep.sum())} samples"
    else:
        message = (
            "no daylight: the sun stays below the horizon (apparent elevation <= 0) over the "
            "whole "
            f"span at latitude {lat}°, longitude {lon}° (polar night)"
        )
    # Picked on the host and put back (`device_put`): indexing the device arrays, or
    # `jnp.asarray` of NumPy, would compile a program for each new count of samples.
    picked = lambda a: jax.device_put(np.asarray(a)[idx])
    return SunPath(
        directions=picked(pos.direction),
        weights=jax.device_put(w[keep]),
        times=tm[keep].astype("datetime64[ns]"),
        elevation_deg=picked(pos.apparent_elevation),
        azimuth_deg=picked(pos.azimuth),
        daylight_hours=jax.device_put(np.float64(hours)),
        has_daylight=has,
        message=message,
    )


def _kwargs(elevation, pressure, temperature, delta_t, delta_ut1, atmos_refract) -> dict:
    return dict(
        elevation=elevation, pressure=pressure, temperature=temperature, delta_t=delta_t,
        delta_ut1=delta_ut1, atmos_refract=atmos_refract,
    )  # fmt: skip


def sun_path(
    latitude: float,
    longitude: float,
    start: object,
    end: object,
    *,
    step_minutes: float = 10.0,
    elevation: float = 0.0,
    pressure: float = 1013.25,
    temperature: float = 12.0,
    delta_t: float | None = None,
    delta_ut1: float = 0.0,
    atmos_refract: float = 0.5667,
) -> SunPath:
    """Sun path at one site (``latitude``, ``longitude`` in degrees) over [``start``, ``end``)
    (UTC instants: ISO-8601 with Z/offset, aware datetimes or datetime64), in steps of
    ``step_minutes`` (the last step may be shorter). Weights are hours of daylight (apparent
    elevation > 0) per sample; see the module docstring for the rule. The remaining keywords
    are those of ``sun_position``."""
    a = _to_ns(as_datetime64(start), "start").reshape(1)
    b = _to_ns(as_datetime64(end), "end").reshape(1)
    if not b[0] > a[0]:
        raise ValueError(f"`end` must be after `start`, got start={start!r}, end={end!r}")
    kw = _kwargs(elevation, pressure, temperature, delta_t, delta_ut1, atmos_refract)
    return _path_from_windows(latitude, longitude, a, b, step_minutes, kw)


def sun_path_window(
    latitude: float,
    longitude: float,
    dates: object,
    start_hour: float,
    end_hour: float,
    *,
    step_minutes: float = 10.0,
    elevation: float = 0.0,
    pressure: float = 1013.25,
    temperature: float = 12.0,
    delta_t: float | None = None,
    delta_ut1: float = 0.0,
    atmos_refract: float = 0.5667,
) -> SunPath:
    """Sun path over the hours [``start_hour``, ``end_hour``) UTC (0 <= start < end <= 24) of each
    of ``dates`` ('YYYY-MM-DD' strings or datetime64[D], one or many), concatenated."""
    if not (0.0 <= start_hour < end_hour <= 24.0):
        raise ValueError(
            f"hours must satisfy 0 <= start_hour < end_hour <= 24, got {start_hour!r}, {end_hour!r}"
        )
    d = _to_ns(parse_date(dates).reshape(-1), "dates")
    a = d + round(start_hour * _NS_PER_HOUR)
    b = d + round(end_hour * _NS_PER_HOUR)
    kw = _kwargs(elevation, pressure, temperature, delta_t, delta_ut1, atmos_refract)
    return _path_from_windows(latitude, longitude, a, b, step_minutes, kw)


def sun_path_day(
    latitude: float,
    longitude: float,
    date: object,
    *,
    step_minutes: float = 10.0,
    elevation: float = 0.0,
    pressure: float = 1013.25,
    temperature: float = 12.0,
    delta_t: float | None = None,
    delta_ut1: float = 0.0,
    atmos_refract: float = 0.5667,
) -> SunPath:
    """Sun path over one UTC day, 00:00 to 24:00 UTC of ``date`` ('YYYY-MM-DD' or datetime64[D])."""
    if parse_date(date).ndim != 0:
        raise ValueError(f"`date` must be a single date, got {date!r}")
    return sun_path_window(
        latitude, longitude, date, 0.0, 24.0, step_minutes=step_minutes, elevation=elevation,
        pressure=pressure, temperature=temperature, delta_t=delta_t, delta_ut1=delta_ut1,
        atmos_refract=atmos_refract,
    )  # fmt: skip


def sun_path_dates(
    latitude: float,
    longitude: float,
    start_date: object,
    end_date: object,
    *,
    step_minutes: float = 10.0,
    elevation: float = 0.0,
    pressure: float = 1013.25,
    temperature: float = 12.0,
    delta_t: float | None = None,
    delta_ut1: float = 0.0,
    atmos_refract: float = 0.5667,
) -> SunPath:
    """Sun path over the whole UTC days ``start_date`` .. ``end_date``, both included."""
    d0, d1 = parse_date(start_date), parse_date(end_date)
    if d0.ndim != 0 or d1.ndim != 0 or not d1 >= d0:
        raise ValueError(
            f"need single dates with end_date >= start_date, got {start_date!r}, {end_date!r}"
        )
    return sun_path(
        latitude, longitude, d0.astype("datetime64[ns]"),
        (d1 + np.timedelta64(1, "D")).astype("datetime64[ns]"),
        step_minutes=step_minutes, elevation=elevation, pressure=pressure, temperature=temperature,
        delta_t=delta_t, delta_ut1=delta_ut1, atmos_refract=atmos_refract,
    )  # fmt: skip


def sun_path_year(
    latitude: float,
    longitude: float,
    year: int,
    *,
    step_minutes: float = 30.0,
    elevation: float = 0.0,
    pressure: float = 1013.25,
    temperature: float = 12.0,
    delta_t: float | None = None,
    delta_ut1: float = 0.0,
    atmos_refract: float = 0.5667,
) -> SunPath:
    """Sun path over a whole UTC calendar ``year`` (365 or 366 days)."""
    if int(year) != year:
        raise ValueError(f"`year` must be an integer, got {year!r}")
    y = int(year)
    return sun_path_dates(
        latitude, longitude, f"{y:04d}-01-01", f"{y:04d}-12-31", step_minutes=step_minutes,
        elevation=elevation, pressure=pressure, temperature=temperature, delta_t=delta_t,
        delta_ut1=delta_ut1, atmos_refract=atmos_refract,
    )  # fmt: skip
