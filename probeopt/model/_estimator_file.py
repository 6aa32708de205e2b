"""The prior estimate's file, `probeopt.estimator/2`: saved beside the design it was fitted to.

```json
{"schema": "probeopt.estimator/2", "design": NAME, "k": k, "reconstruction": {...},
 "prior": {...}, "noise": σ, "shrinkage": λ,
 "second_moment": [[...k...] × k], "cross_moment": [[...k...] × k],
 "sun": {"anchors": [[x, y, z] × b], "second_moments": [[[...k...] × k] × b]} | null}
```

The moments are those of `LinearEstimator` (docs/formats.md); any subset of seen patches is
solved from them when the lighting is reconstructed. `sun` holds a sun-aware estimate's
`SunMoments`. Version 1 (no `sun`) is still read, as an estimate without them.
"""

import json
import os
import pathlib

import jax.numpy as jnp
import numpy as np

from .._atomic import write_text
from ..design import ProbeDesign
from ._estimator import LinearEstimator, SunMoments

ESTIMATOR_SCHEMA = "probeopt.estimator/2"
#: The versions `load_estimator` reads.
READABLE_ESTIMATOR_SCHEMAS = ("probeopt.estimator/1", ESTIMATOR_SCHEMA)


def save_estimator(
    path: str | os.PathLike,
    estimator: LinearEstimator,
    design: ProbeDesign,
    *,
    reconstruction: dict,
    prior: dict,
) -> None:
    """Write `estimator` (fitted to `design`) atomically as `probeopt.estimator/2` JSON, with
    the reconstruction and prior it was fitted for (their `describe()`)."""
    text = estimator_json(estimator, design, reconstruction=reconstruction, prior=prior)
    write_text(path, text)


def estimator_json(
    estimator: LinearEstimator, design: ProbeDesign, *, reconstruction: dict, prior: dict
) -> str:
    """The `probeopt.estimator/2` document of `save_estimator`, as text."""
    sun = estimator.sun
    data = {
        "schema": ESTIMATOR_SCHEMA,
        "design": design.name,
        "k": design.k,
        "directions": np.asarray(design.directions, np.float64).tolist(),
        "reconstruction": reconstruction,
        "prior": prior,
        "noise": estimator.noise,
        "shrinkage": float(estimator.shrinkage),
        "second_moment": np.asarray(estimator.second_moment, np.float64).tolist(),
        "cross_moment": np.asarray(estimator.cross_moment, np.float64).tolist(),
        "sun": None
        if sun is None
        else {
            "anchors": np.asarray(sun.anchors, np.float64).tolist(),
            "second_moments": np.asarray(sun.second_moments, np.float64).tolist(),
        },
    }
    return json.dumps(data, indent=1) + "\n"


def load_estimator(
    path: str | os.PathLike, design: ProbeDesign | None = None
) -> tuple[LinearEstimator, dict]:
    """Read a `probeopt.estimator/2` (or /1) file: the estimator and its JSON header (design, prior,
    reconstruction). With `design`, check it was fitted to this design (same k and cells)."""
    try:
        data = json.loads(pathlib.Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ValueError(
            f"{os.fspath(path)}: not a readable {ESTIMATOR_SCHEMA} file ({err})"
        ) from None
    if not isinstance(data, dict) or data.get("schema") not in READABLE_ESTIMATOR_SCHEMAS:
        raise ValueError(f"{os.fspath(path)}: expected schema {ESTIMATOR_SCHEMA!r}")
    try:
        k = int(data["k"])
        sxx = np.asarray(data["second_moment"], np.float64)
        syx = np.asarray(data["cross_moment"], np.float64)
        sun = data.get("sun")
        if sun is not None:
            anchors = np.asarray(sun["anchors"], np.float64)
            moments = np.asarray(sun["second_moments"], np.float64)
            b = anchors.shape[0]
            if anchors.shape != (b, 3) or moments.shape != (b, k, k) or b == 0:
                raise ValueError(f"sun: anchors must be b×3 and second_moments b×{k}×{k}")
            sun = SunMoments(jnp.asarray(anchors), jnp.asarray(moments))
        estimator = LinearEstimator(
            jnp.asarray(sxx),
            jnp.asarray(syx),
            jnp.asarray(float(data["shrinkage"])),
            float(data["noise"]),
            sun,
        )
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise ValueError(f"{os.fspath(path)}: malformed {ESTIMATOR_SCHEMA} file ({err})") from None
    if sxx.shape != (k, k) or syx.shape != (k, k):
        raise ValueError(f"{os.fspath(path)}: the moments must be {k}×{k}")
    if design is not None:
        fitted = np.asarray(data.get("directions", []), np.float64).reshape(-1, 3)
        ours = np.asarray(design.directions, np.float64)
        same = fitted.shape == ours.shape and np.allclose(fitted, ours, atol=1e-9)
        if not same:
            raise ValueError(
                f"{os.fspath(path)}: fitted to design {data.get('design')!r} (k = {k}), not to "
                f"{design.name!r} (k = {design.k})"
            )
    header = {key: data.get(key) for key in ("design", "k", "reconstruction", "prior")}
    return estimator, header
