"""Large k: the printed geometry chosen by the simulated response (issue 15, item 6).

For a preset and a declared camera (pixels across the probe), `probeopt.fabricate.
choose_geometry` tries the automatic sizing and then, per shell radius R (30, 45, 60, 90 mm),
the smallest printable patch the camera resolves on the smallest kernel the walls allow; each
is built, ray-cast (`simulate_response`, 6000 directions) and scored on `default_check()`
(16 held-out environments each of the Zürich sun path on 21 June and the indoor prior, 64
random occluded cosines): the ideal, printed and calibrated shading error of physical_response's
part A, at a smaller size.

Writes ``results.md`` and ``results.json``.

    python experiments/large_k_geometry.py -o out/large-k [--preset 110d] [--camera-pixels N ...]
"""

import argparse
import json
import pathlib
import time

import jax


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/large-k"))
    parser.add_argument("--preset", default="110d")
    parser.add_argument("--camera-pixels", type=float, nargs="+", default=[1000.0])
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    from probeopt._atomic import write_text
    from probeopt.design import preset
    from probeopt.fabricate import ProbeParameters, choose_geometry, default_check

    started = time.perf_counter()
    check = default_check()
    lines = [
        "| camera px | R mm | r mm | a mm | patch px | margin bound | leakage | sun path: ideal "
        "/ printed / calibrated | ratio | indoor: ideal / printed / calibrated | ratio |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | --- | ---: |",
    ]
    blob = {}
    for pixels in args.camera_pixels:
        parameters = ProbeParameters(camera_pixels=pixels, auto_shell_radius=True)
        choice = choose_geometry(preset(args.preset), parameters, check)
        blob[f"{pixels:g}"] = choice.report()
        for i, c in enumerate(choice.candidates):
            if not c["built"]:
                continue
            mark = " **(chosen)**" if i == choice.chosen else ""
            e, q = c["errors"], c["ratio"]
            cells = [
                " / ".join(f"{100 * e[s][m]:.2f} %" for m in ("ideal", "printed", "calibrated"))
                + f" | {q[s]:.2f}x"
                for s in ("sunpath", "indoor")
            ]
            lines.append(
                f"| {pixels:g} | {c['shell_radius_mm']:g}{mark} | {c['kernel_radius_mm']:.2f} | "
                f"{c['patch_radius_mm']:.2f} | {c['patch_pixels']:.1f} | "
                f"{c['margin_bound_deg']:.2f}° | {100 * c['leakage']:.1f} % | "
                + " | ".join(cells)
                + " |"
            )
        lines.append("")
        lines.append(f"camera {pixels:g} px: " + (choice.reason or "target met"))
        lines.append("")
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    text = f"# Large k: {args.preset}'s printed geometry\n\n" + "\n".join(lines) + "\n"
    write_text(out / "results.md", text)
    settings = {"preset": args.preset, "seconds": time.perf_counter() - started}
    write_text(out / "results.json", json.dumps({"settings": settings, **blob}, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
