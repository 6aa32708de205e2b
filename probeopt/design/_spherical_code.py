"""Minimal-energy spherical codes: the uniform directions of the ``14d`` and ``110d`` presets.

The points minimise the Coulomb (Thomson) energy E = Σ_{i<j} 1/|u_i − u_j| over unit vectors u.
The minimisation is deterministic: it starts from a spherical Fibonacci set and runs L-BFGS on
unconstrained vectors p, with u = p/|p| (so the iterate stays on the sphere).

With ``mirror=True`` every point also carries its image reflected in the horizon plane (z → −z),
and the energy of the doubled set is minimised. The image charges act as a reflecting wall, so the
points spread evenly over the open upper hemisphere instead of crowding its rim.
"""

import numpy as np
import scipy.optimize

_MIRROR = np.diag([1.0, 1.0, -1.0])


def coulomb_energy(u: np.ndarray) -> float:
    """E = Σ_{i<j} 1/|u_i − u_j| for points ``u`` of shape (n, 3)."""
    d = np.linalg.norm(u[:, None, :] - u[None, :, :], axis=-1)
    iu = np.triu_indices(len(u), 1)
    return float(np.sum(1.0 / d[iu]))


def _energy_and_grad(
    flat: np.ndarray, n: int, mirror: bool, fixed: np.ndarray
) -> tuple[float, np.ndarray]:
    p = flat.reshape(n, 3)
    r = np.linalg.norm(p, axis=-1, keepdims=True)
    u = p / r
    y = np.concatenate([u, u @ _MIRROR]) if mirror else u
    diff = y[:, None, :] - y[None, :, :]
    dist = np.linalg.norm(diff, axis=-1)
    np.fill_diagonal(dist, np.inf)
    energy = 0.5 * np.sum(1.0 / dist)
    grad_y = -np.sum(diff / dist[..., None] ** 3, axis=1)
    if len(fixed):  # charges that repel the free points but do not move
        diff_f = y[:, None, :] - fixed[None, :, :]
        dist_f = np.linalg.norm(diff_f, axis=-1)
        energy += np.sum(1.0 / dist_f)
        grad_y -= np.sum(diff_f / dist_f[..., None] ** 3, axis=1)
    grad_u = grad_y[:n] + grad_y[n:] @ _MIRROR if mirror else grad_y
    grad_p = (grad_u - u * np.sum(u * grad_u, axis=-1, keepdims=True)) / r
    return float(energy), grad_p.ravel()


def _fibonacci(n: int, upper: bool) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - i / n if upper else 1.0 - 2.0 * i / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    s = np.sqrt(1.0 - z**2)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=-1)


def minimal_energy_code(
    n: int,
    *,
    mirror: bool = False,
    fixed: np.ndarray | None = None,
    start: np.ndarray | None = None,
    restarts: int = 8,
) -> np.ndarray:
    """``n`` unit vectors (n, 3) minimising the Coulomb energy; on the upper hemisphere, with
    mirror images, when ``mirror`` is true. Deterministic, float64.

    ``fixed`` (m, 3) are unit charges that stay where they are: the n free points spread over
    what they leave uncovered. ``start`` (n, 3) replaces the Fibonacci starting set.

    The energy landscape has many local minima for larger n, so the search runs from the
    Fibonacci set and from ``restarts - 1`` jittered copies of it (a fixed seed) and keeps the
    lowest minimum.
    """
    if n < 2:
        raise ValueError(f"`n` must be >= 2, got {n}")
    fixed = np.zeros((0, 3)) if fixed is None else np.asarray(fixed, dtype=np.float64)
    base = _fibonacci(n, upper=mirror) if start is None else np.asarray(start, dtype=np.float64)
    rng = np.random.default_rng(20130521)
    best, best_energy = base, np.inf
    for attempt in range(restarts):
        start = base if attempt == 0 else base + 0.15 * rng.standard_normal(base.shape)
        if mirror:  # keep starts strictly on the upper side of their mirror wall
            start[:, 2] = np.abs(start[:, 2]) + 1e-3
        result = scipy.optimize.minimize(
            _energy_and_grad,
            start.ravel(),
            args=(n, mirror, fixed),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": 20_000, "gtol": 1e-12, "ftol": 1e-15},
        )
        if result.fun < best_energy - 1e-9:
            best, best_energy = result.x.reshape(n, 3), result.fun
    return best / np.linalg.norm(best, axis=-1, keepdims=True)
