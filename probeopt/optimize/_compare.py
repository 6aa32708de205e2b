"""Held-out comparison of designs and the SH baseline: the evaluation table."""

from collections.abc import Mapping, Sequence

import jax
from jaxtyping import PRNGKeyArray

from ..design import ProbeDesign
from ..lighting import AbstractPrior
from ..model import design_metrics, sh_metrics
from ..sphere import SphereGrid, fibonacci_grid

#: Columns of the evaluation table, all relative errors (lower is better).
METRICS = ("radiance", "shading", "shadow")


def compare_designs(
    designs: Mapping[str, ProbeDesign] | Sequence[ProbeDesign],
    prior: AbstractPrior,
    *,
    key: PRNGKeyArray,
    n: int = 256,
    grid: SphereGrid | None = None,
    sh_lmax: Sequence[int] = (4,),
) -> list[dict]:
    """Evaluate ``designs`` and SH baselines on ``n`` held-out samples of ``prior``.

    Every method sees the same environments (the ``"test"`` split of ``key``) and the same
    transport functions, so rows compare like with like. Each row is
    ``{"method", "k", "radiance", "shading", "shadow"}`` with the errors of
    `probeopt.model.design_metrics`: radiance ‖L̂ − L‖²/‖L‖², shading relative RMSE of ∫T L̂
    over all transport functions, shadow the same over occluded ones only. ``sh_lmax`` lists
    the SH baselines (4 is SH-25, 2 is SH-9).
    """
    if isinstance(designs, Mapping):
        named = dict(designs)
    else:
        named = {}
        for d in designs:
            named[d.name if d.name not in named else f"{d.name} #{len(named)}"] = d
    if n < 1:
        raise ValueError(f"`n` must be >= 1 held-out samples, got {n}")
    grid = fibonacci_grid(2**14) if grid is None else grid
    env_key, transport_key = jax.random.split(key)
    envs = prior.sample(env_key, n, grid, split="test")
    rows = []
    for name, design in named.items():
        metrics = design_metrics(design, envs, grid, key=transport_key)
        rows.append({"method": name, "k": design.k, **{m: metrics[m] for m in METRICS}})
    for lmax in sh_lmax:
        metrics = sh_metrics(envs, grid, key=transport_key, lmax=lmax)
        rows.append(
            {"method": f"SH-{(lmax + 1) ** 2}", "k": (lmax + 1) ** 2}
            | {m: metrics[m] for m in METRICS}
        )
    return rows


def table_markdown(rows: Sequence[Mapping]) -> str:
    """The evaluation rows as a Markdown table (errors in percent)."""
    lines = [
        "| method | k | radiance error | shading error | shadow error |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['k']} | {100 * r['radiance']:.2f} % | "
            f"{100 * r['shading']:.2f} % | {100 * r['shadow']:.2f} % |"
        )
    return "\n".join(lines)
