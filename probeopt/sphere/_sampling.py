"""Stratified sample directions: cosine-weighted Fibonacci lattices about surface normals, and
area-uniform points in spherical triangles (Arvo 1995), both randomly shifted per point."""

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


def fibonacci_lattice(count: int) -> np.ndarray:
    """The 2-D Fibonacci lattice of ``count`` points in [0, 1)²: ((j + ½)/count, frac(j/Φ)).
    Any ``count`` works, and every axis-aligned box of area A holds ≈ A·count points."""
    j = np.arange(count, dtype=np.float64)
    return np.stack([(j + 0.5) / count, np.mod(j * _INV_GOLDEN, 1.0)], axis=-1)


def cosine_fibonacci(
    normals: np.ndarray, count: int, jitter: np.ndarray | float, angles: np.ndarray
) -> np.ndarray:
    """``count`` directions per normal, distributed with density (n·ω)/π on its hemisphere.

    Sample j is the Fibonacci lattice point (u_j, φ_j) = (frac((j + ½)/s + a), 2π j/Φ), mapped
    to the unit disk at radius √u_j and lifted to the hemisphere (Malley's method):
    ω = √u cos φ t1' + √u sin φ t2' + √(1 − u) n, with the tangent frame of each point turned
    about n by its own angle β_p (``angles``). The shift a (``jitter``, per point or shared) and
    the rotations are uniform random, so every sample has the cosine density exactly (the
    estimate is unbiased) while the lattice stratifies the hemisphere.

    **Arguments:** `normals` (v, 3) unit ENU; `count` s; `jitter` a in [0, 1), a scalar or
    (v,); `angles` (v,) β in radians. **Returns:** (v, s, 3) unit directions.
    """
    lattice = fibonacci_lattice(count)
    a = np.reshape(np.asarray(jitter, dtype=np.float64), (-1, 1))  # (v or 1, 1)
    u = np.mod(lattice[None, :, 0] + a, 1.0)
    phi = 2.0 * np.pi * lattice[:, 1]
    r = np.sqrt(u)
    x, y = r * np.cos(phi), r * np.sin(phi)
    z = np.sqrt(np.clip(1.0 - u, 0.0, None))
    t1, t2 = tangent_frames(normals)
    cb, sb = np.cos(angles)[:, None], np.sin(angles)[:, None]
    frames = np.stack([cb * t1 + sb * t2, cb * t2 - sb * t1, normals], axis=1)  # (v, 3, 3)
    # One batched matrix product of the local lattice with the per-point frames.
    return np.matmul(np.stack([x, y, z], axis=-1), frames)


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(length > 0.0, length, 1.0)


def triangle_constants(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> dict[str, np.ndarray]:
    """What Arvo's sampler needs of spherical triangles with unit vertices a, b, c (t, 3):
    the solid angle (spherical excess, t,) by the stable formula
    tan(E/2) = |a·(b×c)| / (1 + a·b + b·c + c·a), the angle α at a with its cosine and sine,
    cos c = a·b (the side opposite c), and the unit tangent at a towards c."""
    triple = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    dots = 1.0 + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, c)
    area = 2.0 * np.arctan2(triple, dots + np.einsum("ij,ij->i", c, a))
    ab = np.einsum("ij,ij->i", a, b)
    ac = np.einsum("ij,ij->i", a, c)
    tab = _unit(b - ab[:, None] * a)
    tac = _unit(c - ac[:, None] * a)
    cos_alpha = np.clip(np.einsum("ij,ij->i", tab, tac), -1.0, 1.0)
    return {
        "a": a,
        "b": b,
        "c_perp": tac,
        "area": area,
        "alpha": np.arccos(cos_alpha),
        "cos_alpha": cos_alpha,
        "sin_alpha": np.sqrt(1.0 - cos_alpha**2),
        "cos_c": ab,
    }


def spherical_triangle_points(
    tri: dict[str, np.ndarray], u1: np.ndarray, u2: np.ndarray
) -> np.ndarray:
    """Arvo's area-preserving map of (u1, u2) ∈ [0, 1)² into spherical triangles (Arvo 1995,
    "Stratified sampling of spherical triangles"): u1 picks the point ĉ on arc ac that cuts off
    the sub-triangle a b ĉ of area u1·E, u2 the point along arc b ĉ with
    cos∠(b, ω) = 1 − u2 (1 − ĉ·b). Uniform (u1, u2) give points uniform in solid angle, and a
    stratified set stays stratified.

    **Arguments:** `tri` from `triangle_constants` with arrays (R,) / (R, 3) (one triangle per
    column); `u1`, `u2` (v, R). **Returns:** (v, R, 3) unit directions.
    """
    # Component-wise (v, R) arrays: several times faster than (v, R, 3) with einsum.
    a, b, cp = (tri[name].T for name in ("a", "b", "c_perp"))
    angle = u1 * tri["area"] - tri["alpha"]
    s, t = np.sin(angle), np.cos(angle)
    u = t - tri["cos_alpha"]
    v = s + tri["sin_alpha"] * tri["cos_c"]
    denominator = (v * s + u * t) * tri["sin_alpha"]
    denominator = np.where(np.abs(denominator) > 1e-300, denominator, 1e-300)
    q = np.clip(((v * t - u * s) * tri["cos_alpha"] - v) / denominator, -1.0, 1.0)
    r = np.sqrt(1.0 - q * q)
    c_hat = [q * a[i] + r * cp[i] for i in range(3)]
    cb = c_hat[0] * b[0] + c_hat[1] * b[1] + c_hat[2] * b[2]
    z = 1.0 - u2 * (1.0 - cb)
    w = [c_hat[i] - cb * b[i] for i in range(3)]
    length = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    # ĉ = b only at the sub-triangle's degenerate corner, where z = 1 and w does not matter.
    scale = np.sqrt(np.clip(1.0 - z * z, 0.0, None)) / np.where(length > 0.0, length, 1.0)
    out = np.empty((*u1.shape, 3))
    for i in range(3):
        out[..., i] = z * b[i] + scale * w[i]
    return out
