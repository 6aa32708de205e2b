"""Trace-time shape checks shared by the partition functions."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from ._topology import CellIndex, Topology


def as_directions(name: str, x: ArrayLike, topology: Topology | CellIndex) -> Array:
    """``x`` as a floating array of shape (topology.k, 3), or a ValueError naming ``name``."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(float)
    if x.shape != (topology.k, 3):
        raise ValueError(
            f"`{name}` must have shape (k, 3) = ({topology.k}, 3) to match the topology, "
            f"got {tuple(x.shape)}"
        )
    return x


def as_grid(name: str, x: ArrayLike) -> Array:
    """``x`` as a floating array of shape (n, 3), or a ValueError naming ``name``."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"`{name}` must have shape (n, 3), got {tuple(x.shape)}")
    return x
