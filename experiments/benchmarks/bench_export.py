"""Benchmark: `export_probe` wall time (geometry and response separately) for 14d and 110d, and
the response simulation's ray throughput as a ratio to raw Embree `intersects_any` on the same
mesh in the same run.

    python experiments/benchmarks/bench_export.py [--quick]

Target: exporting 110d in <= 30 s on a 2-core machine.
"""

import argparse
import tempfile
import time

import jax
import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="14d only, coarse tessellation")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)

    from probeopt.design import preset
    from probeopt.fabricate import ProbeParameters, export_probe, ray_intersector

    names = ["14d"] if args.quick else ["14d", "110d"]
    params = ProbeParameters(sphere_segments=64, circle_segments=12) if args.quick else None
    preset("14d")  # warm the partition's jit so the timings are the export's
    for name in names:
        design = preset(name)
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            result = export_probe(design, f"{tmp}/probe", parameters=params, force=True)
            total = time.perf_counter() - start
        s = result.seconds
        summary = result.response["summary"]
        print(
            f"{name}: export {total:.2f} s (geometry {s['geometry']:.2f} s, response "
            f"{s['response']:.2f} s, write {s['write']:.2f} s); margin max "
            f"{summary['margin_deg_max']:.2f}°, leakage mean {summary['leakage_mean']:.3f}"
        )
        # Baseline: the same number of random rays from the patch centres through the same
        # shell mesh, one raw intersects_any call.
        probe = result.probe
        engine = ray_intersector([probe.meshes["shell_top"], probe.meshes["shell_bottom"]])
        rays = summary["rays"]
        rng = np.random.default_rng(0)
        origins = probe.solids.patch_centres[rng.integers(0, probe.cells.k, rays)]
        directions = rng.normal(size=(rays, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        start = time.perf_counter()
        engine.intersects_any(origins, directions)
        raw = time.perf_counter() - start
        ours = rays / summary["seconds"]
        print(
            f"  rays {rays:,}: simulation {ours / 1e6:.2f} Mrays/s, raw intersects_any "
            f"{rays / raw / 1e6:.2f} Mrays/s, ratio {ours / (rays / raw):.2f}"
        )
        if name == "110d":
            print(f"  110d export target 30 s: {'met' if total <= 30 else 'MISSED'}")


if __name__ == "__main__":
    main()
