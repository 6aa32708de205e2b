"""The acceptance tables of the optimizer: optimized k = 14 designs against the paper's presets
and SH-25, on held-out samples of the prior they were optimized for.

1. Sun-path prior at Zürich (47.3769 N, 8.5417 E) on 21 June, whole daylight.
2. Indoor prior (procedural rooms with radiosity).

Each table ends with the paired difference of the per-environment shading error between the
optimized design and every preset, with its 95 % confidence interval (same environments, same
transport functions). A second table per prior gives every design's held-out shading error under
each reconstruction (#14; the sun-aware ones for the sun path only, whose sun is always known):
piecewise-constant (the first table's), sun, prior and sun+prior, the prior estimates fitted on
as many training environments as the design (the prior's train split, another key). The
designs are optimized for the piecewise-constant reconstruction. Writes ``tables.md`` and
``tables.json`` to the output folder. Seeds are fixed.

    python experiments/design_tables.py -o out/tables [--quick]
"""

import argparse
import json
import pathlib
import time

import jax


def reconstruction_errors(methods, prior, names, *, key, n_test, n_train) -> dict:
    """{design: {reconstruction: held-out shading error}} on the held-out environments and
    transport functions of `compare_designs(..., key=key, n=n_test)`."""
    from probeopt.model import (
        PiecewiseConstant,
        PriorLinear,
        ShadingLoss,
        SunAware,
        evaluation_loss,
        shading_per_environment,
    )
    from probeopt.optimize import DEFAULT_GRID_SIZE
    from probeopt.sphere import fibonacci_grid

    grid = fibonacci_grid(DEFAULT_GRID_SIZE)  # compare_designs' grid
    env_key, transport_key = jax.random.split(key)  # as compare_designs splits it
    envs = prior.sample(env_key, n_test, grid, split="test")
    train = prior.sample(jax.random.fold_in(key, 1), n_train, grid, split="train")
    made = {
        "piecewise": PiecewiseConstant(),
        "sun": SunAware(),
        "prior": PriorLinear(samples=train),
        "sun+prior": SunAware(PriorLinear(samples=train)),
    }
    out = {}
    for method, d in methods.items():
        out[method] = {}
        for name in names:
            loss = evaluation_loss(ShadingLoss(reconstruction=made[name]))
            e = shading_per_environment(d, envs, grid, key=transport_key, loss=loss)
            out[method][name] = float(e.mean())
    return out


def reconstruction_markdown(errors: dict) -> str:
    names = list(next(iter(errors.values())))
    lines = ["| method | " + " | ".join(names) + " |", "| --- |" + " ---: |" * len(names)]
    for method, by in errors.items():
        lines.append(f"| {method} | " + " | ".join(f"{100 * v:.2f} %" for v in by.values()) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/tables"))
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    from probeopt._atomic import write_text
    from probeopt.design import outdoor_preset, preset
    from probeopt.lighting import IndoorPrior, SunPathPrior
    from probeopt.model import RECONSTRUCTIONS
    from probeopt.optimize import compare_designs, design, table_markdown

    # The full run trains as the library does by default (`probeopt.optimize.design`: the
    # indoor rooms on more environments, `default_n_train`), the quick one small.
    sizes = dict(n_train=16, n_val=16, n_test=16, steps=20) if args.quick else {}
    cases = {
        "sunpath": (
            "Sun-path prior, Zürich (47.3769 N, 8.5417 E), 21 June, whole daylight",
            SunPathPrior(47.3769, 8.5417, dates=["2026-06-21"]),
            {"14d-outdoor": outdoor_preset(47.3769, 8.5417, "2026-06-21")},
            RECONSTRUCTIONS,
        ),
        "indoor": (
            "Indoor prior (procedural rooms, radiosity)",
            IndoorPrior(),
            {},
            ("piecewise", "prior"),
        ),
    }
    key = jax.random.key(args.seed)
    report, results = [], {}
    for name, (title, prior, extra, reconstructions) in cases.items():
        start = time.perf_counter()
        solution = design(prior, 14, key=key, progress=False, **sizes)
        seconds = time.perf_counter() - start
        used = solution.design.provenance
        n_train, n_val, n_test = used["n_train"], used["n_val"], used["n_test"]
        methods = {"optimized": solution.design, "14d": preset("14d")}
        methods["14d-indoor"] = preset("14d-indoor")
        methods.update(extra)
        rows = compare_designs(
            methods, prior, key=jax.random.fold_in(key, 1), n=n_test, paired="optimized"
        )
        by = {r["method"]: r for r in rows}
        t0 = time.perf_counter()
        by_reconstruction = reconstruction_errors(
            methods,
            prior,
            reconstructions,
            key=jax.random.fold_in(key, 1),
            n_test=n_test,
            n_train=n_train,
        )
        reconstruction_seconds = time.perf_counter() - t0
        gain = 1.0 - by["optimized"]["shading"] / by["14d"]["shading"]
        results[name] = {
            "title": title,
            "rows": rows,
            "design_seconds": seconds,
            "gain_vs_14d": gain,
            "start": solution.design.provenance["start"],
            "outcome": solution.design.provenance["outcome"],
            "starts": [dict(s) for s in solution.starts],
            "train_metrics": solution.train_metrics,
            "val_metrics": solution.val_metrics,
            "by_reconstruction": by_reconstruction,
            "reconstruction_seconds": reconstruction_seconds,
        }
        report += [
            f"### {title}",
            "",
            table_markdown(rows),
            "",
            f"Optimized vs `14d`: {100 * gain:.1f} % lower held-out shading error "
            f"({n_train} training, {n_val} validation and {n_test} held-out environments; "
            f"winner: the start from `{results[name]['start']}`; design took {seconds:.0f} s "
            "including compilation).",
            "",
            f"Held-out shading error by reconstruction ({n_train} training environments for the "
            f"prior estimates; {reconstruction_seconds:.0f} s):",
            "",
            reconstruction_markdown(by_reconstruction),
            "",
        ]
    args.output.mkdir(parents=True, exist_ok=True)
    write_text(args.output / "tables.md", "\n".join(report))
    write_text(args.output / "tables.json", json.dumps(results, indent=1))
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
