"""Transport precomputation throughput vs raw Embree `intersects_any` on the same mesh.

Both run in this process on the same rays' worth of work: the baseline casts the same number of
rays (random directions from the same origins) straight through trimesh's Embree intersector;
the transport run adds direction generation, ray setup and the probe basis's estimate
(``--sampling cosine``: the shared cosine lattice and the cell-exact ratio, the default;
``cells``: per-cell stratified samples and the control variate). Prints rays/s of each and
their ratio (target >= 50 %).

    python experiments/benchmarks/bench_transport.py [--quick]
"""

import argparse
import time

import jax
import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few seconds")
    parser.add_argument("--subdivisions", type=int, default=None, help="icosphere level")
    parser.add_argument("--directions", type=int, default=256, help="rays per point")
    parser.add_argument("--design", default="14d")
    parser.add_argument("--sampling", choices=("cosine", "cells"), default="cosine",
                        help="CellBasis sampling (cells: per-cell stratified)")  # fmt: skip
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    import trimesh

    from probeopt import model, prt
    from probeopt.design import preset
    from probeopt.fabricate import ray_intersector

    level = args.subdivisions if args.subdivisions is not None else (3 if args.quick else 5)
    mesh = trimesh.creation.icosphere(level)
    # A bumpy sphere on a box: rays hit and miss, as on a real object.
    mesh.vertices *= 1 + 0.15 * np.sin(5 * mesh.vertices[:, :1]) * np.cos(4 * mesh.vertices[:, 1:2])
    mesh = trimesh.util.concatenate(
        [mesh, trimesh.creation.box([4, 4, 0.2]).apply_translation([0, 0, -1.3])]
    )
    basis = model.CellBasis(preset(args.design), sampling=args.sampling)
    s = args.directions
    v = len(mesh.vertices)
    # The rays transport actually casts: the samples above each point's tangent plane.
    n = np.asarray(mesh.vertex_normals)
    shifts = np.random.default_rng(0).random((v, 2))
    rays = int(np.sum(np.einsum("vsx,vx->vs", basis.sample(n, s, shifts), n) > 0))
    # Warm up the compiled closed form (unshadowed C_i(n)) outside the timing.
    prt.precompute_transport(mesh, basis, n_directions=1, key=jax.random.key(0))

    engine = ray_intersector([mesh])
    rng = np.random.default_rng(0)
    d = rng.standard_normal((rays, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.repeat(mesh.vertices + 3e-4 * mesh.vertex_normals, -(-rays // v), axis=0)[:rays]
    start = time.perf_counter()
    step = 1 << 18
    for i in range(0, rays, step):
        engine.intersects_any(o[i : i + step], d[i : i + step])
    raw = time.perf_counter() - start

    start = time.perf_counter()
    prt.precompute_transport(mesh, basis, n_directions=s, key=jax.random.key(1))
    full = time.perf_counter() - start
    print(f"mesh: {v} vertices, {len(mesh.faces)} faces; {rays} rays ({rays / v:.0f} per vertex)")
    print(f"raw embree intersects_any : {rays / raw / 1e6:7.3f} Mrays/s ({raw:.2f} s)")
    print(f"precompute_transport      : {rays / full / 1e6:7.3f} Mrays/s ({full:.2f} s)")
    print(f"ratio transport / raw     : {raw / full:7.1%} (target >= 50 %)")


if __name__ == "__main__":
    main()
