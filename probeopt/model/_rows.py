"""Environment batches as rows of scalar radiance: luminance, or one row per RGB channel.

Measurement, reconstruction and both losses are linear in L per channel, so the losses run on
scalar "rows": one per environment (its luminance) or three (its R, G and B channels). A row
also carries its analytic sun and a weight (0 for the padding that makes the row count divisible
by the number of devices). The sky is stored node-major, (n, r): cell integrals are segment sums
over the nodes (`CellAssignment.integrate`), which read a node's r values contiguously.
"""

from typing import Literal

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ..lighting import EnvironmentBatch
from ..lighting.images import LUMA

Channels = Literal["luminance", "rgb"]
CHANNELS = ("luminance", "rgb")


class Rows(eqx.Module):
    """r scalar environments on a grid of n directions.

    - `nodes`: (n, r) sky radiance L(ω_j) (no sun disk), node-major, W·sr⁻¹·m⁻².
    - `sun_direction`: (r, 3) ENU unit vectors towards the sun.
    - `sun_irradiance`: (r,) the sun's normal irradiance E, W·m⁻² (0 for no sun).
    - `weight`: (r,) 1 for a real row, 0 for padding.
    """

    nodes: Float[Array, "n r"]
    sun_direction: Float[Array, "r 3"]
    sun_irradiance: Float[Array, " r"]
    weight: Float[Array, " r"]

    @property
    def size(self) -> int:
        return self.nodes.shape[1]


def check_channels(channels: str) -> None:
    if channels not in CHANNELS:
        raise ValueError(f"`channels` must be one of {CHANNELS}, got {channels!r}")


def as_rows(
    envs: EnvironmentBatch,
    channels: Channels,
    *,
    pad_to: int = 1,
    real: Int[Array, ""] | None = None,
) -> Rows:
    """Rows of `envs`: b luminance rows, or 3b channel rows ordered (env, channel); then zero
    rows of weight 0 up to a multiple of `pad_to`. With `real` (a traced count), only the
    first `real` environments are real: the rows of the others weigh 0 (`pad_environments`)."""
    check_channels(channels)
    radiance = jnp.asarray(envs.radiance)
    sun_d = jnp.asarray(envs.sun_direction)
    sun_e = jnp.asarray(envs.sun_irradiance)
    b, n, _ = radiance.shape
    if channels == "luminance":
        luma = jnp.asarray(LUMA, radiance.dtype)
        nodes = (radiance @ luma).T
        sun_e = sun_e @ luma.astype(sun_e.dtype)
    else:
        nodes = jnp.moveaxis(radiance, 1, 0).reshape(n, 3 * b)
        sun_e = sun_e.reshape(3 * b)
        sun_d = jnp.repeat(sun_d, 3, axis=0)
    r = nodes.shape[1]
    weight = jnp.ones(r, nodes.dtype)
    if real is not None:
        weight = (jnp.arange(b, dtype=jnp.asarray(real).dtype) < real).astype(nodes.dtype)
        weight = weight if channels == "luminance" else jnp.repeat(weight, 3)
    pad = (-r) % pad_to
    if pad:
        up = jnp.zeros((pad, 3), sun_d.dtype).at[:, 2].set(1.0)
        nodes = jnp.concatenate([nodes, jnp.zeros((n, pad), nodes.dtype)], axis=1)
        sun_d = jnp.concatenate([sun_d, up])
        sun_e = jnp.concatenate([sun_e, jnp.zeros(pad, sun_e.dtype)])
        weight = jnp.concatenate([weight, jnp.zeros(pad, weight.dtype)])
    return Rows(nodes, sun_d, sun_e, weight)


def pad_environments(envs: EnvironmentBatch, b: int) -> EnvironmentBatch:
    """`envs` followed by dark environments (no sky, no sun, the sun "up") up to `b` of them:
    one batch shape for splits of different sizes, so a loss prepared on any of them compiles
    once. Pass the real count to `as_rows` (`real`), which weighs the padding 0."""
    pad = b - envs.size
    if pad < 0:
        raise ValueError(f"cannot pad {envs.size} environments down to {b}")
    if pad == 0:
        return envs
    _, n, _ = envs.radiance.shape
    radiance = jnp.asarray(envs.radiance)
    up = jnp.zeros((pad, 3), envs.sun_direction.dtype).at[:, 2].set(1.0)
    return EnvironmentBatch(
        jnp.concatenate([radiance, jnp.zeros((pad, n, 3), radiance.dtype)]),
        jnp.concatenate([jnp.asarray(envs.sun_direction), up]),
        jnp.concatenate(
            [jnp.asarray(envs.sun_irradiance), jnp.zeros((pad, 3), envs.sun_irradiance.dtype)]
        ),
    )


def row_mean(per_row: Float[Array, " r"], rows: Rows) -> Float[Array, ""]:
    """The mean of a per-row quantity over the real (unpadded) rows."""
    w = rows.weight.astype(per_row.dtype)  # float32 training rows may score in float64
    # Padding rows may hold anything (a 0/0 guarded to 0): where, not multiply, keeps NaN out.
    return jnp.sum(jnp.where(w > 0, per_row, 0.0) * w) / jnp.sum(w)


def unrow(
    per_row: Float[Array, " r *rest"], b: int, channels: Channels
) -> Float[Array, "b *rest 3"]:
    """Undo `as_rows` for an RGB per-row quantity: (3b, *rest) → (b, *rest, 3)."""
    x = per_row[: 3 * b].reshape(b, 3, *per_row.shape[1:])
    return jnp.moveaxis(x, 1, -1)
