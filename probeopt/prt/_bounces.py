"""Interreflections (Sloan, Kautz & Snyder 2002): the gather operator over ray hits."""

import numpy as np


def hit_barycentrics(
    vertices: np.ndarray, faces: np.ndarray, tri: np.ndarray, origins: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distance and barycentrics of rays (r, 3) on their (known) hit triangles ``tri`` (r,):
    Möller–Trumbore in float64 (Embree reports only which triangle, in float32).

    **Returns:** `distance` (r,) and `bary` (r, 3), clipped to the triangle and renormalised.
    """
    v0, v1, v2 = (vertices[faces[tri, a]] for a in range(3))
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(dirs, e2)
    det = np.einsum("ij,ij->i", e1, p)
    inv = 1.0 / np.where(np.abs(det) > 1e-300, det, 1e-300)
    t = origins - v0
    u = np.einsum("ij,ij->i", t, p) * inv
    q = np.cross(t, e1)
    w = np.einsum("ij,ij->i", dirs, q) * inv
    distance = np.einsum("ij,ij->i", e2, q) * inv
    bary = np.clip(np.stack([1.0 - u - w, u, w], axis=-1), 0.0, 1.0)
    bary /= np.maximum(bary.sum(axis=1, keepdims=True), 1e-300)
    return distance, bary


class Gather:
    """Accumulates the sparse gather matrix W (v × n_vertices) with
    (W f)(x) = (1/s) Σ_{samples of x that hit the mesh's front side at y} f(y), f(y) interpolated
    from the hit triangle's vertices with barycentrics; then t_{j+1} = W t_j."""

    def __init__(self, n_points: int, n_vertices: int, samples: int):
        self.shape = (n_points, n_vertices)
        self.samples = samples
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []

    def add(self, points: np.ndarray, corners: np.ndarray, bary: np.ndarray) -> None:
        """Hits of ``points`` (r,) on triangles with vertex indices ``corners`` (r, 3)."""
        self.rows.append(np.repeat(points, 3))
        self.cols.append(corners.ravel())
        self.vals.append(bary.ravel() / self.samples)

    def matrix(self):
        import scipy.sparse

        if not self.rows:
            return scipy.sparse.csr_matrix(self.shape)
        return scipy.sparse.csr_matrix(
            (np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
            shape=self.shape,
        )
