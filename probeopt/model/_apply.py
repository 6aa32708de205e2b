"""A reconstruction applied to one probe's real readings, and the prior estimate it needs.

`reconstruct_lighting` is what `probeopt reconstruct`, `capture`, `render` and `prt` call: from
one photo's coefficients c_i = π S_i / (ρ C_i) (per RGB channel, NaN where a patch was not
seen) and the sun's direction in the probe frame, the lighting as the chosen reconstruction
makes it. `train_estimator` fits the `LinearEstimator` of `PriorLinear` (and of
`SunAware(PriorLinear())`) for one design on samples of a prior, with the evaluation's
transport functions.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float, PRNGKeyArray

from ..design import ProbeDesign
from ..lighting import AbstractPrior
from ..sphere import SphereGrid, check_directions
from ._assign import default_temperature
from ._discrete import cell_basis
from ._estimator import LinearEstimator
from ._loss import ShadingLoss
from ._reconstruction import MIN_SIGNATURE, AbstractReconstruction, SunSight, check_reconstruction


@dataclasses.dataclass(frozen=True)
class ReconstructedLighting:
    """One probe's lighting as a reconstruction makes it.

    - `coefficients`: (k, 3) ĉ_i, W·sr⁻¹·m⁻², linear RGB: the sky's cell radiances (NaN where
      unknown: unseen under `PiecewiseConstant`).
    - `estimated`: (k,) which cells were filled by estimation rather than read.
    - `sun_direction`: (3,) ENU unit vector, or None (no sun known).
    - `sun_irradiance`: (3,) Ê, W·m⁻² at normal incidence, RGB (zeros without a sun term).
    - `sun_detected`: whether the sun term applies (False: below the horizon, behind a cloud,
      or its patch does not face it).
    - `reconstruction`: its `describe()`.
    """

    coefficients: np.ndarray
    estimated: np.ndarray
    sun_direction: np.ndarray | None
    sun_irradiance: np.ndarray
    sun_detected: bool
    reconstruction: dict


def ideal_sun_signature(
    design: ProbeDesign,
    direction: Float[ArrayLike, " 3"],
    *,
    cosine_integrals: Float[ArrayLike, " k"] | None = None,
) -> np.ndarray:
    """v_i = (n_i·s)⁺ [s ∈ P_i] / C_i (k,) of an ideal probe, sr⁻¹: with the exact C_i, or with
    the given `cosine_integrals` (e.g. the quadrature of the grid the readings were taken on);
    0 for a cell with C_i = 0."""
    from ..partition import nearest_cell

    s = np.asarray(direction, np.float64)
    cell = int(nearest_cell(s, np.asarray(design.directions, np.float64)))
    if cosine_integrals is None:
        from ..partition import cell_cosine_integrals, voronoi_topology

        topology = voronoi_topology(np.asarray(design.directions))
        cosine_integrals = cell_cosine_integrals(design.directions, design.normals, topology)
    c = float(np.asarray(cosine_integrals, np.float64)[cell])
    v = np.zeros(design.k)
    facing = max(float(np.asarray(design.normals, np.float64)[cell] @ s), 0.0)
    v[cell] = facing / c if c > 0 else 0.0
    return v


def reconstruct_lighting(
    design: ProbeDesign,
    coefficients: Float[ArrayLike, "k 3"],
    *,
    reconstruction: AbstractReconstruction,
    sun_direction: Float[ArrayLike, " 3"] | None = None,
    sun_signature: Float[ArrayLike, " k"] | None = None,
    estimator: LinearEstimator | None = None,
) -> ReconstructedLighting:
    """Apply `reconstruction` to one probe's piecewise-constant `coefficients` (k, 3)
    (W·sr⁻¹·m⁻², NaN for a patch that was not seen; a calibrated printed probe's may dip
    below 0).

    - `sun_direction`: (3,) the sun in the probe frame (ENU unit vector; below the horizon is
      allowed and gives no sun term); needed by a sun-aware reconstruction.
    - `sun_signature`: (k,) the coefficients a unit normal irradiance from the sun adds, for a
      printed probe (`probeopt.fabricate.Response.sun_signature`); default the ideal probe's
      (`ideal_sun_signature`).
    - `estimator`: the fitted `LinearEstimator` (`train_estimator`) of a reconstruction with a
      prior.
    """
    check_reconstruction(reconstruction)
    c = np.asarray(coefficients, np.float64)
    k = design.k
    if c.shape != (k, 3):
        raise ValueError(f"`coefficients` must have shape ({k}, 3), got {c.shape}")
    # Seen coefficients may be slightly negative: a printed probe's calibration Q mixes
    # patches (its readings S >= 0 are what `probeopt.capture.Readings` checks).
    seen = np.all(np.isfinite(c), axis=1)
    prior = reconstruction.prior
    if prior is not None and (estimator is None or estimator.k != k):
        raise ValueError(
            f"the {reconstruction.name!r} reconstruction needs a LinearEstimator fitted to this "
            f"design (k = {k}): `train_estimator`"
        )
    sight, s = None, None
    if reconstruction.uses_sun:
        if sun_direction is None:
            raise ValueError(f"the {reconstruction.name!r} reconstruction needs `sun_direction`")
        s = np.asarray(sun_direction, np.float64)
        check_directions("sun_direction", jnp.asarray(s))
        norm = float(np.linalg.norm(s))
        if s.shape != (3,) or not np.isfinite(norm) or norm == 0:
            raise ValueError(f"`sun_direction` must be a non-zero 3-vector, got {s.tolist()}")
        s = s / norm
        v = ideal_sun_signature(design, s) if sun_signature is None else sun_signature
        v = np.asarray(v, np.float64)
        if v.shape != (k,):
            raise ValueError(f"`sun_signature` must have shape ({k},), got {v.shape}")
        from ..partition import nearest_cell

        cell = int(nearest_cell(s, np.asarray(design.directions, np.float64)))
        facing = float(np.asarray(design.normals, np.float64)[cell] @ s)
        usable = bool(s[2] > 0 and facing >= MIN_SIGNATURE)
        sight = SunSight(
            jnp.asarray(np.repeat(s[None], 3, 0)),
            jnp.full(3, cell),
            jnp.asarray(np.repeat(v[None], 3, 0)),
            jnp.full(3, usable),
        )
    rows = jnp.asarray(np.where(seen[:, None], c, 0.0).T)  # (3, k): a row per channel
    out = _estimate(
        reconstruction, rows, jnp.asarray(seen), sight, estimator, jnp.asarray(design.directions)
    )
    coeff = np.asarray(out.coefficients, np.float64).T
    known = np.asarray(out.known).all(axis=0)
    coeff = np.where(known[:, None], coeff, np.nan)
    detected = bool(np.asarray(out.sun_detected).any())
    e = np.asarray(out.sun_irradiance, np.float64) if detected else np.zeros(3)
    return ReconstructedLighting(
        coefficients=coeff,
        estimated=np.asarray(out.estimated).any(axis=0) & known,
        sun_direction=s,
        sun_irradiance=e,
        sun_detected=detected,
        reconstruction=reconstruction.describe(),
    )


@eqx.filter_jit
def _estimate(reconstruction, rows, seen, sun, estimator, directions):
    """`reconstruction.estimate`, compiled once per design size (its solves and the sun
    estimate's per-anchor tables run as one program, not op by op)."""
    return reconstruction.estimate(
        rows, seen, sun=sun, estimator=estimator, directions=directions.astype(rows.dtype)
    )


@eqx.filter_jit
def _fit(prepared, directions, normals, grid, temperature):
    basis = cell_basis(directions, normals, grid, temperature)
    ct = basis.integrate(prepared.transport)
    return prepared.fit(basis, ct)


def train_estimator(
    design: ProbeDesign,
    prior: AbstractPrior,
    reconstruction: AbstractReconstruction,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray,
    n: int,
    loss: ShadingLoss | None = None,
) -> LinearEstimator:
    """Fit the prior estimate of `reconstruction` (one with a `prior`) for `design` on `n`
    samples of `prior` (the "train" split of `key`) on `grid`, for the shading error under
    `loss`'s transport (default the evaluation's `ShadingLoss`, luminance rows). A sun-aware
    reconstruction's estimate is fitted on the sky alone, with moments conditioned on the
    samples' suns (`SunMoments`)."""
    from ._evaluate import evaluation_loss, prepare_loss

    check_reconstruction(reconstruction)
    if reconstruction.prior is None:
        raise ValueError(f"the {reconstruction.name!r} reconstruction has no prior to train")
    k_samples, k_transport = jax.random.split(key)
    envs = prior.sample(k_samples, n, grid, split="train")
    loss = evaluation_loss(loss)
    loss = dataclasses.replace(loss, reconstruction=reconstruction)
    prepared = prepare_loss(loss, envs, grid, key=k_transport)
    return _fit(prepared, design.directions, design.normals, grid, default_temperature(grid.size))
