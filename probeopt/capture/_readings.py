"""A probe's readings, `probeopt.readings/1`: what each patch reflected, before any conversion.

```json
{"schema": "probeopt.readings/1", "albedo": ρ,
 "cells": [{"cell": 0, "radiance": [r, g, b]}, {"cell": 1, "radiance": null}, ...]}
```

`radiance` is S_i, the radiance the white patch i reflects, W·sr⁻¹·m⁻² (or the camera's
relative units), linear RGB, null for a patch that was not read. A Lambertian patch of albedo ρ
under the lighting L reflects S_i = ρ/π ∫_{P_i} L(ω)(n_i·ω)⁺ dω, so the coefficient it implies is
c_i = π S_i / (ρ C_i) (ideal probe), or c = π (Q S) / (ρ C) through a printed probe's
calibration Q (`Readings.coefficients`). `probeopt capture` writes the file (readings.json:
S = exposure · the patch's linear value) and `probeopt reconstruct` reads it.
"""

import dataclasses
import json
import math
import os

import numpy as np

from .._atomic import write_text

READINGS_SCHEMA = "probeopt.readings/1"


@dataclasses.dataclass(frozen=True, eq=False)
class Readings:
    """One probe's patch readings.

    - `albedo`: ρ ∈ (0, 1] of the white patches.
    - `radiance`: (k, 3) S_i, W·sr⁻¹·m⁻², linear RGB; NaN rows for patches not read.
    """

    albedo: float
    radiance: np.ndarray

    def __post_init__(self):
        s = np.asarray(self.radiance, np.float64)
        if s.ndim != 2 or s.shape[1] != 3 or s.shape[0] < 1:
            raise ValueError(f"`radiance` must have shape (k, 3), got {s.shape}")
        rows = np.isnan(s).any(axis=1)
        if np.any(np.isnan(s[rows]).sum(axis=1) != 3):
            raise ValueError("`radiance` must be NaN on a whole row (a patch not read) or nowhere")
        if not np.all(np.isfinite(s[~rows])) or np.any(s[~rows] < 0):
            raise ValueError("`radiance` must be finite and >= 0 on the patches read")
        if not (isinstance(self.albedo, int | float) and 0.0 < self.albedo <= 1.0):
            raise ValueError(f"`albedo` must lie in (0, 1], got {self.albedo!r}")
        object.__setattr__(self, "radiance", s)

    @property
    def k(self) -> int:
        return self.radiance.shape[0]

    @property
    def seen(self) -> np.ndarray:
        """(k,) whether each patch was read."""
        return ~np.isnan(self.radiance).any(axis=1)

    def coefficients(self, cosine_integrals, *, response=None) -> np.ndarray:
        """c (k, 3), W·sr⁻¹·m⁻², NaN where not read: π S_i / (ρ C_i) with the cosine integrals
        C_i (k,) sr, or through a printed probe's `probeopt.fabricate.Response` π (Q_s S)_i /
        (ρ C_i), Q_s its calibration refitted on the patches read (`calibration_for`)."""
        c = np.asarray(cosine_integrals, np.float64)
        if c.shape != (self.k,):
            raise ValueError(f"`cosine_integrals` must have shape ({self.k},), got {c.shape}")
        seen = self.seen
        s = self.radiance[seen]
        if response is not None:
            if np.asarray(response.calibration).shape != (self.k, self.k):
                raise ValueError(
                    f"the response is for k = {len(response.calibration)} patches, the "
                    f"readings have {self.k}"
                )
            s = response.calibration_for(seen) @ s
        out = np.full((self.k, 3), np.nan)
        out[seen] = np.pi * s / (self.albedo * c[seen, None])
        return out

    def to_json(self) -> dict:
        cells = [
            {"cell": i, "radiance": [float(v) for v in row] if ok else None}
            for i, (row, ok) in enumerate(zip(self.radiance, self.seen, strict=True))
        ]
        return {"schema": READINGS_SCHEMA, "albedo": float(self.albedo), "cells": cells}


def save_readings(path: str | os.PathLike, readings: Readings) -> None:
    """Write `readings` atomically as `probeopt.readings/1` JSON."""
    write_text(path, json.dumps(readings.to_json(), indent=1) + "\n")


def _number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def load_readings(path: str | os.PathLike, *, k: int | None = None) -> Readings:
    """Read a `probeopt.readings/1` file; with `k`, check it has one entry per cell 0..k−1.

    **Raises:** `ValueError` naming the file and the field: a wrong schema, an albedo outside
    (0, 1], a cell missing, repeated or out of range, a radiance that is not null or 3 finite
    numbers >= 0.
    """
    where = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            data = json.loads(f.read())
    except (OSError, ValueError) as err:
        raise ValueError(f"{where}: not a readable {READINGS_SCHEMA} file ({err})") from None
    if not isinstance(data, dict) or data.get("schema") != READINGS_SCHEMA:
        got = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{where}: `schema` must be {READINGS_SCHEMA!r}, got {got!r}")
    albedo = data.get("albedo")
    if not _number(albedo) or not 0.0 < albedo <= 1.0:
        raise ValueError(f"{where}: `albedo` must be a number in (0, 1], got {albedo!r}")
    cells = data.get("cells")
    if not isinstance(cells, list) or not cells:
        raise ValueError(f"{where}: `cells` must be a non-empty list of {{cell, radiance}}")
    n = len(cells) if k is None else k
    if len(cells) != n:
        raise ValueError(f"{where}: `cells` has {len(cells)} entries, the design has k = {n} cells")
    radiance = np.full((n, 3), np.nan)
    done = np.zeros(n, bool)
    for entry in cells:
        index = entry.get("cell") if isinstance(entry, dict) else None
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < n:
            raise ValueError(
                f"{where}: `cells[].cell` must be an integer 0..{n - 1} (one per design cell), "
                f"got {index!r}"
            )
        if done[index]:
            raise ValueError(f"{where}: `cells[].cell` {index} appears twice")
        done[index] = True
        value = entry.get("radiance", "missing")
        if value is None:
            continue
        if (
            not isinstance(value, list)
            or len(value) != 3
            or not all(_number(v) for v in value)
            or any(v < 0 for v in value)
        ):
            raise ValueError(
                f"{where}: cell {index} `radiance` must be null or 3 finite numbers >= 0 "
                f"(linear RGB, W sr^-1 m^-2), got {value!r}"
            )
        radiance[index] = value
    return Readings(float(albedo), radiance)
