"""Lighting priors: distributions of environments that a design is optimized for."""

import abc
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

from ...sphere import SphereGrid

Split = Literal["train", "test"]

# The train and test streams of every prior come from disjoint sub-keys of the user's key, so a
# held-out evaluation never sees a training sample.
_SPLIT_FOLD = {"train": 0, "test": 1}


def split_key(key: PRNGKeyArray, split: Split) -> PRNGKeyArray:
    """The sub-key of ``key`` that a prior uses for ``split`` ("train" or "test")."""
    if split not in _SPLIT_FOLD:
        raise ValueError(f"`split` must be 'train' or 'test', got {split!r}")
    return jax.random.fold_in(key, _SPLIT_FOLD[split])


class EnvironmentBatch(eqx.Module):
    """A batch of b environments sampled onto a sphere grid of n directions.

    The radiance L(ω) on the grid excludes the sun disk; the sun is carried analytically, as a
    direction and a normal irradiance, so that the model and renderer integrate it exactly
    instead of aliasing a 0.53° disk on the grid. Environments without a sun have zero sun
    irradiance.

    **Fields:**

    - `radiance`: `(b, n, 3)` linear Rec.709 RGB radiance, W·sr⁻¹·m⁻² per channel, at
      `grid.directions`.
    - `sun_direction`: `(b, 3)` ENU unit vectors towards the sun.
    - `sun_irradiance`: `(b, 3)` RGB normal irradiance of the sun disk, W·m⁻², i.e. the integral
      of the disk's radiance over its solid angle (zero when there is no sun).
    """

    radiance: Float[Array, "b n 3"]
    sun_direction: Float[Array, "b 3"]
    sun_irradiance: Float[Array, "b 3"]

    def __check_init__(self):
        b, _, c = self.radiance.shape
        if c != 3 or self.sun_direction.shape != (b, 3) or self.sun_irradiance.shape != (b, 3):
            raise ValueError(
                "EnvironmentBatch needs radiance (b, n, 3), sun_direction (b, 3) and "
                f"sun_irradiance (b, 3), got {self.radiance.shape}, "
                f"{self.sun_direction.shape}, {self.sun_irradiance.shape}"
            )

    @property
    def size(self) -> int:
        """The number of environments b."""
        return self.radiance.shape[0]

    @classmethod
    def without_sun(cls, radiance: Float[Array, "b n 3"]) -> "EnvironmentBatch":
        """A batch of environments that have no analytic sun."""
        b = radiance.shape[0]
        up = jnp.zeros((b, 3), radiance.dtype).at[:, 2].set(1.0)
        return cls(radiance, up, jnp.zeros((b, 3), radiance.dtype))


class AbstractPrior(eqx.Module):
    """A distribution of lighting environments.

    Subclasses sample deterministically from a JAX PRNG key: the same key, split and size give
    the same environments, bit for bit on the same device.
    """

    @abc.abstractmethod
    def sample(
        self, key: PRNGKeyArray, n: int, grid: SphereGrid, *, split: Split = "train"
    ) -> EnvironmentBatch:
        """Draw ``n`` environments onto ``grid``, from the ``split`` stream of ``key``."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """The prior as JSON, recorded in a design file's ``prior``."""
