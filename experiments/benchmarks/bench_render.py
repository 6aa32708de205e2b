"""Benchmark the reference renderer.

- PRT render with precomputed per-pixel transport (target: ≤ 1 s at 512 × 512 with the 110D
  basis) against two baselines in the same process: a plain NumPy einsum of the same size, and
  the memory-bandwidth bound (bytes of transport streamed / measured copy bandwidth).
- Transport precompute time per pixel (CellBasis 14D + 110D + SH-25 from one set of rays), at
  a smaller size, and Monte Carlo ground-truth time per sample per pixel.

Run: python experiments/benchmarks/bench_render.py [--quick] [--size 512]
"""

import argparse
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def bandwidth_gb_s(nbytes: int = 1 << 28) -> float:
    """Measured memory bandwidth of a large copy (read + write), GB/s."""
    a = np.ones(nbytes // 8)
    b = np.empty_like(a)
    seconds = _best(lambda: np.copyto(b, a), 3)
    return 2 * a.nbytes / seconds / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="128 x 128, few repeats")
    parser.add_argument("--size", type=int, default=512, help="render size (square), pixels")
    parser.add_argument("--precompute-size", type=int, default=96, help="transport test size")
    parser.add_argument("--directions", type=int, default=128, help="transport rays per pixel")
    args = parser.parse_args()
    size = 128 if args.quick else args.size
    pre_size = 48 if args.quick else args.precompute_size

    from probeopt.design import preset
    from probeopt.lighting.outdoor import outdoor_environment
    from probeopt.model import CellBasis, SHBasis
    from probeopt.render import (
        PixelTransport,
        as_lighting,
        make_view,
        pixel_transport,
        render_ground_truth,
    )

    # 1. The render: a 110D transport of the full image size (random values: the time depends
    # only on the shapes), rendered by PixelTransport.radiance.
    v, m = size * size, 110
    rng = np.random.default_rng(0)
    t = rng.random((v, m))
    c = rng.random((m, 3))
    albedo = np.full(v, 0.5)
    transport = PixelTransport((t,), (np.zeros((0, v, m)),), albedo, 0.5)
    repeat = 3 if args.quick else 5
    render_s = _best(lambda: transport.radiance(0, c), repeat)
    einsum_s = _best(lambda: albedo[:, None] * np.einsum("vm,mc->vc", t, c), repeat)
    bw = bandwidth_gb_s()
    bound_s = t.nbytes / (bw * 1e9)
    print(f"PRT render {size}x{size}, m = {m}: {render_s * 1e3:.1f} ms (target <= 1000 ms)")
    print(f"  baseline NumPy einsum: {einsum_s * 1e3:.1f} ms; ratio {render_s / einsum_s:.2f}")
    print(
        f"  bandwidth bound: {t.nbytes / 1e6:.0f} MB at {bw:.1f} GB/s = {bound_s * 1e3:.1f} ms; "
        f"ratio {render_s / bound_s:.2f}"
    )

    # 2. Transport precompute and Monte Carlo on the poles scene.
    s = np.array([0.6, -0.5, 0.45])
    lighting = as_lighting(outdoor_environment(jax.numpy.asarray(s / np.linalg.norm(s))))
    view = make_view("poles", size=(pre_size, pre_size))
    hits = int(view.gbuffer.hit.sum())
    bases = (CellBasis(preset("14d")), CellBasis(preset("110d")), SHBasis(4))
    # Compile the bases' closed forms first (jit), then time.
    pixel_transport(
        view.scene, view.tracer, view.gbuffer, bases, n_directions=4, key=jax.random.key(0)
    )
    start = time.perf_counter()
    pixel_transport(
        view.scene,
        view.tracer,
        view.gbuffer,
        bases,
        n_directions=args.directions,
        key=jax.random.key(1),
    )
    pre_s = time.perf_counter() - start
    per_pixel = pre_s / hits
    print(
        f"transport precompute (14D + 110D + SH-25, {args.directions} rays/pixel): "
        f"{pre_s:.2f} s for {hits} pixels = {per_pixel * 1e6:.0f} us/pixel "
        f"(~{per_pixel * size * size:.0f} s at {size}x{size})"
    )
    spp = 8
    mc_s = _best(lambda: render_ground_truth(view, lighting, spp=spp, key=jax.random.key(2)), 2)
    print(
        f"Monte Carlo: {mc_s / spp * 1e3:.1f} ms per spp for {hits} pixels "
        f"({mc_s / spp / hits * 1e9:.0f} ns per sample per pixel); "
        f"ratio MC(1 spp) / PRT render {mc_s / spp / max(render_s * hits / v, 1e-12):.1f}"
    )


if __name__ == "__main__":
    main()
