"""The result of a design run."""

import equinox as eqx
import numpy as np
from jaxtyping import Float

from ..design import Metadata, ProbeDesign
from ._outcome import Outcome


class Solution(eqx.Module):
    """What `probeopt.optimize.design` returns.

    **Fields:**

    - `design`: the best `ProbeDesign` (lowest validation loss among the feasible starts, or the
      best preset unchanged: outcome `preset_kept`), with
      `prior` = the prior's description and `provenance` recording the loss, key, sizes,
      constraints, metrics and the probeopt/jax versions.
    - `outcome`: an `Outcome` item; `Outcome[solution.outcome]` is its message.
    - `history`: (steps,) the training loss (without penalty) at every step of the best start.
    - `train_metrics`, `val_metrics`, `test_metrics`: {"radiance", "shading", "shadow"} errors
      (see `probeopt.model.design_metrics`) on the training, the validation and the held-out
      environments. The validation environments chose the winner, so only `test_metrics` is an
      unbiased estimate. For an `HDRIPrior` the training environments are the training files
      (augmented) and the held-out ones are the held-out files: train against held-out-file
      error. `test_metrics` is None when the prior holds out no file (`test_fraction=0`).
    - `validation`: how the winner was chosen and what the test metrics measure, a sentence.
    - `cv_loss`: with validation by file (`folds`), the returned design's cross-validated loss
      (its start's mean validation loss on the files each fold held out, or the kept
      preset's); None otherwise.
    - `starts`: one summary dict per start: name, final train loss, validation loss (None
      where the start's design failed the checks), outcome name.
    """

    design: ProbeDesign
    outcome: Outcome
    history: Float[np.ndarray, " steps"]
    train_metrics: dict[str, float]
    val_metrics: dict[str, float]
    test_metrics: dict[str, float] | None
    starts: tuple[Metadata, ...] = eqx.field(static=True)
    validation: str = eqx.field(static=True, default="")
    cv_loss: float | None = eqx.field(static=True, default=None)

    @property
    def message(self) -> str:
        """The outcome's message."""
        return Outcome[self.outcome]
