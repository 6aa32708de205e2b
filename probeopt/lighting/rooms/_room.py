"""Procedural indoor rooms: a diffuse box with ceiling panels, spherical lamps and windows onto an
outdoor environment, lit by a radiosity solve, seen from a probe inside."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, PRNGKeyArray

from ...sphere import check_directions
from ..images import LUMA, EnvMap
from ..outdoor import (
    AnalyticSun,
    OutdoorEnvironment,
    random_outdoor_environment,
    rasterise_environment,
)
from ._radiosity import (
    box_patches,
    exit_patch,
    form_factor_matrix,
    gauss_weights,
    receiver_points,
    sphere_irradiance,
)

#: Divisor (lm/W) from the luminance of indoor emitters (cd/m²) to stored radiance. The sky's
#: calibrated scale (`SKY_LUMINOUS_EFFICACY` = 300 on Preetham's luminance) corresponds to true
#: daylight luminance over ~125 lm/W, so lamps use 125 to keep lamp-to-window ratios physical.
LAMP_LUMINOUS_EFFICACY = 125.0

# `random_room` draws the outdoor environment from fold_in(key, _OUTDOOR_STREAM), apart from the
# sequence that draws the room, so that passing `outdoor` changes no other draw of the room.
_OUTDOOR_STREAM = 0x0D


class Room(eqx.Module):
    """A box room [0, W] × [0, D] × [0, H] (ENU, metres) with its solved radiosity.

    Patches are the box's 6 faces × n² in the order of `probeopt/lighting/rooms/_radiosity.py`
    (floor, ceiling, west, east, south, north). Window patches are
    openings: they reflect and emit nothing, and show `outdoor` to anything looking through them.

    **Fields:**

    - `size`: (W, D, H), shape `(3,)`, metres.
    - `probe`: probe position inside the box, shape `(3,)`, metres.
    - `albedo`: diffuse reflectance ρ per patch, shape `(P, 3)`.
    - `emission`: emitted exitance E per patch, shape `(P, 3)`, W/m² (radiance E / π).
    - `window`: window mask, shape `(P,)`.
    - `lamp_centres`, `lamp_radii`, `lamp_radiance`: spherical lamps, shapes `(L, 3)`, `(L,)`,
      `(L, 3)` (metres, metres, W·sr⁻¹·m⁻²); an off lamp has zero radiance.
    - `outdoor`: the `OutdoorEnvironment` behind the windows.
    - `radiosity`: B per patch, shape `(P, 3)`, W/m² (radiance B / π).
    - `irradiance`: H per patch, everything arriving (from patches, lamps, windows, sun), W/m².
    - `n_per_side`: n (static).
    """

    size: Float[Array, "3"]
    probe: Float[Array, "3"]
    albedo: Float[Array, "p 3"]
    emission: Float[Array, "p 3"]
    window: Bool[Array, " p"]
    lamp_centres: Float[Array, "l 3"]
    lamp_radii: Float[Array, " l"]
    lamp_radiance: Float[Array, "l 3"]
    outdoor: OutdoorEnvironment
    radiosity: Float[Array, "p 3"]
    irradiance: Float[Array, "p 3"]
    n_per_side: int = eqx.field(static=True)

    @property
    def patch_areas(self) -> Float[Array, " p"]:
        """A_j, shape `(P,)`, m²."""
        return box_patches(self.size, self.n_per_side)[3]

    @property
    def sun(self) -> AnalyticSun:
        """The sun as seen from the probe: the outdoor sun if the ray from the probe towards it
        leaves through a window, else the same direction with zero irradiance."""
        s = self.outdoor.sun
        patch, _ = exit_patch(self.size, self.n_per_side, self.probe, s.direction)
        visible = self.window[patch]
        return AnalyticSun(s.direction, jnp.where(visible, s.irradiance, 0.0))

    def radiance(self, directions: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
        """Radiance reaching the probe from `directions`; see `room_radiance`."""
        return room_radiance(self, directions)

    def to_envmap(self, height: int, *, include_sun_disk: bool = True) -> EnvMap:
        """Rasterise the probe's view to an equirect `EnvMap` of `height` rows (float32); the
        sun seen through a window is painted as in `OutdoorEnvironment.to_envmap`."""
        return EnvMap(rasterise_environment(self, height, include_sun_disk))


@eqx.filter_jit
def room_radiance(room: Room, directions: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
    """Radiance arriving at the probe along each direction (without the sun disk).

    A ray from the probe p along ω first meets a lamp (nearest ray–sphere hit) or the box. On a
    lamp it sees the lamp's radiance; on a wall patch j it sees B_j / π (Lambertian); on a window
    patch it sees `room.outdoor.radiance(ω)`.

    **Arguments:**

    - `room`: the `Room`.
    - `directions`: unit directions, shape `(*b, 3)`, ENU frame.

    **Returns:** radiance, shape `(*b, 3)`, W·sr⁻¹·m⁻², linear Rec.709.
    """
    check_directions("directions", directions)
    return seen_radiance(room, directions, windows=True)


def seen_radiance(
    room: Room, directions: Float[Array, "*b 3"], *, windows: bool, checked: bool = True
) -> Float[Array, "*b 3"]:
    """`room_radiance` (not jitted); `windows=False` (static) skips the outdoor lookup for a
    room known to have no windows, which is most of the cost of viewing one. With `checked`,
    a room that has windows after all raises at run time (`eqx.error_if`); a caller that
    knows passes False (see `box_room`'s `checked`)."""
    origins = jnp.broadcast_to(room.probe, directions.shape)
    patch, _ = exit_patch(room.size, room.n_per_side, origins, directions)
    surface = room.radiosity[patch] / jnp.pi
    if windows:
        outdoor = room.outdoor.radiance(directions)
        surface = jnp.where(room.window[patch][..., None], outdoor, surface)
    elif checked:
        surface = eqx.error_if(surface, jnp.any(room.window), "the room has windows")
    if room.lamp_radii.shape[0] == 0:
        return surface
    # Ray–sphere: |p + tω − c|² = r², t = b − √(b² − q) with b = ω·(c − p), q = |c − p|² − r².
    delta = room.lamp_centres - room.probe[None]
    b = directions @ delta.T
    lead = (1,) * (b.ndim - 1)
    q = (jnp.sum(delta * delta, axis=-1) - room.lamp_radii**2).reshape((*lead, -1))
    disc = b * b - q
    lit = jnp.any(room.lamp_radiance > 0, axis=-1).reshape((*lead, -1))
    hit = (disc > 0) & (b > 0) & lit
    t = jnp.where(hit, b - jnp.sqrt(jnp.where(hit, disc, 0.0)), jnp.inf)
    nearest = jnp.argmin(t, axis=-1)
    any_hit = jnp.any(hit, axis=-1)[..., None]
    return jnp.where(any_hit, room.lamp_radiance[nearest], surface)


def _window_irradiance(
    centres: Float[Array, "p 3"],
    ff: Float[Array, "p p"],
    window: Bool[Array, " p"],
    outdoor: OutdoorEnvironment,
    size: int,
    checked: bool,
) -> Float[Array, "p 3"]:
    """H_i^win = π Σ_w F_iw L_out(ω_iw) over the window patches w, ω_iw the unit direction from
    patch i's centre to w's. Only the first `size` window patches (static) are looked up, so the
    outdoor radiance is evaluated P × `size` times instead of P²."""
    p = window.shape[0]
    if size == 0:
        message = "a room has window patches but `max_window_patches` is 0"
        zero = jnp.zeros((p, 3))
        return eqx.error_if(zero, jnp.any(window), message) if checked else zero
    count = jnp.sum(window)
    index = jnp.nonzero(window, size=size, fill_value=0)[0]
    valid = jnp.arange(size) < count
    toward = centres[index][None, :, :] - centres[:, None, :]  # (p, size, 3)
    dist2 = jnp.sum(toward * toward, axis=-1, keepdims=True)
    usable = valid[None, :, None] & (dist2 > 0)
    toward = jnp.where(usable, toward / jnp.sqrt(jnp.where(usable, dist2, 1.0)), 0.0)
    out = outdoor.radiance(jnp.where(usable, toward, jnp.asarray([[[0.0, 0.0, 1.0]]])))
    sky = jnp.pi * jnp.einsum("iw,iwc->ic", jnp.where(valid[None, :], ff[:, index], 0.0), out)
    if not checked:
        return sky
    return eqx.error_if(
        sky, count > size, "a room has more window patches than `max_window_patches`"
    )


@eqx.filter_jit
def box_room(
    size: Float[Array, "3"],
    probe: Float[Array, "3"],
    *,
    albedo: Float[Array, "p 3"],
    emission: Float[Array, "p 3"],
    window: Bool[Array, " p"],
    outdoor: OutdoorEnvironment,
    lamp_centres: Float[Array, "l 3"] | None = None,
    lamp_radii: Float[Array, " l"] | None = None,
    lamp_radiance: Float[Array, "l 3"] | None = None,
    n_per_side: int = 12,
    receiver_samples: int = 2,
    max_window_patches: int | None = None,
    checked: bool = True,
) -> Room:
    """Solve the radiosity of a box room and return the `Room`.

    For every patch i: B_i = E_i + ρ_i (Σ_j F_ij B_j + H_i^ext), a linear system
    (I − diag ρ F) B = E + ρ H^ext solved per channel (`jnp.linalg.solve`). F is
    `form_factor_matrix`; the external irradiance H^ext, averaged over `receiver_samples`²
    points of each patch, is

    - lamps: Σ_l π L_l (r_l / d)² cos β (`sphere_irradiance`),
    - windows: Σ_{w ∈ windows} π F_iw L_out(ω_iw), ω_iw the direction from the point to the window
      patch's centre, L_out the outdoor radiance (sky + ground),
    - sun: E_sun max(n_i · s, 0) where the ray from the point towards the sun leaves through a
      window (a sun patch on the floor or wall).

    Window patches are forced to ρ = 0, E = 0 (light leaving through them is lost).

    **Arguments:**

    - `size`: (W, D, H), metres, shape `(3,)`. `probe`: position inside, shape `(3,)`.
    - `albedo`, `emission`: per patch, shape `(P, 3)`, P = 6 n² (keyword-only, as are the rest).
    - `window`: window mask, shape `(P,)`.
    - `outdoor`: the `OutdoorEnvironment` seen through windows.
    - `lamp_centres`, `lamp_radii`, `lamp_radiance`: optional spherical lamps.
    - `n_per_side`, `receiver_samples`: static discretisation.
    - `max_window_patches`: an upper bound on the number of window patches (static; default
      all P). The window term looks up the outdoors for every (patch, window patch) pair, so a
      tight bound saves most of its cost; a room with more window patches raises at run time.
    - `checked`: that run-time check (`eqx.error_if`). A caller whose bound holds by
      construction (`random_room`) passes False: a run-time check is a host callback, and JAX
      keeps no program with one in its persistent compilation cache.

    **Returns:** the `Room` with `radiosity` and `irradiance` filled in.
    """
    n = int(n_per_side)
    p = 6 * n * n
    for name, arr, shape in (
        ("albedo", albedo, (p, 3)),
        ("emission", emission, (p, 3)),
        ("window", window, (p,)),
    ):
        if arr.shape != shape:
            raise ValueError(
                f"`{name}` must have shape {shape} for n_per_side={n}, got {arr.shape}"
            )
    if max_window_patches is None:
        max_window_patches = p
    if isinstance(max_window_patches, bool) or not isinstance(max_window_patches, int):
        raise ValueError(
            f"`max_window_patches` must be an integer in [0, {p}], got {max_window_patches!r}"
        )
    if not 0 <= max_window_patches <= p:
        raise ValueError(
            f"`max_window_patches` must be an integer in [0, {p}], got {max_window_patches!r}"
        )
    if lamp_centres is None:
        lamp_centres, lamp_radii, lamp_radiance = jnp.zeros((0, 3)), jnp.zeros(0), jnp.zeros((0, 3))
    albedo = jnp.where(window[:, None], 0.0, albedo)
    emission = jnp.where(window[:, None], 0.0, emission)

    _, centres, normals, _ = box_patches(size, n)
    ff = form_factor_matrix(size, n, receiver_samples)
    points = receiver_points(size, n, receiver_samples)
    weights = jnp.asarray(gauss_weights(receiver_samples))
    normals_s = jnp.broadcast_to(normals[:, None, :], points.shape)

    lamps = sphere_irradiance(points, normals_s, lamp_centres, lamp_radii, lamp_radiance)
    sun = outdoor.sun
    patch, _ = exit_patch(size, n, points, jnp.broadcast_to(sun.direction, points.shape))
    on_normals = sun.irradiance_on(normals_s)
    sunlit = window[patch][..., None].astype(on_normals.dtype) * on_normals
    direct = jnp.einsum("s,psc->pc", weights, lamps + sunlit)
    external = direct + _window_irradiance(
        centres, ff, window, outdoor, max_window_patches, checked
    )

    rhs = emission + albedo * external
    system = jnp.eye(p)[None] - albedo.T[:, :, None] * ff[None]
    radiosity = jnp.linalg.solve(system, rhs.T[..., None])[..., 0].T
    irradiance = ff @ radiosity + external
    return Room(
        size,
        probe,
        albedo,
        emission,
        window,
        lamp_centres,
        lamp_radii,
        lamp_radiance,
        outdoor,
        radiosity,
        irradiance,
        n,
    )


# Tints of white light, linear Rec.709 at luminance 1: warm (≈ 2700 K) and cool (≈ 6500 K).
_WARM = np.array([1.28, 0.93, 0.62])
_COOL = np.array([0.97, 1.0, 1.06])


def _white(u: Array) -> Array:
    tint = (1.0 - u) * jnp.asarray(_WARM) + u * jnp.asarray(_COOL)
    return tint / (tint @ jnp.asarray(LUMA))


@eqx.filter_jit
def random_room(
    key: PRNGKeyArray,
    *,
    outdoor: OutdoorEnvironment | None = None,
    n_per_side: int = 12,
    max_panels: int = 4,
    max_lamps: int = 3,
    max_windows: int = 2,
    size_range: tuple[tuple[float, float], ...] = ((3.0, 10.0), (3.0, 10.0), (2.4, 4.0)),
    albedo_range: tuple[float, float] = (0.2, 0.85),
    wall_margin: float = 0.5,
    receiver_samples: int = 2,
) -> Room:
    """Sample a furnished-free room: box, surfaces, emitters, windows and probe position.

    - Size (W, D, H) uniform in `size_range` (metres). Each face's albedo is uniform in
      `albedo_range` times a ±8 % per-channel tint.
    - Ceiling panels (0…`max_panels`, 1–3 × 1–3 patches): luminance 1500–6000 cd/m², warm to cool
      white, stored radiance L_v / `LAMP_LUMINOUS_EFFICACY`. At least one panel or lamp is on.
    - Lamps (0…`max_lamps`): spheres of radius 5–15 cm emitting 400–2000 lm
      (L_v = Φ / (4π² r²)), at least 30 cm from walls and `r + 0.4` m from the probe.
    - Windows (0…`max_windows`) on random walls: 1–5 patches wide, from ~0.9 m to ~2.4 m high,
      opening onto `outdoor` (sampled by `random_outdoor_environment` if not given, from a
      key of its own: the room's every other draw is the same with or without `outdoor`).
    - The probe is uniform in the box shrunk by `wall_margin` on every side, at most 2 m high.

    Fixed maximum counts keep every shape static, so the function vmaps over keys.

    **Arguments:**

    - `key`: PRNG key.
    - the rest: static configuration (keyword-only); `outdoor` is a pytree.

    **Returns:** a solved `Room`. Deterministic per key.
    """
    n = int(n_per_side)
    keys = iter(jax.random.split(key, 24))
    lo = jnp.asarray([r[0] for r in size_range])
    hi = jnp.asarray([r[1] for r in size_range])
    size = jax.random.uniform(next(keys), (3,), minval=lo, maxval=hi)
    if outdoor is None:
        outdoor = random_outdoor_environment(jax.random.fold_in(key, _OUTDOOR_STREAM))

    probe_lo = jnp.full(3, wall_margin)
    probe_hi = jnp.minimum(size - wall_margin, jnp.asarray([jnp.inf, jnp.inf, 2.0]))
    probe = jax.random.uniform(next(keys), (3,), minval=probe_lo, maxval=probe_hi)

    face_albedo = jax.random.uniform(
        next(keys), (6, 1), minval=albedo_range[0], maxval=albedo_range[1]
    )
    tint = jax.random.uniform(next(keys), (6, 3), minval=0.92, maxval=1.08)
    albedo = jnp.repeat(jnp.clip(face_albedo * tint, 0.0, 0.95), n * n, axis=0)

    # Counts: at least one emitter overall.
    n_panels = jax.random.randint(next(keys), (), 0, max_panels + 1)
    n_lamps = jax.random.randint(next(keys), (), 0, max_lamps + 1)
    n_panels = jnp.where((n_panels + n_lamps == 0) & (max_panels > 0), 1, n_panels)
    n_lamps = jnp.where((n_panels + n_lamps == 0), 1, n_lamps)

    ij = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    ij = jnp.asarray(ij)
    emission = jnp.zeros((6 * n * n, 3))
    k_c, k_h, k_l, k_t = jax.random.split(next(keys), 4)
    centre = jax.random.randint(k_c, (max_panels, 2), 1, max(n - 1, 2))
    half = jax.random.randint(k_h, (max_panels, 2), 0, 2)
    lum = jax.random.uniform(k_l, (max_panels,), minval=1500.0, maxval=6000.0)
    colour = jax.vmap(_white)(jax.random.uniform(k_t, (max_panels,)))
    on = jnp.arange(max_panels) < n_panels
    inside = jnp.all(jnp.abs(ij[None] - centre[:, None]) <= half[:, None], axis=-1) & on[:, None]
    panel_radiance = (lum / LAMP_LUMINOUS_EFFICACY)[:, None] * colour
    # Overlapping panels: take the brightest (max), not the sum.
    ceiling = jnp.max(jnp.where(inside[..., None], panel_radiance[:, None], 0.0), axis=0)
    emission = emission.at[n * n : 2 * n * n].set(jnp.pi * ceiling)

    k_r, k_f, k_p, k_t2 = jax.random.split(next(keys), 4)
    radii = jax.random.uniform(k_r, (max_lamps,), minval=0.05, maxval=0.15)
    flux = jax.random.uniform(k_f, (max_lamps,), minval=400.0, maxval=2000.0)
    # Eight candidate positions per lamp; keep the first far enough from the probe.
    margin = radii[:, None, None] + 0.3
    z_top = size[2] - radii - 0.1
    cand = jax.random.uniform(k_p, (max_lamps, 8, 3))
    cand_lo = jnp.concatenate(
        [margin[..., :1], margin[..., :1], jnp.full_like(margin[..., :1], 0.5)], -1
    )
    cand_hi = jnp.concatenate(
        [
            size[0] - margin[..., :1],
            size[1] - margin[..., :1],
            z_top[:, None, None] + 0 * margin[..., :1],
        ],
        -1,
    )
    cand = cand_lo + cand * (cand_hi - cand_lo)
    far = jnp.linalg.norm(cand - probe[None, None], axis=-1) > radii[:, None] + 0.4
    first = jnp.argmax(far, axis=-1)
    centres = jnp.take_along_axis(cand, first[:, None, None], axis=1)[:, 0]
    lamp_on = (jnp.arange(max_lamps) < n_lamps) & jnp.any(far, axis=-1)
    lamp_lum = flux / (4.0 * jnp.pi**2 * radii**2)
    lamp_colour = jax.vmap(_white)(jax.random.uniform(k_t2, (max_lamps,)))
    lamp_radiance = jnp.where(
        lamp_on[:, None], (lamp_lum / LAMP_LUMINOUS_EFFICACY)[:, None] * lamp_colour, 0.0
    )

    k_n, k_w, k_c2, k_h2 = jax.random.split(next(keys), 4)
    n_windows = jax.random.randint(k_n, (), 0, max_windows + 1)
    wall = jax.random.randint(k_w, (max_windows,), 2, 6)
    col = jax.random.randint(k_c2, (max_windows,), 1, max(n - 1, 2))
    half_w = jax.random.randint(k_h2, (max_windows,), 0, 3)
    rows = jnp.asarray((np.arange(n) + 0.5) / n) * size[2]
    row_ok = (rows > 0.9) & (rows < jnp.minimum(2.4, size[2] - 0.3))
    win_on = jnp.arange(max_windows) < n_windows
    in_window = (
        (jnp.abs(ij[None, :, 0] - col[:, None]) <= half_w[:, None]) & row_ok[ij[:, 1]][None]
    ) & win_on[:, None]
    faces = jnp.repeat(jnp.arange(6), n * n)
    per_window = jnp.tile(in_window, (1, 6)) & (faces[None] == wall[:, None])
    window = jnp.any(per_window, axis=0)

    return box_room(
        size,
        probe,
        albedo=albedo,
        emission=emission,
        window=window,
        outdoor=outdoor,
        lamp_centres=centres,
        lamp_radii=radii,
        lamp_radiance=lamp_radiance,
        n_per_side=n,
        receiver_samples=receiver_samples,
        # Each window spans at most 5 columns and the n rows of one wall: the bound holds by
        # construction, so the program carries no run-time check of it.
        max_window_patches=min(max_windows * min(5, n) * n, 4 * n * n),
        checked=False,
    )


def uniform_albedo(n_per_side: int, albedo: Float[ArrayLike, ""] | Float[ArrayLike, "3"]) -> Array:
    """Per-patch albedo `(6 n², 3)` for one albedo (scalar or RGB) on every face."""
    a = jnp.broadcast_to(jnp.asarray(albedo, dtype=float), (3,))
    return jnp.broadcast_to(a, (6 * n_per_side**2, 3))
