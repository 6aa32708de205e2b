"""Held-out comparison of designs and the SH baseline on a prior: the evaluation table, with
paired differences of the shading error and their confidence intervals.

The scores themselves come from `probeopt.model` (`design_metrics`, `sh_metrics`,
`shading_per_environment`, one prepare-then-score path); this layer draws the held-out
environments from a prior and compares methods on them."""

import math
from collections.abc import Mapping, Sequence

import jax
import numpy as np
from jaxtyping import ArrayLike, Float, PRNGKeyArray

from ..design import ProbeDesign
from ..lighting import AbstractPrior
from ..model import (
    AbstractReconstruction,
    RadianceLoss,
    ShadingLoss,
    design_metrics,
    evaluation_loss,
    sh_metrics,
    sh_shading_per_environment,
    shading_per_environment,
)
from ..sphere import SphereGrid, fibonacci_grid
from ._defaults import default_n_train, default_reconstruction

#: Columns of the evaluation table, all relative errors (lower is better).
METRICS = ("radiance", "shading", "shadow")


def paired_difference(
    a: Float[ArrayLike, " na"], b: Float[ArrayLike, " nb"], *, level: float = 0.95
) -> dict:
    """The paired difference Δ_e = a_e − b_e of two methods' errors on the same environments:
    its mean Δ̄, the Student-t confidence interval Δ̄ ± t_{(1+level)/2, n−1} s/√n (s the sample
    standard deviation of Δ_e, n >= 2 environments) and the fraction of environments where a is
    lower. Returns {"mean", "ci": [lo, hi], "level", "n", "a_better"}."""
    from scipy.stats import t

    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(
            "`a` and `b` must be per-environment errors of the same length >= 2, got shapes "
            f"{a.shape} and {b.shape}"
        )
    if not 0 < level < 1:
        raise ValueError(f"`level` must be in (0, 1), got {level!r}")
    diff = a - b
    n = diff.size
    mean = float(diff.mean())
    half = float(t.ppf(0.5 + level / 2, n - 1) * diff.std(ddof=1) / math.sqrt(n))
    return {
        "mean": mean,
        "ci": [mean - half, mean + half],
        "level": level,
        "n": n,
        "a_better": float(np.mean(diff < 0)),
    }


#: Held-out environments of a comparison (`compare_designs`, `probeopt evaluate`, the table of
#: `probeopt design`): enough for a paired 95 % CI of about ±0.5 points on indoor shading.
N_HELD_OUT = 256
#: The SH baselines of a comparison, by lmax: SH-25.
SH_BASELINES = (4,)


def compare_designs(
    designs: Mapping[str, ProbeDesign] | Sequence[ProbeDesign],
    prior: AbstractPrior,
    *,
    key: PRNGKeyArray,
    n: int = N_HELD_OUT,
    grid: SphereGrid | None = None,
    sh_lmax: Sequence[int] = SH_BASELINES,
    paired: str | None = None,
    pair_sh: bool = False,
    reconstruction: AbstractReconstruction | None = None,
    n_train: int | None = None,
) -> list[dict]:
    """Evaluate ``designs`` and SH baselines on ``n`` held-out samples of ``prior``.

    Every method sees the same environments (the ``"test"`` split of ``key``) and the same
    transport functions (`probeopt.model.EVAL_TRANSPORT` of them), so rows compare like with
    like. Each row is
    ``{"method", "k", "radiance", "shading", "shadow"}`` with the errors of
    `probeopt.model.design_metrics`: radiance ‖L̂ − L‖²/‖L‖², shading relative RMSE of ∫T L̂
    over all transport functions, shadow the same over occluded ones only. ``sh_lmax`` lists
    the SH baselines (4 is SH-25, 2 is SH-9).

    ``paired`` names one of the designs (e.g. "optimized"): its row then gains
    ``"paired": {other: paired_difference(ε_paired, ε_other)}`` for every other design, the
    difference of the per-environment shading errors with its 95 % confidence interval.
    Because both methods see the same environments and transport functions, this interval is
    much narrower than the spread of either mean between evaluation draws. With ``pair_sh``
    it is also paired with each SH baseline (keyed by its row's method, e.g. "SH-25").

    Every probe is scored with `reconstruction` (default `default_reconstruction(prior)`); a
    prior estimate in it is fitted on ``n_train`` samples of the ``"train"`` split (default
    `default_n_train(prior)`), so the held-out scores are out of sample.
    """
    if isinstance(designs, Mapping):
        named = dict(designs)
    else:
        named = {}
        for d in designs:
            named[d.name if d.name not in named else f"{d.name} #{len(named)}"] = d
    if n < 1:
        raise ValueError(f"`n` must be >= 1 held-out samples, got {n}")
    if paired is not None and paired not in named:
        raise ValueError(f"`paired` must name one of the designs {list(named)}, got {paired!r}")
    if not isinstance(pair_sh, bool):
        raise ValueError(f"`pair_sh` must be True or False, got {pair_sh!r}")
    if paired is not None and n < 2:
        raise ValueError(f"`paired` needs `n` >= 2 held-out samples, got {n}")
    grid = fibonacci_grid(2**14) if grid is None else grid
    env_key, transport_key = jax.random.split(key)
    envs = prior.sample(env_key, n, grid, split="test")
    reconstruction = default_reconstruction(prior) if reconstruction is None else reconstruction
    if not isinstance(reconstruction, AbstractReconstruction):
        raise ValueError(
            f"`reconstruction` must be a probeopt.model reconstruction, got {reconstruction!r}"
        )
    if reconstruction.prior is not None:
        n_train = default_n_train(prior) if n_train is None else n_train
        reconstruction = reconstruction.fitted_on(
            prior.sample(env_key, n_train, grid, split="train")
        )
    shading = evaluation_loss(ShadingLoss(reconstruction=reconstruction))
    radiance = RadianceLoss(reconstruction=reconstruction)
    rows = []
    for name, design in named.items():
        metrics = design_metrics(
            design, envs, grid, key=transport_key, shading=shading, radiance=radiance
        )
        rows.append({"method": name, "k": design.k, **{m: metrics[m] for m in METRICS}})
    if paired is not None:
        errors = {
            name: shading_per_environment(design, envs, grid, key=transport_key, loss=shading)
            for name, design in named.items()
        }
        row = next(r for r in rows if r["method"] == paired)
        row["paired"] = {
            other: paired_difference(errors[paired], errors[other])
            for other in named
            if other != paired
        }
    for lmax in sh_lmax:
        metrics = sh_metrics(envs, grid, key=transport_key, lmax=lmax, shading=shading)
        method = f"SH-{(lmax + 1) ** 2}"
        rows.append({"method": method, "k": (lmax + 1) ** 2} | {m: metrics[m] for m in METRICS})
        if paired is not None and pair_sh:
            sh = sh_shading_per_environment(envs, grid, key=transport_key, lmax=lmax, loss=shading)
            row["paired"][method] = paired_difference(errors[paired], sh)
    return rows


def table_markdown(rows: Sequence[Mapping]) -> str:
    """The evaluation rows as a Markdown table (errors in percent), followed by one line per
    paired difference (see `compare_designs`' ``paired``), in percentage points (pp: a
    difference of two errors, not a relative change): "`optimized` − `14d-indoor`: −0.43 pp
    [−0.61, −0.25] 95 % CI, lower in 71 % of 256 environments"."""
    lines = [
        "| method | k | radiance error | shading error | shadow error |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['k']} | {100 * r['radiance']:.2f} % | "
            f"{100 * r['shading']:.2f} % | {100 * r['shadow']:.2f} % |"
        )
    notes = []
    for r in rows:
        for other, d in r.get("paired", {}).items():
            lo, hi = (100 * c for c in d["ci"])
            notes.append(
                f"- shading error, `{r['method']}` − `{other}`: {_signed(100 * d['mean'])} pp "
                f"[{_signed(lo)}, {_signed(hi)}] {100 * d['level']:.0f} % CI, lower in "
                f"{100 * d['a_better']:.0f} % of {d['n']} environments"
            )
    if notes:
        lines += ["", "Paired differences on the same held-out environments:", "", *notes]
    return "\n".join(lines)


def _signed(x: float) -> str:
    return f"{x:+.2f}".replace("-", "−")
