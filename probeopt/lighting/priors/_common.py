"""Small pieces shared by the concrete priors: grid and count checks, per-sample keys, sampling
in chunks, the yaw rotation and the JSON key check."""

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Int, Key, PRNGKeyArray

from ...sphere import SphereGrid


def check_count(n: object) -> int:
    """`n` as a positive Python int (the number of environments to draw)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"`n` must be a positive integer, got {n!r}")
    return n


def check_grid(grid: object) -> SphereGrid:
    if not isinstance(grid, SphereGrid):
        raise ValueError(f"`grid` must be a probeopt.sphere.SphereGrid, got {type(grid).__name__}")
    return grid


def sample_keys(key: PRNGKeyArray, n: int, start: Int[ArrayLike, ""] = 0) -> Key[Array, " n"]:
    """Key i = fold_in(key, i) for i = start … start + n − 1: sample i depends on (key, i) only,
    so the first m samples of a draw of n are the draw of m (a larger batch extends a smaller
    one), and a draw can be made in chunks (`start` may be traced)."""
    return jax.vmap(lambda i: jax.random.fold_in(key, i))(start + jnp.arange(n))


#: Environments per compiled sampling call (`sample_in_chunks`).
SAMPLE_CHUNK = 64


def sample_in_chunks(draw: Callable[[Int[Array, ""]], Any], n: int) -> Any:
    """`n` samples as `draw(start)` for start = 0, `SAMPLE_CHUNK`, … (each call draws the
    `SAMPLE_CHUNK` samples from `start` on, `sample_keys(key, SAMPLE_CHUNK, start)`), joined and
    cut to `n`. `start` is an array (traced in a compiled `draw`), so one compilation serves
    every `n`; as sample i depends on (key, i) only, the samples are those of one draw of n."""
    parts = [draw(start) for start in jnp.arange(0, n, SAMPLE_CHUNK)]
    return jax.tree.map(lambda *a: jnp.concatenate(a)[:n], *parts)


def yaw_matrix(delta_rad: jax.Array) -> jax.Array:
    """R = [[cos δ, sin δ, 0], [−sin δ, cos δ, 0], [0, 0, 1]] in ENU: a turn about Up that adds
    δ to the azimuth (clockwise from North), as `EnvMap.rotate_yaw`."""
    c, s = jnp.cos(delta_rad), jnp.sin(delta_rad)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack(
        [jnp.stack([c, s, zero]), jnp.stack([-s, c, zero]), jnp.stack([zero, zero, one])]
    )


def check_keys(kind: str, obj: dict, known: set[str]) -> None:
    """Refuse keys that `describe()` never writes (typos in a hand-written prior)."""
    unknown = sorted(set(obj) - known - {"kind"})
    if unknown:
        raise ValueError(
            f"unknown keys {unknown} for a {kind!r} prior; known keys are {sorted(known)}"
        )
