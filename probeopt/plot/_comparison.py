"""The render comparison figure, in the style of Calian et al. 2013, Figures 4 and 5."""

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle


def comparison_figure(
    names: Sequence[str],
    renders: Sequence[np.ndarray],
    reconstructions: Sequence[np.ndarray],
    *,
    crop: tuple[int, int, int, int],
    errors: Sequence[np.ndarray | None],
    metrics: Sequence[Mapping[str, float] | None],
    error_max: float | None = None,
    column_inches: float = 2.4,
) -> Figure:
    """A row per view, a column per method: the render with an inset of the environment as the
    method sees it (top), a zoom on the crop rectangle (middle) and the error against the
    ground truth (bottom), with the relative RMSE and the shadow error in the title.

    **Arguments:**

    - `names`: q method names (the first is usually "ground truth").
    - `renders`: q tone-mapped sRGB images (H, W, 3) uint8.
    - `reconstructions`: q equirect previews (h, 2h, 3) uint8 (the probe's L̂, SH-25's
      reconstruction, the true lighting for the ground truth).
    - `crop`: (row0, row1, col0, col1), the zoomed rectangle in pixels.
    - `errors`: q per-pixel error maps (H, W) (e.g. |I − G| luminance / mean G), None for the
      reference column.
    - `metrics`: q mappings with "relative_rmse" and "shadow_rmse" (fractions), or None.
    - `error_max`: the top of the error colour scale (default: the 99th percentile of all).
    - `column_inches`: width of one column.

    **Returns:** a `matplotlib.figure.Figure` (no pyplot state).
    """
    q = len(names)
    if not (len(renders) == len(reconstructions) == len(errors) == len(metrics) == q) or q == 0:
        raise ValueError(
            "`names`, `renders`, `reconstructions`, `errors` and `metrics` must have the same "
            f"non-zero length, got {q}, {len(renders)}, {len(reconstructions)}, {len(errors)}, "
            f"{len(metrics)}"
        )
    r0, r1, c0, c1 = crop
    shown = [e for e in errors if e is not None]
    if error_max is None:
        error_max = (
            float(np.percentile(np.concatenate([e.ravel() for e in shown]), 99)) if shown else 1.0
        )
        error_max = error_max if error_max > 0 else 1.0
    h, w = renders[0].shape[:2]
    fig = Figure(figsize=(column_inches * q, column_inches * (2 + h / w) + 0.6))
    grid = fig.add_gridspec(3, q, height_ratios=[h / w, 1, 1], hspace=0.25, wspace=0.05)
    image = None
    for j in range(q):
        top = fig.add_subplot(grid[0, j])
        top.imshow(renders[j], interpolation="nearest")
        top.add_patch(
            Rectangle((c0 - 0.5, r0 - 0.5), c1 - c0, r1 - r0, fill=False, edgecolor="yellow", lw=1)
        )
        title = names[j]
        m = metrics[j]
        if m is not None:
            title += (
                f"\nrRMSE {100 * m['relative_rmse']:.1f}%  shadow {100 * m['shadow_rmse']:.1f}%"
            )
        top.set_title(title, fontsize=8)
        inset = top.inset_axes((0.0, 0.0, 0.45, 0.225))
        inset.imshow(reconstructions[j], interpolation="nearest")
        for ax in (top, inset):
            ax.set_xticks([])
            ax.set_yticks([])
        middle = fig.add_subplot(grid[1, j])
        middle.imshow(renders[j][r0:r1, c0:c1], interpolation="nearest")
        middle.set_xticks([])
        middle.set_yticks([])
        bottom = fig.add_subplot(grid[2, j])
        bottom.set_xticks([])
        bottom.set_yticks([])
        if errors[j] is None:
            bottom.set_axis_off()
            bottom.text(0.5, 0.5, "reference", ha="center", va="center", fontsize=8)
        else:
            image = bottom.imshow(errors[j], cmap="magma", vmin=0.0, vmax=error_max)
    if image is not None:
        bar = fig.colorbar(image, ax=[fig.axes[-1]], fraction=0.05, pad=0.02)
        bar.ax.tick_params(labelsize=6)
        bar.set_label("|error| / mean", fontsize=7)
    return fig
