"""The render comparison figure, in the style of Calian et al. 2013, Figures 4 and 5."""

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

# Negative pixels of an inset (SH ringing) are painted in this colour (RGB, 0–255) and counted.
NEGATIVE_COLOUR = (40, 90, 220)
#: The caption under the figure: what each number in the column titles measures.
METRICS_CAPTION = (
    "rRMSE: relative RMSE ‖I − G‖ / ‖G‖ of the render I against the ground truth G over the "
    "object's pixels (RGB). Shadow-region error: the same over the cast-shadow pixels only (they "
    "face the sun but their ray to it is blocked; without a sun, those receiving under half the "
    "unoccluded irradiance). G is dark there, so a method that fills the shadows with light "
    "scores above 100 %. Insets: the environment as each method sees it."
)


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
    negatives: Sequence[np.ndarray | None] | None = None,
) -> Figure:
    """A row per view, a column per method: the render with an inset of the environment as the
    method sees it (top), a zoom on the crop rectangle (middle) and the error against the
    ground truth (bottom), with the relative RMSE and the shadow-region error in the title and
    their definitions in a caption (`METRICS_CAPTION`).

    **Arguments:**

    - `names`: q method names (the first is usually "ground truth").
    - `renders`: q tone-mapped sRGB images (H, W, 3) uint8.
    - `reconstructions`: q equirect previews (h, 2h, 3) uint8 (the probe's L̂, SH-25's
      reconstruction, the true lighting for the ground truth).
    - `crop`: (row0, row1, col0, col1), the zoomed rectangle in pixels.
    - `errors`: q per-pixel error maps (H, W) (e.g. |I − G| luminance / mean G), None for the
      reference column.
    - `metrics`: q mappings with "relative_rmse" and "shadow_rmse" (fractions), or None.
    - `negatives`: q masks (h, 2h) bool of the inset pixels whose linear value is negative (an
      SH expansion rings below zero around a bright sun), or None. Those pixels are painted in
      `NEGATIVE_COLOUR` and the inset says which fraction they are.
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
    if negatives is None:
        negatives = [None] * q
    caption_inches = 0.75
    height = column_inches * (2 + h / w) + 0.8 + caption_inches
    fig = Figure(figsize=(column_inches * q, height))
    grid = fig.add_gridspec(
        3, q, height_ratios=[h / w, 1, 1], hspace=0.25, wspace=0.05,
        bottom=caption_inches / height, top=1 - 0.75 / height, left=0.02,
        right=1 - 1.0 / (column_inches * q),  # an inch for the colour bar and its label
    )  # fmt: skip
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
                f"\nrRMSE {100 * m['relative_rmse']:.1f} %"
                f"\nshadow-region error {100 * m['shadow_rmse']:.0f} %"
            )
        shown_env = np.array(reconstructions[j])
        negative = negatives[j]
        if negative is not None and np.any(negative):
            shown_env[np.asarray(negative, dtype=bool)] = NEGATIVE_COLOUR
            share = 100.0 * float(np.mean(negative))
            title += f"\ninset: ringing, {share:.0f} % of pixels < 0 (blue)"
        top.set_title(title, fontsize=8)
        inset = top.inset_axes((0.0, 0.0, 0.45, 0.225))
        inset.imshow(shown_env, interpolation="nearest")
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
            bottom.set_axis_off()  # the reference has no error against itself
        else:
            image = bottom.imshow(errors[j], cmap="magma", vmin=0.0, vmax=error_max)
            image_ax = bottom
    if image is not None:
        # An axes of its own beside the last error map, so every map keeps its size.
        bar = fig.colorbar(image, cax=image_ax.inset_axes((1.04, 0.0, 0.05, 1.0)))
        bar.ax.tick_params(labelsize=6)
        bar.set_label("|error| / mean", fontsize=7)
    fig.text(
        0.01, 0.1 / height, METRICS_CAPTION, fontsize=6, ha="left", va="bottom",
        wrap=True,
    )  # fmt: skip
    return fig
