"""`IndoorPrior`: procedural rooms (`random_room`) seen from a probe inside them."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Key, PRNGKeyArray

from ...sphere import SphereGrid
from .._checks import Number, check_int, check_number, check_range
from ..outdoor import TURBIDITY_RANGE, random_outdoor_environment
from ..rooms import Room, random_room, seen_radiance
from ._common import check_count, check_grid, check_keys, sample_keys
from ._prior import AbstractPrior, EnvironmentBatch, Split, split_key

_SIZE_LIMITS = ((1.0, 100.0), (1.0, 100.0), (2.4, 20.0))


class IndoorPrior(AbstractPrior):
    """Indoor environments: random box rooms lit by ceiling panels, lamps and windows.

    Sample i is `random_room` (see `probeopt.lighting.rooms.random_room` for the distributions of
    size, albedos, panels 1500–6000 cd/m², lamps 400–2000 lm and probe position) with the
    options below, solved by radiosity, and evaluated at the grid directions from the probe
    (`room_radiance`). Behind the windows is `random_outdoor_environment` (a random daytime
    sun, turbidity, ground and clouds). The sun is the batch's analytic sun when the probe sees
    it through a window (`Room.sun`), otherwise its irradiance is zero.

    With probability `window_probability` a room is drawn with up to `max_windows` windows
    (`random_room` draws 0…`max_windows` uniformly, so a fraction 1/(max_windows + 1) of these
    rooms still has none), otherwise with none. Rooms are solved in jit-compiled, vmapped
    batches of `batch_size`; the form factors (about 9 (n²)² (2·2) contour integrals per room,
    n = `n_per_side`, by the box's mirror symmetry) and the radiosity solve ((6 n²)³) dominate
    the cost.
    """

    n_per_side: int = eqx.field(static=True)
    max_panels: int = eqx.field(static=True)
    max_lamps: int = eqx.field(static=True)
    max_windows: int = eqx.field(static=True)
    window_probability: float = eqx.field(static=True)
    size_range: tuple[tuple[float, float], ...] = eqx.field(static=True)
    albedo_range: tuple[float, float] = eqx.field(static=True)
    wall_margin: float = eqx.field(static=True)
    turbidity_range: tuple[float, float] = eqx.field(static=True)
    ground_albedo_range: tuple[float, float] = eqx.field(static=True)
    max_cloud_cover: float = eqx.field(static=True)
    min_sun_elevation_deg: float = eqx.field(static=True)
    batch_size: int = eqx.field(static=True)

    def __init__(
        self,
        *,
        n_per_side: int = 6,
        max_panels: int = 4,
        max_lamps: int = 3,
        max_windows: int = 2,
        window_probability: Number = 0.5,
        size_range: tuple[tuple[Number, Number], ...] = ((3.0, 10.0), (3.0, 10.0), (2.4, 4.0)),
        albedo_range: tuple[Number, Number] = (0.2, 0.85),
        wall_margin: Number = 0.5,
        turbidity_range: tuple[Number, Number] = (2.0, 6.0),
        ground_albedo_range: tuple[Number, Number] = (0.1, 0.35),
        max_cloud_cover: Number = 0.6,
        min_sun_elevation_deg: Number = 5.0,
        batch_size: int = 16,
    ):
        """**Arguments** (all keyword-only):

        - `n_per_side`: radiosity patches per face side (6 n² patches), >= 2.
        - `max_panels`, `max_lamps`, `max_windows`: maximum numbers of ceiling panels,
          spherical lamps and windows (at least one panel or lamp).
        - `window_probability`: probability in [0, 1] that a room may have windows.
        - `size_range`: ((W0, W1), (D0, D1), (H0, H1)) room size ranges, metres (H >= 2.4).
        - `albedo_range`: (min, max) wall albedo in [0, 0.95].
        - `wall_margin`: the probe keeps this distance from every wall, metres.
        - `turbidity_range`, `ground_albedo_range`, `max_cloud_cover`,
          `min_sun_elevation_deg`: the outdoor environment behind windows.
        - `batch_size`: rooms solved per vmapped batch (memory vs. speed; results do not
          depend on it beyond rounding).
        """
        self.n_per_side = check_int("n_per_side", n_per_side, 2)
        self.max_panels = check_int("max_panels", max_panels, 0)
        self.max_lamps = check_int("max_lamps", max_lamps, 0)
        if self.max_panels + self.max_lamps == 0:
            raise ValueError("`max_panels` + `max_lamps` must be >= 1: a room needs a light")
        self.max_windows = check_int("max_windows", max_windows, 0)
        self.window_probability = check_number("window_probability", window_probability, 0.0, 1.0)
        if self.max_windows == 0 and self.window_probability > 0:
            raise ValueError(
                f"`window_probability` = {window_probability!r} needs `max_windows` >= 1"
            )
        if isinstance(size_range, str) or len(size_range) != 3:
            raise ValueError(f"`size_range` must hold three (min, max) pairs, got {size_range!r}")
        self.size_range = tuple(
            check_range(f"size_range[{i}]", r, *lim)
            for i, (r, lim) in enumerate(zip(size_range, _SIZE_LIMITS, strict=True))
        )
        self.albedo_range = check_range("albedo_range", albedo_range, 0.0, 0.95)
        self.wall_margin = check_number("wall_margin", wall_margin, 0.05, 10.0)
        if 2.0 * self.wall_margin >= min(r[0] for r in self.size_range):
            raise ValueError(
                f"`wall_margin` = {wall_margin!r} leaves no room for the probe in the smallest "
                f"room {tuple(r[0] for r in self.size_range)}"
            )
        self.turbidity_range = check_range("turbidity_range", turbidity_range, *TURBIDITY_RANGE)
        self.ground_albedo_range = check_range("ground_albedo_range", ground_albedo_range, 0.0, 1.0)
        self.max_cloud_cover = check_number("max_cloud_cover", max_cloud_cover, 0.0, 1.0)
        self.min_sun_elevation_deg = check_number(
            "min_sun_elevation_deg", min_sun_elevation_deg, 0.0, 89.0
        )
        self.batch_size = check_int("batch_size", batch_size, 1)

    def window_flags(self, key: PRNGKeyArray, n: int, *, split: Split = "train") -> np.ndarray:
        """Whether each of the `n` rooms may have windows (bool, shape `(n,)`)."""
        keys = sample_keys(split_key(key, split), check_count(n))
        return np.asarray(_window_flags(keys, self.window_probability))

    def _batches(self, key: PRNGKeyArray, n: int, split: Split, view):
        """Solve the `n` rooms in batches of one static shape; apply `view(rooms, windows)` to
        each batch (`windows` False for a batch without windows) and reassemble the results
        in sample order."""
        keys = sample_keys(split_key(key, split), check_count(n))
        flags = np.asarray(_window_flags(keys, self.window_probability))
        chunk = min(self.batch_size, 1 << (n - 1).bit_length())
        parts, order = [], []
        for allowed in (False, True):
            idx = np.flatnonzero(flags == allowed)
            if idx.size == 0:
                continue
            # Pad each group to whole batches so one compiled shape serves every n.
            padded = np.concatenate([idx, np.full((-idx.size) % chunk, idx[0])])
            for start in range(0, padded.size, chunk):
                take = padded[start : start + chunk]
                rooms = _solve_rooms(self, keys[take], self.max_windows if allowed else 0)
                keep = min(chunk, idx.size - start)
                seen = view(rooms, allowed and self.max_windows > 0)
                parts.append(jax.tree.map(lambda a, k=keep: a[:k], seen))
                order.append(take[:keep])
        rank = np.argsort(np.concatenate(order))
        return jax.tree.map(lambda *a: jnp.concatenate(a)[rank], *parts)

    def sample_rooms(self, key: PRNGKeyArray, n: int, *, split: Split = "train") -> Room:
        """The `n` solved rooms behind `sample` (a `Room` whose array leaves have a leading
        axis of size `n`), e.g. to inspect their geometry or check their energy balance."""
        return self._batches(key, n, split, lambda rooms, windows: rooms)

    def sample(
        self, key: PRNGKeyArray, n: int, grid: SphereGrid, *, split: Split = "train"
    ) -> EnvironmentBatch:
        """Draw `n` indoor environments onto `grid`: radiance `(n, m, 3)` (W·sr⁻¹·m⁻²) seen
        from each room's probe, and the sun where the probe sees it through a window."""
        grid = check_grid(grid)
        return self._batches(key, n, split, lambda rooms, windows: _view(rooms, grid, windows))

    def describe(self) -> dict:
        """The prior as JSON: `kind` "indoor" and every constructor argument."""
        return {
            "kind": "indoor",
            "n_per_side": self.n_per_side,
            "max_panels": self.max_panels,
            "max_lamps": self.max_lamps,
            "max_windows": self.max_windows,
            "window_probability": self.window_probability,
            "size_range": [list(r) for r in self.size_range],
            "albedo_range": list(self.albedo_range),
            "wall_margin": self.wall_margin,
            "turbidity_range": list(self.turbidity_range),
            "ground_albedo_range": list(self.ground_albedo_range),
            "max_cloud_cover": self.max_cloud_cover,
            "min_sun_elevation_deg": self.min_sun_elevation_deg,
            "batch_size": self.batch_size,
        }

    @classmethod
    def from_json(cls, obj: dict) -> "IndoorPrior":
        """Rebuild the prior from `describe()`'s output."""
        names = set(cls().describe()) - {"kind"}
        check_keys("indoor", obj, names)
        kwargs = {k: obj[k] for k in names if k in obj}
        if "size_range" in kwargs:
            kwargs["size_range"] = tuple(tuple(r) for r in kwargs["size_range"])
        for k in ("albedo_range", "turbidity_range", "ground_albedo_range"):
            if k in kwargs:
                kwargs[k] = tuple(kwargs[k])
        return cls(**kwargs)


@jax.jit
def _window_flags(keys: Key[Array, " n"], probability: Float[ArrayLike, ""]) -> Bool[Array, " n"]:
    return jax.vmap(lambda k: jax.random.uniform(jax.random.fold_in(k, 0)) < probability)(keys)


@eqx.filter_jit
def _solve_rooms(prior: IndoorPrior, keys: Key[Array, " b"], max_windows: int) -> Room:
    def one(k):
        outdoor = random_outdoor_environment(
            jax.random.fold_in(k, 1),
            turbidity_range=prior.turbidity_range,
            ground_albedo_range=prior.ground_albedo_range,
            max_cloud_cover=prior.max_cloud_cover,
            min_sun_elevation_deg=prior.min_sun_elevation_deg,
        )
        return random_room(
            jax.random.fold_in(k, 2),
            outdoor=outdoor,
            n_per_side=prior.n_per_side,
            max_panels=prior.max_panels,
            max_lamps=prior.max_lamps,
            max_windows=max_windows,
            size_range=prior.size_range,
            albedo_range=prior.albedo_range,
            wall_margin=prior.wall_margin,
        )

    return jax.vmap(one)(keys)


@eqx.filter_jit
def _view(rooms: Room, grid: SphereGrid, windows: bool) -> EnvironmentBatch:
    def one(room: Room) -> tuple[Float[Array, "m 3"], Float[Array, "3"], Float[Array, "3"]]:
        sun = room.sun
        # `windows` is False only for rooms solved with no windows (`_batches`).
        radiance = seen_radiance(room, grid.directions, windows=windows, checked=False)
        return radiance, sun.direction, sun.irradiance

    radiance, direction, irradiance = jax.vmap(one)(rooms)
    return EnvironmentBatch(radiance, direction, irradiance)
