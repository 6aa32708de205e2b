"""Pictures of a prior's samples: `EnvMap`s with the analytic sun painted in (for previews,
galleries and the CLI)."""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

from ...partition import nearest_cell
from ...sphere import SphereGrid, equirect_directions, equirect_grid, equirect_solid_angles
from .._checks import check_int
from ..images import EnvMap
from ..outdoor import AnalyticSun, sun_disk_radiance
from ._common import check_count
from ._prior import AbstractPrior, EnvironmentBatch, Split


@eqx.filter_jit
def _nearest_nodes(height: int, nodes: Float[Array, "m 3"]) -> Array:
    return jax.lax.map(lambda row: nearest_cell(row, nodes), equirect_directions(height))


def sample_envmap(
    batch: EnvironmentBatch,
    i: int,
    *,
    height: int,
    grid: SphereGrid | None = None,
    include_sun_disk: bool = True,
) -> EnvMap:
    """Environment `i` of `batch` as an equirect `EnvMap` of `height` rows.

    Without `grid` the batch must have been sampled on `probeopt.sphere.equirect_grid(height)`
    (its n = 2·height² values are the pixels). With `grid` (the grid it was sampled on) each
    pixel takes the value of its nearest node. With `include_sun_disk` the analytic sun is
    painted by `sun_disk_radiance` with a one-pixel blur (π/height), so the pixels' integral of
    the disk equals the sun's normal irradiance.

    **Arguments:**

    - `batch`: an `EnvironmentBatch` (radiance `(b, n, 3)`).
    - `i`: which environment, 0 <= i < b.
    - `height`: rows of the image (width 2·height), keyword-only like the rest.
    - `grid`: the `SphereGrid` of the batch, or None for an equirect grid of `height`.
    - `include_sun_disk`: paint the sun.

    **Returns:** an `EnvMap` (float32, W·sr⁻¹·m⁻² where the prior is physical).
    """
    height = check_int("height", height, 1)
    if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < batch.size:
        raise ValueError(f"`i` must be an index into the batch of {batch.size}, got {i!r}")
    values = batch.radiance[i]
    if grid is None:
        if values.shape[0] != 2 * height * height:
            raise ValueError(
                f"the batch has {values.shape[0]} directions, not the 2·height² = "
                f"{2 * height * height} of equirect_grid({height}); pass the `grid` it was "
                "sampled on"
            )
        image = values.reshape(height, 2 * height, 3)
    else:
        if grid.size != values.shape[0]:
            raise ValueError(
                f"`grid` has {grid.size} nodes but the batch has {values.shape[0]} directions"
            )
        image = values[_nearest_nodes(height, grid.directions)]
    if include_sun_disk:
        sun = AnalyticSun(batch.sun_direction[i], batch.sun_irradiance[i])
        image = image + sun_disk_radiance(
            equirect_directions(height),
            sun,
            solid_angles=equirect_solid_angles(height),
            min_radius_rad=float(jnp.pi / height),
        )
    return EnvMap(jnp.maximum(image, 0.0))


def prior_envmaps(
    prior: AbstractPrior,
    key: PRNGKeyArray,
    n: int,
    *,
    height: int = 64,
    split: Split = "train",
    include_sun_disk: bool = True,
) -> list[EnvMap]:
    """`n` samples of `prior` (from `key`, `split`) as `EnvMap`s of `height` rows, sampled
    directly at the pixel centres (`equirect_grid(height)`) with the sun painted in."""
    n = check_count(n)
    height = check_int("height", height, 1)
    batch = prior.sample(key, n, equirect_grid(height), split=split)
    return [
        sample_envmap(batch, i, height=height, include_sun_disk=include_sun_disk) for i in range(n)
    ]
