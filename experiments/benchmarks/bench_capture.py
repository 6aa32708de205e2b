"""Capture throughput: N rendered frames of the exported 14d probe at 1024×768 (two rings
round the probe, 20–35° and 45–70° elevation), against the bare OpenCV board detection +
solvePnP on the same frames (the ratio is capture / bare). Target: 60 frames ≤ 10 s on the
2-core machine.

Run: python experiments/benchmarks/bench_capture.py [--quick] [--frames 60]
"""

import argparse
import tempfile
import time

import numpy as np


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--quick", action="store_true", help="6 frames")
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from probeopt.capture import (
        SyntheticProbe,
        camera_pose,
        capture,
        charuco_board,
        detect_board,
        estimate_pose,
        orbit_cameras,
        project_centres,
    )
    from probeopt.design import preset
    from probeopt.fabricate import export_probe
    from probeopt.lighting.outdoor import outdoor_environment
    from probeopt.render import as_lighting

    n = 6 if args.quick else args.frames
    folder = tempfile.mkdtemp() + "/14d"
    export_probe(preset("14d"), folder)
    synthetic = SyntheticProbe(folder)
    lighting = as_lighting(outdoor_environment(jnp.asarray([0.5, -0.5, 0.7])), height=64)
    textures = synthetic.patch_textures(lighting)
    half = n // 2
    cams = orbit_cameras(half, elevations_deg=(20.0, 35.0)) + orbit_cameras(
        n - half, elevations_deg=(45.0, 70.0), phase_deg=180.0 / max(half, 1)
    )
    exposure = 0.8 / float(textures.max())
    start = time.perf_counter()
    frames = [
        (f"f{j}", synthetic.render(c, textures, exposure=exposure, rng=np.random.default_rng(j)))
        for j, c in enumerate(cams)
    ]
    rendering = time.perf_counter() - start
    k = camera_pose(cams[0])[0]
    capture(synthetic.probe, frames[:1], intrinsics=k)  # warm-up (imports, Embree scenes)
    start = time.perf_counter()
    result = capture(synthetic.probe, frames, intrinsics=k, exposure=1 / exposure)
    ours = time.perf_counter() - start
    board = charuco_board(synthetic.probe.marker)
    start = time.perf_counter()
    for _, image in frames:
        estimate_pose(detect_board(image, board, intrinsics=k), k)
    bare = time.perf_counter() - start
    registration = 0.0
    for record, camera in zip(result.frames, cams, strict=True):
        if record.pose is not None:
            kk, r, t = camera_pose(camera)
            true = project_centres(synthetic.probe, r, t, kk)
            registration = max(registration, np.linalg.norm(true - record.centres_px, axis=1).max())
    used = sum(r.pose is not None for r in result.frames)
    print(
        f"capture: {n} frames 1024x768 in {ours:.2f} s ({ours / n * 1e3:.0f} ms/frame; target "
        f"60 frames <= 10 s); bare detection+solvePnP {bare:.2f} s; ratio {ours / bare:.2f}\n"
        f"frames registered {used}/{n}, max registration error {registration:.3f} px, "
        f"patches seen {int(np.sum(result.seen))}/{result.probe.k} "
        f"(rendering the frames took {rendering:.1f} s)"
    )


if __name__ == "__main__":
    main()
