"""The optimizer's loss history, with the validation loss of every start's final design."""

import math
from collections.abc import Mapping, Sequence

import numpy as np
from jaxtyping import ArrayLike, Float
from matplotlib.axes import Axes
from matplotlib.figure import Figure


def _finite(value) -> bool:
    return value is not None and math.isfinite(float(value)) and float(value) > 0


#: The least gap between two start labels, as a fraction of the log axis's height (the
#: labels' text is about 3 % of the default figure's axes high).
LABEL_GAP = 0.05


def _label_heights(values: Sequence[float], ylim: tuple[float, float]) -> list[float]:
    """Heights for labels at `values` on a log axis spanning `ylim`: each at its value, moved
    up just enough to keep `LABEL_GAP` from the one below (close validation losses would
    print their names on top of each other)."""
    gap = LABEL_GAP * (math.log10(ylim[1]) - math.log10(ylim[0]))
    order = sorted(range(len(values)), key=lambda i: values[i])
    heights = [0.0] * len(values)
    floor = -math.inf
    for i in order:
        floor = max(math.log10(values[i]), floor + gap)
        heights[i] = 10.0**floor
    return heights


def plot_loss_history(
    history: Float[ArrayLike, " steps"],
    *,
    ax: Axes | None = None,
    label: str | None = None,
    name: str | None = None,
    start: str | None = None,
    starts: Sequence[Mapping] | None = None,
) -> Axes:
    """The training loss against the optimizer step, on a log scale.

    **Arguments:**

    - `history`: (steps,) the training loss (hard objective, without penalty) at every step of
      one start (`Solution.history`: the winning start's).
    - `label`: the curve's legend label (default: "training loss", with `start` when given).
    - `name`, `start`: the design's name ("optimized-k14-from-14d-indoor") and the start the
      curve belongs to ("14d-indoor"), shown in the title.
    - `starts`: the summaries of every start (`Solution.starts`, or the design's provenance
      "starts": dicts with "name", "train_loss", "val_loss"). The optimizer records the
      validation loss once per start, of its final design, not per step: each is drawn as a
      marker after the last step (the winner, `start`, filled), labelled with its name; a start
      whose design failed the checks (no validation loss) is left out.
    """
    if ax is None:
        ax = Figure(figsize=(6.5, 3.8), layout="constrained").add_subplot()
    h = np.asarray(history, dtype=np.float64)
    if label is None:
        label = "training loss" + ("" if start is None else f" (start {start})")
    ax.plot(np.arange(len(h)), h, label=label)
    last = max(len(h) - 1, 0)
    shown = [s for s in starts or () if _finite(s.get("val_loss"))]
    if shown:
        ax.scatter(
            [], [], marker="o", s=22, edgecolor="tab:red", facecolor="none",
            label="validation loss of each start's final design, ★ the winner\n"
            "(recorded once per start, not per step)",
        )  # fmt: skip
    for summary in shown:
        winner = summary.get("name") == start
        ax.scatter(
            [last], [float(summary["val_loss"])], marker="*" if winner else "o",
            s=70 if winner else 22, edgecolor="tab:red",
            facecolor="tab:red" if winner else "none", zorder=3,
        )  # fmt: skip
    ax.set_yscale("log")
    heights = _label_heights([float(s["val_loss"]) for s in shown], ax.get_ylim())
    for summary, height in zip(shown, heights, strict=True):
        winner = summary.get("name") == start
        ax.annotate(
            str(summary.get("name")) + (" (winner)" if winner else ""),
            (last, float(summary["val_loss"])),
            xytext=(last + 0.03 * max(last, 1), height),
            va="center",
            fontsize=6.5,
            fontweight="bold" if winner else "normal",
        )
    if shown:
        ax.set_xlim(-0.02 * last, 1.3 * last if last else 1.0)  # room for the start names
    ax.set_xlabel("step")
    ax.set_ylabel("loss (hard objective)")
    ax.grid(True, which="both", linewidth=0.3)
    if name is not None or start is not None:
        title = name or ""
        if start is not None:
            title += ("\n" if title else "") + f"training curve of the winning start: {start}"
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best")  # away from the curve and the start markers
    return ax
