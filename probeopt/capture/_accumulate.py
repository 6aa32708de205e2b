"""Accumulation over frames: per patch, the weighted mean of its accepted frame values.

Frame f gives patch i a value S_i^f (linear, per channel) when the patch was fully visible,
unsaturated and found (`Observation.status == "ok"`). The estimate is

    S_i = Σ_f w_f S_i^f / Σ_f w_f,   w_f = V_f cos θ_f,

V_f ∈ {0, 1} the visibility of the whole sample disk (partial views are refused, so V_f is 0
or 1) and θ_f the view angle: head-on views see the disk largest and least foreshortened.
A patch no frame accepted has no estimate; the counts say why.
"""

import dataclasses
from collections import Counter

import numpy as np

OK = "ok"


@dataclasses.dataclass(frozen=True)
class Observation:
    """Patch `cell` in frame `frame`: `status` "ok", "saturated", "not found" or a
    `PatchView` status; `value` (c,) linear, `weight` w_f, `pixels`, `spread`."""

    frame: int
    cell: int
    status: str
    value: np.ndarray | None = None
    weight: float = 0.0
    pixels: int = 0
    spread: float = 0.0


class Accumulator:
    """Collects `Observation`s of k patches with c channels."""

    def __init__(self, k: int, channels: int = 3):
        self.k = k
        self.sums = np.zeros((k, channels))
        self.weights = np.zeros(k)
        self.squares = np.zeros((k, channels))
        self.seen = np.zeros(k, dtype=np.int64)
        self.statuses = [Counter() for _ in range(k)]

    def add(self, obs: Observation) -> None:
        self.statuses[obs.cell][obs.status] += 1
        if obs.status == OK and obs.value is not None and obs.weight > 0:
            self.sums[obs.cell] += obs.weight * obs.value
            self.squares[obs.cell] += obs.weight * obs.value**2
            self.weights[obs.cell] += obs.weight
            self.seen[obs.cell] += 1

    def values(self) -> np.ndarray:
        """(k, c) S_i, NaN for the patches no frame accepted."""
        w = self.weights[:, None]
        return np.where(w > 0, self.sums / np.where(w > 0, w, 1.0), np.nan)

    def relative_spread(self) -> np.ndarray:
        """(k,) the weighted standard deviation across frames over the mean (luminance-free:
        the largest over channels); NaN where unseen, 0 for a single frame."""
        mean = self.values()
        w = self.weights[:, None]
        var = np.where(w > 0, self.squares / np.where(w > 0, w, 1.0) - mean**2, np.nan)
        std = np.sqrt(np.maximum(var, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(mean > 0, std / np.where(mean > 0, mean, 1.0), 0.0)
        return np.where(self.seen > 0, np.nanmax(np.where(np.isnan(mean), 0, rel), axis=1), np.nan)

    def reason(self, cell: int, frames: int) -> str | None:
        """Why patch ``cell`` has no estimate (None when it has one)."""
        if self.seen[cell] > 0:
            return None
        counts = self.statuses[cell]
        if counts.get("saturated"):
            return (
                f"saturated in all {counts['saturated']} frames that saw it fully: lower the "
                "exposure"
            )
        if counts.get("not found"):
            return (
                f"no white patch where it was expected in {counts['not found']} frames (dirt, "
                "a shadow, or another probe)"
            )
        if counts:
            why = ", ".join(f"{status} in {n}" for status, n in sorted(counts.items()))
            return f"never seen fully in {frames} frames with the board ({why})"
        return "never seen: no frame showed the registration board"
