"""The spherical-harmonic baseline: SH-25 (l <= 4) projection of an environment, windowed."""

from typing import Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..lighting import EnvironmentBatch
from ..sphere import SphereGrid, check_lmax
from ._discrete import sh_grid_basis
from ._rows import as_rows, unrow

Window = Literal["none", "hanning", "lanczos"]
WINDOWS = ("none", "hanning", "lanczos")


def sh_window(lmax: int, window: Window = "none", width: float | None = None) -> np.ndarray:
    """Per-coefficient window factors σ_l, shape ((lmax + 1)²,), l-major.

    - "none": σ_l = 1.
    - "hanning": σ_l = (1 + cos(π l / w)) / 2 for l < w, else 0.
    - "lanczos": σ_l = sinc(l / w) = sin(π l / w) / (π l / w) for l < w, else 0 (Lanczos σ-factors).

    The width w defaults to lmax + 1. Windowing trades sharpness for less ringing (Gibbs) of a
    truncated expansion around bright, small sources such as the sun (Sloan 2008).
    """
    lmax = check_lmax(lmax)
    if window not in WINDOWS:
        raise ValueError(f"`window` must be one of {WINDOWS}, got {window!r}")
    w = float(lmax + 1 if width is None else width)
    if not w > 0:
        raise ValueError(f"`width` must be > 0, got {width!r}")
    l = np.arange(lmax + 1, dtype=np.float64)  # noqa: E741
    if window == "none":
        band = np.ones_like(l)
    elif window == "hanning":
        band = np.where(l < w, 0.5 * (1 + np.cos(np.pi * l / w)), 0.0)
    else:
        band = np.where(l < w, np.sinc(l / w), 0.0)
    return np.repeat(band, 2 * np.arange(lmax + 1) + 1)


@eqx.filter_jit
def _sh_coefficients(envs, grid, window, lmax):
    basis = sh_grid_basis(grid, lmax, window)
    return unrow(basis.coefficients(as_rows(envs, "rgb")), envs.size, "rgb")


def sh_coefficients(
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    lmax: int = 4,
    window: Window = "none",
    width: float | None = None,
) -> Float[Array, "b s 3"]:
    """SH coefficients of each environment, the sun included as a delta:

        c_lm = σ_l ( ∫ L_sky(ω) Y_lm(ω) dω + E_sun Y_lm(s) ),

    the sky by `grid` quadrature. Evaluate with `probeopt.sphere.sh_evaluate(c[b], d)`.

    **Arguments:** `envs` (b environments on `grid`), `grid`, `lmax` (4 gives SH-25), `window`
    and `width` (see `sh_window`).

    **Returns:** (b, (lmax + 1)², 3), W·sr⁻¹·m⁻²·√sr, l-major (docs/conventions.md).
    """
    if envs.radiance.shape[1] != grid.size:
        raise ValueError(
            f"`envs` was sampled on {envs.radiance.shape[1]} directions but `grid` has {grid.size}"
        )
    window_factors = jnp.asarray(sh_window(lmax, window, width))
    return _sh_coefficients(envs, grid, window_factors, check_lmax(lmax))
