"""Benchmark: wall time of `probeopt.optimize.design(...)`, compilation included, for a
sun-path prior at k = 14 and k = 110, with the default sizes (2^14 grid, 256 training,
128 validation and 256 held-out environments, the default steps); also the held-out shading
error (with the design's reconstruction, the sun-path default) beside the k-matching preset's as
the paper reads it (piecewise-constant), on the same environments and transport functions.

    python experiments/benchmarks/bench_design.py [--quick]

Targets (2-core machine): k = 14 within 60 s, k = 110 within 5 min. --quick runs 30 steps.
The prior is the real sun-path prior of `probeopt optimize --prior sunpath` at Zürich on
21 June (whole daylight); its sampling (SPA, sky model) is inside the timed region.

Each line splits the wall time into compilation (the programs XLA compiled, and the seconds of
tracing, lowering and compiling them, from `jax.monitoring`) and the rest ("run"). With
`--cache DIR` the persistent compilation cache is on in DIR, as `probeopt optimize` has it
(`probeopt._jax_cache`): a second invocation shows the warm start.
"""

import argparse
import os
import time

import jax


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="30 steps, 64 environments")
    parser.add_argument("--k", type=int, nargs="*", default=[14, 110])
    parser.add_argument("--cache", help="persistent compilation cache folder (default: off)")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    if args.cache:
        from probeopt._jax_cache import MIN_COMPILE_SECONDS

        jax.config.update("jax_compilation_cache_dir", args.cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    from probeopt._jax_cache import CompileTally

    compiles = CompileTally()

    from probeopt.design import preset
    from probeopt.lighting import SunPathPrior
    from probeopt.lighting.priors import split_key
    from probeopt.model import design_metrics, evaluation_loss
    from probeopt.optimize import default_reconstruction, design

    # What `probeopt optimize --prior sunpath --lat 47.3769 --lon 8.5417 --date 2026-06-21` builds.
    prior = SunPathPrior(47.3769, 8.5417, dates=["2026-06-21"])
    recon = default_reconstruction(prior).name
    for k in args.k:
        kwargs = dict(steps=30, n_train=64, n_val=32, n_test=64) if args.quick else {}
        key = jax.random.key(0)
        before = compiles.snapshot()
        start = time.perf_counter()
        sol = design(prior, k, key=key, progress=False, **kwargs)
        seconds = time.perf_counter() - start
        split = compiles.since(before)
        from probeopt.sphere import fibonacci_grid

        grid = fibonacci_grid(2**14)
        n_test = kwargs.get("n_test", 256)
        envs = prior.sample(jax.random.fold_in(key, 0), n_test, grid, split="test")
        name = {14: "14d", 110: "110d"}.get(k)
        baseline = ""
        if name is not None:
            t_key = split_key(jax.random.fold_in(key, 1), "test")
            shading = evaluation_loss()  # what `design` reports its test metrics with
            ref = design_metrics(preset(name), envs, grid, key=t_key, shading=shading)["shading"]
            # The preset is scored as the paper reads it (piecewise-constant); the design with
            # its own reconstruction (the sun-path default, the sun and the prior's estimate).
            baseline = f"; {name} (piecewise-constant) {ref:.4f}"
        print(
            f"k = {k}: design() {seconds:.1f} s incl. compilation ({split.programs} programs "
            f"compiled in {split.compile_s:.1f} s, of which XLA {split.xla_s:.1f} s; {split.hits} "
            f"from the persistent cache; run {seconds - split.compile_s:.1f} s), "
            f"{sol.history.size} steps x {len(sol.starts)} starts, "
            f"outcome {sol.starts and sol.design.provenance['outcome']}; held-out shading "
            f"({recon}) {sol.test_metrics['shading']:.4f}{baseline}; "
            f"load average {os.getloadavg()[0]:.1f}"
        )


if __name__ == "__main__":
    main()
