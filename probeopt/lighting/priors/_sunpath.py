"""`SunPathPrior`: outdoor skies at one site, with the sun drawn along its path over given dates
and clock hours."""

import datetime as _dt
import zoneinfo
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int, Key, PRNGKeyArray

from ...sphere import SphereGrid
from .._checks import Number, check_bool, check_number, check_range
from ..outdoor import TURBIDITY_RANGE, outdoor_environment
from ._common import (
    SAMPLE_CHUNK,
    check_count,
    check_grid,
    check_keys,
    sample_in_chunks,
    sample_keys,
    yaw_matrix,
)
from ._prior import AbstractPrior, EnvironmentBatch, Split, split_key

_UTC = _dt.UTC


def _parse_date(name: str, value: object) -> _dt.date:
    if not isinstance(value, str):
        raise ValueError(f"`{name}` must hold 'YYYY-MM-DD' strings, got {value!r}")
    try:
        return _dt.date.fromisoformat(value.strip())
    except ValueError:
        raise ValueError(f"`{name}` must hold 'YYYY-MM-DD' dates, got {value!r}") from None


def _zone(tz: object) -> zoneinfo.ZoneInfo:
    if not isinstance(tz, str) or not tz:
        raise ValueError(f"`tz` must be an IANA time-zone name such as 'Europe/Zurich', got {tz!r}")
    try:
        return zoneinfo.ZoneInfo(tz)
    except (zoneinfo.ZoneInfoNotFoundError, ValueError):
        raise ValueError(f"`tz` {tz!r} is not a known IANA time zone") from None


def utc_windows(
    dates: Sequence[_dt.date], hours: tuple[float, float] | None, tz: str
) -> list[tuple[_dt.datetime, _dt.datetime]]:
    """The UTC instants [start, end) of the clock hours [H0, H1) of each date in `tz`.

    Clock times are wall-clock times in the zone (so 10–14 in Europe/Zurich is 08–12 UTC in
    summer and 09–13 UTC in winter); without hours the window is the whole local day, from
    local midnight to the next local midnight (23 or 25 h on the days clocks change).
    """
    zone = _zone(tz)
    h0, h1 = (0.0, 24.0) if hours is None else hours
    out = []
    for d in dates:
        midnight = _dt.datetime.combine(d, _dt.time(0), tzinfo=zone)
        # Aware + timedelta is wall-clock arithmetic in the same zone, as wanted for clock hours.
        start = (midnight + _dt.timedelta(hours=h0)).astimezone(_UTC)
        end = (midnight + _dt.timedelta(hours=h1)).astimezone(_UTC)
        if end > start:
            out.append((start, end))
    return out


def _daylight_path(latitude, longitude, windows, step_minutes):
    """The `probeopt.solar.SunPath` over the UTC windows, in time order, as numpy (None when the
    sun never rises in them)."""
    from ...solar import sun_path_windows

    if not windows:
        return None
    starts, ends = (
        np.array([np.datetime64(w[i].replace(tzinfo=None), "ns") for w in windows]) for i in (0, 1)
    )
    path = sun_path_windows(latitude, longitude, starts, ends, step_minutes=step_minutes)
    if not path.has_daylight:
        return None
    times = path.times.astype("datetime64[ns]").astype(np.int64)
    order = np.argsort(times, kind="stable")
    fields = ("directions", "weights", "elevation_deg", "azimuth_deg")
    out = {f: np.asarray(getattr(path, f))[order] for f in fields}
    out["times_ns"] = times[order]
    return out


class SunPathPrior(AbstractPrior):
    """Clear or cloudy skies at one site, the sun drawn along its path in chosen dates and hours.

    Each sample draws an instant t from the daylight of the chosen span with probability ∝
    time (the weights of `probeopt.solar.sun_path_window`: hours of daylight per step, with
    steps of `step_minutes` represented by the NREL SPA sun at their midpoints; steps whose
    midpoint is not above the refracted horizon are dropped), a turbidity T, ground albedo a
    and cloud cover N uniform on their ranges, and optionally a yaw δ uniform on [0°, 360°)
    (then every direction is turned about Up by δ: for a probe whose heading is unknown).
    The environment is `outdoor_environment(s(t), T, a, N)`: Preetham sky (+ clouds) and
    ground on the grid, the sun disk carried analytically (ESRA beam irradiance, W/m²).

    Construct with exactly one of `dates` or `date_range`. The sun path is computed once here
    (the SPA over every step); sampling is jit-compiled and vmapped.
    """

    latitude: float = eqx.field(static=True)
    longitude: float = eqx.field(static=True)
    dates: tuple[str, ...] | None = eqx.field(static=True)
    date_range: tuple[str, str] | None = eqx.field(static=True)
    hours: tuple[float, float] | None = eqx.field(static=True)
    tz: str = eqx.field(static=True)
    turbidity_range: tuple[float, float] = eqx.field(static=True)
    ground_albedo_range: tuple[float, float] = eqx.field(static=True)
    cloud_cover_range: tuple[float, float] = eqx.field(static=True)
    random_yaw: bool = eqx.field(static=True)
    step_minutes: float = eqx.field(static=True)
    directions: Float[Array, "m 3"]
    weights: Float[Array, " m"]
    times_ns: Int[Array, " m"]
    elevation_deg: Float[Array, " m"]
    azimuth_deg: Float[Array, " m"]

    def __init__(
        self,
        latitude: Number,
        longitude: Number,
        *,
        dates: Sequence[str] | str | None = None,
        date_range: tuple[str, str] | None = None,
        hours: tuple[Number, Number] | None = None,
        tz: str = "UTC",
        turbidity_range: tuple[Number, Number] = (2.0, 5.0),
        ground_albedo_range: tuple[Number, Number] = (0.1, 0.3),
        cloud_cover_range: tuple[Number, Number] = (0.0, 0.0),
        random_yaw: bool = False,
        step_minutes: Number = 5.0,
    ):
        """**Arguments:**

        - `latitude`, `longitude`: the site, degrees (North and East positive).
        - `dates`: calendar dates 'YYYY-MM-DD' (a list, or one string), local to `tz`.
        - `date_range`: (first, last) 'YYYY-MM-DD', both included.
        - `hours`: (H0, H1) clock hours in `tz`, 0 <= H0 < H1 <= 24 (fractions allowed); None
          for the whole daylight of each date.
        - `tz`: IANA time-zone name of the dates and hours ("UTC" by default).
        - `turbidity_range`: (min, max) Preetham turbidity within [1.7, 10].
        - `ground_albedo_range`: (min, max) grey ground albedo within [0, 1].
        - `cloud_cover_range`: (min, max) cloud cover within [0, 1] (0: clear).
        - `random_yaw`: turn each sample about Up by a uniform random angle.
        - `step_minutes`: time step of the sun path, minutes (0 < step <= 60).

        **Raises:** `ValueError` for bad arguments and when the span has no daylight (polar
        night).
        """
        self.latitude = check_number("latitude", latitude, -90.0, 90.0)
        self.longitude = check_number("longitude", longitude, -180.0, 180.0)
        if (dates is None) == (date_range is None):
            raise ValueError("give exactly one of `dates` (a list of 'YYYY-MM-DD') or `date_range`")
        if dates is not None:
            items = [dates] if isinstance(dates, str) else list(dates)
            if not items:
                raise ValueError("`dates` must hold at least one 'YYYY-MM-DD' date, got []")
            days = sorted({_parse_date("dates", d) for d in items})
            self.dates, self.date_range = tuple(d.isoformat() for d in days), None
        else:
            if isinstance(date_range, str) or len(date_range) != 2:
                raise ValueError(f"`date_range` must be a pair (first, last), got {date_range!r}")
            first, last = (_parse_date("date_range", d) for d in date_range)
            if last < first:
                raise ValueError(f"`date_range` must have first <= last, got {date_range!r}")
            days = [first + _dt.timedelta(days=i) for i in range((last - first).days + 1)]
            self.dates, self.date_range = None, (first.isoformat(), last.isoformat())
        if hours is not None:
            h0, h1 = check_range("hours", hours, 0.0, 24.0, allow_equal=False)
            hours = (h0, h1)
        self.hours = hours
        _zone(tz)
        self.tz = tz
        self.turbidity_range = check_range("turbidity_range", turbidity_range, *TURBIDITY_RANGE)
        self.ground_albedo_range = check_range("ground_albedo_range", ground_albedo_range, 0.0, 1.0)
        self.cloud_cover_range = check_range("cloud_cover_range", cloud_cover_range, 0.0, 1.0)
        self.random_yaw = check_bool("random_yaw", random_yaw)
        self.step_minutes = check_number("step_minutes", step_minutes, 1e-3, 60.0)

        path = _daylight_path(
            self.latitude, self.longitude, utc_windows(days, hours, tz), step_minutes
        )
        keep = None if path is None else path["elevation_deg"] > 0.0
        if path is None or not keep.any():
            span = self.date_range if self.dates is None else self.dates
            when = "" if hours is None else f" between {hours[0]:g} and {hours[1]:g} h {tz}"
            raise ValueError(
                f"no daylight at latitude {self.latitude}°, longitude {self.longitude}° on "
                f"{', '.join(span) if self.dates else ' to '.join(span)}{when}: the sun stays "
                "below the horizon (polar night or hours at night)"
            )
        self.directions = jnp.asarray(path["directions"][keep])
        self.weights = jnp.asarray(path["weights"][keep])
        self.times_ns = jnp.asarray(path["times_ns"][keep])
        self.elevation_deg = jnp.asarray(path["elevation_deg"][keep])
        self.azimuth_deg = jnp.asarray(path["azimuth_deg"][keep])

    def sun_path(self):
        """The daylight sun path the prior draws from, as a `probeopt.solar.SunPath` (times
        UTC), e.g. for plots; `weights` are hours per sample."""
        from ...solar import SunPath

        hours = float(jnp.sum(self.weights))
        return SunPath(
            directions=self.directions,
            weights=self.weights,
            times=np.asarray(self.times_ns).astype("datetime64[ns]"),
            elevation_deg=self.elevation_deg,
            azimuth_deg=self.azimuth_deg,
            daylight_hours=jnp.asarray(hours),
            has_daylight=True,
            message=f"{hours:.4f} h of daylight in {self.weights.shape[0]} samples",
        )

    def sample_indices(
        self, key: PRNGKeyArray, n: int, *, split: Split = "train"
    ) -> Int[Array, " n"]:
        """Which sun-path samples `sample` uses (indices into `sun_path()`), shape `(n,)`."""
        keys = sample_keys(split_key(key, split), check_count(n))
        return _indices(self.weights, keys)

    def sample_times(self, key: PRNGKeyArray, n: int, *, split: Split = "train") -> np.ndarray:
        """The UTC instants (`datetime64[ns]`, shape `(n,)`) of the samples `sample` draws."""
        idx = np.asarray(self.sample_indices(key, n, split=split))
        return np.asarray(self.times_ns)[idx].astype("datetime64[ns]")

    def sample(
        self, key: PRNGKeyArray, n: int, grid: SphereGrid, *, split: Split = "train"
    ) -> EnvironmentBatch:
        """Draw `n` outdoor environments onto `grid` (radiance `(n, m, 3)` W·sr⁻¹·m⁻², the sun
        as direction and normal irradiance), from the `split` stream of `key`.

        Environments are drawn in chunks of `SAMPLE_CHUNK` by one compiled program, so every
        batch size shares one compilation; sample i depends on (key, split, i) only."""
        ranges = jnp.asarray(
            [self.turbidity_range, self.ground_albedo_range, self.cloud_cover_range]
        )
        n, grid, key = check_count(n), check_grid(grid), split_key(key, split)
        cloudy = self.cloud_cover_range[1] > 0.0
        return sample_in_chunks(
            lambda start: _sample_chunk(
                self.directions, self.weights, ranges, self.random_yaw, cloudy, key, start, grid
            ),
            n,
        )

    def describe(self) -> dict:
        """The prior as JSON: `kind` "sunpath" and every constructor argument."""
        return {
            "kind": "sunpath",
            "latitude": self.latitude,
            "longitude": self.longitude,
            "dates": None if self.dates is None else list(self.dates),
            "date_range": None if self.date_range is None else list(self.date_range),
            "hours": None if self.hours is None else list(self.hours),
            "tz": self.tz,
            "turbidity_range": list(self.turbidity_range),
            "ground_albedo_range": list(self.ground_albedo_range),
            "cloud_cover_range": list(self.cloud_cover_range),
            "random_yaw": self.random_yaw,
            "step_minutes": self.step_minutes,
            "daylight_hours": float(jnp.sum(self.weights)),
            "path_samples": int(self.weights.shape[0]),
        }

    @classmethod
    def from_json(cls, obj: dict) -> "SunPathPrior":
        """Rebuild the prior from `describe()`'s output."""
        info = {"daylight_hours", "path_samples"}
        args = {
            "latitude",
            "longitude",
            "dates",
            "date_range",
            "hours",
            "tz",
            "turbidity_range",
            "ground_albedo_range",
            "cloud_cover_range",
            "random_yaw",
            "step_minutes",
        }
        check_keys("sunpath", obj, args | info)
        kwargs = {k: obj[k] for k in args if k in obj}
        for k in (
            "hours",
            "date_range",
            "turbidity_range",
            "ground_albedo_range",
            "cloud_cover_range",
        ):
            if kwargs.get(k) is not None:
                kwargs[k] = tuple(kwargs[k])
        if "latitude" not in kwargs or "longitude" not in kwargs:
            raise ValueError("a 'sunpath' prior needs 'latitude' and 'longitude'")
        return cls(kwargs.pop("latitude"), kwargs.pop("longitude"), **kwargs)


def _indices(weights: Float[Array, " m"], keys: Key[Array, " n"]) -> Int[Array, " n"]:
    # Inverse CDF of the time weights; the per-sample key is folded so index i only depends
    # on (key, i), as the rest of the sample.
    cdf = jnp.cumsum(weights)
    u = jax.vmap(lambda k: jax.random.uniform(jax.random.fold_in(k, 0)))(keys) * cdf[-1]
    return jnp.clip(jnp.searchsorted(cdf, u, side="right"), 0, cdf.shape[0] - 1)


# Only arrays and the two flags reach the compiled sampler, so priors that differ in site, dates
# or ranges but not in array shapes share one compilation, whatever the batch size.
@eqx.filter_jit
def _sample_chunk(
    directions: Float[Array, "m 3"],
    weights: Float[Array, " m"],
    ranges: Float[Array, "3 2"],
    random_yaw: bool,
    cloudy: bool,
    key: PRNGKeyArray,
    start: Int[ArrayLike, ""],
    grid: SphereGrid,
) -> EnvironmentBatch:
    keys = sample_keys(key, SAMPLE_CHUNK, start)
    index = _indices(weights, keys)

    def one(k, i):
        k_t, k_a, k_n, k_c, k_y = jax.random.split(jax.random.fold_in(k, 1), 5)
        s = directions[i]
        if random_yaw:
            s = yaw_matrix(jax.random.uniform(k_y, (), maxval=2.0 * jnp.pi)) @ s
        t, a, c = (
            jax.random.uniform(kk, (), minval=r[0], maxval=r[1])
            for kk, r in zip((k_t, k_a, k_n), ranges, strict=True)
        )
        # A clear-sky prior skips the cloud field statically (its density would be 0).
        c = c if cloudy else 0.0
        # The ranges were checked by the prior, so the draws need no run-time check (which
        # would keep this program out of the persistent compilation cache).
        env = outdoor_environment(
            s, turbidity=t, ground_albedo=a, cloud_cover=c, key=k_c, checked=False
        )
        return env.radiance(grid.directions), env.sun.direction, env.sun.irradiance

    radiance, direction, irradiance = jax.vmap(one)(keys, index)
    return EnvironmentBatch(radiance, direction, irradiance)
