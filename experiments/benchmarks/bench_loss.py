"""Benchmark: `ShadingLoss` value + straight-through gradient for k = 14, 30, 110 and 440 on
N = 2^14 grid directions and 256 environments, against (a) a plain NumPy/SciPy implementation of
the same hard objective, VALUE ONLY (cKDTree cell assignment, bincount cell sums), and (b) the
time to stream the environment rows the loss reads once from memory (a numpy sum over the same
array: the bandwidth bound).

    python experiments/benchmarks/bench_loss.py [--quick]

The training rows are luminance in float32, as `probeopt.optimize.design` uses them; the designs
are spread (a jittered Fibonacci set), as the optimiser's iterates are. k = 30 and 440 show how
the cost grows with k. Targets (issue #18): within 5x the stream of the rows, and
faster than the NumPy value alone. The load average is printed with the figures.
"""

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np


def _best_of(fn, repeats):
    fn()  # warm up (compilation)
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - start)
    return best


def _numpy_shading(directions, grid_d, grid_w, rows, sun_d, sun_e, transport_grid, truth, scale):
    """The hard ShadingLoss value in NumPy/SciPy: nearest generator by cKDTree, cell sums by
    bincount, mean-direction normals by quadrature (what the JAX loss computes)."""
    from scipy.spatial import cKDTree

    k = directions.shape[0]
    tree = cKDTree(directions)
    cell = tree.query(grid_d)[1]
    mean = np.stack([np.bincount(cell, grid_w * grid_d[:, x], k) for x in range(3)], axis=1)
    normals = mean / np.linalg.norm(mean, axis=1, keepdims=True)
    cos = np.maximum(np.sum(normals[cell] * grid_d, axis=1), 0.0)
    wc = grid_w * cos
    c_i = np.bincount(cell, wc, k)
    onehot = np.zeros((grid_d.shape[0], k))
    onehot[np.arange(grid_d.shape[0]), cell] = 1.0
    s = rows @ (onehot * wc[:, None])
    sun_cell = tree.query(sun_d)[1]
    s[np.arange(len(sun_e)), sun_cell] += sun_e * np.maximum(
        np.sum(normals[sun_cell] * sun_d, axis=1), 0.0
    )
    coeffs = s / c_i
    cell_transport = transport_grid @ (onehot * grid_w[:, None])
    err = coeffs @ cell_transport.T - truth
    return np.mean(np.sqrt(np.mean(err**2, axis=1)) / scale)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 2^12, 64 environments")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)

    from probeopt.lighting import EnvironmentBatch
    from probeopt.model import ShadingLoss, cell_basis, default_temperature
    from probeopt.sphere import fibonacci_grid, safe_normalize

    n, b = (2**12, 64) if args.quick else (2**14, 256)
    repeats = 3 if args.quick else 5
    grid = fibonacci_grid(n)
    key = jax.random.key(0)
    radiance = 1.0 + jax.random.uniform(key, (b, n, 3), dtype=jnp.float32)
    sun = jax.random.normal(jax.random.key(1), (b, 3))
    sun = sun / jnp.linalg.norm(sun, axis=1, keepdims=True)
    envs = EnvironmentBatch(radiance, sun, jnp.full((b, 3), 100.0))
    loss = ShadingLoss()
    prepared = loss.prepare(envs, grid, key=jax.random.key(2))
    tau = default_temperature(n)
    nodes = np.asarray(prepared.rows.nodes)  # (n, b), as the loss reads them
    rows = np.ascontiguousarray(nodes.T)
    print(
        f"N = {n} directions, {b} environments, {loss.n_transport} transport functions; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    for k in (14, 30, 110, 440):
        # A spread design, as the optimiser's iterates are: a Fibonacci set, each direction
        # moved by 0.3 mean spacings (random uniform directions bunch, and the nearest-cell
        # search then falls back to its dense form: exact, slower).
        spacing = float(np.sqrt(4 * np.pi / k))
        jitter = jax.random.normal(jax.random.key(k), (k, 3))
        p = fibonacci_grid(k).directions + 0.3 * spacing * jitter

        @jax.jit
        def value_and_grad(p, prepared):
            return jax.value_and_grad(
                lambda p: prepared(cell_basis(safe_normalize(p), None, grid, tau))
            )(p)

        ours = _best_of(lambda p=p: value_and_grad(p, prepared), repeats)
        d = np.asarray(safe_normalize(p), dtype=np.float64)
        numpy_args = tuple(
            np.asarray(x, dtype=np.float64)
            for x in (
                grid.directions,
                grid.weights,
                rows,
                prepared.rows.sun_direction,
                prepared.rows.sun_irradiance,
                prepared.transport.T,
                prepared.truth,
                prepared.scale,
            )
        )
        ref = _best_of(lambda d=d, a=numpy_args: _numpy_shading(d, *a), repeats)
        stream = _best_of(lambda: nodes.sum(), repeats)
        ours_v = float(value_and_grad(p, prepared)[0])
        ref_v = float(_numpy_shading(d, *numpy_args))
        print(
            f"k = {k}: loss+grad {ours * 1e3:.1f} ms; NumPy/SciPy value only {ref * 1e3:.1f} ms "
            f"(ratio ours/numpy {ours / ref:.2f}); streaming the {rows.nbytes / 1e6:.0f} MB of "
            f"rows once {stream * 1e3:.1f} ms (ratio ours/stream {ours / stream:.1f}); "
            f"values {ours_v:.6f} vs {ref_v:.6f}; load average {os.getloadavg()[0]:.1f}"
        )


if __name__ == "__main__":
    main()
