"""The sky at a site and instant: the NREL SPA sun (`probeopt.solar`) fed to the outdoor
model, as an `OutdoorEnvironment` or an `EnvMap` with the sun disk painted in."""

import jax
from jaxtyping import ArrayLike, Float, PRNGKeyArray

from .._checks import check_int
from ..images import EnvMap
from ._outdoor import OutdoorEnvironment, outdoor_environment


def sky_environment(
    latitude: float,
    longitude: float,
    time: object,
    *,
    turbidity: Float[ArrayLike, ""] = 3.0,
    ground_albedo: Float[ArrayLike, ""] = 0.2,
    cloud_cover: Float[ArrayLike, ""] = 0.0,
    key: PRNGKeyArray | None = None,
) -> OutdoorEnvironment:
    """The outdoor environment at a site and instant: the sun from `probeopt.solar.sun_position`
    (NREL SPA, apparent direction), then `outdoor_environment`.

    **Arguments:**

    - `latitude`, `longitude`: degrees, North and East positive.
    - `time`: one UTC instant (ISO-8601 with Z or an offset, an aware datetime, datetime64).
    - `turbidity`, `ground_albedo`, `cloud_cover`: as `outdoor_environment` (keyword-only).
    - `key`: PRNG key of the cloud field (None: `jax.random.key(0)`).

    **Returns:** an `OutdoorEnvironment` (a sun below the horizon has zero irradiance and the
    sky fades out over civil twilight).
    """
    from ...solar import sun_position

    position = sun_position(time, latitude, longitude)
    direction = position.direction
    if direction.shape != (3,):
        raise ValueError(
            f"`time` must be a single instant, got an array of shape {direction.shape[:-1]}"
        )
    return outdoor_environment(
        direction,
        turbidity=turbidity,
        ground_albedo=ground_albedo,
        cloud_cover=cloud_cover,
        key=jax.random.key(0) if key is None else key,
    )


def sky_envmap(
    latitude: float,
    longitude: float,
    time: object,
    *,
    turbidity: Float[ArrayLike, ""] = 3.0,
    ground_albedo: Float[ArrayLike, ""] = 0.2,
    cloud_cover: Float[ArrayLike, ""] = 0.0,
    key: PRNGKeyArray | None = None,
    height: int = 256,
    include_sun_disk: bool = True,
) -> EnvMap:
    """`sky_environment(...)` rasterised to an `EnvMap` of `height` rows, with the sun disk
    painted so that its pixels integrate to the sun's normal irradiance (W/m²)."""
    env = sky_environment(
        latitude,
        longitude,
        time,
        turbidity=turbidity,
        ground_albedo=ground_albedo,
        cloud_cover=cloud_cover,
        key=key,
    )
    return env.to_envmap(check_int("height", height, 1), include_sun_disk=include_sun_disk)
