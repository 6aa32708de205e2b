"""What a design run records about how it was made: the package versions and the key."""

import importlib.metadata

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import PRNGKeyArray

#: The packages whose versions a design's provenance records.
RECORDED_PACKAGES = ("probeopt", "jax", "equinox", "optimistix")


def key_json(key: PRNGKeyArray) -> list[int]:
    """A PRNG key (typed or raw uint32) as the JSON list of its key data."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return np.asarray(key).ravel().tolist()


def versions() -> dict[str, str]:
    """The installed version of each of `RECORDED_PACKAGES` ("unknown" when not installed)."""

    def version(name):
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "unknown"

    return {name: version(name) for name in RECORDED_PACKAGES}
