"""Lighting coefficients a method measures from an environment, and its reconstruction L̂."""

import jax.numpy as jnp
import numpy as np

from ..design import ProbeDesign
from ..fabricate import Response
from ..model import probe_coefficients, reconstruct, sh_coefficients
from ..sphere import sh_evaluate
from ._environment import Lighting


def probe_readings(response: Response, lighting: Lighting, *, albedo: float = 1.0) -> np.ndarray:
    """The printed patches' readings S (k, 3), W·m⁻² (radiance × sr) times ρ/π, through a
    simulated `probeopt.fabricate.Response` (`simulate_response`, or an export's `response`),
    the probe standing on its page:

        S_i = ρ/π [Σ_j M_b,ij L_sky(ω_j) + E_sun m_s,i],

    M_b `Response.on_page` (M for a response without a page) and m_s `Response.sun_response`
    (exact when the export's meshes are at hand, else the nearest grid node's); `albedo` ρ of
    the kernel's white patches.
    """
    m = response.on_page
    directions = np.asarray(response.directions, dtype=np.float64)
    s = m @ lighting.radiance(directions)
    if lighting.has_sun:
        m_s = response.sun_response(np.asarray(lighting.sun.direction, dtype=np.float64))
        s = s + np.outer(m_s, np.asarray(lighting.sun.irradiance))
    return albedo / np.pi * s


def measured_probe_coefficients(
    design: ProbeDesign, lighting: Lighting, *, response: Response | None = None
) -> np.ndarray:
    """The cell radiances L_i (k, 3), W·sr⁻¹·m⁻², a probe of `design` infers under `lighting`.

    Ideal (no `response`): `probeopt.model.probe_coefficients` on the sky map's pixel grid,
    L_i = S_i / (ρ/π C_i), the sun added exactly. Through a simulated `response` (a
    `probeopt.fabricate.Response`, e.g. a loaded `ProbeExport`'s `response`): the printed
    patches read S_i ∝ Σ_j M_b,ij L_sky(ω_j) + E_sun m_s,i (`probe_readings`), calibrated as
    L_i = (Q S)_i / C_i (the factor ρ/π cancels).
    """
    if response is None:
        envs, grid = lighting.batch()
        return np.asarray(probe_coefficients(design, envs, grid)[0], dtype=np.float64)
    m, q = np.asarray(response.matrix), np.asarray(response.calibration)
    if m.shape[0] != design.k or q.shape != (design.k, design.k):
        raise ValueError(
            f"the probe response is for k = {m.shape[0]} patches, the design {design.name!r} "
            f"has k = {design.k}"
        )
    s = probe_readings(response, lighting)  # ρ = 1: L_i = (Q S)_i / (C_i/π)
    c = np.asarray(response.cosine_integrals, dtype=np.float64)
    return (q @ s) / (c[:, None] / np.pi)


def measured_sh_coefficients(lighting: Lighting, *, lmax: int = 4) -> np.ndarray:
    """SH coefficients c_lm (s, 3) of the lighting, the sun as a delta (`sh_coefficients`)."""
    envs, grid = lighting.batch()
    return np.asarray(sh_coefficients(envs, grid, lmax=lmax)[0], dtype=np.float64)


def probe_reconstruction(
    design: ProbeDesign, coefficients: np.ndarray, directions: np.ndarray
) -> np.ndarray:
    """L̂(ω) = L_{i(ω)} at directions (..., 3) → (..., 3): the environment as the probe sees it."""
    flat = jnp.asarray(directions.reshape(-1, 3))
    out = reconstruct(design, jnp.asarray(coefficients)[None], flat)[0]
    return np.asarray(out).reshape(directions.shape)


def sh_reconstruction(coefficients: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Σ_lm c_lm Y_lm(ω) at directions (..., 3) → (..., 3) (may ring negative)."""
    return np.asarray(sh_evaluate(jnp.asarray(coefficients), jnp.asarray(directions)))
