"""Benchmark: the chunk size of the design's solve (`probeopt.optimize._solve.CHUNK_STEPS`),
the cost of a compiled call per chunk against how often the progress display moves.

    python experiments/benchmarks/bench_chunk.py [--chunks 1 5 10 20] [--steps 60] [--repeat 3]
    python experiments/benchmarks/bench_chunk.py --quick

For each chunk size, `design(...)` of the sun-path prior at Zürich on 21 June, k = 14 at the
--quick sizes of bench_design.py (64 training environments, 2^14 grid), in 1 + --repeat rounds
that take the chunk sizes in turn (a drifting load shifts them alike); the first round
compiles, the others are timed and the best kept: the solve's wall time (from the "preparing"
stage to the "choosing" one, so with the loss's preparation) and the mean time between the
bursts of step events the host reports after each chunk. The baseline is one chunk of all the
steps (no progress until the end).
"""

import argparse
import functools
import itertools
import os
import time

import jax


def _timed(design, prior, sizes):
    """One design run: (the solve's seconds, the mean seconds between bursts of step events or
    None when there was one burst, the number of starts)."""
    events = []
    design(
        prior,
        14,
        key=jax.random.key(0),
        progress=lambda e: events.append((time.perf_counter(), e)),
        **sizes,
    )
    t0 = next(t for t, e in events if e.get("stage", "").startswith("preparing"))
    t1 = next(t for t, e in events if e.get("stage", "").startswith("choosing"))
    steps = [t for t, e in events if "step" in e]
    bursts = [b - a for a, b in itertools.pairwise(steps) if b - a > 1e-3]
    starts = len({e["start"] for _, e in events if "step" in e})
    return t1 - t0, (sum(bursts) / len(bursts) if bursts else None), starts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chunks", type=int, nargs="*", default=[1, 5, 10, 20])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--repeat", type=int, default=3, help="timed rounds after the first")
    parser.add_argument("--quick", action="store_true", help="chunks 1 and 5 of 10 steps, once")
    args = parser.parse_args()
    if args.quick:
        args.chunks, args.steps, args.repeat = [1, 5], 10, 1
    jax.config.update("jax_enable_x64", True)

    from probeopt.lighting import SunPathPrior
    from probeopt.optimize import _design, design
    from probeopt.optimize._solve import CHUNK_STEPS, solve

    prior = SunPathPrior(47.3769, 8.5417, dates=["2026-06-21"])
    sizes = dict(steps=args.steps, n_train=64, n_val=32, n_test=64)
    print(f"CHUNK_STEPS = {CHUNK_STEPS}; k = 14, {args.steps} steps")
    chunks = [*args.chunks, args.steps]
    runs: dict[int, list] = {chunk: [] for chunk in chunks}
    # Round robin, the first round compiling: a drifting load shifts every chunk size alike.
    for round in range(1 + args.repeat):
        for chunk in chunks:
            _design.solve = functools.partial(solve, chunk=chunk)
            timed = _timed(design, prior, sizes)
            if round:
                runs[chunk].append(timed)
    _design.solve = solve
    for chunk in chunks:
        solve_s = min(s for s, _, _ in runs[chunk])
        starts = runs[chunk][0][2]
        gaps = [g for _, g, _ in runs[chunk] if g is not None]
        gap = f"every {min(gaps):.2f} s" if gaps else "at the end only"
        print(
            f"chunk {chunk:3d}: solve {solve_s:.2f} s (best of {args.repeat}; {starts} starts x "
            f"{args.steps} steps, {1e3 * solve_s / (starts * args.steps):.1f} ms a start-step); "
            f"progress {gap}; load average {os.getloadavg()[0]:.1f}"
        )


if __name__ == "__main__":
    main()
