"""The outdoor environment: Preetham sky, optional clouds, an analytic sun and a consistently lit
ground, evaluable on any direction grid and rasterisable to an EnvMap."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

from ...sphere import check_directions, equirect_directions, equirect_solid_angles
from .._checks import check_number, check_range
from ..images import LUMA, EnvMap
from ._clouds import CloudLayer, cloud_zenith_radiance, overcast_radiance, random_clouds
from ._ground import ground_radiance, horizontal_irradiance, upper_hemisphere_grid
from ._sky import TURBIDITY_RANGE, check_turbidity, preetham_sky, sun_unit_vector
from ._sun import AnalyticSun, analytic_sun, sun_disk_radiance


class OutdoorEnvironment(eqx.Module):
    """Sky (+ clouds) above the horizon, Lambertian ground below, and the sun kept analytic.

    L(ω) = (1 − c(ω)) L_Preetham(ω) + c(ω) L_overcast(ω) for ω_z > 0 and L = a E_h / π for
    ω_z < 0, where c is the cloud density and E_h the total horizontal irradiance (sun + sky).
    The sun's disk is *not* in `radiance`: it is `sun` (an `AnalyticSun`), which models and
    renderers integrate exactly; `to_envmap` can paint it.

    **Fields:**

    - `sun_direction`: unit direction to the sun, shape `(3,)`, ENU.
    - `turbidity`: T, scalar.
    - `ground_albedo`: a per channel, shape `(3,)`.
    - `sun`: the `AnalyticSun` (cloud-attenuated).
    - `clouds`: the `CloudLayer`, or None for a sky known to be clear when traced (built with
      `cloud_cover` the number 0): then no cloud field is evaluated at all.
    - `cloud_radiance`: zenith radiance of the clouds, W·sr⁻¹·m⁻².
    - `e_horizontal`: E_h, shape `(3,)`, W/m², the ground's irradiance.
    """

    sun_direction: Float[Array, "3"]
    turbidity: Float[Array, ""]
    ground_albedo: Float[Array, "3"]
    sun: AnalyticSun
    clouds: CloudLayer | None
    cloud_radiance: Float[Array, ""]
    e_horizontal: Float[Array, "3"]

    def sky_radiance(self, directions: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
        """Sky radiance (clear sky blended with clouds), zero at and below the horizon.

        Shape `(*b, 3)` in, `(*b, 3)` out, W·sr⁻¹·m⁻² per channel."""
        # T was checked when the environment was built (or drawn in range by a sampler).
        clear = preetham_sky(directions, self.sun_direction, self.turbidity, checked=False)
        if self.clouds is None:
            return clear
        c = self.clouds.density(directions)[..., None]
        return (1.0 - c) * clear + c * overcast_radiance(directions, self.cloud_radiance)

    def radiance(self, directions: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
        """Sky above and ground below the horizon, without the sun disk.

        **Arguments:** `directions`, unit ENU vectors of shape `(*b, 3)`.

        **Returns:** radiance, shape `(*b, 3)`, W·sr⁻¹·m⁻², linear Rec.709.
        """
        check_directions("directions", directions)
        return self.sky_radiance(directions) + ground_radiance(
            directions, self.ground_albedo, self.e_horizontal
        )

    def to_envmap(self, height: int, *, include_sun_disk: bool = True) -> EnvMap:
        """Rasterise to an equirect `EnvMap` of `height` rows (width 2·height), float32.

        Pixels are point samples of `radiance` at the pixel centres. With `include_sun_disk`, the
        sun is painted by `sun_disk_radiance` with the pixel solid angles and a blur radius of
        one pixel (π / height), so Σ_pixels L_sun ΔΩ = E_sun exactly and the brightest pixel is
        the one nearest the sun.
        """
        return EnvMap(rasterise_environment(self, height, include_sun_disk))


@eqx.filter_jit
def rasterise_environment(env, height: int, include_sun_disk: bool) -> Float[Array, "h w 3"]:
    """Equirect image of `env.radiance` (+ the sun disk) for `to_envmap`, one XLA program."""
    directions = equirect_directions(height)
    image = env.radiance(directions)
    if include_sun_disk:
        image = image + sun_disk_radiance(
            directions,
            env.sun,
            solid_angles=equirect_solid_angles(height),
            min_radius_rad=float(np.pi / height),
        )
    return image.astype(jnp.float32)


@eqx.filter_jit
def outdoor_environment(
    sun_direction: Float[Array, "3"],
    *,
    turbidity: Float[ArrayLike, ""] = 3.0,
    ground_albedo: Float[ArrayLike, ""] | Float[ArrayLike, "3"] = 0.2,
    cloud_cover: Float[ArrayLike, ""] = 0.0,
    key: PRNGKeyArray | None = None,
    quadrature: tuple[int, int] = (32, 64),
    checked: bool = True,
) -> OutdoorEnvironment:
    """Build the outdoor environment for a sun direction.

    1. Clear sky: `preetham_sky`; clear sun: `analytic_sun` (ESRA beam, Kasten–Young air mass).
    2. Clouds of cover N from `key` (`random_clouds`): the sun is attenuated by the cloud along
       its line, E_sun ← (1 − c(s)) E_sun, and the sky blends to a CIE overcast sky of zenith
       radiance `cloud_zenith_radiance(N, G_clear)`.
    3. Ground: E_h = E_sun max(s_z, 0) + ∫_{z>0} L_sky cos θ dω (Gauss–Legendre × midpoint grid
       of `quadrature` = (n_elevation, n_azimuth) nodes), L_g = a E_h / π.

    **Arguments:**

    - `sun_direction`: direction to the sun, shape `(3,)`, ENU (normalised here); e.g.
      `probeopt.solar.sun_position(...).direction`.
    - `turbidity`: T ∈ [1.7, 10] (keyword-only, as are the rest).
    - `ground_albedo`: a ∈ [0, 1], scalar or RGB `(3,)`.
    - `cloud_cover`: N ∈ [0, 1]; N > 0 needs `key`.
    - `key`: PRNG key for the cloud field.
    - `quadrature`: static node counts of the horizontal-irradiance quadrature.
    - `checked`: check T, a and N at run time when they are traced (`eqx.error_if`; concrete
      values are checked when traced either way). A sampler whose draws lie in range by
      construction passes False: a run-time check is a host callback, and JAX keeps no
      program with one in its persistent compilation cache.

    **Returns:** an `OutdoorEnvironment`.
    """
    if sun_direction.shape != (3,):
        raise ValueError(f"`sun_direction` must have shape (3,), got {tuple(sun_direction.shape)}")
    albedo = jnp.asarray(ground_albedo, dtype=float)
    if albedo.shape not in ((), (3,)):
        raise ValueError(f"`ground_albedo` must be a scalar or shape (3,), got {albedo.shape}")
    albedo = jnp.broadcast_to(albedo, (3,))
    if checked:
        albedo = eqx.error_if(
            albedo, (albedo < 0) | (albedo > 1), "`ground_albedo` must be in [0, 1]"
        )
    # A cover given as the number 0 is clear at trace time: no cloud field (its density would
    # be exactly 0 everywhere, at the cost of 48 plane waves per direction).
    clear = isinstance(cloud_cover, int | float) and cloud_cover == 0
    if key is None and not clear:
        raise ValueError(f"`cloud_cover` = {cloud_cover!r} needs a `key` for the cloud field")
    cover = jnp.asarray(cloud_cover, dtype=float)
    if checked:
        cover = eqx.error_if(cover, (cover < 0) | (cover > 1), "`cloud_cover` must be in [0, 1]")
    t = check_turbidity(turbidity, checked=checked)
    s = sun_unit_vector(sun_direction)

    grid = upper_hemisphere_grid(*quadrature)
    clear_sun = analytic_sun(s, t, checked=False)  # T is checked above
    clear_sky = preetham_sky(grid.directions, s, t, checked=False)
    clear_global = (horizontal_irradiance(clear_sky, grid) + clear_sun.horizontal_irradiance()) @ (
        jnp.asarray(LUMA)
    )
    clouds = None if clear else random_clouds(key, cover)
    cloud_radiance = cloud_zenith_radiance(cover, clear_global)
    sun = clear_sun if clear else AnalyticSun(s, clear_sun.irradiance * (1.0 - clouds.density(s)))
    env = OutdoorEnvironment(s, t, albedo, sun, clouds, cloud_radiance, jnp.zeros(3))
    e_h = horizontal_irradiance(env.sky_radiance(grid.directions), grid)
    return eqx.tree_at(lambda e: e.e_horizontal, env, e_h + sun.horizontal_irradiance())


@eqx.filter_jit
def random_outdoor_environment(
    key: PRNGKeyArray,
    *,
    turbidity_range: tuple[float, float] = (2.0, 6.0),
    ground_albedo_range: tuple[float, float] = (0.1, 0.35),
    max_cloud_cover: float = 0.6,
    min_sun_elevation_deg: float = 5.0,
) -> OutdoorEnvironment:
    """Sample an outdoor environment: a random daytime sun, turbidity, ground and clouds.

    The sun's azimuth is uniform and sin(elevation) uniform on [sin e_min, 1] (the sky dome's
    area above e_min), T and a are uniform on their ranges (a slightly tinted: ±5 % per
    channel), and the cloud cover uniform on [0, `max_cloud_cover`]. Deterministic per key.

    **Arguments:**

    - `key`: PRNG key.
    - `turbidity_range`, `ground_albedo_range`, `max_cloud_cover`, `min_sun_elevation_deg`:
      static ranges (keyword-only).

    **Returns:** an `OutdoorEnvironment`.
    """
    # The ranges are checked here, on the host, so every draw lies in range by construction
    # and the program needs no run-time check (`outdoor_environment`'s `checked`).
    check_range("turbidity_range", turbidity_range, *TURBIDITY_RANGE)
    check_range("ground_albedo_range", ground_albedo_range, 0.0, 1.0)
    check_number("max_cloud_cover", max_cloud_cover, 0.0, 1.0)
    check_number("min_sun_elevation_deg", min_sun_elevation_deg, 0.0, 89.0)
    k_az, k_el, k_t, k_a, k_tint, k_cover, k_clouds = jax.random.split(key, 7)
    az = jax.random.uniform(k_az, (), minval=-jnp.pi, maxval=jnp.pi)
    sin_el = jax.random.uniform(k_el, (), minval=np.sin(np.deg2rad(min_sun_elevation_deg)))
    cos_el = jnp.sqrt(1.0 - sin_el**2)
    s = jnp.stack([jnp.sin(az) * cos_el, jnp.cos(az) * cos_el, sin_el])
    t = jax.random.uniform(k_t, (), minval=turbidity_range[0], maxval=turbidity_range[1])
    a = jax.random.uniform(k_a, (), minval=ground_albedo_range[0], maxval=ground_albedo_range[1])
    a = jnp.clip(a * jax.random.uniform(k_tint, (3,), minval=0.95, maxval=1.05), 0.0, 1.0)
    cover = jax.random.uniform(k_cover, (), maxval=max_cloud_cover)
    return outdoor_environment(
        s, turbidity=t, ground_albedo=a, cloud_cover=cover, key=k_clouds, checked=False
    )
