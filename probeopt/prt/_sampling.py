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


def cosine_fibonacci(normals: np.ndarray, count: int, shifts: np.ndarray) -> np.ndarray:
    """``count`` directions per normal, distributed with density (n·ω)/π on its hemisphere.

    Sample j of point p is the Fibonacci lattice point (u_j, φ_j) = (frac((j + ½)/s + a_p),
    2π frac(j/Φ + b_p)) with the point's Cranley–Patterson shift (a_p, b_p) = ``shifts[p]``,
    mapped to the unit disk at radius √u_j and lifted to the hemisphere (Malley's method), so
    ω = √u cos φ t1 + √u sin φ t2 + √(1 − u) n. The lattice stratifies the hemisphere, and the
    shift makes the estimate unbiased and decorrelates neighbouring points.

    **Arguments:** `normals` (v, 3) unit ENU; `count` s; `shifts` (v, 2) in [0, 1).
    **Returns:** (v, s, 3) unit directions.
    """
    j = np.arange(count, dtype=np.float64)
    u = np.mod((j[None, :] + 0.5) / count + shifts[:, :1], 1.0)
    phi = 2.0 * np.pi * np.mod(j[None, :] * _INV_GOLDEN + shifts[:, 1:], 1.0)
    r = np.sqrt(u)
    x, y, z = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.clip(1.0 - u, 0.0, None))
    t1, t2 = tangent_frames(normals)
    return (
        x[..., None] * t1[:, None, :] + y[..., None] * t2[:, None, :] + z[..., None] * normals[:, None, :]
    )
