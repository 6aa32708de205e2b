"""Converters from probeopt's SH (real orthonormal, l-major, ENU) to real-time engines' SH-9.

All four engines use a Y-up world; we take GL = R · ENU (`enu_to_gl`: East → +X, Up → +Y,
North → −Z, optionally turned by ``heading_deg`` for the engines whose world frame the app
chooses: three.js, ARCore and Filament; ARKit's is fixed to North, see below). In that frame
each engine's basis is ±K_j · poly_j(x, y, z) with
poly = (1, y, z, x, xy, yz, 3z² − 1, xz, x² − y²) and
K = (0.282095, 0.488603 ×3, 1.092548 ×2, 0.315392, 1.092548, 0.546274):

- **three.js** `LightProbe.sh` (`SphericalHarmonics3`, 9 × `Vector3` RGB, `toArray` interleaved):
  radiance coefficients in the positive basis (`getBasisAt`); the shader's
  `shGetIrradianceAt` applies the cosine convolution (0.886227 = π K_0, 1.023328 = 2π/3 K_1,
  0.858086 = 2 · π/4 · K_4, …) and returns irradiance E; the Lambert BRDF multiplies by ρ/π.
- **ARCore** `LightEstimate.getEnvironmentalHdrAmbientSphericalHarmonics()` (27 floats, 9 × RGB
  interleaved): radiance coefficients in a basis with the Condon–Shortley sign (−1)^m (Filament's
  convention); the ARCore samples pre-multiply by (0.282095, −0.325735, 0.325735, −0.325735,
  0.273137, −0.273137, 0.078848, −0.273137, 0.136569) = (−1)^m (Â_l/π) K_j and evaluate the
  polynomial, giving E/π.
- **ARKit** `ARDirectionalLightEstimate.sphericalHarmonicsCoefficients` (27 floats, planar:
  9 R, then 9 G, then 9 B). Apple documents only the layout; we *assume* the positive basis
  and radiance coefficients, as three.js, in ARKit's world frame with
  `ARWorldTrackingConfiguration.worldAlignment = .gravityAndHeading`: Apple defines its axes as
  x East, y Up (against gravity), z South, (0, 0, −1) pointing to true North; that is GL above
  with heading 0, whatever way the device faced. The frame is North-fixed, so a heading does not
  apply to ARKit (`engine_matrix` refuses one). A `.gravity`-aligned session's −Z is instead the
  camera's initial direction: it needs the app's own heading, and the threejs matrix (the same
  basis) turned by it, laid out planar.
- **Filament** `cmgen --sh-shader` / `IndirectLight::Builder::irradiance(3, sh)` (9 × RGB):
  pre-convolved and pre-scaled, f_j = (Â_l/π) K_j c_j (Filament's (−1)^m in its basis and in its
  polynomial factors cancel), so the shader's `Irradiance_SphericalHarmonics(n)` =
  Σ_j f_j poly_j(n) = E(n)/π.
"""

import math
from typing import Literal

import numpy as np

from ..model import cosine_lobe_sh
from ..sphere import gauss_legendre_grid, sh_basis
from ._lookup import enu_to_gl

Engine = Literal["threejs", "arcore", "arkit", "filament"]
ENGINES = ("threejs", "arcore", "arkit", "filament")
#: The engines whose SH live in a North-fixed world frame (no heading applies).
NORTH_FIXED = ("arkit",)

#: The positive constants K_j of the nine SH-9 polynomials (1, y, z, x, xy, yz, 3z²−1, xz, x²−y²).
K9 = np.array(
    [
        0.5 / math.sqrt(math.pi),
        math.sqrt(3.0 / (4.0 * math.pi)),
        math.sqrt(3.0 / (4.0 * math.pi)),
        math.sqrt(3.0 / (4.0 * math.pi)),
        0.5 * math.sqrt(15.0 / math.pi),
        0.5 * math.sqrt(15.0 / math.pi),
        0.25 * math.sqrt(5.0 / math.pi),
        0.5 * math.sqrt(15.0 / math.pi),
        0.25 * math.sqrt(15.0 / math.pi),
    ]
)
#: (−1)^m for the SH-9 indices (m = 0, −1, 0, 1, −2, −1, 0, 1, 2).
CONDON_SHORTLEY9 = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0])
_DEGREE9 = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])


def sh_rotation_matrix(rotation: np.ndarray, lmax: int) -> np.ndarray:
    """M (n, n), n = (lmax + 1)², with M_ji = ∫ Y_j(R ω) Y_i(ω) dω: if L(ω) = Σ_i c_i Y_i(ω)
    then L = Σ_j (M c)_j Y_j(R ω), the coefficients in the frame ω' = R ω. Exact (a product
    Gauss–Legendre rule integrates the degree-2 lmax polynomials without error)."""
    import jax.numpy as jnp

    grid = gauss_legendre_grid(lmax + 2)
    w = np.asarray(grid.weights)
    d = np.asarray(grid.directions)
    y = np.asarray(sh_basis(jnp.asarray(d), lmax))
    yr = np.asarray(sh_basis(jnp.asarray(d @ np.asarray(rotation).T), lmax))
    return (yr * w[:, None]).T @ y


def engine_heading(engine: Engine, heading_deg: float) -> float:
    """The heading that applies to `engine`: `heading_deg` for an app-chosen world frame, 0 for
    a North-fixed one (`NORTH_FIXED`)."""
    return 0.0 if engine in NORTH_FIXED else float(heading_deg)


def engine_matrix(engine: Engine, *, heading_deg: float = 0.0) -> np.ndarray:
    """The (9, 9) matrix A with engine coefficients e_j = Σ_i A_ji c_i per colour channel, for
    probeopt SH-9 coefficients c (radiance, ENU); see the module docstring for each engine.

    `heading_deg` h (degrees clockwise from North) is the azimuth of the engine's −Z axis, for
    the engines whose world frame the app chooses; a nonzero h for a North-fixed engine
    (`NORTH_FIXED`: ARKit's `.gravityAndHeading` frame) raises ValueError."""
    if engine not in ENGINES:
        raise ValueError(f"`engine` must be one of {ENGINES}, got {engine!r}")
    if engine in NORTH_FIXED and heading_deg != 0.0:
        raise ValueError(
            f"`heading_deg` does not apply to {engine!r}, got {heading_deg!r}: its SH live in "
            "ARKit's .gravityAndHeading world frame, fixed to North (x East, y Up, z South)"
        )
    rotate = sh_rotation_matrix(enu_to_gl(heading_deg), 2)
    a_hat = cosine_lobe_sh(2)[_DEGREE9]
    scale = {
        "threejs": np.ones(9),
        "arkit": np.ones(9),
        "arcore": CONDON_SHORTLEY9,
        "filament": a_hat / math.pi * K9,
    }[engine]
    return scale[:, None] * rotate


def sh_to_engine(coefficients, engine: Engine, *, heading_deg: float = 0.0) -> np.ndarray:
    """Convert SH radiance coefficients c_lm (ENU; shape (n,) or (n, 3) with n >= 9, only
    l <= 2 used) to ``engine``'s array:

    - "threejs": (9, 3) (or (9,)) — `LightProbe.sh.coefficients[j]` = Vector3(r, g, b);
    - "arcore": (27,) RGB interleaved (r0, g0, b0, r1, …) as ARCore returns;
    - "arkit": (27,) planar (r0..r8, g0..g8, b0..b8);
    - "filament": (9, 3) pre-scaled irradiance SH (`cmgen --sh-shader`).

    Monochrome (n,) input gives (9,) for three.js/Filament and (9,) for ARCore/ARKit as well.
    `heading_deg`: see `engine_matrix` (ARKit's frame is North-fixed: only 0 is accepted).
    """
    c = np.asarray(coefficients, dtype=np.float64)
    if c.ndim not in (1, 2) or c.shape[0] < 9 or (c.ndim == 2 and c.shape[1] != 3):
        raise ValueError(
            f"`coefficients` must have shape (n,) or (n, 3) with n >= 9, got {c.shape}"
        )
    e = np.tensordot(engine_matrix(engine, heading_deg=heading_deg), c[:9], axes=1)
    if c.ndim == 1:
        return e
    if engine == "arcore":
        return e.reshape(-1)
    if engine == "arkit":
        return e.T.reshape(-1)
    return e
