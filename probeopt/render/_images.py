"""Linear images to disk: OpenEXR (linear float32) and tone-mapped 8-bit sRGB PNG."""

import os

import jax.numpy as jnp
import numpy as np

from ..lighting.images import LUMA, aces_fitted, srgb_oetf, write_hdr_image


def exposure_scale(image: np.ndarray, mask: np.ndarray | None = None) -> float:
    """k = 0.18 / exp(mean log(10⁻⁶ + Y)) over `mask` (all pixels by default): Reinhard's key,
    the log-average luminance mapped to middle grey (as `EnvMap.preview_srgb`)."""
    y = image.reshape(-1, 3) @ LUMA
    if mask is not None and mask.any():
        y = y[mask.reshape(-1)]
    return float(0.18 / np.exp(np.mean(np.log(1e-6 + np.maximum(y, 0.0)))))


def tonemap(image: np.ndarray, scale: float) -> np.ndarray:
    """8-bit sRGB of linear RGB: round(255 · OETF(ACES(k L))), negatives clipped to 0."""
    mapped = srgb_oetf(aces_fitted(jnp.asarray(np.maximum(scale * image, 0.0))))
    return np.asarray(jnp.round(255.0 * mapped)).astype(np.uint8)


def write_exr(path: str | os.PathLike, image: np.ndarray) -> None:
    """Linear float32 OpenEXR (negative values, e.g. SH ringing, are clipped to 0: EXR files
    here hold radiance)."""
    write_hdr_image(path, np.maximum(np.asarray(image, dtype=np.float32), 0.0))


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """An 8-bit sRGB (h, w, 3) PNG, atomically (`probeopt.lighting`'s writer)."""
    from ..lighting.images import write_png as _write

    _write(path, image)
