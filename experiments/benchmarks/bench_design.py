"""Benchmark: wall time of `probeopt.optimize.design(...)`, compilation included, for a
sun-path-like prior at k = 14 and k = 110, with the default sizes (2^14 grid, 256 training
and 256 held-out environments, the default steps); also the held-out shading error against the
k-matching preset's, on the same environments and transport functions.

    python experiments/benchmarks/bench_design.py [--quick]

Targets (2-core machine): k = 14 within 60 s, k = 110 within 5 min. --quick runs 30 steps.
The prior is a small stand-in defined here (a gradient sky and a sun on one day's arc at 45° N),
so the benchmark does not depend on probeopt.lighting's concrete priors.
"""

import argparse
import math
import time

import jax
import jax.numpy as jnp


def _sun_path_prior():
    from probeopt.lighting import AbstractPrior, EnvironmentBatch, split_key

    class SunPath(AbstractPrior):
        def sample(self, key, n, grid, *, split="train"):
            kh, kd, kc = jax.random.split(split_key(key, split), 3)
            lat = math.radians(45.0)
            hour = jax.random.uniform(kh, (n,), minval=-1.3, maxval=1.3)
            dec = jax.random.uniform(kd, (n,), minval=-0.17, maxval=0.17)
            east = -jnp.cos(dec) * jnp.sin(hour)
            north = jnp.sin(dec) * jnp.cos(lat) - jnp.cos(dec) * jnp.cos(hour) * jnp.sin(lat)
            up = jnp.sin(dec) * jnp.sin(lat) + jnp.cos(dec) * jnp.cos(hour) * jnp.cos(lat)
            s = jnp.stack([east, north, up], -1)
            z = grid.directions[:, 2][:, None]
            circumsolar = 3.0 * jnp.exp(4 * (grid.directions @ s.T - 1))
            sky = jnp.where(z > 0, 20.0 * (1.0 + 0.5 * (1 - z) + circumsolar), 5.0).T
            cloud = jax.random.uniform(kc, (n, 1), minval=0.3, maxval=1.0)
            e = jnp.where(up[:, None] > 0, 900.0 * jnp.maximum(up, 0)[:, None] ** 0.3 * cloud, 0)
            rgb = jnp.asarray([[[0.8, 0.9, 1.2]]])
            return EnvironmentBatch(sky[..., None] * rgb, s, e * jnp.ones((1, 3)))

        def describe(self):
            return {"type": "bench-sunpath"}

    return SunPath()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="30 steps, 64 environments")
    parser.add_argument("--k", type=int, nargs="*", default=[14, 110])
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)

    from probeopt.design import preset
    from probeopt.lighting import split_key
    from probeopt.model import design_metrics
    from probeopt.optimize import design

    prior = _sun_path_prior()
    for k in args.k:
        kwargs = dict(steps=30, n_train=64, n_test=64) if args.quick else {}
        key = jax.random.key(0)
        start = time.perf_counter()
        sol = design(prior, k, key=key, progress=False, **kwargs)
        seconds = time.perf_counter() - start
        from probeopt.sphere import fibonacci_grid

        grid = fibonacci_grid(2**14)
        n_test = kwargs.get("n_test", 256)
        envs = prior.sample(jax.random.fold_in(key, 0), n_test, grid, split="test")
        name = {14: "14d", 110: "110d"}.get(k)
        baseline = ""
        if name is not None:
            t_key = split_key(jax.random.fold_in(key, 1), "test")
            ref = design_metrics(preset(name), envs, grid, key=t_key)["shading"]
            ratio = sol.test_metrics["shading"] / ref
            baseline = f"; {name} {ref:.4f}, ratio optimised/{name} {ratio:.2f}"
        print(
            f"k = {k}: design() {seconds:.1f} s incl. compilation, {sol.history.size} steps x "
            f"{len(sol.starts)} starts, outcome {sol.starts and sol.design.provenance['outcome']}; "
            f"held-out shading {sol.test_metrics['shading']:.4f}{baseline}"
        )


if __name__ == "__main__":
    main()
