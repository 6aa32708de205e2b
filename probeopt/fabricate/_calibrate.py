"""The export's calibration: Q fitted on a prior's own environments (issue 15, items 3 and 6).

The white-noise Q (`calibration_matrix`) treats every environment as equally likely at every
direction; a printed 110d probe leaks about a third of each patch's response from its
neighbours, and undoing that for white noise costs more than the priors' smooth skies need.
Fitted on N training environments L_n of the priors the probe is meant for (split "train",
disjoint from the check's held-out "test" draw), Q is `Response.fitted_on`'s

    Q = argmin Σ_n |Q M_b L_n − B L_n|² / |B L_n|² + μ (the white-noise fit),

with the sun in L_n as the radiance E / w_j* at the grid node j* nearest it (so that Q also
maps the sun's leakage, as the piecewise-constant reconstruction and `ShadingCheck` read it;
`SunAware` removes the sun exactly through `Response.sun_signature` with the same Q) and each
sample scaled by 1 / |B L_n| so that bright suns do not outweigh rooms. The target is B, the
samples' own view below the horizon (``aim="samples"``): the page hides the ground, and Q
learns it from the rest.

Which priors: the design's own (`ProbeDesign.prior`) when it records one and it can be rebuilt,
else the priors of `default_check` (the Zürich sun path of 21 June and rooms), the ones the
geometry search scores on.
"""

import dataclasses
import functools
import json

import numpy as np

from ._check import CHECK_SITE

#: Training environments per prior (the large-k study: 256 per prior bring the printed 110d
#: within 1.25x of its ideal on both priors at R = 30 mm).
CALIBRATION_SAMPLES = 256


def calibration_priors(design) -> tuple[dict, str]:
    """({name: prior}, description) of the priors the export fits Q on for ``design``."""
    from ..lighting import IndoorPrior, SunPathPrior
    from ..lighting.priors import prior_from_json

    if design is not None and design.prior is not None:
        described = design.prior.to_json()
        try:
            prior = prior_from_json(described)
        except (ValueError, OSError):
            prior = None
        if prior is not None:
            return {str(described.get("kind", "design")): prior}, "design"
    lat, lon, date = CHECK_SITE
    return {
        "sunpath": SunPathPrior(lat, lon, dates=[date]),
        "indoor": IndoorPrior(),
    }, "check"


@functools.cache
def _samples(priors_json: str, grid_size: int, n: int) -> np.ndarray:
    import jax

    from ..lighting.images import LUMA
    from ..lighting.priors import prior_from_json
    from ..sphere import fibonacci_grid

    grid = fibonacci_grid(grid_size)
    directions = np.asarray(grid.directions, np.float64)
    w = np.asarray(grid.weights, np.float64)
    luma = np.asarray(LUMA, np.float64)
    rows = []
    for j, described in enumerate(json.loads(priors_json)):
        prior = prior_from_json(described)
        key = jax.random.fold_in(jax.random.key(7), j)
        envs = prior.sample(key, n, grid, split="train")
        sky = np.asarray(envs.radiance, np.float64) @ luma
        if envs.sun_direction is not None:
            sun = np.asarray(envs.sun_direction, np.float64)
            e = np.asarray(envs.sun_irradiance, np.float64) @ luma
            node = np.argmax(sun @ directions.T, axis=1)
            sky[np.arange(n), node] += e / w[node]
        rows.append(sky)
    return np.concatenate(rows)


def calibration_samples(priors: dict, grid_size: int, n: int = CALIBRATION_SAMPLES) -> np.ndarray:
    """L (b, grid_size): ``n`` "train" environments of each prior in ``priors`` ({name:
    prior}), luminance radiance on `fibonacci_grid(grid_size)`, the sun at its nearest node
    (module docstring); cached per process."""
    described = json.dumps([p.describe() for p in priors.values()], sort_keys=True)
    return _samples(described, grid_size, n)


def prior_calibration(
    response, radiance: np.ndarray, *, source: str | None = None, priors: dict | None = None
):
    """``response`` with Q fitted on ``radiance`` (b, n) (`calibration_samples`), each sample
    scaled by 1 / |B L_n| (module docstring). ``source`` ("design" or "check") and ``priors``
    ({name: prior}) are recorded in `Response.calibration_priors` (response.json)."""
    ideal = radiance @ np.asarray(response.ideal, np.float64).T
    scale = np.linalg.norm(ideal, axis=1)
    keep = scale > 0
    fitted = response.fitted_on(radiance[keep] / scale[keep, None], aim="samples")
    record = {
        "source": source,
        "samples": int(keep.sum()),
        "priors": None if priors is None else [p.describe() for p in priors.values()],
    }
    return dataclasses.replace(fitted, calibration_priors=record)
