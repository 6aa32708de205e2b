"""A gallery of a lighting prior's samples: tone-mapped equirect pictures in a grid."""

import math

import numpy as np
from jaxtyping import PRNGKeyArray
from matplotlib.figure import Figure

from ..lighting import AbstractPrior
from ..lighting.images import LUMA
from ..lighting.priors import Split, sample_envmap
from ..sphere import equirect_grid


def _title(info: dict) -> str:
    kind = info.get("kind", "lighting")
    if kind == "sunpath":
        span = info["dates"] or info["date_range"]
        days = ", ".join(span[:3]) + (" …" if len(span) > 3 else "")
        if info["date_range"]:
            days = " to ".join(span)
        hours = "" if info["hours"] is None else f", {info['hours'][0]:g}–{info['hours'][1]:g} h"
        return (
            f"sun-path prior at {info['latitude']:.2f}°, {info['longitude']:.2f}° "
            f"({days}{hours} {info['tz']})"
        )
    if kind == "hdri":
        return f"HDRI prior ({len(info['paths'])} files, {info.get('units', 'relative')} units)"
    return f"{kind} prior"


def _sun_label(elevation_deg: float, irradiance: float, info: dict) -> str:
    """A panel's sun: "sun 34°, 912 W/m²", or "sun 34°, 1.23e+03 (relative)" for a prior whose
    description says its `units` are "relative" (an HDRI prior of uncalibrated maps)."""
    if info.get("units") == "relative":
        return f"sun {elevation_deg:.0f}°, {irradiance:.3g} (relative)"
    return f"sun {elevation_deg:.0f}°, {irradiance:.0f} W/m²"


def prior_gallery(
    prior: AbstractPrior,
    key: PRNGKeyArray,
    n: int = 16,
    *,
    height: int = 64,
    split: Split = "train",
    columns: int | None = None,
    exposure: float | None = None,
) -> Figure:
    """A figure of `n` samples of `prior`, each an equirect picture (centre column North, row 0
    the zenith) with the analytic sun painted as a small disk.

    Samples are drawn at the pixel centres (`prior.sample` on `equirect_grid(height)`), the sun
    painted by `probeopt.lighting.priors.sample_envmap` and each picture tone-mapped by
    `EnvMap.preview_srgb` (ACES curve; the log-average luminance to middle grey unless
    `exposure`, in stops, is given). A panel with a sun is labelled with its elevation and
    normal irradiance (luminance-weighted; W/m², or "(relative)" when the prior's description
    says its `units` are "relative", as for an HDRI prior of uncalibrated maps).

    **Arguments:**

    - `prior`: any `probeopt.lighting.AbstractPrior`.
    - `key`: PRNG key of the samples; `n`: how many (default 16).
    - `height`: picture rows (width 2·height); `split`: "train" or "test".
    - `columns`: panels per row (default min(4, n)).
    - `exposure`: one exposure in stops for every panel, or None for each its own.

    **Returns:** a `matplotlib.figure.Figure`.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"`n` must be a positive integer, got {n!r}")
    columns = min(4, n) if columns is None else columns
    if isinstance(columns, bool) or not isinstance(columns, int) or columns < 1:
        raise ValueError(f"`columns` must be a positive integer, got {columns!r}")
    info = prior.describe()
    batch = prior.sample(key, n, equirect_grid(height), split=split)
    sun_e = np.asarray(batch.sun_irradiance) @ np.asarray(LUMA)
    sun_el = np.degrees(np.arcsin(np.clip(np.asarray(batch.sun_direction)[:, 2], -1.0, 1.0)))
    rows = math.ceil(n / columns)
    fig = Figure(figsize=(3.0 * columns, 1.7 * rows + 0.5), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False)
    for j, ax in enumerate(axes.flat):
        ax.set_axis_off()
        if j >= n:
            continue
        env = sample_envmap(batch, j, height=height)
        ax.imshow(env.preview_srgb(exposure=exposure), interpolation="nearest")
        label = f"#{j}"
        if sun_e[j] > 0:
            label += "  " + _sun_label(float(sun_el[j]), float(sun_e[j]), info)
        ax.set_title(label, fontsize=8)
    fig.suptitle(f"{_title(info)}: {n} {split} samples", fontsize=10)
    return fig
