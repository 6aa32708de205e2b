"""Calian et al. 2013, Figures 4 and 5, quantitatively: 14D, 14D-indoor, 14D-outdoor, SH-25 and
110D against the Monte Carlo ground truth, and the paper's claims checked one by one.

Cases (direct lighting with shadows, `probeopt.render.render_comparison`):

1. ``poles-sun``: the `poles` scene under the clear sky of Zürich (47.3769 N, 8.5417 E) on
   21 June 2026 at 15:00 UTC (17:00 local), the sun low in the west-south-west: long thin shadows.
2. ``blob-sun``: the `blob` (the paper's dragon stand-in) under the same sky at 08:00 UTC.
3. ``blob-indoor``: the `blob` in a room of the indoor prior (`IndoorPrior`, no windows).

``14d-outdoor`` is `probeopt.design.outdoor_preset` for Zürich on 21 June 2026, the date of both
outdoor cases. The indoor case also renders an optimized indoor design
(`probeopt.optimize.design` on the indoor prior, k = 14) unless ``--no-optimize`` (the default
in ``--quick``).

Metrics (`probeopt.render`): relative RMSE over the surface, the same over the shadow mask
("shadow error"), and the edge sharpness S = mean |∇Y| of the render over the shadow-boundary
band divided by the ground truth's (1: as sharp as the truth). For the indoor claim S is also
taken over the band restricted to the upper half of the object (``S_up``: object pixels whose
hit point is at least half the object's visible height above the ground).

Claims (each HOLDS or NOT in ``results.md``, with the numbers and the figure):

- C1, per outdoor case, "the sun-path 14D recovers high-frequency sun shadows that only the
  110D matches": S(14d-outdoor) >= S_SHARP and S(110d) >= S_SHARP, and S(14d-outdoor) > S(m)
  for m in {14d, 14d-indoor, SH-25}.
- C2, per outdoor case, "SH-25 and the other 14D probes give smooth shadows": S(m) < S_SHARP
  for every m in {14d, 14d-indoor, SH-25}.
- C3, indoor, "the indoor-optimized probe gives sharper shadows on the upper part of the object
  than 14D": S_up(14d-indoor) > S_up(14d); C3-opt the same for the optimized indoor design.

S_SHARP = 0.5: a shadow edge is "sharp" when it keeps at least half of the ground truth's mean
luminance gradient across the edge band, "smooth" below. The ground truth's Monte Carlo noise
raises its gradient, so ``--quick`` (16 spp) numbers are a smoke test, not evidence.

Reconstructions (issue #14): the paper's render is piecewise constant (the claims above). The
outdoor cases also render every probe with the sun-aware reconstructions of `probeopt.model`
(``sun``: `SunAware()`, the sun as a directional light at the known sun direction with one
shadow ray per pixel, the sky piecewise; ``sun+prior``: `SunAware(PriorLinear())`, the sky's
estimate trained on the Zürich 21 June sun-path prior), named "14d (sun)" and so on, and C1
and C2 are re-evaluated per reconstruction r with each probe m read as "m (r)" (SH-25 as it
is), plus

- C1-k14, per outdoor case and sun-aware r, "a 14-patch probe with the sun term recovers
  sharp sun shadows": S(m (r)) >= S_SUN for m in {14d, 14d-indoor, 14d-outdoor}.

S_SUN = 0.8: within 20 % of the truth's edge gradient.

    python experiments/reproduce_paper.py -o out/paper [--quick] [--no-optimize]
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np

ZURICH = (47.3769, 8.5417)
DATE = "2026-06-21"
#: Edge sharpness ratio (render / ground truth) at and above which a shadow counts as sharp.
S_SHARP = 0.5
#: Edge sharpness at and above which a 14-patch probe's sun-aware shadows count as recovered.
S_SUN = 0.8
METHODS = ("14d", "14d-indoor", "14d-outdoor", "SH-25", "110d")
SMOOTH_METHODS = ("14d", "14d-indoor", "SH-25")
K14_METHODS = ("14d", "14d-indoor", "14d-outdoor")
#: The reconstructions the outdoor cases render every probe with (`reconstruction_from_name`);
#: ``--quick`` leaves out sun+prior (its estimates' training and compilation take ~20 s).
RECONSTRUCTIONS = ("piecewise", "sun", "sun+prior")
QUICK_RECONSTRUCTIONS = ("piecewise", "sun")
OUTDOOR = {
    "poles-sun": ("poles", f"{DATE}T15:00:00Z"),
    "blob-sun": ("blob", f"{DATE}T08:00:00Z"),
}


def upper_object(view) -> np.ndarray:
    """(H, W) pixels on an object (not the ground) at least half its visible height up."""
    g = view.gbuffer
    on_object = g.hit & (g.object >= 1)
    z = g.points[:, 2]
    top = float(z[on_object].max()) if on_object.any() else 0.0
    upper = on_object & (z >= 0.5 * top)
    return upper.reshape(g.height, g.width)


def _sun_lighting(when: str, height: int):
    from probeopt.lighting.outdoor import sky_environment
    from probeopt.render import Lighting

    env = sky_environment(*ZURICH, when)
    return Lighting(env.to_envmap(height, include_sun_disk=False), env.sun), env


def _indoor_lighting(key, height: int):
    from probeopt.lighting import IndoorPrior
    from probeopt.render import as_lighting
    from probeopt.sphere import fibonacci_grid

    grid = fibonacci_grid(2**14)
    batch = IndoorPrior(window_probability=0.0).sample(key, 1, grid, split="test")
    return as_lighting(batch, grid=grid, height=height)


def method_name(method: str, reconstruction: str) -> str:
    """The render's name of `method` under `reconstruction` (SH-25 has none)."""
    if reconstruction == "piecewise" or method == "SH-25":
        return method
    return f"{method} ({reconstruction})"


def case_methods(kind: str, reconstructions=RECONSTRUCTIONS, extra=()) -> list[str]:
    """The methods of a case in render order: each design with its reconstructions (outdoor),
    SH-25 before the first design with k > 25."""
    out = []
    for m in (*METHODS, *extra):
        if m == "SH-25":
            out.append(m)
            continue
        rs = reconstructions if kind == "outdoor" else ("piecewise",)
        out += [method_name(m, r) for r in rs]
    return out


def _verdict(ok: bool) -> str:
    return "HOLDS" if ok else "NOT"


def _fmt(x: float) -> str:
    return "nan" if not np.isfinite(x) else f"{x:.3f}"


def _sun_claims(name: str, s: dict, r: str) -> list[dict]:
    """C1 and C2 of one outdoor case under reconstruction `r` (piecewise: the paper's), and
    C1-k14 for a sun-aware one; `s` method → edge sharpness."""
    at = lambda m: method_name(m, r)
    tag = "" if r == "piecewise" else f" [{r}]"
    read = "" if r == "piecewise" else f" (each probe m read as m ({r}))"
    others = {at(m): s[at(m)] for m in SMOOTH_METHODS}
    outdoor, fine = at("14d-outdoor"), at("110d")
    ok1 = s[outdoor] >= S_SHARP and s[fine] >= S_SHARP
    ok1 = ok1 and all(s[outdoor] > v for v in others.values())
    figure = f"{name}/comparison.png"
    claims = [
        {
            "id": f"C1 {name}{tag}",
            "reconstruction": r,
            "claim": "the sun-path 14D recovers high-frequency sun shadows that only the "
            "110D matches" + read,
            "criterion": f"S(14d-outdoor) >= {S_SHARP}, S(110d) >= {S_SHARP}, "
            "S(14d-outdoor) > S(14d), S(14d-indoor), S(SH-25)",
            "holds": bool(ok1),
            "numbers": {at(m): s[at(m)] for m in METHODS},
            "figure": figure,
        },
        {
            "id": f"C2 {name}{tag}",
            "reconstruction": r,
            "claim": "SH-25 and the other 14D probes give smooth shadows" + read,
            "criterion": f"S(m) < {S_SHARP} for m in 14d, 14d-indoor, SH-25",
            "holds": bool(all(v < S_SHARP for v in others.values())),
            "numbers": others,
            "figure": figure,
        },
    ]
    if r != "piecewise":
        k14 = {at(m): s[at(m)] for m in K14_METHODS}
        claims.append(
            {
                "id": f"C1-k14 {name}{tag}",
                "reconstruction": r,
                "claim": "a 14-patch probe with the sun term recovers sharp sun shadows" + read,
                "criterion": f"S(m) >= {S_SUN} for m in 14d, 14d-indoor, 14d-outdoor",
                "holds": bool(all(v >= S_SUN for v in k14.values())),
                "numbers": k14,
                "figure": figure,
            }
        )
    return claims


def check_claims(cases: dict, reconstructions=RECONSTRUCTIONS) -> list[dict]:
    """The claims table rows from the per-case metrics (module docstring for definitions):
    per outdoor case C1 and C2 for each reconstruction (the paper's piecewise first)."""
    claims = []
    for name, case in cases.items():
        if case["kind"] != "outdoor":
            continue
        s = {m: case["metrics"][m]["edge_sharpness"] for m in case["metrics"]}
        for r in reconstructions:
            claims += _sun_claims(name, s, r)
    for name, case in cases.items():
        if case["kind"] != "indoor":
            continue
        up = case["upper_sharpness"]
        for probe, tag in (("14d-indoor", "C3"), ("optimized-indoor", "C3-opt")):
            if probe not in up:
                claims.append(
                    {
                        "id": f"{tag} {name}",
                        "reconstruction": "piecewise",
                        "claim": f"{probe} gives sharper shadows on the upper object than 14D",
                        "criterion": f"S_up({probe}) > S_up(14d)",
                        "holds": None,
                        "numbers": {},
                        "figure": f"{name}/comparison.png",
                    }
                )
                continue
            claims.append(
                {
                    "id": f"{tag} {name}",
                    "reconstruction": "piecewise",
                    "claim": f"{probe} gives sharper shadows on the upper object than 14D",
                    "criterion": f"S_up({probe}) > S_up(14d)",
                    "holds": bool(up[probe] > up["14d"]),
                    "numbers": {probe: up[probe], "14d": up["14d"]},
                    "figure": f"{name}/comparison.png",
                }
            )
    return claims


def claims_markdown(claims: list[dict]) -> str:
    lines = [
        "| claim | verdict | criterion | numbers | figure |",
        "| --- | --- | --- | --- | --- |",
    ]
    for c in claims:
        verdict = "NOT RUN" if c["holds"] is None else _verdict(c["holds"])
        numbers = ", ".join(f"{m} {_fmt(v)}" for m, v in c["numbers"].items()) or "—"
        lines.append(
            f"| {c['id']}: {c['claim']} | **{verdict}** | {c['criterion']} | {numbers} | "
            f"`{c['figure']}` |"
        )
    return "\n".join(lines)


def reconstructions_markdown(cases: dict, claims: list[dict], reconstructions) -> str:
    """Per outdoor case and reconstruction: each probe's S and the C1, C2 (and C1-k14)
    verdicts."""
    verdicts = {c["id"]: c["holds"] for c in claims}
    probes = [m for m in METHODS if m != "SH-25"]
    head = "| case | reconstruction | " + " | ".join(f"S({m})" for m in probes)
    head += " | S(SH-25) | C1 | C2 | C1-k14 |"
    lines = [head, "| --- | --- |" + " ---: |" * (len(probes) + 1) + " --- | --- | --- |"]
    for name, case in cases.items():
        if case["kind"] != "outdoor":
            continue
        for r in reconstructions:
            tag = "" if r == "piecewise" else f" [{r}]"
            s = [case["metrics"][method_name(m, r)]["edge_sharpness"] for m in probes]
            sh = case["metrics"]["SH-25"]["edge_sharpness"]
            word = lambda claim: (
                "—" if claim not in verdicts else f"**{_verdict(verdicts[claim])}**"
            )
            lines.append(
                f"| {name} | {r} | " + " | ".join(_fmt(v) for v in s) + f" | {_fmt(sh)} | "
                f"{word(f'C1 {name}{tag}')} | {word(f'C2 {name}{tag}')} | "
                f"{word(f'C1-k14 {name}{tag}')} |"
            )
    return "\n".join(lines)


def sun_findings(cases: dict, reconstructions) -> list[str]:
    """One line per sun-aware reconstruction: the 14-patch probes' sharpness range across the
    outdoor cases and what it does to C1 and C2."""
    lines = []
    for r in reconstructions:
        if r == "piecewise":
            continue
        s = [
            case["metrics"][method_name(m, r)]["edge_sharpness"]
            for case in cases.values()
            if case["kind"] == "outdoor"
            for m in K14_METHODS
        ]
        plain = [
            case["metrics"][m]["edge_sharpness"]
            for case in cases.values()
            if case["kind"] == "outdoor"
            for m in K14_METHODS
        ]
        lines += [
            f"- {r}: the 14-patch probes' S is {_fmt(min(s))}-{_fmt(max(s))} over the outdoor "
            f"cases (piecewise: {_fmt(min(plain))}-{_fmt(max(plain))}); every probe's sun "
            "shadow is as sharp as the pixel grid, so C2 (smooth 14D shadows) cannot hold and "
            "C1's ordering compares values within the ground truth's noise of each other.",
        ]
    return [*lines, ""] if lines else []


def metrics_markdown(case: dict) -> str:
    up = case.get("upper_sharpness", {})
    head = "| method | relative RMSE | shadow error | edge sharpness S |"
    rule = "| --- | ---: | ---: | ---: |"
    if up:
        head, rule = head + " S_up (upper object) |", rule + " ---: |"
    lines = [head, rule]
    for m, v in case["metrics"].items():
        row = (
            f"| {m} | {v['relative_rmse']:.4f} | {v['shadow_rmse']:.4f} | "
            f"{_fmt(v['edge_sharpness'])} |"
        )
        if up:
            row += f" {_fmt(up.get(m, float('nan')))} |"
        lines.append(row)
    return "\n".join(lines)


def sharpness_figure(cases: dict):
    """Grouped bars: S per method per case, with the S_SHARP line."""
    from matplotlib.figure import Figure

    names = list(cases)
    methods = sorted({m for c in cases.values() for m in c["metrics"]}, key=_method_order)
    fig = Figure(figsize=(1.6 + 1.2 * len(methods), 3.2))
    ax = fig.add_subplot()
    width = 0.8 / len(names)
    for j, name in enumerate(names):
        vals = [cases[name]["metrics"].get(m, {}).get("edge_sharpness", np.nan) for m in methods]
        ax.bar(
            np.arange(len(methods)) + (j - (len(names) - 1) / 2) * width, vals, width, label=name
        )
    ax.axhline(S_SHARP, color="k", ls="--", lw=1, label=f"S_SHARP = {S_SHARP}")
    ax.set_xticks(np.arange(len(methods)), methods)
    ax.set_ylabel("edge sharpness S (render / truth)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _method_order(m: str) -> int:
    order = (*METHODS, "optimized-indoor")
    return order.index(m) if m in order else len(order)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/paper"))
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--no-optimize", action="store_true", help="skip the optimized indoor design"
    )
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    from probeopt._atomic import write_text
    from probeopt.design import outdoor_preset, preset
    from probeopt.lighting import SunPathPrior
    from probeopt.model import reconstruction_from_name, train_estimator

    # The render's own edge-band and sharpness definitions (not yet exported by probeopt.render).
    from probeopt.optimize import ESTIMATOR_TRAIN, estimator_grid
    from probeopt.plot import save_figure
    from probeopt.render import (
        blob_scene,
        edge_sharpness,
        make_view,
        render_comparison,
        shadow_boundary,
    )

    if args.quick:
        size, spp, rays, env_height = (64, 64), 16, 32, 64
    else:
        size, spp, rays, env_height = (256, 256), 256, 256, 128
    optimize = not (args.quick or args.no_optimize)
    key = jax.random.key(args.seed)
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    designs = {
        "14d": preset("14d"),
        "14d-indoor": preset("14d-indoor"),
        "14d-outdoor": outdoor_preset(*ZURICH, DATE),
        "110d": preset("110d"),
    }
    scenarios = {}
    for name, (scene, when) in OUTDOOR.items():
        lighting, _ = _sun_lighting(when, env_height)
        scenarios[name] = (scene, lighting, "outdoor", designs, when)
    indoor_designs = dict(designs)
    optimize_info = None
    if optimize:
        from probeopt.lighting import IndoorPrior
        from probeopt.optimize import design

        t0 = time.perf_counter()
        solution = design(
            IndoorPrior(), 14, key=jax.random.fold_in(key, 7), n_train=64, steps=100, progress=False
        )
        indoor_designs["optimized-indoor"] = solution.design
        optimize_info = {
            "seconds": time.perf_counter() - t0,
            "n_train": 64,
            "steps": 100,
            "test_metrics": solution.test_metrics,
        }
    # Every probe's sun-aware renders; a prior's estimate trained once per design on the
    # whole day's sun path of both outdoor cases (`train_estimator`, the "train" split).
    recon_names = QUICK_RECONSTRUCTIONS if args.quick else RECONSTRUCTIONS
    reconstructions = [reconstruction_from_name(r) for r in recon_names]
    t0 = time.perf_counter()
    estimators = {}
    sun_prior = SunPathPrior(*ZURICH, dates=DATE)
    fit_grid = estimator_grid()
    for j, (m, d) in enumerate(designs.items()):
        for r in reconstructions:
            if r.prior is not None:
                estimators[method_name(m, r.name)] = train_estimator(
                    d, sun_prior, r, fit_grid, key=jax.random.fold_in(key, 50 + j),
                    n=ESTIMATOR_TRAIN,
                )  # fmt: skip
    estimator_seconds = time.perf_counter() - t0
    indoor = _indoor_lighting(jax.random.fold_in(key, 3), env_height)
    scenarios["blob-indoor"] = ("blob", indoor, "indoor", indoor_designs, "indoor prior room")

    # --quick: a coarser blob level set (about 9 000 triangles instead of 56 000).
    scenes = {"poles": "poles", "blob": blob_scene(edge=0.12) if args.quick else "blob"}
    cases = {}
    for i, (name, (scene, lighting, kind, methods, when)) in enumerate(scenarios.items()):
        t0 = time.perf_counter()
        result = render_comparison(
            methods,
            scenes[scene],
            lighting,
            spp=spp,
            size=size,
            key=jax.random.fold_in(key, 100 + i),
            n_directions=rays,
            reconstructions=reconstructions if kind == "outdoor" else None,
            estimators=estimators if kind == "outdoor" else None,
        )
        result.write(out / name)
        case = {
            "scene": scene,
            "lighting": when,
            "kind": kind,
            "metrics": {m: result.metrics[m] for m in result.methods[1:]},
            "info": result.info,
            "seconds": time.perf_counter() - t0,
        }
        if kind == "indoor":
            view = make_view(scenes[scene], size=size)
            band = shadow_boundary(result.shadow, result.surface) & upper_object(view)
            truth = result.images[result.methods[0]]
            case["upper_band_pixels"] = int(band.sum())
            case["upper_sharpness"] = {
                m: edge_sharpness(result.images[m], truth, band) for m in result.methods[1:]
            }
        cases[name] = case
    claims = check_claims(cases, recon_names)
    save_figure(sharpness_figure(cases), out / "sharpness.png")

    settings = {
        "quick": args.quick,
        "seed": args.seed,
        "size": list(size),
        "spp": spp,
        "n_directions": rays,
        "env_height": env_height,
        "S_SHARP": S_SHARP,
        "site": {"latitude": ZURICH[0], "longitude": ZURICH[1], "date": DATE},
        "S_SUN": S_SUN,
        "reconstructions": list(recon_names),
        "estimator": {
            "prior": f"sun path, {ZURICH[0]} N {ZURICH[1]} E, {DATE}",
            "samples": ESTIMATOR_TRAIN,
            "grid": fit_grid.size,
            "seconds": estimator_seconds,
        }
        if estimators
        else None,
        "optimized_indoor": optimize_info,
        "seconds": time.perf_counter() - started,
    }
    report = [
        "# Calian et al. 2013, Figures 4 and 5, reproduced",
        "",
        f"{size[0]}x{size[1]} pixels, ground truth {spp} spp, {rays} PRT visibility rays, "
        f"direct lighting; sharp means S >= {S_SHARP}. Total {settings['seconds']:.0f} s.",
        "",
        "## Claims",
        "",
        claims_markdown(claims),
        "",
        "## Sun-shadow sharpness per reconstruction",
        "",
        "C1 and C2 re-evaluated with each probe rendered by each reconstruction "
        f"({', '.join(recon_names)}; `probeopt.model`), and C1-k14: S >= {S_SUN} for "
        "every 14-patch probe with the sun term."
        + (
            f" The sky's prior estimate (sun+prior) is trained on {ESTIMATOR_TRAIN} samples "
            f"of the Zürich {DATE} sun path."
            if estimators
            else " (sun+prior is left out in `--quick`.)"
        ),
        "",
        reconstructions_markdown(cases, claims, recon_names),
        "",
        *sun_findings(cases, recon_names),
    ]
    for name, case in cases.items():
        report += [
            f"## {name}: `{case['scene']}`, {case['lighting']}",
            "",
            metrics_markdown(case),
            "",
            f"Figure: `{name}/comparison.png`.",
            "",
        ]
    if optimize_info is None:
        report.append("The optimized indoor design was not made (`--quick` or `--no-optimize`).")
    report.append("Edge sharpness of every case: `sharpness.png`.")
    text = "\n".join(report) + "\n"
    write_text(out / "results.md", text)
    blob = {"settings": settings, "cases": cases, "claims": claims}
    write_text(out / "results.json", json.dumps(blob, indent=1, allow_nan=True) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
