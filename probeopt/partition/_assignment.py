"""Which cell a direction falls in: hard (the Voronoi cell) and soft (a softmax relaxation).

`nearest_cell` is the one place the library computes "the cell of ω", argmax_i ω·d_i: every
package that needs it (model, prt, render, ...) calls it, so they agree on every tie.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ._checks import as_grid


def nearest_cell(
    directions: Float[ArrayLike, "*batch 3"], generators: Float[ArrayLike, "k 3"]
) -> Int[ArrayLike, "*batch"]:
    """The Voronoi cell of each direction: i(ω) = argmax_i ω·d_i, the nearest generator d_i
    (on the unit sphere the largest dot product is the smallest angle). Ties, on cell
    boundaries, go to the lowest index i.

    NumPy in, NumPy out: with two NumPy arrays the dot products are one `np.matmul` over the
    batch (a stacked product for ndim > 2), otherwise one `jnp.matmul` (traceable under jit
    and vmap). No shape checks, so it is cheap inside loops: see `hard_assignment` for the
    checked entry point.

    **Arguments:**

    - `directions`: (..., 3) unit directions ω, ENU frame.
    - `generators`: (k, 3) unit generator directions d_i, ENU frame.

    **Returns:** (...) integer cell indices in [0, k).
    """
    if isinstance(directions, np.ndarray) and isinstance(generators, np.ndarray):
        return np.argmax(np.matmul(directions, generators.T), axis=-1)
    return jnp.argmax(jnp.matmul(directions, jnp.asarray(generators).T), axis=-1)


def _logits(directions: ArrayLike, grid_directions: ArrayLike) -> Array:
    d = as_grid("directions", directions)
    w = as_grid("grid_directions", grid_directions)
    return w @ d.T


@eqx.filter_jit
def hard_assignment(
    directions: Float[ArrayLike, "k 3"], grid_directions: Float[ArrayLike, "n 3"]
) -> Int[Array, " n"]:
    """The cell of each grid direction: argmax_i ω · d_i, the nearest generator.

    This is exactly the Voronoi cell P_i (ties, on cell boundaries, go to the lowest index).

    **Arguments:**

    - `directions`: (k, 3) unit generator directions d_i, ENU frame.
    - `grid_directions`: (n, 3) unit directions ω, ENU frame.

    **Returns:** (n,) cell indices in [0, k).
    """
    d = as_grid("directions", directions)
    return nearest_cell(as_grid("grid_directions", grid_directions), d)


@eqx.filter_jit
def soft_assignment(
    directions: Float[ArrayLike, "k 3"],
    grid_directions: Float[ArrayLike, "n 3"],
    temperature: float | Float[ArrayLike, ""],
) -> Float[Array, "n k"]:
    """A differentiable relaxation of `hard_assignment`: softmax_i((ω · d_i) / τ).

    The temperature τ is in units of the dot product (a cosine): two generators whose dot
    products with ω differ by τ get weights in the ratio e. Near a cell boundary at angle θ from
    the generators, moving by δ changes the dot-product gap by about 2 sin(θ) δ, so the soft
    boundary is about τ / (2 sin θ) radians wide. As τ → 0 the rows tend to the one-hot
    `hard_assignment`. Each row sums to 1.

    **Arguments:**

    - `directions`: (k, 3) unit generator directions d_i, ENU frame.
    - `grid_directions`: (n, 3) unit directions ω, ENU frame.
    - `temperature`: τ > 0, a scalar.

    **Returns:** (n, k) weights.
    """
    if isinstance(temperature, int | float) and not temperature > 0:
        raise ValueError(f"`temperature` must be > 0, got {temperature!r}")
    tau = jnp.asarray(temperature)
    if tau.shape != ():
        raise ValueError(f"`temperature` must be a scalar, got shape {tuple(tau.shape)}")
    tau = eqx.error_if(tau, tau <= 0, "`temperature` must be > 0")
    return jax.nn.softmax(_logits(directions, grid_directions) / tau, axis=1)
