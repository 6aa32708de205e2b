"""Choose `design`'s anchor λ for HDRI priors on the training files alone.

The design runs of experiments/hdri_real.py (same maps, same split, same sizes and keys), once
per λ: each reports its cross-validated loss over the 3 file folds of the 12 training files
(`Solution.cv_loss`, the loss `design` chooses its winner on). The held-out files are not
scored here. The λ with the lowest cross-validated loss is the candidate default
(`probeopt.optimize.HDRI_ANCHOR`). Writes ``results.md`` and ``results.json``.

    python experiments/hdri_anchor.py -o out/hdri-anchor --cache DIR [--ks 14] [--anchors 0 0.3]
"""

import argparse
import json
import pathlib
import time

import jax


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "-o", "--output", type=pathlib.Path, default=pathlib.Path("out/hdri-anchor")
    )
    parser.add_argument("--cache", type=pathlib.Path, default=pathlib.Path("~/.cache/probeopt"))
    parser.add_argument("--ks", type=int, nargs="+", default=[14])
    parser.add_argument("--anchors", type=float, nargs="+", default=[0.0, 0.1, 0.3, 1.0])
    parser.add_argument("--quick", action="store_true", help="small sizes (development)")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import hdri_real  # experiments/ is on sys.path when this script runs

    from probeopt._atomic import write_text
    from probeopt.lighting import HDRIPrior
    from probeopt.model import PiecewiseConstant, ShadingLoss
    from probeopt.optimize import design
    from probeopt.sphere import fibonacci_grid

    if args.quick:
        sizes = dict(n_train=8, n_val=8, steps=5, starts=1)
        grid, resolution = fibonacci_grid(2**11), 32
    else:
        sizes = dict(n_train=hdri_real.N_TRAIN, n_val=64, steps=100, starts=2)
        grid, resolution = fibonacci_grid(2**13), 256
    folder, _ = hdri_real.fetch_maps(args.cache)
    prior = HDRIPrior(folder, test_files=list(hdri_real.HELD_OUT), resolution=resolution)
    key = jax.random.key(0)
    args.output.mkdir(parents=True, exist_ok=True)
    rows = []
    for i, k in enumerate(args.ks):
        for lam in args.anchors:
            t0 = time.perf_counter()
            solution = design(
                prior,
                k,
                key=hdri_real.design_key(key, k, i),
                n_test=8,
                grid=grid,
                loss=ShadingLoss(reconstruction=PiecewiseConstant()),
                anchor=lam,
                progress=False,
                **sizes,
            )
            cv = solution.design.provenance.to_json()["cross_validation"]
            rows.append(
                {
                    "k": k,
                    "anchor": lam,
                    "cv_loss": solution.cv_loss,
                    "start": solution.design.provenance["start"],
                    "outcome": solution.design.provenance["outcome"],
                    "start_means": cv["start_means"],
                    "preset_means": cv["preset_means"],
                    "seconds": time.perf_counter() - t0,
                }
            )
            lines = [
                "# The anchor λ, cross-validated on the training files",
                "",
                "| k | λ | cross-validated | chosen start | outcome | every start (CV) "
                "| presets unchanged (CV) |",
                "| ---: | ---: | ---: | --- | --- | --- | --- |",
            ]
            pct = lambda d: ", ".join(
                f"{n} {'-' if v is None else f'{100 * v:.2f} %'}" for n, v in d.items()
            )
            for r in rows:
                lines.append(
                    f"| {r['k']} | {r['anchor']:g} | {100 * r['cv_loss']:.2f} % | {r['start']} | "
                    f"{r['outcome']} | {pct(r['start_means'])} | {pct(r['preset_means'])} |"
                )
            write_text(args.output / "results.md", "\n".join(lines) + "\n")
            write_text(
                args.output / "results.json",
                json.dumps({"sizes": sizes, "rows": rows}, indent=1) + "\n",
            )
            print(lines[-1], flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
