"""The exact projection of piecewise-constant probe lighting onto real SH.

P_{lm,i} = ∫_{P_i} Y_lm(ω) dω, so the SH coefficients of L̂ = Σ_i L_i [ω ∈ P_i] are c = P L.
"""

import numpy as np

from ..partition import cell_polygons
from ..sphere import sh_basis


def _subdivide(tri: np.ndarray, levels: int) -> np.ndarray:
    """Midpoint-subdivide flat triangles (t, 3, 3) ``levels`` times: (t · 4^levels, 3, 3)."""
    for _ in range(levels):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
        tri = np.concatenate(
            [
                np.stack([a, ab, ca], axis=1),
                np.stack([ab, b, bc], axis=1),
                np.stack([ca, bc, c], axis=1),
                np.stack([ab, bc, ca], axis=1),
            ]
        )
    return tri


def spherical_triangle_rule(tri: np.ndarray, order: int, levels: int):
    """Nodes (n, 3) and weights (n,) sr integrating over the spherical triangles that the flat
    triangles ``tri`` (t, 3, 3) project onto (radially from the origin).

    The flat triangle p(u, w) = a + u(b − a) + w(c − a) maps to ω = p/|p| with
    dω = (p · N)/|p|³ du dw, N = (b − a) × (c − a): a smooth integrand, so a collapsed
    (Duffy) product Gauss–Legendre rule of ``order`` points per axis on each of the 4^levels
    sub-triangles converges exponentially. Returns nodes grouped by input triangle:
    node r belongs to triangle r // (4^levels · order²).
    """
    x, wx = np.polynomial.legendre.leggauss(order)
    x, wx = 0.5 * (x + 1.0), 0.5 * wx
    xi, eta = np.meshgrid(x, x, indexing="ij")
    u = xi.ravel()
    w = ((1.0 - xi) * eta).ravel()
    jac = (np.outer(wx, wx) * (1.0 - xi)).ravel()
    t = tri.shape[0]
    sub = _subdivide(tri, levels)  # grouped by level order, not by input triangle
    per = 4**levels
    # Reorder so the sub-triangles of input triangle r are contiguous.
    order_idx = (np.arange(per)[None, :] * t + np.arange(t)[:, None]).ravel()
    sub = sub[order_idx]
    a, b, c = sub[:, 0], sub[:, 1], sub[:, 2]
    normal = np.cross(b - a, c - a)
    p = (
        a[:, None, :]
        + u[None, :, None] * (b - a)[:, None, :]
        + w[None, :, None] * (c - a)[:, None, :]
    )
    r = np.linalg.norm(p, axis=-1)
    weights = jac[None, :] * np.einsum("snx,sx->sn", p, normal) / r**3
    return (p / r[..., None]).reshape(-1, 3), weights.reshape(-1)


def sh_projection_matrix(
    directions: np.ndarray, lmax: int = 4, *, order: int = 10, levels: int = 2
) -> np.ndarray:
    """P_{lm,i} = ∫_{P_i} Y_lm(ω) dω ((lmax + 1)², k), by fanning each cell from its generator
    into spherical triangles and integrating them with `spherical_triangle_rule` (the cell is
    convex and contains its generator). With the defaults the error is at rounding level for
    lmax <= 4 (Σ_lm P_{00,i} matches |P_i|/(2√π) to ~1e-13)."""
    import jax.numpy as jnp

    d = np.asarray(directions, dtype=np.float64)
    loops, _ = cell_polygons(d)
    tris, owner = [], []
    for i, loop in enumerate(loops):
        nxt = np.roll(loop, -1, axis=0)
        fan = np.stack([np.broadcast_to(d[i], loop.shape), loop, nxt], axis=1)
        tris.append(fan)
        owner.append(np.full(len(loop), i))
    tri = np.concatenate(tris)
    owner = np.concatenate(owner)
    nodes, weights = spherical_triangle_rule(tri, order, levels)
    per_tri = nodes.shape[0] // tri.shape[0]
    y = np.asarray(sh_basis(jnp.asarray(nodes), lmax))
    wy = (weights[:, None] * y).reshape(tri.shape[0], per_tri, -1).sum(axis=1)  # (t, n_sh)
    out = np.zeros((y.shape[1], d.shape[0]))
    np.add.at(out.T, owner, wy)
    return out
