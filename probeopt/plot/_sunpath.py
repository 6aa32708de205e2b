"""The sun path on the equirect map: the days' arcs, marks at whole hours and a legend saying the
days and the hours shown (local clock time with its zone when known, else UTC)."""

import datetime as _dt
import zoneinfo

import numpy as np
from jaxtyping import ArrayLike, Float
from matplotlib.axes import Axes

# Listing more days than this in the legend gives way to "first – last (n days)".
_LISTED_DAYS = 3


def _local(times: np.ndarray, tz: str) -> list[_dt.datetime]:
    zone = zoneinfo.ZoneInfo(tz)
    seconds = np.asarray(times).astype("datetime64[s]").astype(np.int64)
    return [_dt.datetime.fromtimestamp(int(s), _dt.UTC).astimezone(zone) for s in seconds]


def _step_seconds(times: np.ndarray) -> float:
    gaps = np.diff(np.asarray(times).astype("datetime64[ns]").astype(np.int64)) / 1e9
    gaps = gaps[gaps > 0]
    return float(np.median(gaps)) if len(gaps) else 0.0


def _days(days: list[_dt.date]) -> str:
    if len(days) == 1:
        return days[0].isoformat()
    consecutive = (days[-1] - days[0]).days == len(days) - 1
    if len(days) <= _LISTED_DAYS and not consecutive:
        return ", ".join(d.isoformat() for d in days)
    every = "" if consecutive else " of them"
    return f"{days[0].isoformat()} – {days[-1].isoformat()} ({len(days)} days{every})"


def _offset(moment: _dt.datetime) -> str:
    total = int(moment.utcoffset().total_seconds()) // 60
    sign = "+" if total >= 0 else "−"
    return f"UTC{sign}{abs(total) // 60:02d}:{abs(total) % 60:02d}"


def sun_path_label(times: np.ndarray, tz: str | None = None) -> str:
    """The legend of a sun path sampled at UTC instants ``times`` (datetime64, (n,)): its days
    and its clock hours in ``tz`` (an IANA zone; None or "UTC" for UTC), each sample standing
    for the step around it, e.g. "sun path 2026-06-21, 14:00–18:00 Europe/Berlin (UTC+02:00)".
    The hours are the earliest start and latest end over the days, to the minute."""
    zone = tz or "UTC"
    local = _local(times, zone)
    half = _dt.timedelta(seconds=_step_seconds(times) / 2)
    starts = [t - half for t in local]
    ends = [t + half for t in local]
    clock = [(t.hour * 60 + t.minute + round(t.second / 60)) for t in starts]
    first = min(clock)
    last = max(t.hour * 60 + t.minute + round(t.second / 60) for t in ends)
    days = sorted({t.date() for t in local})
    hours = f"{first // 60:02d}:{first % 60:02d}–{last // 60:02d}:{last % 60:02d}"
    where = "UTC" if zone == "UTC" else f"{zone} ({_offset(local[0])})"
    return f"sun path {_days(days)}, {hours} {where}"


def hour_marks(times: np.ndarray, tz: str | None = None) -> list[tuple[int, int]]:
    """(sample index, local hour) of the sample nearest each whole clock hour of the first day
    in ``tz`` (within half a step), for marking the path's hours."""
    local = _local(times, tz or "UTC")
    limit = _step_seconds(times) / 2 + 1e-6
    best: dict[int, tuple[float, int]] = {}
    for i, t in enumerate(local):
        if t.date() != local[0].date():
            continue
        seconds = t.minute * 60 + t.second
        hour, off = (t.hour, seconds) if seconds <= 1800 else (t.hour + 1, 3600 - seconds)
        if off <= limit and off < best.get(hour, (np.inf, 0))[0]:
            best[hour] = (off, i)
    return [(i, hour) for hour, (_, i) in sorted(best.items())]


def plot_sun_path_map(
    ax: Axes,
    directions: Float[ArrayLike, "n 3"],
    *,
    times: np.ndarray | None = None,
    tz: str | None = None,
    polyline=None,
) -> None:
    """Draw a sun path of ENU unit ``directions`` (n, 3) on an equirect map ``ax`` drawn by
    ``polyline(ax, points, **style)``: one line per day (a gap in ``times`` longer than twice
    the step starts a new one), a dot and "14 h" at each whole local hour of the first day, and
    a legend entry from `sun_path_label` (or "sun path" when ``times`` is None)."""
    d = np.asarray(directions, dtype=np.float64)
    style = dict(color="tab:orange", linewidth=2.0)
    if times is None:
        polyline(ax, d, **style)
        ax.plot([], [], label="sun path", **style)
        return
    times = np.asarray(times).astype("datetime64[ns]")
    step = _step_seconds(times)
    gaps = np.diff(times.astype(np.int64)) / 1e9
    for part in np.split(d, np.flatnonzero(gaps > 2 * step) + 1):
        polyline(ax, part, **style)
    ax.plot([], [], label=sun_path_label(times, tz), **style)
    marks = hour_marks(times, tz)
    if not marks:
        return
    index = np.array([i for i, _ in marks])
    az = np.degrees(np.arctan2(d[index, 0], d[index, 1]))
    el = np.degrees(np.arcsin(np.clip(d[index, 2], -1.0, 1.0)))
    ax.scatter(az, el, s=14, color="tab:orange", edgecolor="black", linewidth=0.5, zorder=4)
    for (_, hour), a, e in zip(marks, az, el, strict=True):
        ax.annotate(
            f"{hour} h",
            (a, e),
            textcoords="offset points",
            xytext=(0, -10),
            ha="center",
            fontsize=6.5,
            color="saddlebrown",
            bbox=dict(boxstyle="round,pad=0.1", facecolor="white", edgecolor="none", alpha=0.7),
        )
