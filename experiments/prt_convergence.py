"""PRT convergence with k: the probe renders of 6d, 14d and 110d (and SH-25) against the Monte
Carlo ground truth on the `poles` scene, over a sun path.

The environments are clear skies (Preetham sky, ESRA sun,
`probeopt.lighting.outdoor.sky_environment`) at Zürich (47.3769 N, 8.5417 E) on 21 June 2024, every
hour from 07:00 to 19:00 CEST (quick: 09, 11, 15, 17). The per-pixel transport does not depend on
the lighting, so it is computed once for all methods; each instant costs a ground truth and the
coefficients. Errors are over surface pixels: relative RMSE ‖I − G‖/‖G‖, and the same over the
sun's cast-shadow mask (`probeopt.render._metrics`). Reported per instant and as the mean over
the path.

Writes ``convergence.png`` (errors vs k, with image rows at three instants),
``convergence.md`` and ``convergence.json`` to the output folder. Seeds are fixed.

    python experiments/prt_convergence.py -o out/prt-convergence [--quick]
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np

LATITUDE, LONGITUDE = 47.3769, 8.5417
DESIGNS = ("6d", "14d", "110d")


def instants(quick: bool) -> list[str]:
    hours = (9, 11, 15, 17) if quick else tuple(range(7, 20))
    return [f"2024-06-21T{h:02d}:00:00+02:00" for h in hours]


def run(*, quick: bool, seed: int, size: int, rays: int, spp: int, progress: bool) -> dict:
    """Render every instant; returns the JSON-ready results and the images of each instant."""
    from probeopt.design import preset
    from probeopt.lighting.outdoor import sky_environment
    from probeopt.model import CellBasis, SHBasis
    from probeopt.render import (
        as_lighting,
        make_view,
        measured_probe_coefficients,
        measured_sh_coefficients,
        pixel_transport,
        relative_rmse,
        render_ground_truth,
        sun_facing_and_visible,
    )

    key = jax.random.key(seed)
    view = make_view("poles", size=(size, size))
    designs = [preset(name) for name in DESIGNS]
    bases = (*(CellBasis(d) for d in designs), SHBasis(4))
    names = (*DESIGNS, "SH-25")
    start = time.perf_counter()
    transport = pixel_transport(
        view.scene,
        view.tracer,
        view.gbuffer,
        bases,
        n_directions=rays,
        key=jax.random.fold_in(key, 0),
        progress=progress or None,
    )
    transport_seconds = time.perf_counter() - start
    surface = view.surface
    rows, images = [], []
    for i, when in enumerate(instants(quick)):
        lighting = as_lighting(
            sky_environment(LATITUDE, LONGITUDE, when), height=32 if quick else 64
        )
        s = np.asarray(lighting.sun.direction, dtype=np.float64)
        truth = render_ground_truth(
            view, lighting, spp=spp, key=jax.random.fold_in(key, i + 1), sun_disk=False
        )
        cos, visible = sun_facing_and_visible(view.gbuffer, lighting, view.tracer)
        shadow = view.gbuffer.image(((cos > 0) & ~visible).astype(float)) > 0.5
        coefficients = [measured_probe_coefficients(d, lighting) for d in designs]
        coefficients.append(measured_sh_coefficients(lighting, lmax=4))
        row = {
            "time": when,
            "sun_elevation_deg": float(np.degrees(np.arcsin(s[2]))),
            "sun_azimuth_deg": float(np.degrees(np.arctan2(s[0], s[1])) % 360.0),
            "shadow_pixels": int(shadow.sum()),
            "relative_rmse": {},
            "shadow_rmse": {},
        }
        frame = {"ground truth": truth}
        for j, name in enumerate(names):
            image = view.gbuffer.image(transport.radiance(j, coefficients[j]), 0.0)
            # The sky behind the scene is the ground truth's: only surface pixels are shaded.
            image = np.where(surface[..., None], image, truth)
            frame[name] = image
            row["relative_rmse"][name] = relative_rmse(image, truth, surface)
            row["shadow_rmse"][name] = relative_rmse(image, truth, shadow & surface)
        rows.append(row)
        images.append(frame)
    mean = {
        metric: {n: float(np.nanmean([r[metric][n] for r in rows])) for n in names}
        for metric in ("relative_rmse", "shadow_rmse")
    }
    results = {
        "scene": "poles",
        "site": {"latitude": LATITUDE, "longitude": LONGITUDE, "date": "2024-06-21"},
        "size": size,
        "rays": rays,
        "spp": spp,
        "seed": seed,
        "transport_seconds": transport_seconds,
        "instants": rows,
        "mean": mean,
        "monotone": bool(
            mean["relative_rmse"]["6d"]
            > mean["relative_rmse"]["14d"]
            > mean["relative_rmse"]["110d"]
        ),
    }
    return {"results": results, "images": images, "surface": surface}


def markdown(results: dict) -> str:
    names = (*DESIGNS, "SH-25")
    lines = [
        "# PRT convergence with k (`poles`, Zürich sun path, 21 June)",
        "",
        f"{results['size']}² pixels, {results['rays']} transport rays per pixel, ground truth "
        f"{results['spp']} spp, direct light with shadows. Relative RMSE over surface pixels "
        "(shadow: over the sun's cast-shadow mask).",
        "",
        "| time (CEST) | sun el° | " + " | ".join(names) + " | shadow: " + " | ".join(names) + " |",
        "|---" * (2 + 2 * len(names)) + "|",
    ]
    for r in results["instants"]:
        err = " | ".join(f"{r['relative_rmse'][n]:.3f}" for n in names)
        sh = " | ".join(f"{r['shadow_rmse'][n]:.2f}" for n in names)
        lines.append(f"| {r['time'][11:16]} | {r['sun_elevation_deg']:.1f} | {err} | {sh} |")
    m = results["mean"]
    err = " | ".join(f"**{m['relative_rmse'][n]:.3f}**" for n in names)
    sh = " | ".join(f"**{m['shadow_rmse'][n]:.2f}**" for n in names)
    lines += [f"| mean | | {err} | {sh} |", ""]
    verdict = "decreases" if results["monotone"] else "does NOT decrease"
    lines.append(f"The mean relative RMSE {verdict} monotonically 6d → 14d → 110d.")
    return "\n".join(lines) + "\n"


def _tonemap(image: np.ndarray, scale: float) -> np.ndarray:
    x = np.maximum(image * scale, 0.0)
    return np.clip((x / (1.0 + x)) ** (1.0 / 2.2), 0.0, 1.0)


def figure(results: dict, images: list, surface: np.ndarray):
    import matplotlib.pyplot as plt

    names = (*DESIGNS, "SH-25")
    ks = [6, 14, 110]
    rows = results["instants"]
    picks = sorted({0, len(rows) // 2, len(rows) - 1})
    fig = plt.figure(figsize=(12, 4 + 2.2 * len(picks)), layout="constrained")
    grid = fig.add_gridspec(1 + len(picks), 5, height_ratios=[1.6] + [1.0] * len(picks))
    for col, (metric, title) in enumerate(
        (("relative_rmse", "relative RMSE"), ("shadow_rmse", "shadow error (cast-shadow mask)"))
    ):
        ax = fig.add_subplot(grid[0, 2 * col : 2 * col + 2 + (col == 1)])
        for r in rows:
            ax.plot(ks, [r[metric][n] for n in DESIGNS], color="0.8", lw=0.8)
        ax.plot(ks, [results["mean"][metric][n] for n in DESIGNS], "o-", color="C0", lw=2,
                label="probe, mean over the sun path")  # fmt: skip
        ax.axhline(results["mean"][metric]["SH-25"], color="C3", ls="--", label="SH-25 (mean)")
        ax.set_xscale("log")
        ax.set_xticks(ks, [f"{k}d" for k in ks])
        ax.set_xlabel("probe cells k")
        ax.set_title(title)
        ax.legend(fontsize=8)
    from probeopt.lighting.images import LUMA

    for row, i in enumerate(picks, start=1):
        frame = images[i]
        truth = frame["ground truth"]
        luma = truth @ np.asarray(LUMA)
        scale = 0.18 / float(np.exp(np.mean(np.log(np.maximum(luma[surface], 1e-6)))))
        for col, name in enumerate(("ground truth", *names)):
            ax = fig.add_subplot(grid[row, col])
            ax.imshow(_tonemap(frame[name], scale), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            label = name
            if name != "ground truth":
                label += f"  {rows[i]['relative_rmse'][name]:.3f}"
            else:
                label += f"  {rows[i]['time'][11:16]}, el {rows[i]['sun_elevation_deg']:.0f}°"
            ax.set_title(label, fontsize=8)
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/prt"))
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", type=int, default=None, help="image side (default 96; 32)")
    parser.add_argument("--rays", type=int, default=None, help="transport rays (512; 128)")
    parser.add_argument("--spp", type=int, default=None, help="ground-truth spp (256; 32)")
    parser.add_argument("--no-figure", action="store_true", help="tables only")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    from probeopt._atomic import write_text

    out = run(
        quick=args.quick,
        seed=args.seed,
        size=args.size or (32 if args.quick else 96),
        rays=args.rays or (128 if args.quick else 512),
        spp=args.spp or (32 if args.quick else 256),
        progress=not args.quick,
    )
    results = out["results"]
    args.output.mkdir(parents=True, exist_ok=True)
    write_text(args.output / "convergence.json", json.dumps(results, indent=1) + "\n")
    write_text(args.output / "convergence.md", markdown(results))
    if not args.no_figure:
        from probeopt.plot import save_figure

        save_figure(figure(results, out["images"], out["surface"]), args.output / "convergence.png")
    print(markdown(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
