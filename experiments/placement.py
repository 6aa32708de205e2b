"""Placement-robust capture (issue 15): readings of a probe put down off its printed footprint.

The exported probe is photographed by `probeopt.capture.SyntheticProbe` standing at a known
`Placement` (the foot moved by an offset, the probe turned about it) under the outdoor sky of
the capture tests, from two rings of cameras (25° and 55° above the board, 1024 × 768, 2 × 2
samples per pixel). Each set of photos is captured twice: with the placement read at the
printed footprint (what capture did before, `placement=Placement()`) and with the placement
estimated from the patches (the default). The reference is the capture of the correctly
placed probe. Per placement: the estimate, its per-frame spread, the patches read, and the
largest relative error of a reading S_i against the reference over the patches read in both
(the wrong-design check is off, so that the misplaced "before" captures are read at all).
Writes ``placement.md`` and ``placement.json``.

    python experiments/placement.py -o out/placement [--quick] [--design 14d]
"""

import argparse
import json
import math
import pathlib
import tempfile
import time

import numpy as np

PLACEMENTS = [  # (Δx mm, Δy mm, ψ °), board frame
    (0.0, 0.0, 0.0),
    (0.5, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (2.0, 0.0, 0.0),
    (0.0, 0.0, 1.5),
    (0.0, 0.0, 3.0),
    (0.0, 0.0, -3.0),
    (-1.41, 1.41, 0.0),
    (1.41, -1.41, 3.0),
    (-2.0, 0.0, -3.0),
    (3.5, 0.0, 0.0),
    (0.0, 0.0, 7.0),
]
#: --quick: no offset, the hardest one within the limits, and one beyond them.
QUICK_PLACEMENTS = [(0.0, 0.0, 0.0), (1.41, -1.41, 3.0), (3.5, 0.0, 0.0)]


def shoot(synthetic, lighting, placement, cameras):
    from probeopt.capture import camera_pose

    textures = synthetic.patch_textures(lighting)
    exposure = 0.8 / float(textures.max())
    frames = [
        (
            f"f{j}",
            synthetic.render(
                c,
                textures,
                exposure=exposure,
                rng=np.random.default_rng(j),
                placement=placement,
                supersample=2,
            ),
        )
        for j, c in enumerate(cameras)
    ]
    return frames, exposure, camera_pose(cameras[0])[0]


def main(argv=None) -> int:
    import jax.numpy as jnp

    from probeopt.capture import (
        CaptureSettings,
        Placement,
        PlacementError,
        SyntheticProbe,
        capture,
        orbit_cameras,
    )
    from probeopt.design import preset
    from probeopt.fabricate import export_probe
    from probeopt.lighting import EnvMap
    from probeopt.lighting.outdoor import outdoor_environment
    from probeopt.render import Lighting
    from probeopt.sphere import equirect_directions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, required=True)
    parser.add_argument("--design", default="14d")
    parser.add_argument(
        "--quick", action="store_true", help="4 + 4 cameras instead of 6 + 6, 3 placements"
    )
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    n = 4 if args.quick else 6
    cameras = orbit_cameras(n, elevations_deg=(25.0, 25.0)) + orbit_cameras(
        n, elevations_deg=(55.0, 55.0), phase_deg=180.0 / n
    )
    with tempfile.TemporaryDirectory() as tmp:
        export_probe(preset(args.design), pathlib.Path(tmp) / args.design)
        synthetic = SyntheticProbe(pathlib.Path(tmp) / args.design)
    el, az = math.radians(40.0), math.radians(135.0)
    sun = jnp.asarray([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
    env = outdoor_environment(sun)
    lighting = Lighting(EnvMap(jnp.maximum(env.radiance(equirect_directions(64)), 0.0)), env.sun)

    def run(frames, exposure, intrinsics, placement):
        return capture(
            synthetic.probe,
            frames,
            intrinsics=intrinsics,
            exposure=1.0 / exposure,
            albedo=synthetic.albedo,
            calibrated=False,
            placement=placement,
            # Read whatever the footprints show: the patch check would refuse most
            # misplaced "before" captures as another design, hiding the reading error.
            settings=CaptureSettings(wrong_design_fraction=0.0),
        )

    reference = run(*shoot(synthetic, lighting, Placement(), cameras), Placement())
    rows = []
    for dx, dy, yaw in QUICK_PLACEMENTS if args.quick else PLACEMENTS:
        true = Placement((dx, dy), yaw)
        start = time.time()
        shot = shoot(synthetic, lighting, true, cameras)
        row = {"true": [dx, dy, yaw]}
        for name, placement in (("before", Placement()), ("after", "estimate")):
            try:
                result = run(*shot, placement)
            except PlacementError as e:
                row[name] = {"refused": str(e)}
                continue
            both = result.seen & reference.seen
            rel = np.abs(result.values[both] - reference.values[both]) / reference.values[both]
            entry = {
                "read": int(result.seen.sum()),
                "of_reference": int(reference.seen.sum()),
                "max_rel_error": float(rel.max()) if len(rel) else None,
            }
            if name == "after":
                est = result.placement
                entry["estimate"] = [*est.placement.offset_mm, est.placement.yaw_deg]
                entry["spread_mm"], entry["spread_yaw_deg"] = est.spread()
            row[name] = entry
        row["seconds"] = time.time() - start
        rows.append(row)
    doc = {"design": args.design, "cameras": len(cameras), "quick": args.quick, "rows": rows}
    (args.output / "placement.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    lines = [
        f"# Placement-robust capture ({args.design}, {len(cameras)} photos each)",
        "",
        "| true Δx, Δy mm, ψ ° | estimated Δx, Δy mm, ψ ° | spread mm, ° | read | "
        "max reading error before | after |",
        "|---|---|---|---|---|---|",
    ]

    def err(entry):
        if "refused" in entry:
            return "refused"
        e = entry["max_rel_error"]
        return "–" if e is None else f"{100 * e:.1f} % ({entry['read']})"

    for row in rows:
        after = row["after"]
        if "refused" in after:
            said = after["refused"].split(" off ")[0].removeprefix("the probe stands ")
            estimate, spread, read = f"refused: {said}", "", ""
        else:
            estimate = "{:+.2f}, {:+.2f}, {:+.2f}".format(*after["estimate"])
            s_mm, s_yaw = after["spread_mm"], after["spread_yaw_deg"]
            spread = (
                f"{s_mm:.2f}, " + ("–" if s_yaw is None else f"{s_yaw:.2f}")
                if s_mm is not None
                else "–"
            )
            read = f"{after['read']}/{after['of_reference']}"
        lines.append(
            "| {:+.2f}, {:+.2f}, {:+.1f} | {} | {} | {} | {} | {} |".format(
                *row["true"], estimate, spread, read, err(row["before"]), err(after)
            )
        )
    (args.output / "placement.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
