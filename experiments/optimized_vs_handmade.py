"""Optimized designs against the hand-made ones at k = 6, 14, 30 and 110, on held-out samples of
the prior each was optimized for, with the held-out shading error as a function of k.

Priors: indoor (`IndoorPrior`), sun path (`SunPathPrior`) at latitudes 0°, 47.3769° N and 70° N
(longitude 8.5417 E) on the June and December solstices of 2026 (at 70° N the March equinox
replaces December, which is polar night), and an HDRI folder (`HDRIPrior`): ``--hdri DIR``, or
else a folder of generated maps (clear skies of `sky_envmap` at several sites and hours, and
indoor rooms of `prior_envmaps`) written to ``<output>/hdri`` — the report says which.

For each prior and k, `probeopt.optimize.design` (ShadingLoss, default solver) against the
presets with k directions (6: 6d; 14: 14d, 14d-indoor, and 14d-outdoor for a sun path, built
for its site and date; 110: 110d), the minimal-energy code at k = 30 (no preset), and SH-9 and
SH-25, all through `probeopt.optimize.compare_designs` on the same held-out environments and
transport functions. Every design is made and scored with the paper's piecewise-constant
reconstruction (`PiecewiseConstant()`) by default: this experiment compares partitions. With
``--reconstruction default`` each prior's designs are made and scored for the reconstruction
the library uses for it (`probeopt.optimize.default_reconstruction`: the sun as a light and the
prior's estimate of the sky, `sun+prior`, for a sun path; piecewise for the others), the
prior's estimate fitted on the training environments; experiments/design_tables.py and
experiments/reconstructions.py compare the reconstructions on fixed designs.
Writes ``results.md``, ``results.json`` and ``error_vs_k.png``.

``--hdri-real`` runs the real-map axis instead: 18 photographed Poly Haven maps, fetched from
the npm registry into ``--cache``, a fixed set of 6 held out by file, at k = 14, 30 and 110,
with a per-file table (experiments/hdri_real.py, which it runs into ``<output>``).

    python experiments/optimized_vs_handmade.py -o out/optimized [--quick] [--hdri DIR]
        [--reconstruction piecewise|default] [--priors NAME ...] [--ks K ...]
    python experiments/optimized_vs_handmade.py -o out/hdri-real --hdri-real [--cache DIR]
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np

LONGITUDE = 8.5417
SUNPATH = (
    (0.0, "2026-06-21"),
    (0.0, "2026-12-21"),
    (47.3769, "2026-06-21"),
    (47.3769, "2026-12-21"),
    (70.0, "2026-06-21"),
    (70.0, "2026-03-20"),
)
KS = (6, 14, 30, 110)


def make_hdri_folder(folder: pathlib.Path, key, *, n_sky: int, n_rooms: int, height: int) -> list:
    """Write `n_sky` clear skies (sites and hours spread over the world and the day) and
    `n_rooms` indoor rooms as EXR files into `folder`; returns their descriptions."""
    from probeopt.lighting import IndoorPrior, save_envmap
    from probeopt.lighting.outdoor import sky_envmap
    from probeopt.lighting.priors import prior_envmaps

    folder.mkdir(parents=True, exist_ok=True)
    sites = [(47.3769, 8.5417), (-33.87, 151.21), (1.35, 103.82), (64.13, -21.9), (40.71, -74.0)]
    made = []
    for i in range(n_sky):
        lat, lon = sites[i % len(sites)]
        # Local mornings to afternoons: 8 h to 16 h solar time, converted to UTC by longitude.
        hour = (8.0 + 8.0 * i / max(n_sky - 1, 1) - lon / 15.0) % 24
        month = ("06", "12", "03", "09")[i % 4]
        when = f"2026-{month}-21T{int(hour):02d}:{int(60 * (hour % 1)):02d}:00Z"
        env = sky_envmap(lat, lon, when, turbidity=2.0 + (i % 4), height=height)
        path = folder / f"sky_{i:02d}.exr"
        save_envmap(path, env)
        made.append({"file": path.name, "latitude": lat, "longitude": lon, "time": when})
    if n_rooms:
        rooms = prior_envmaps(IndoorPrior(), key, n_rooms, height=height)
        for i, env in enumerate(rooms):
            path = folder / f"room_{i:02d}.exr"
            save_envmap(path, env)
            made.append({"file": path.name, "room": i})
    return made


def handmade(k: int, site: tuple[float, str] | None) -> dict:
    """The hand-made designs with k directions."""
    from probeopt.design import ProbeDesign, minimal_energy_code, outdoor_preset, preset

    if k == 6:
        return {"6d": preset("6d")}
    if k == 14:
        out = {"14d": preset("14d"), "14d-indoor": preset("14d-indoor")}
        if site is not None:
            out["14d-outdoor"] = outdoor_preset(site[0], LONGITUDE, site[1])
        return out
    if k == 110:
        return {"110d": preset("110d")}
    return {f"min-energy-{k}": ProbeDesign(minimal_energy_code(k), name=f"min-energy-{k}")}


def curve_figure(results: dict):
    """Held-out shading error vs k, one panel per prior."""
    from matplotlib.figure import Figure

    names = list(results)
    # One colour per method in every panel (SH as triangles, designs as squares).
    methods = sorted({r["method"] for v in results.values() for r in v["rows"]} - {"optimized"})
    colour = {m: f"C{1 + j % 9}" for j, m in enumerate(methods)}
    cols = min(3, len(names))
    rows = -(-len(names) // cols)
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows))
    for p, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, p + 1)
        table = results[name]["rows"]
        opt = sorted((r["k"], r["shading"]) for r in table if r["method"] == "optimized")
        ax.plot(*zip(*opt, strict=True), "o-", color="C0", label="optimized")
        hand = [r for r in table if r["method"] not in ("optimized",)]
        for method in sorted({r["method"] for r in hand}):
            pts = sorted((r["k"], r["shading"]) for r in hand if r["method"] == method)
            marker = "^" if method.startswith("SH-") else "s"
            ax.plot(*zip(*pts, strict=True), marker, color=colour[method], label=method)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("k (coefficients)")
        ax.set_ylabel("held-out shading error")
        # The title up to its parenthesised details (the HDRI note is a sentence).
        ax.set_title(results[name]["title"].split(" (")[0], fontsize=8)
        ax.legend(fontsize=6)
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/optimized"))
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hdri", type=pathlib.Path, default=None, help="a folder of HDR maps")
    parser.add_argument(
        "--hdri-real",
        action="store_true",
        help="only the real-map axis: photographed maps held out by file "
        "(experiments/hdri_real.py)",
    )
    parser.add_argument(
        "--cache",
        type=pathlib.Path,
        default=pathlib.Path("~/.cache/probeopt"),
        help="--hdri-real: where the downloaded maps are kept",
    )
    parser.add_argument(
        "--priors",
        nargs="+",
        default=None,
        help="run only these priors (names as in the report: indoor, sunpath-47.3769N-06-21, hdri)",
    )
    parser.add_argument("--ks", type=int, nargs="+", default=None, help="run only these k")
    parser.add_argument(
        "--reconstruction",
        choices=("piecewise", "default"),
        default="piecewise",
        help="make and score every design for the paper's piecewise reconstruction, or for "
        "each prior's default (probeopt.optimize.default_reconstruction)",
    )
    parser.add_argument(
        "--replot",
        action="store_true",
        help="only redraw error_vs_k.png and the summary of results.md from the output "
        "folder's results.json",
    )
    args = parser.parse_args(argv)
    if args.replot:
        from probeopt.plot import save_figure

        try:
            saved = json.loads((args.output / "results.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            parser.error(f"--replot needs a results.json from a run in {args.output}: {e}")
        save_figure(curve_figure(saved["priors"]), args.output / "error_vs_k.png")
        _replace_summary(args.output / "results.md", saved["priors"])
        return 0
    if args.ks is not None and any(k < 4 for k in args.ks):
        parser.error(f"--ks must be integers >= 4, got {args.ks}")
    if args.hdri_real:
        import importlib.util

        spec = importlib.util.spec_from_file_location(
            "hdri_real", pathlib.Path(__file__).with_name("hdri_real.py")
        )
        real = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(real)
        return real.run(args.output, cache=args.cache, quick=args.quick, seed=args.seed, ks=args.ks)
    jax.config.update("jax_enable_x64", True)

    from probeopt.lighting import HDRIPrior, IndoorPrior, SunPathPrior
    from probeopt.model import PiecewiseConstant, ShadingLoss
    from probeopt.optimize import (
        compare_designs,
        default_n_train,
        default_reconstruction,
        design,
        table_markdown,
    )
    from probeopt.sphere import fibonacci_grid

    if args.quick:
        ks, n_train, n_test, steps, grid = (6,), 8, 8, 5, fibonacci_grid(2**12)
        sunpath, n_sky, n_rooms = SUNPATH[2:3], 4, 0
    else:
        ks, n_train, n_test, steps, grid = KS, 64, 128, 100, fibonacci_grid(2**13)
        sunpath, n_sky, n_rooms = SUNPATH, 12, 4
    if args.ks is not None:
        ks = tuple(args.ks)
    key = jax.random.key(args.seed)
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    if args.hdri is None:
        hdri_dir = out / "hdri"
        files = make_hdri_folder(
            hdri_dir, jax.random.fold_in(key, 5), n_sky=n_sky, n_rooms=n_rooms, height=64
        )
        hdri_note = (
            f"no --hdri folder given: generated {len(files)} maps into `{hdri_dir.name}/` "
            f"({n_sky} clear skies of `sky_envmap`, {n_rooms} rooms of the indoor prior)"
        )
    else:
        hdri_dir, files = args.hdri, None
        hdri_note = f"HDRI folder `{hdri_dir}`"

    priors = {}
    # The rooms of the indoor prior vary far more than one site's sun path: 64 of them overfit,
    # so the indoor designs train on the library's default count (`default_n_train`), as
    # `probeopt optimize --prior indoor` and experiments/design_tables.py do.
    piecewise = PiecewiseConstant()

    def reconstruction_for(prior):
        return piecewise if args.reconstruction == "piecewise" else default_reconstruction(prior)

    indoor_train, indoor_loss = default_n_train(IndoorPrior()), ShadingLoss()
    train_options = {"indoor": {}}
    if not args.quick:
        priors["indoor"] = ("Indoor prior (procedural rooms, radiosity)", IndoorPrior(), None)
    for lat, date in sunpath:
        name = f"sunpath-{lat:g}N-{date[5:]}"
        title = f"Sun path, {lat:g}° N {LONGITUDE} E, {date}"
        priors[name] = (title, SunPathPrior(lat, LONGITUDE, dates=[date]), (lat, date))
    priors["hdri"] = (f"HDRI folder prior ({hdri_note})", HDRIPrior(hdri_dir), None)
    if args.priors is not None:
        unknown = sorted(set(args.priors) - set(priors))
        if unknown:
            parser.error(f"--priors: unknown {unknown}; expected some of {sorted(priors)}")
        priors = {name: priors[name] for name in args.priors}

    def settings():
        return {
            "quick": args.quick,
            "seed": args.seed,
            "ks": list(ks),
            "n_train": n_train,
            "n_train_indoor": indoor_train,
            "n_test": n_test,
            "steps": steps,
            "grid_size": grid.size,
            "reconstruction": args.reconstruction,
            "hdri": str(hdri_dir),
            "hdri_generated": files,
            "seconds": time.perf_counter() - started,
        }

    results = {}
    report = [
        "# Optimized vs hand-made designs",
        "",
        f"Held-out shading error (relative RMSE of ∫T L̂ over random occluded transport) on "
        f"{n_test} held-out environments per prior; designs optimized on {n_train} "
        f"({indoor_train} rooms with {indoor_loss.n_transport} transport functions for the indoor "
        f"prior) with "
        f"{steps} Adam steps on a {grid.size}-node grid. HDRI: {hdri_note}.",
        "",
    ]
    for p, (name, (title, prior, site)) in enumerate(priors.items()):
        rows, gains = [], []
        for i, k in enumerate(ks):
            t0 = time.perf_counter()
            solution = design(
                prior,
                k,
                key=jax.random.fold_in(key, 10 * p + i),
                n_test=n_test,
                steps=steps,
                grid=grid,
                progress=False,
                loss=ShadingLoss(reconstruction=reconstruction_for(prior)),
                **train_options.get(name, dict(n_train=n_train)),
            )
            seconds = time.perf_counter() - t0
            methods = {"optimized": solution.design, **handmade(k, site)}
            part = compare_designs(
                methods,
                prior,
                key=jax.random.fold_in(key, 1000 + p),
                n=n_test,
                grid=grid,
                sh_lmax=(2, 4) if i == 0 else (),
                reconstruction=reconstruction_for(prior),
                **({} if name == "indoor" else {"n_train": n_train}),
            )
            for r in part:
                r["design_seconds"] = seconds if r["method"] == "optimized" else None
            rows += part
            opt = next(r["shading"] for r in part if r["method"] == "optimized")
            best = min(
                (r for r in part if r["method"] in methods and r["method"] != "optimized"),
                key=lambda r: r["shading"],
            )
            gains.append(
                {
                    "k": k,
                    "best_handmade": best["method"],
                    "gain": 1.0 - opt / best["shading"],
                }
            )
        rows.sort(key=lambda r: (r["k"], r["method"] != "optimized", r["method"]))
        made_for = reconstruction_for(prior).name
        results[name] = {"title": title, "rows": rows, "gains": gains, "reconstruction": made_for}
        report += [f"## {title}", "", f"Made and scored for `{made_for}`.", "",
                   table_markdown(rows), ""]  # fmt: skip
        report += [
            f"- k = {g['k']}: optimized {100 * g['gain']:+.1f} % lower shading error than the "
            f"best hand-made design ({g['best_handmade']})."
            for g in gains
        ]
        report.append("")
        _write(out, report, results, settings(), final=False)
    _write(out, report, results, settings(), final=True)
    print((out / "results.md").read_text(encoding="utf-8"))
    return 0


def summary_table(results: dict) -> str:
    """The held-out shading error of each prior's optimized design at each k, and in brackets
    how much lower it is than the best hand-made design with as many cells, or which preset
    `design` kept (outcome `preset_kept`: the optimized row is that preset's exactly)."""
    ks = sorted({g["k"] for prior in results.values() for g in prior["gains"]})
    lines = [
        "| prior | " + " | ".join(f"k = {k}" for k in ks) + " |",
        "| --- |" + " ---: |" * len(ks),
    ]
    for prior in results.values():
        cells = {}
        for g in prior["gains"]:
            opt = next(
                r["shading"]
                for r in prior["rows"]
                if r["method"] == "optimized" and r["k"] == g["k"]
            )
            note = (
                f"{g['best_handmade']} kept"
                if g["gain"] == 0.0
                else f"{-100 * g['gain']:+.1f} % vs {g['best_handmade']}"
            )
            cells[g["k"]] = f"{100 * opt:.1f} % ({note})"
        name = prior["title"].split(" (")[0]  # the title without its parenthesised details
        lines.append(f"| {name} | " + " | ".join(cells.get(k, "") for k in ks) + " |")
    return "\n".join(lines)


def _replace_summary(path: pathlib.Path, results: dict) -> None:
    """Rewrite the summary and the closing line of a finished run's results.md."""
    from probeopt._atomic import write_text

    text = path.read_text(encoding="utf-8")
    cut = min(i for i in (text.find("## Summary"), text.find("Curve: `error_vs_k.png`")) if i >= 0)
    write_text(path, text[:cut] + "\n".join(_closing(results, final=True)) + "\n")


def _closing(results: dict, *, final: bool) -> list[str]:
    end = (
        "Curve: `error_vs_k.png` (held-out shading error vs k, log–log)."
        if final
        else "(Run in progress: priors still to come.)"
    )
    return ["## Summary", "", summary_table(results), "", end]


def _write(out: pathlib.Path, report: list, results: dict, settings: dict, *, final: bool):
    """results.md, results.json and (when `final`) the curve, after each prior: a long run
    leaves its finished priors on disk."""
    from probeopt._atomic import write_text
    from probeopt.plot import save_figure

    lines = [*report, *_closing(results, final=final)]
    if final:
        save_figure(curve_figure(results), out / "error_vs_k.png")
    write_text(out / "results.md", "\n".join(lines) + "\n")
    blob = {"settings": settings, "priors": results}
    write_text(out / "results.json", json.dumps(blob, indent=1, default=_json) + "\n")


def _json(x):
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


if __name__ == "__main__":
    raise SystemExit(main())
