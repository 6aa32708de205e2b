"""UTC instants: parsing (ISO-8601 with Z/offset, aware datetimes, datetime64) and the split
Julian-day representation that keeps the SPA's float64 accuracy.

Why a split: a Julian day near 2.45e6 held in one float64 has a resolution of 4.7e-10 day =
40 µs, i.e. 1.7e-7° of Earth rotation. ``JulianDay`` stores ``day`` (integer-valued days since
J2000.0 = 2000-01-01T12:00:00 UTC) and ``frac`` (the day fraction, nominally in [-0.5, 0.5)),
so the rotation angle 360.98564736629° × (day + frac) can be reduced exactly (see ``_spa``) and
the resolution is 1e-16 day (10 ps) anywhere in years -2000..6000.

Calendar: ISO-8601 dates are proleptic Gregorian (also before 1582), as in numpy and pvlib.
Leap seconds are not modelled: UTC is taken as a uniform scale (like Unix time); ΔUT1 covers
the difference UT1 - UTC.
"""

import datetime as _dt
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Real, Shaped

# 2000-01-01T12:00 UTC is Unix day 10957.5.
_UNIX_DAY_OF_J2000_MIDNIGHT = 10957
_JD_J2000 = 2451545.0
_US_PER_DAY = 86_400_000_000


class JulianDay(eqx.Module):
    """A UTC instant (or array of them) as JD = 2451545 + ``day`` + ``frac``.

    ``day`` is integer-valued (days since J2000.0, 2000-01-01T12:00 UTC) and ``frac`` the day
    fraction. Both are float64 arrays that broadcast together (e.g. a scalar base ``day`` and an
    array of offsets in ``frac``), so a ``JulianDay`` is a pytree that can be traced, vmapped and
    differentiated (through ``frac``). Build one with
    ``julian_day_from_unix``, ``julian_day_from_jd`` or ``to_julian_day``.
    """

    day: Float[Array, "..."]
    frac: Float[Array, "..."]

    @property
    def jd(self) -> Float[Array, "..."]:
        """The Julian day as one float64 (40 µs resolution near the present)."""
        return (self.day + _JD_J2000) + self.frac

    @property
    def shape(self) -> tuple[int, ...]:
        return jnp.broadcast_shapes(jnp.shape(self.day), jnp.shape(self.frac))


def julian_day_from_unix(unix_seconds: Real[ArrayLike, "*batch"]) -> JulianDay:
    """``JulianDay`` of Unix seconds (seconds since 1970-01-01T00:00:00 UTC, no leap seconds).

    JD = s / 86400 + 2440587.5, split exactly: k = floor(s / 86400) days and the remainder
    s - 86400 k (exact by Sterbenz's lemma). Differentiable in s (d frac / d s = 1 / 86400)."""
    s = jnp.asarray(unix_seconds, dtype=jnp.float64)
    k = jnp.floor(s / 86400.0)
    rem = s - 86400.0 * k
    return JulianDay(k - _UNIX_DAY_OF_J2000_MIDNIGHT, rem / 86400.0 - 0.5)


def julian_day_from_jd(jd: Real[ArrayLike, "*batch"]) -> JulianDay:
    """``JulianDay`` of a float64 Julian day (UTC). The split itself is exact, but a single
    float64 JD only resolves ~40 µs; prefer ``julian_day_from_unix`` or datetime64 input."""
    d = jnp.asarray(jd, dtype=jnp.float64) - _JD_J2000
    day = jnp.floor(d + 0.5)
    return JulianDay(day, d - day)


_ISO = re.compile(
    r"^\s*(?P<date>[+-]?\d{4,6}-\d{2}-\d{2})[T ](?P<h>\d{2}):(?P<m>\d{2})"
    r"(?::(?P<s>\d{2})(?:[.,](?P<f>\d+))?)?\s*(?P<tz>Z|z|[+-]\d{2}(?::?\d{2})?)\s*$"
)


def parse_time(s: str) -> np.datetime64:
    """Parse an ISO-8601 instant that ends in ``Z`` or carries a UTC offset, e.g.
    ``2003-10-17T19:30:30Z`` or ``2003-10-17T12:30:30-07:00``, into ``datetime64[us]`` UTC.

    Microsecond resolution covers the SPA's whole range (years -2000..6000), which
    datetime64[ns] cannot (it ends in 2262); 1 µs is 4e-9° of solar motion. Naive strings
    are refused: the SPA needs UTC and a silent local-time guess would shift the sun by the
    offset (15° per hour).
    """
    if not isinstance(s, str):
        raise ValueError(f"`time` string expected, got {type(s).__name__} {s!r}")
    m = _ISO.match(s)
    if m is None:
        if re.match(r"^\s*[+-]?\d{4,6}-\d{2}-\d{2}([T ]\d{2}:\d{2}(:\d{2}([.,]\d+)?)?)?\s*$", s):
            raise ValueError(
                f"`time` {s!r} has no UTC offset: naive times are refused; "
                "append 'Z' for UTC or an offset such as '+02:00'"
            )
        raise ValueError(f"`time` {s!r} is not an ISO-8601 instant like '2003-10-17T19:30:30Z'")
    try:
        date = np.datetime64(m["date"], "D")
    except ValueError as err:
        raise ValueError(f"`time` {s!r} has an invalid date: {err}") from None
    h, mi = int(m["h"]), int(m["m"])
    sec = int(m["s"] or 0)
    if h > 24 or mi > 59 or sec > 60 or (h == 24 and (mi or sec or m["f"])):
        raise ValueError(f"`time` {s!r} has an invalid time of day")
    frac_us = int((m["f"] or "0")[:6].ljust(6, "0"))
    tz = m["tz"]
    offset_min = 0
    if tz not in ("Z", "z"):
        sign = -1 if tz[0] == "-" else 1
        digits = tz[1:].replace(":", "")
        oh, om = int(digits[:2]), int(digits[2:4] or 0)
        if oh > 23 or om > 59:
            raise ValueError(f"`time` {s!r} has an invalid UTC offset {tz!r}")
        offset_min = sign * (60 * oh + om)
    us = ((h * 60 + mi - offset_min) * 60 + sec) * 1_000_000 + frac_us
    return date.astype("datetime64[us]") + np.timedelta64(us, "us")


def _datetime_to_datetime64(t: _dt.datetime) -> np.datetime64:
    offset = t.utcoffset()
    if offset is None:
        raise ValueError(
            f"`time` {t!r} is a naive datetime: naive times are refused; "
            "give it a tzinfo (e.g. datetime.timezone.utc)"
        )
    naive = t.replace(tzinfo=None)
    return np.datetime64(naive, "us") - np.timedelta64(
        offset // _dt.timedelta(microseconds=1), "us"
    )


def as_datetime64(time: object) -> np.ndarray:
    """Any supported time input as a numpy datetime64 array (UTC)."""
    if isinstance(time, str):
        return np.asarray(parse_time(time))
    if isinstance(time, _dt.datetime):
        return np.asarray(_datetime_to_datetime64(time))
    if isinstance(time, _dt.date):
        raise ValueError(f"`time` {time!r} is a date, not an instant; give an aware datetime")
    if isinstance(time, list | tuple):
        return np.asarray([as_datetime64(t)[()] for t in time])
    arr = np.asarray(time)
    if arr.dtype.kind == "M":
        return arr
    if arr.dtype.kind in "UO":
        return np.vectorize(lambda t: as_datetime64(t)[()], otypes=["datetime64[us]"])(arr)
    raise ValueError(
        f"`time` must be datetime64, ISO-8601 strings with Z/offset, aware datetimes or a "
        f"JulianDay; got an array of dtype {arr.dtype}. For Unix seconds or Julian days as floats "
        "use probeopt.solar.julian_day_from_unix / julian_day_from_jd"
    )


def julian_day_from_datetime64(t: Shaped[np.ndarray, "*batch"] | np.datetime64) -> JulianDay:
    """``JulianDay`` of numpy datetime64 values (any unit), split with integer arithmetic,
    exact to the input's resolution (or 1 µs, whichever is coarser)."""
    t = np.asarray(t)
    if t.dtype.kind != "M":
        raise ValueError(f"`time` must be datetime64, got dtype {t.dtype}")
    if np.any(np.isnat(t)):
        raise ValueError("`time` contains NaT")
    unit, count = np.datetime_data(t.dtype)
    if unit in ("ns", "ps", "fs", "as"):
        ticks = t.astype(np.int64)
        per_day = 86400 * {"ns": 10**9, "ps": 10**12, "fs": 10**15, "as": 10**18}[unit] // count
    else:
        ticks = t.astype("datetime64[us]").astype(np.int64)
        per_day = _US_PER_DAY
    days = np.floor_divide(ticks, per_day)
    rem = ticks - days * per_day
    # `device_put`, not `jnp.asarray`, which compiles a program for every new shape.
    return JulianDay(
        jax.device_put(np.asarray(days - _UNIX_DAY_OF_J2000_MIDNIGHT, dtype=np.float64)),
        jax.device_put(np.asarray(rem / per_day - 0.5, dtype=np.float64)),
    )


def to_julian_day(time: object) -> JulianDay:
    """``JulianDay`` of any supported time input: a ``JulianDay`` (returned as is), numpy
    datetime64 (scalar or array, UTC), ISO-8601 strings ending in Z or an offset, or
    timezone-aware ``datetime`` objects (or lists/arrays of these). Naive times are refused."""
    if isinstance(time, JulianDay):
        return time
    return julian_day_from_datetime64(as_datetime64(time))


def julian_day_to_datetime64(t: JulianDay, unit: str = "us") -> np.ndarray:
    """Concrete ``JulianDay`` back to datetime64 (rounded to ``unit``: 'us' or 'ns')."""
    per_day = {"us": _US_PER_DAY, "ns": _US_PER_DAY * 1000}[unit]
    day = np.asarray(t.day, dtype=np.float64)
    frac = np.asarray(t.frac, dtype=np.float64) + 0.5
    ticks = (day + _UNIX_DAY_OF_J2000_MIDNIGHT).astype(np.int64) * per_day
    ticks = ticks + np.round(frac * per_day).astype(np.int64)
    return ticks.astype(f"datetime64[{unit}]")


def parse_date(date: object) -> np.ndarray:
    """Calendar date(s) as ``datetime64[D]``: 'YYYY-MM-DD' strings, datetime64 (truncated to
    the day) or ``datetime.date``; lists/arrays of these."""
    if isinstance(date, str):
        if not re.match(r"^\s*[+-]?\d{4,6}-\d{2}-\d{2}\s*$", date):
            raise ValueError(f"`date` must be 'YYYY-MM-DD', got {date!r}")
        try:
            return np.asarray(np.datetime64(date.strip(), "D"))
        except ValueError as err:
            raise ValueError(f"`date` {date!r} is invalid: {err}") from None
    if isinstance(date, _dt.datetime):
        raise ValueError(f"`date` must be a calendar date, got the datetime {date!r}")
    if isinstance(date, _dt.date):
        return np.asarray(np.datetime64(date, "D"))
    if isinstance(date, list | tuple):
        return np.asarray([parse_date(d)[()] for d in date], dtype="datetime64[D]")
    arr = np.asarray(date)
    if arr.dtype.kind == "M":
        return arr.astype("datetime64[D]")
    if arr.dtype.kind in "UO":
        return np.vectorize(lambda d: parse_date(d)[()], otypes=["datetime64[D]"])(arr)
    raise ValueError(f"`date` must be 'YYYY-MM-DD' or datetime64[D], got {date!r}")


def day_times(date: str, step_minutes: float) -> np.ndarray:
    """Instants 00:00, 00:00 + step, ... < 24:00 UTC on ``date`` ('YYYY-MM-DD'), as
    ``datetime64[us]``. ``step_minutes`` must be positive and finite."""
    d = parse_date(date)
    if d.ndim != 0:
        raise ValueError(f"`date` must be a single date, got {date!r}")
    if not (np.isfinite(step_minutes) and step_minutes > 0):
        raise ValueError(f"`step_minutes` must be positive and finite, got {step_minutes!r}")
    step_us = round(step_minutes * 60e6)
    if step_us < 1:
        raise ValueError(f"`step_minutes` must be at least 1 µs, got {step_minutes!r}")
    n = -(-_US_PER_DAY // step_us)
    return d.astype("datetime64[us]") + np.arange(n, dtype=np.int64) * np.timedelta64(step_us, "us")


def is_concrete(x: object) -> bool:
    """False for JAX tracers (values only known at run time under jit/vmap/grad)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(x))
