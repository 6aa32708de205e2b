"""Which UTC span "a date" means at a place: the local solar day, or clock hours in a zone."""

import datetime as _dt
import zoneinfo

import numpy as np

from ._time import parse_date


def _zone(tz: str) -> _dt.tzinfo:
    if tz.upper() == "UTC":
        return _dt.UTC
    try:
        return zoneinfo.ZoneInfo(tz)
    except (zoneinfo.ZoneInfoNotFoundError, ValueError):
        raise ValueError(f"`tz` {tz!r} is not an IANA time zone such as 'Europe/Zurich'") from None


def parse_hours(text: str) -> tuple[float, float]:
    """``'H0-H1'`` (e.g. ``'9-17'`` or ``'8.5-12.25'``) as clock hours with 0 <= H0 < H1 <= 24."""
    try:
        h0, h1 = (float(part) for part in text.split("-"))
    except ValueError:
        raise ValueError(f"`hours` must look like 'H0-H1', e.g. '9-17', got {text!r}") from None
    if not (0.0 <= h0 < h1 <= 24.0):
        raise ValueError(f"`hours` must satisfy 0 <= H0 < H1 <= 24, got {text!r}")
    return h0, h1


def local_window(
    date: object,
    longitude: float,
    *,
    hours: tuple[float, float] | None = None,
    tz: str = "UTC",
) -> tuple[np.datetime64, np.datetime64]:
    """The UTC span [start, end) that ``date`` ('YYYY-MM-DD') stands for at ``longitude`` (°E).

    With ``hours`` = (H0, H1), the span is the clock times H0..H1 on that date in the IANA zone
    ``tz`` (daylight saving applied). Without ``hours``, it is the whole *local solar day*:
    local-mean-solar midnight to midnight, UTC + longitude/15 h, so that one day's daylight arc
    is never cut in two by the UTC date line, whatever the zone. Returns ``datetime64[us]``.
    """
    day = parse_date(date)
    if day.ndim != 0:
        raise ValueError(f"`date` must be a single date, got {date!r}")
    if hours is None:
        offset_us = round(float(longitude) / 15.0 * 3.6e9)
        start = day.astype("datetime64[us]") - np.timedelta64(offset_us, "us")
        return start, start + np.timedelta64(86_400_000_000, "us")
    h0, h1 = hours
    if not (0.0 <= h0 < h1 <= 24.0):
        raise ValueError(f"`hours` must satisfy 0 <= H0 < H1 <= 24, got {hours!r}")
    zone = _zone(tz)
    midnight = _dt.datetime.fromisoformat(str(day)).replace(tzinfo=zone)

    def utc(hour: float) -> np.datetime64:
        local = midnight + _dt.timedelta(hours=hour)
        # Wall-clock arithmetic in the zone, then to UTC (handles the DST switch days).
        local = local.replace(tzinfo=None).replace(tzinfo=zone)
        return np.datetime64(local.astimezone(_dt.UTC).replace(tzinfo=None), "us")

    return utc(h0), utc(h1)


def local_sun_path(
    latitude: float,
    longitude: float,
    dates: object,
    *,
    hours: tuple[float, float] | None = None,
    tz: str = "UTC",
    step_minutes: float = 10.0,
    **spa_kwargs,
):
    """The sun path over the `local_window` of each of ``dates`` ('YYYY-MM-DD', one or many),
    concatenated: the daylight a sun-path prior or preset of those dates covers.

    Returns a `SunPath`; ``spa_kwargs`` are those of `sun_position` (elevation, pressure, ...).
    """
    from ._sunpath import sun_path_windows

    days = parse_date(dates).reshape(-1)
    if days.size == 0:
        raise ValueError("`dates` must hold at least one date")
    windows = [local_window(d, longitude, hours=hours, tz=tz) for d in days]
    starts = np.array([w[0] for w in windows])
    ends = np.array([w[1] for w in windows])
    return sun_path_windows(latitude, longitude, starts, ends, step_minutes, **spa_kwargs)
