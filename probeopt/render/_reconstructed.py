"""A probe's lighting as a reconstruction makes it, and the sun term of its PRT render.

A reconstruction (`probeopt.model`: `PiecewiseConstant`, `SunAware`, `PriorLinear`) turns the
probe's piecewise-constant coefficients c_i = π S_i / (ρ C_i) into sky cell coefficients ĉ_i and,
when it knows the sun, a directional sun of normal irradiance Ê at the direction ŝ it assumes
(the true sun turned by its heading error, if any). The render is then

    L_o(x) = ρ t(x)·ĉ + ρ/π Ê (n(x)·ŝ)⁺ V(x, ŝ),

the sky through the cell basis' precomputed transport t (`PixelTransport`), the sun with one
shadow ray per pixel towards ŝ (hard shadows, as sharp as the pixel grid; the Monte Carlo
ground truth samples the 0.53° disk, whose penumbra is below a pixel at the built-in scenes'
scale). With interreflections (`bounces` > 0) the sun term is direct light only.

The probe's coefficients are the piecewise render's own readings
(`measured_probe_coefficients`), and the signature v is the one those readings have: ideal,
`probeopt.model.probe_coefficients` on the sky map's pixel grid,
c_i = (∫_{P_i} L (n_i·ω)⁺ dω + E (n_i·s)⁺ [s ∈ P_i]) / C_i with the grid's C_i, so
v_i = (n_i·s)⁺ [s ∈ P_i] / C_i with the same C_i (`probeopt.model.ideal_sun_signature` takes
the exact C_i, a little different from the grid's); printed, through the simulated
`Response` and its calibration, the calibrated response to a directional light,
v = Q m_s / C, m_s = M[:, j*] / w_{j*} (j* the response node nearest ŝ). Either way a sun
alone gives c = E v, and the sun-aware reconstruction recovers Ê = E exactly.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import PRNGKeyArray

from ..design import ProbeDesign
from ..fabricate import Response
from ..lighting import AbstractPrior, EnvironmentBatch
from ..model import (
    AbstractReconstruction,
    LinearEstimator,
    ReconstructedLighting,
    ideal_sun_signature,
    measure,
    reconstruct_lighting,
    train_estimator,
)
from ._coefficients import measured_probe_coefficients, probe_reconstruction
from ._environment import Lighting

#: The sun's disk in an environment preview, in pixel pitches of radius: the true 0.27° disk is
#: far below a preview pixel (2.8° at 64 rows), so it is painted larger, its energy kept.
PREVIEW_SUN_PIXELS = 1.5
#: Where the sun is taken to be when the lighting has none: below the horizon, so a sun-aware
#: reconstruction detects no sun (`probeopt.model.reconstruct_lighting`).
_NO_SUN = np.array([0.0, 0.0, -1.0])


def grid_sun_signature(
    design: ProbeDesign, lighting: Lighting, direction: np.ndarray
) -> np.ndarray:
    """v (k,), sr⁻¹: an ideal probe's signature on the sky map's pixel grid (module docstring):
    (n_{i*}·ŝ)⁺ / C_{i*} in the cell i* of ŝ, C from the readings of a unit sky."""
    _, grid = lighting.batch()
    unit = EnvironmentBatch(jnp.ones((1, grid.size, 3)), jnp.asarray([[0.0, 0.0, 1.0]]),
                            jnp.zeros((1, 3)))  # fmt: skip
    c = np.pi * np.asarray(measure(design, unit, grid)[0, :, 0], dtype=np.float64)
    return ideal_sun_signature(design, direction, cosine_integrals=c)


def assumed_sun(reconstruction: AbstractReconstruction, lighting: Lighting) -> np.ndarray:
    """ŝ (3,): the lighting's sun as `reconstruction` takes it to be (below the horizon when
    the lighting has no sun)."""
    if not lighting.has_sun:
        return _NO_SUN.copy()
    s = jnp.asarray(lighting.sun.direction, jnp.float64)[None]
    return np.asarray(reconstruction.assumed_sun(s)[0], dtype=np.float64)


def reconstructed_probe_lighting(
    design: ProbeDesign,
    lighting: Lighting,
    reconstruction: AbstractReconstruction,
    *,
    response: Response | None = None,
    estimator: LinearEstimator | None = None,
) -> ReconstructedLighting:
    """The lighting a probe of `design` reconstructs from `lighting` (module docstring):
    ideal, or through the printed `response` (its calibrated coefficients may ring below zero
    next to a bright sun over a dark sky; they enter as they are, so that c = x + Ê v holds),
    and `estimator` for a reconstruction with a prior."""
    c = measured_probe_coefficients(design, lighting, response=response)
    s = assumed_sun(reconstruction, lighting)
    signature = None
    if reconstruction.uses_sun:
        if response is None:
            signature = grid_sun_signature(design, lighting, s)
        else:
            signature = response.sun_signature(s)
    return reconstruct_lighting(
        design,
        c,
        reconstruction=reconstruction,
        sun_direction=s if reconstruction.uses_sun else None,
        sun_signature=signature,
        estimator=estimator,
    )


def fitted_estimator(
    design: ProbeDesign,
    prior: AbstractPrior,
    reconstruction: AbstractReconstruction,
    *,
    key: PRNGKeyArray,
    n: int | None = None,
) -> LinearEstimator:
    """`train_estimator` on `n` samples of `prior` (default `probeopt.optimize.ESTIMATOR_TRAIN`)
    on the `probeopt.optimize.estimator_grid`."""
    from ..optimize import ESTIMATOR_TRAIN, estimator_grid

    n = ESTIMATOR_TRAIN if n is None else n
    grid = estimator_grid()
    return train_estimator(design, prior, reconstruction, grid, key=key, n=n)


def sun_term(
    albedo: np.ndarray, cos: np.ndarray, visible: np.ndarray, irradiance: np.ndarray
) -> np.ndarray:
    """ρ/π Ê (n·ŝ)⁺ V (h, 3) from per-hit ρ (h,), (n·ŝ)⁺ (h,), V (h,) bool and Ê (3,) W·m⁻²."""
    weight = np.asarray(albedo, dtype=np.float64) / math.pi * cos * visible
    return weight[:, None] * np.asarray(irradiance, dtype=np.float64)[None, :]


def reconstruction_preview(
    design: ProbeDesign, lighting: ReconstructedLighting, directions: np.ndarray
) -> np.ndarray:
    """The environment as the reconstruction sees it at equirect `directions` (h, 2h, 3): the
    sky's L̂ (unknown cells black) plus, when detected, the sun as a disk of radius
    `PREVIEW_SUN_PIXELS` pixel pitches and radiance Ê / Ω_disk."""
    c = np.nan_to_num(np.asarray(lighting.coefficients, dtype=np.float64), nan=0.0)
    out = probe_reconstruction(design, c, directions)
    if lighting.sun_detected:
        radius = PREVIEW_SUN_PIXELS * math.pi / directions.shape[0]
        solid_angle = 2.0 * math.pi * (1.0 - math.cos(radius))
        inside = directions @ np.asarray(lighting.sun_direction) >= math.cos(radius)
        out = np.array(out)
        out[inside] += np.asarray(lighting.sun_irradiance) / solid_angle
    return out


def estimator_key(key: PRNGKeyArray, index: int) -> PRNGKeyArray:
    """The training key of method `index` of a comparison (apart from its render keys)."""
    return jax.random.fold_in(key, 1000 + index)
