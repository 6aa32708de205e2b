"""From a probe's readings to its lighting: the design or printed probe, the sun, the prior
estimate, and `probeopt.model.reconstruct_lighting`.

A design file is an ideal probe: c_i = π S_i / (ρ C_i) with the exact cosine integrals, and
the sun's signature v_i = (n_i·s)⁺ [s ∈ P_i] / C_i. An exported folder is the printed probe: its
simulated `probeopt.fabricate.Response` calibrates the readings (c = π (Q S) / (ρ C)) and gives
the sun's signature through the real shell (`Response.sun_signature`), which leaks into
neighbouring patches.
"""

import os
from pathlib import Path

import numpy as np

from ..design import ProbeDesign
from ..fabricate import Response
from ..model import AbstractReconstruction, LinearEstimator, ReconstructedLighting
from ._readings import Readings
from ._sun import ProbeSun


def load_probe_design(path: str | os.PathLike) -> tuple[ProbeDesign, Response | None]:
    """The probe at `path`: a `probeopt.design/1` file (an ideal probe: no response), or a
    folder `probeopt export` wrote (its design and simulated response, if it has one)."""
    p = Path(path)
    if p.is_dir():
        from ..fabricate import ProbeExport

        export = ProbeExport.load(p)
        return export.design, export.response
    from ..design import load_design

    return load_design(p), None


def readings_reconstruction(sun_known: bool, all_seen: bool = True) -> AbstractReconstruction:
    """The reconstruction of a probe's readings when none is asked for (`probeopt reconstruct`
    and `probeopt capture`).

    - Every patch read: `SunAware()` when the sun's direction at the capture is known (the
      sun as a light, its cell's sky from its seen neighbours), else `PiecewiseConstant()`.
      `SunAware(PriorLinear())` scores better on held-out skies (Zürich 21 June, 14d: 0.78 %
      against 1.80 % shading error; experiments/reconstructions.py) but first trains a prior
      estimate for the site and date, so a bare request does without it.
    - Some patch unread (facing below the cameras, saturated, rejected): the same with the
      prior's estimate, `SunAware(PriorLinear())` or `PriorLinear()`, which fills the unread
      cells from the read ones and flags them as estimated (the others leave them unknown).
    """
    from ..model import PiecewiseConstant, PriorLinear, SunAware

    if all_seen:
        return SunAware() if sun_known else PiecewiseConstant()
    return SunAware(PriorLinear()) if sun_known else PriorLinear()


def fit_probe_estimator(
    design: ProbeDesign,
    prior,
    reconstruction: AbstractReconstruction,
    *,
    key,
    n: int | None = None,
    grid_size: int | None = None,
) -> LinearEstimator:
    """`probeopt.model.train_estimator` on `n` samples of `prior` (default
    `probeopt.optimize.ESTIMATOR_TRAIN`) on a Fibonacci grid of `grid_size` nodes (default
    `probeopt.optimize.ESTIMATOR_GRID_SIZE`)."""
    from ..model import train_estimator
    from ..optimize import ESTIMATOR_GRID_SIZE, ESTIMATOR_TRAIN
    from ..sphere import fibonacci_grid

    n = ESTIMATOR_TRAIN if n is None else n
    grid = fibonacci_grid(ESTIMATOR_GRID_SIZE if grid_size is None else grid_size)
    return train_estimator(design, prior, reconstruction, grid, key=key, n=n)


def _exact_cosine_integrals(design: ProbeDesign) -> np.ndarray:
    from ..partition import cell_cosine_integrals, voronoi_topology

    topology = voronoi_topology(np.asarray(design.directions))
    return np.asarray(cell_cosine_integrals(design.directions, design.normals, topology))


def reconstruct_readings(
    design: ProbeDesign,
    readings: Readings,
    *,
    reconstruction: AbstractReconstruction,
    sun: ProbeSun | None = None,
    response: Response | None = None,
    estimator: LinearEstimator | None = None,
) -> ReconstructedLighting:
    """The lighting `reconstruction` makes of `readings` (one per cell of `design`), with the
    `sun` in the probe frame (needed by a sun-aware reconstruction; below the horizon gives
    no sun term), the printed probe's `response` (None: the ideal probe) and the fitted
    `estimator` of a reconstruction with a prior."""
    from ..model import reconstruct_lighting

    if readings.k != design.k:
        raise ValueError(
            f"the readings have {readings.k} cells, the design {design.name!r} has k = {design.k}"
        )
    if response is not None and np.asarray(response.matrix).shape[0] != design.k:
        raise ValueError(f"the response is not for a k = {design.k} probe")
    if reconstruction.uses_sun and sun is None:
        raise ValueError(f"the {reconstruction.name!r} reconstruction needs the sun (`sun`)")
    c_int = (
        _exact_cosine_integrals(design)
        if response is None
        else np.asarray(response.cosine_integrals, np.float64)
    )
    coefficients = readings.coefficients(c_int, response=response)
    direction = signature = None
    if reconstruction.uses_sun:
        direction = sun.direction
        if response is not None:
            signature = response.sun_signature(direction, seen=readings.seen)
    return reconstruct_lighting(
        design,
        coefficients,
        reconstruction=reconstruction,
        sun_direction=direction,
        sun_signature=signature,
        estimator=estimator,
    )
