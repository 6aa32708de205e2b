"""Benchmark: exact partition geometry in JAX against scipy's SphericalVoronoi.

Times the Voronoi vertices, solid angles and cosine integrals (mean-direction normals) of one
design with k = 14 and k = 110 directions, jit-compiled and after warm-up, and of a batch of
designs (small random perturbations of one design, so that they share its topology: checked with
`topology_margin` on every design and with `voronoi_topology` on a few) evaluated with `jax.vmap`.
The baseline, in the same run, is `scipy.spatial.SphericalVoronoi(d)` + `calculate_areas()` (which
gives vertices and areas but no cosine integrals), looped over the designs. Compile times are
reported separately.

    python experiments/benchmarks/bench_partition.py [--quick] [--batch 1000]
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import SphericalVoronoi


def fibonacci_design(k: int, seed: int) -> np.ndarray:
    """k well-spread directions (a randomly rotated Fibonacci lattice, generic position)."""
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    r = np.sqrt(1 - z * z)
    az = i * np.pi * (3 - np.sqrt(5))
    d = np.stack([r * np.cos(az), r * np.sin(az), z], axis=1)
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return d @ q.T


def perturbed_batch(base, topology, n, seed):
    """n perturbations of ``base`` that keep its topology (margin checked on each)."""
    import probeopt.partition as pp

    rng = np.random.default_rng(seed)
    scale = 0.1 * float(pp.topology_margin(jnp.asarray(base), topology))
    margins = jax.jit(jax.vmap(lambda d: pp.topology_margin(d, topology)))
    for _ in range(20):
        batch = base[None] + scale * rng.normal(size=(n, *base.shape))
        batch /= np.linalg.norm(batch, axis=-1, keepdims=True)
        if np.all(np.asarray(margins(jnp.asarray(batch))) > 0):
            break
        scale /= 2
    else:
        raise RuntimeError("could not perturb the design without changing its topology")
    for d in batch[:5]:  # an independent check of the shared topology on a few designs
        if {tuple(sorted(t)) for t in pp.voronoi_topology(d).triangles.tolist()} != {
            tuple(sorted(t)) for t in topology.triangles.tolist()
        }:
            raise RuntimeError("a perturbed design has a different Delaunay triangulation")
    return batch, scale


def best_time(fn, repeats):
    """The fastest of ``repeats`` runs of ``fn()`` (seconds), blocking on JAX results."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_k(k, n_batch, repeats):
    import probeopt.partition as pp

    base = fibonacci_design(k, seed=k)
    topology = pp.voronoi_topology(base)
    batch, scale = perturbed_batch(base, topology, n_batch, seed=1)

    def geometry(d):
        normals = pp.mean_directions(d, topology)
        return (
            pp.voronoi_vertices(d, topology),
            pp.cell_solid_angles(d, topology),
            pp.cell_cosine_integrals(d, normals, topology),
        )

    single, batched = jax.jit(geometry), jax.jit(jax.vmap(geometry))
    d0, db = jnp.asarray(base), jnp.asarray(batch)
    t0 = time.perf_counter()
    single_c = single.lower(d0).compile()
    t1 = time.perf_counter()
    batched_c = batched.lower(db).compile()
    t2 = time.perf_counter()
    compile_single, compile_batched = t1 - t0, t2 - t1

    # Same answers as scipy, on the first design of the batch.
    areas = SphericalVoronoi(batch[0]).calculate_areas()
    err = float(np.max(np.abs(np.asarray(batched_c(db)[1][0]) - areas)))

    jax_single = best_time(lambda: single_c(d0), repeats)
    jax_batched = best_time(lambda: batched_c(db), repeats)
    scipy_single = best_time(lambda: SphericalVoronoi(base).calculate_areas(), repeats)
    scipy_batched = best_time(
        lambda: [SphericalVoronoi(d).calculate_areas() for d in batch], max(1, repeats // 3)
    )
    return {
        "k": k,
        "n": n_batch,
        "scale": scale,
        "err": err,
        "compile_single": compile_single,
        "compile_batched": compile_batched,
        "jax_single": jax_single,
        "scipy_single": scipy_single,
        "jax_batched": jax_batched,
        "scipy_batched": scipy_batched,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="k = 14 only, small batch, few repeats"
    )
    parser.add_argument("--batch", type=int, default=None, help="designs per batch (1000)")
    parser.add_argument("--repeats", type=int, default=None, help="timing repeats (best of)")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    n_batch = args.batch or (50 if args.quick else 1000)
    repeats = args.repeats or (3 if args.quick else 10)

    print(f"JAX {jax.__version__} on {jax.devices()[0].device_kind}, float64")
    print("geometry = Voronoi vertices + solid angles + cosine integrals (mean-direction normals)")
    print("scipy    = SphericalVoronoi(d) + calculate_areas() (vertices and areas only)\n")
    # Compilation dominates a quick run, so it compiles for k = 14 only.
    for k in (14,) if args.quick else (14, 110):
        r = bench_k(k, n_batch, repeats)
        print(f"k = {k}: max |solid angle − scipy| = {r['err']:.1e} sr")
        print(
            f"  compile: single {r['compile_single']:.2f} s, "
            f"vmap over {r['n']} {r['compile_batched']:.2f} s"
        )
        print(
            f"  one design:   jax {r['jax_single'] * 1e6:9.1f} µs   scipy "
            f"{r['scipy_single'] * 1e6:9.1f} µs   speed-up "
            f"{r['scipy_single'] / r['jax_single']:6.1f}x"
        )
        print(
            f"  {r['n']} designs: jax {r['jax_batched'] * 1e3:9.2f} ms   scipy "
            f"{r['scipy_batched'] * 1e3:9.2f} ms   speed-up "
            f"{r['scipy_batched'] / r['jax_batched']:6.1f}x   (perturbation {r['scale']:.1e})"
        )


if __name__ == "__main__":
    main()
