"""Cosine-weighted, randomly shifted Fibonacci directions about each surface normal."""

import math

import numpy as np

_INV_GOLDEN = 2.0 / (1.0 + math.sqrt(5.0))


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents (t1, t2) with t1 × t2 = n for unit normals (v, 3): the branchless
    construction of Duff et al. 2017 (continuous except across n_z = 0⁻)."""
    n = normals
    sign = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t1 = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=-1)
    t2 = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=-1)
    return t1, t2


def cosine_fibonacci(
    normals: np.ndarray, count: int, jitter: float, angles: np.ndarray
) -> np.ndarray:
    """``count`` directions per normal, distributed with density (n·ω)/π on its hemisphere.

    Sample j is the Fibonacci lattice point (u_j, φ_j) = (frac((j + ½)/s + a), 2π j/Φ), mapped
    to the unit disk at radius √u_j and lifted to the hemisphere (Malley's method):
    ω = √u cos φ t1' + √u sin φ t2' + √(1 − u) n, with the tangent frame of each point turned
    about n by its own angle β_p (``angles``). The shift a (``jitter``, shared) and the
    rotations are uniform random, so every sample has the cosine density exactly (the estimate
    is unbiased) while the lattice stratifies the hemisphere. The directions are one batched
    matrix product of the shared local set with the per-point frames.

    **Arguments:** `normals` (v, 3) unit ENU; `count` s; `jitter` a in [0, 1); `angles` (v,) β
    in radians. **Returns:** (v, s, 3) unit directions.
    """
    j = np.arange(count, dtype=np.float64)
    u = np.mod((j + 0.5) / count + jitter, 1.0)
    phi = 2.0 * np.pi * np.mod(j * _INV_GOLDEN, 1.0)
    r = np.sqrt(u)
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.clip(1.0 - u, 0.0, None))], -1)
    t1, t2 = tangent_frames(normals)
    cb, sb = np.cos(angles)[:, None], np.sin(angles)[:, None]
    frames = np.stack([cb * t1 + sb * t2, cb * t2 - sb * t1, normals], axis=1)  # (v, 3, 3)
    return np.matmul(local[None], frames)
