"""Per-texel transport: rasterise the mesh's UV triangles and compute transport at each texel."""

import os
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Int

from ..model import AbstractBasis
from ._storage import _npz_bytes, atomic_write_bytes
from ._transport import Transport, precompute_transport


class TexelTransport(eqx.Module):
    """Transport at the texels a mesh's UV layout covers.

    - `transport`: a `Transport` with one point per covered texel.
    - `texels`: (t, 2) int (row, column) of each point; row 0 is the top of the image (v = 1).
    - `resolution`: (H, W).
    """

    transport: Transport
    texels: Int[Array, "t 2"]
    resolution: tuple[int, int] = eqx.field(static=True)

    def image(self) -> tuple[np.ndarray, np.ndarray]:
        """(b, H, W, m) transport (zero outside the layout) and the (H, W) coverage mask."""
        h, w = self.resolution
        b, _, m = self.transport.bounces.shape
        out = np.zeros((b, h, w, m))
        mask = np.zeros((h, w), dtype=bool)
        rc = np.asarray(self.texels)
        out[:, rc[:, 0], rc[:, 1], :] = np.asarray(self.transport.bounces)
        mask[rc[:, 0], rc[:, 1]] = True
        return out, mask


def rasterise_uv(mesh, resolution: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The texel centres inside the UV triangles: (row, col) (t, 2), their face (t,) and
    barycentrics (t, 3). Texel (r, c) has centre (u, v) = ((c + ½)/W, 1 − (r + ½)/H); a texel
    covered by several triangles takes the first."""
    uv = getattr(mesh.visual, "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        raise ValueError("`mesh` has no per-vertex UV coordinates (mesh.visual.uv)")
    h, w = resolution
    xy = np.stack([np.asarray(uv)[:, 0] * w, (1.0 - np.asarray(uv)[:, 1]) * h], axis=-1)
    taken = np.full((h, w), -1, dtype=np.int64)
    bary_img = np.zeros((h, w, 3))
    for f, (a, b, c) in enumerate(np.asarray(mesh.faces)):
        tri = xy[[a, b, c]]
        lo = np.clip(np.floor(tri.min(axis=0) - 0.5).astype(int), 0, [w - 1, h - 1])
        hi = np.clip(np.ceil(tri.max(axis=0) - 0.5).astype(int), 0, [w - 1, h - 1])
        cols, rows = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        centre = np.stack([cols.ravel() + 0.5, rows.ravel() + 0.5], axis=-1)
        e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
        det = e1[0] * e2[1] - e1[1] * e2[0]
        if abs(det) < 1e-14:
            continue
        d = centre - tri[0]
        beta = (d[:, 0] * e2[1] - d[:, 1] * e2[0]) / det
        gamma = (e1[0] * d[:, 1] - e1[1] * d[:, 0]) / det
        alpha = 1.0 - beta - gamma
        inside = (alpha >= -1e-9) & (beta >= -1e-9) & (gamma >= -1e-9)
        r, cc = rows.ravel()[inside], cols.ravel()[inside]
        free = taken[r, cc] < 0
        r, cc = r[free], cc[free]
        taken[r, cc] = f
        bary_img[r, cc] = np.stack([alpha, beta, gamma], axis=-1)[inside][free]
    rows, cols = np.nonzero(taken >= 0)
    return np.stack([rows, cols], axis=-1), taken[rows, cols], bary_img[rows, cols]


def texel_transport(
    mesh, basis: AbstractBasis, resolution: int | tuple[int, int], **options
) -> TexelTransport:
    """Transport at every texel of ``mesh``'s UV layout at ``resolution`` (H = W = an int, or
    (H, W)): each covered texel's surface point and interpolated (normalised) vertex normal are
    passed to `precompute_transport` with ``options`` (``key``, ``shadowed``, ``ground``,
    ``n_directions``, ``progress``, …; ``bounces`` must be 0: interreflections are per vertex).

    **Raises:** `ValueError` without per-vertex UVs, for a bad resolution, or with bounces.
    """
    if isinstance(resolution, int):
        resolution = (resolution, resolution)
    h, w = (int(x) for x in resolution)
    if h < 1 or w < 1:
        raise ValueError(f"`resolution` must be positive, got {resolution!r}")
    if options.get("bounces", 0):
        raise ValueError("`texel_transport` supports `bounces=0` only (bounces are per vertex)")
    texels, face, bary = rasterise_uv(mesh, (h, w))
    if len(texels) == 0:
        raise ValueError("the mesh's UV triangles cover no texel centre at this resolution")
    corners = np.asarray(mesh.faces)[face]
    points = np.einsum("ta,tax->tx", bary, np.asarray(mesh.vertices)[corners])
    normals = np.einsum("ta,tax->tx", bary, np.asarray(mesh.vertex_normals)[corners])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    transport = precompute_transport(mesh, basis, points=points, normals=normals, **options)
    return TexelTransport(transport, jnp.asarray(texels), (h, w))


def save_texel_npz(texel: TexelTransport, path: "str | os.PathLike[str]") -> Path:
    """Write ``transport`` (b, H, W, m) float32 and ``mask`` (H, W) to ``path`` (atomically)."""
    image, mask = texel.image()
    return atomic_write_bytes(path, _npz_bytes(transport=image.astype(np.float32), mask=mask))
