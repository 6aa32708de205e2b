"""Initial designs for the multi-start: the presets with k directions, and random starts."""

import jax
import numpy as np
from jaxtyping import PRNGKeyArray

from ..sphere import fibonacci_grid

# The presets' sizes, known without building them (the 110-point code takes a while).
_PRESET_K = {"6d": 6, "14d": 14, "14d-indoor": 14, "110d": 110}


def preset_starts(k: int) -> list[tuple[str, np.ndarray]]:
    """(name, directions) of each preset with k directions (14d-outdoor needs a site: skipped)."""
    from ..design import preset

    names = [name for name, size in _PRESET_K.items() if size == k]
    return [(name, np.asarray(preset(name).directions, dtype=np.float64)) for name in names]


def _rotation(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_starts(key: PRNGKeyArray, k: int, count: int) -> list[tuple[str, np.ndarray]]:
    """`count` starts: the k-point Fibonacci set under a uniformly random rotation (a random
    unit quaternion), each point jittered by a Gaussian of 0.3 mean spacings. Evenly spread
    but different, so no start begins with a degenerate sliver cell."""
    base = np.asarray(fibonacci_grid(k).directions, dtype=np.float64)
    spacing = np.sqrt(4 * np.pi / k)
    out = []
    for i in range(count):
        kq, kj = jax.random.split(jax.random.fold_in(key, i))
        q = np.asarray(jax.random.normal(kq, (4,)), dtype=np.float64)
        jitter = 0.3 * spacing * np.asarray(jax.random.normal(kj, (k, 3)), dtype=np.float64)
        d = base @ _rotation(q).T + jitter
        out.append((f"random-{i}", d / np.linalg.norm(d, axis=1, keepdims=True)))
    return out
