"""The optimizer's loss history."""

import numpy as np
from jaxtyping import ArrayLike, Float
from matplotlib.axes import Axes
from matplotlib.figure import Figure


def plot_loss_history(
    history: Float[ArrayLike, " steps"], *, ax: Axes | None = None, label: str | None = None
) -> Axes:
    """The training loss against the optimizer step, on a log scale."""
    if ax is None:
        ax = Figure(figsize=(6, 3.5), layout="constrained").add_subplot()
    h = np.asarray(history, dtype=np.float64)
    ax.plot(np.arange(len(h)), h, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("training loss (hard objective)")
    ax.grid(True, which="both", linewidth=0.3)
    if label is not None:
        ax.legend()
    return ax
