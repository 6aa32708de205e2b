"""Large k: the printed geometry chosen by the simulated response (issue 15, item 6).

For a preset and a declared camera (pixels across the probe), `probeopt.fabricate.
choose_geometry` tries the automatic sizing and then, per shell radius R (30, 45, 60, 90 mm),
the smallest printable patch the camera resolves on the smallest kernel the walls allow; each
is built, ray-cast (`simulate_response`, 6000 directions) and scored on `default_check()`
(16 held-out environments each of the Zürich sun path on 21 June and the indoor prior, 64
random occluded cosines): the ideal, printed and calibrated shading error of physical_response's
part A, at a smaller size.

With ``--fitted N``, each built candidate is scored again with a calibration fitted on N
training samples of each prior (split "train") instead of the white-noise Q: the least-squares
Q minimising Σ |Q S_printed − S_ideal|² / |S_ideal|² over both priors' samples (ridge 1e-6 of
the mean eigenvalue). The export does not use it (issue 15 item 3 fits the calibration on the
prior's samples); it tells whether the calibration or the geometry limits the printed probe.

Writes ``results.md`` and ``results.json``.

    python experiments/large_k_geometry.py -o out/large-k [--preset 110d] [--camera-pixels N ...]
"""

import argparse
import dataclasses
import json
import pathlib
import time

import jax
import numpy as np


def training_sets(n: int) -> dict:
    """{prior: (sky (n, 6000) luminance, sun (n, 3), irradiance (n,))}, split "train"."""
    from probeopt.fabricate._check import CHECK_SITE
    from probeopt.lighting import IndoorPrior, SunPathPrior
    from probeopt.lighting.images import LUMA
    from probeopt.sphere import fibonacci_grid

    grid, luma = fibonacci_grid(6000), np.asarray(LUMA)
    lat, lon, date = CHECK_SITE
    priors = {"sunpath": SunPathPrior(lat, lon, dates=[date]), "indoor": IndoorPrior()}
    out = {}
    for j, (name, prior) in enumerate(priors.items()):
        envs = prior.sample(jax.random.fold_in(jax.random.key(7), j), n, grid, split="train")
        out[name] = (
            np.asarray(envs.radiance) @ luma,
            np.asarray(envs.sun_direction),
            np.asarray(envs.sun_irradiance) @ luma,
        )
    return out


def fitted_calibration(response, cells, train: dict) -> np.ndarray:
    """Q = argmin Σ_e |Q S_e − S*_e|² / |S*_e|² + λ|Q|² over every training environment e
    (S the printed reading on its page, `Response.on_page`, as `ShadingCheck` reads it; S* the
    ideal; the sun at its nearest node for S, exact for S*)."""
    m, b, w = response.on_page, response.ideal, response.weights
    printed, ideal = [], []
    for y, sun, e in train.values():
        node = np.argmax(sun @ response.directions.T, axis=1)
        s = y @ m.T + e[:, None] * (m[:, node] / w[node]).T
        owner = np.argmax(sun @ cells.directions.T, axis=1)
        cos = np.maximum(np.einsum("bx,bx->b", cells.normals[owner], sun), 0.0)
        t = y @ b.T
        t[np.arange(len(y)), owner] += e * cos
        scale = 1.0 / np.linalg.norm(t, axis=1, keepdims=True)
        printed.append(s * scale)
        ideal.append(t * scale)
    s, t = np.concatenate(printed), np.concatenate(ideal)
    gram = s.T @ s
    gram += 1e-6 * np.trace(gram) / len(gram) * np.eye(len(gram))
    return np.linalg.solve(gram, s.T @ t).T


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/large-k"))
    parser.add_argument("--preset", default="110d")
    parser.add_argument("--camera-pixels", type=float, nargs="+", default=[1000.0])
    parser.add_argument("--fitted", type=int, default=0, help="training samples per prior")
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
    train = training_sets(args.fitted) if args.fitted else None
    fitted_lines = [
        "| camera px | R mm | r mm | a mm | sun path: calibrated (fitted Q) | ratio | indoor: "
        "calibrated (fitted Q) | ratio |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for pixels in args.camera_pixels:
        parameters = ProbeParameters(camera_pixels=pixels, auto_shell_radius=True)
        tried = []
        choice = choose_geometry(preset(args.preset), parameters, check, keep=tried)
        blob[f"{pixels:g}"] = choice.report()
        if train is not None:
            blob[f"{pixels:g}"]["fitted"] = []
            for probe, response in tried:
                q = fitted_calibration(response, probe.cells, train)
                errors = check.errors(dataclasses.replace(response, calibration=q), probe.cells)
                blob[f"{pixels:g}"]["fitted"].append(errors)
                p = probe.parameters
                cells = " | ".join(
                    f"{100 * errors[s]['calibrated']:.2f} % | "
                    f"{errors[s]['calibrated'] / errors[s]['ideal']:.2f}x"
                    for s in ("sunpath", "indoor")
                )
                fitted_lines.append(
                    f"| {pixels:g} | {p.shell_radius_mm:g} | {p.kernel_radius_mm:.2f} | "
                    f"{p.patch_radius_mm:.2f} | {cells} |"
                )
            # The search itself, scored with the fitted calibration (what export would choose).
            refit = choose_geometry(
                preset(args.preset),
                parameters,
                check,
                calibrate=lambda response, cells: dataclasses.replace(
                    response, calibration=fitted_calibration(response, cells, train)
                ),
            )
            blob[f"{pixels:g}"]["fitted_choice"] = refit.report()
            c = refit.candidates[refit.chosen]
            fitted_lines.append(
                f"| {pixels:g} | search with the fitted Q: R = {c['shell_radius_mm']:g}, r = "
                f"{c['kernel_radius_mm']:.2f}, a = {c['patch_radius_mm']:.2f} "
                f"({'target met' if refit.target_met else 'target missed'}) | "
                + " | ".join(
                    f"{100 * c['errors'][s]['calibrated']:.2f} % | {c['ratio'][s]:.2f}x"
                    for s in ("sunpath", "indoor")
                )
                + " |"
            )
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
    if train is not None:
        lines += [f"Calibration fitted on {args.fitted} training samples per prior:", ""]
        lines += fitted_lines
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
