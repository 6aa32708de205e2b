"""Image errors of a render against the ground truth: overall, in shadows, at shadow edges.

Definitions (all over surface pixels only; the background is the environment and identical):

- **relative RMSE**: e = ‖I − G‖ / ‖G‖, the norms over the pixels of the mask and the RGB channels.
- **shadow mask**: with a sun, the pixels whose surface faces the sun ((n·s) > 0) but whose ray
  to the sun's centre is blocked (cast shadows, not the attached shadow of the terminator).
  Without a sun, the pixels whose ground truth receives less than 1/`threshold` of the
  irradiance an unoccluded surface of the same normal would: E_unshadowed(n) / E(x) >
  `threshold` (2 by default), with E(x) = π L_o / ρ and E_unshadowed from the lighting's SH-9
  projection (Ramamoorthi & Hanrahan's irradiance formula, a few per cent at most).
- **shadow error**: the relative RMSE restricted to the shadow mask.
- **edge sharpness**: the mean gradient magnitude of the luminance on the shadow boundary band
  (the mask's one-pixel boundary, dilated by one pixel), relative to the ground truth's: 1 is
  as sharp as the truth, below 1 blurrier.
"""

import numpy as np

from ..lighting.images import LUMA
from ..sphere import equirect_grid, sh_basis, sh_project
from ._environment import Lighting
from ._gbuffer import GBuffer


def relative_rmse(image: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> float:
    """‖I − G‖ / ‖G‖ over the pixels of `mask` (H, W) and all channels; NaN for an empty mask."""
    if not mask.any():
        return float("nan")
    diff = (image - reference)[mask]
    norm = np.sqrt(np.sum(reference[mask] ** 2))
    return float(np.sqrt(np.sum(diff**2)) / norm) if norm > 0 else float("nan")


def unshadowed_irradiance(lighting: Lighting, normals: np.ndarray) -> np.ndarray:
    """E(n) ≈ Σ_{l ≤ 2} Â_l c_lm Y_lm(n) + E_sun (n·s)⁺ (m, 3) for unit normals (m, 3)."""
    import jax.numpy as jnp

    grid = equirect_grid(lighting.sky.height)
    c = np.asarray(sh_project(jnp.asarray(lighting.sky.radiance, float).reshape(-1, 3), grid, 2))
    a = np.array([np.pi] + [2 * np.pi / 3] * 3 + [np.pi / 4] * 5)
    y = np.asarray(sh_basis(jnp.asarray(normals), 2))
    e = (y * a) @ c
    sun = np.maximum(normals @ np.asarray(lighting.sun.direction, float), 0.0)
    return e + sun[:, None] * np.asarray(lighting.sun.irradiance, float)


def shadow_mask(
    gbuffer: GBuffer,
    lighting: Lighting,
    ground_truth: np.ndarray,
    sun_cos: np.ndarray,
    sun_visible: np.ndarray,
    *,
    threshold: float = 2.0,
) -> np.ndarray:
    """(H, W) bool shadow mask (module docstring); `ground_truth` (H, W, 3), `sun_cos` and
    `sun_visible` (h,) per hit (`sun_facing_and_visible`)."""
    if lighting.has_sun:
        values = (sun_cos > 0) & ~sun_visible
    else:
        hit = gbuffer.hit
        e = ground_truth.reshape(-1, 3)[hit] @ LUMA * np.pi / np.maximum(gbuffer.albedo[hit], 1e-6)
        e0 = unshadowed_irradiance(lighting, gbuffer.normals[hit]) @ LUMA
        values = e0 > threshold * np.maximum(e, 1e-12)
    return gbuffer.image(values.astype(float)) > 0.5


def shadow_boundary(mask: np.ndarray, surface: np.ndarray) -> np.ndarray:
    """The band of surface pixels within one pixel of the mask's boundary (H, W) bool."""
    from scipy import ndimage

    edge = mask & ~ndimage.binary_erosion(mask)
    return ndimage.binary_dilation(edge) & surface


def edge_sharpness(image: np.ndarray, reference: np.ndarray, band: np.ndarray) -> float:
    """Mean |∇Y| of `image` over `band` divided by that of `reference` (NaN if either is 0)."""
    if not band.any():
        return float("nan")
    grad = lambda img: np.hypot(*np.gradient(img @ LUMA))
    ref = float(np.mean(grad(reference)[band]))
    return float(np.mean(grad(image)[band]) / ref) if ref > 0 else float("nan")


def shadow_crop(band: np.ndarray, surface: np.ndarray, *, fraction: float = 0.3):
    """A square crop (row0, row1, col0, col1) of side `fraction`·min(H, W) holding the most
    shadow-boundary pixels (the most surface pixels when there is no boundary)."""
    from scipy import ndimage

    h, w = band.shape
    side = max(4, round(fraction * min(h, w)))
    score = band.astype(float) if band.any() else surface.astype(float)
    density = ndimage.uniform_filter(score, size=side, mode="constant")
    half = side // 2
    density[:half] = density[h - side + half + 1 :] = -1.0
    density[:, :half] = density[:, w - side + half + 1 :] = -1.0
    r, c = np.unravel_index(int(np.argmax(density)), density.shape)
    r0, c0 = int(r - half), int(c - half)
    return r0, r0 + side, c0, c0 + side
