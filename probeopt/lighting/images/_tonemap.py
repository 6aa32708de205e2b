"""Tone mapping of linear HDR radiance to 8-bit sRGB for previews (not for measurements)."""

from typing import Literal

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

Tonemap = Literal["aces", "reinhard", "clip"]


def reinhard(x: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """Reinhard et al. (2002) global operator per channel: x / (1 + x), maps [0, ∞) to [0, 1)."""
    return x / (1.0 + x)


def aces_fitted(x: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """Narkowicz's (2015) fit of the ACES filmic curve, per channel, clipped to [0, 1].

    f(x) = x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14), applied to 0.6 x: the 0.6 pre-exposure of
    the fit's published use is folded in (so 1 maps to 0.67 and 0.18 to 0.14 before encoding).
    """
    x = 0.6 * x
    return jnp.clip(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)


def srgb_oetf(x: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """The sRGB encoding (IEC 61966-2-1) of linear values in [0, 1].

    V = 12.92 x for x ≤ 0.0031308, else 1.055 x^(1/2.4) − 0.055. Inputs are clipped to [0, 1].
    """
    x = jnp.clip(x, 0.0, 1.0)
    # The double where keeps the fractional power off 0, where its gradient is infinite.
    safe = jnp.where(x > 0.0031308, x, 1.0)
    return jnp.where(x > 0.0031308, 1.055 * safe ** (1.0 / 2.4) - 0.055, 12.92 * x)


def tonemap_srgb(
    radiance: Float[Array, "*b 3"],
    *,
    scale: float | Float[Array, ""] = 1.0,
    operator: Tonemap = "aces",
) -> np.ndarray:
    """8-bit sRGB display values of linear Rec.709 radiance.

    V = round(255 · OETF(T(scale · L))) with T the tone curve (`aces_fitted`, `reinhard`, or
    "clip" = min(·, 1)) applied per channel and OETF = `srgb_oetf`. Rec.709 and sRGB share
    primaries, so no colour matrix is needed.

    **Arguments:**

    - `radiance`: linear RGB, shape `(*b, 3)`.
    - `scale`: exposure multiplier applied before the curve (2^stops).
    - `operator`: "aces", "reinhard" or "clip".

    **Returns:** a NumPy uint8 array of shape `(*b, 3)`.
    """
    curves = {"aces": aces_fitted, "reinhard": reinhard, "clip": lambda v: jnp.minimum(v, 1.0)}
    if operator not in curves:
        raise ValueError(f"`operator` must be one of {tuple(curves)}, got {operator!r}")
    mapped = srgb_oetf(curves[operator](jnp.maximum(scale * jnp.asarray(radiance), 0.0)))
    return np.asarray(jnp.round(255.0 * mapped)).astype(np.uint8)
