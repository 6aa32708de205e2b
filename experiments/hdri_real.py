"""Optimized designs against the presets on real photographed HDR maps, held out by file.

The maps: the 18 CC0 Poly Haven environments (256 × 512 EXR) that the npm package
``@pmndrs/assets`` 1.7.0 ships as data (``hdri/<name>.exr.js``: a base64 ``data:`` URL).
`fetch_maps` downloads the package tarball from the npm registry into ``--cache`` (default
``~/.cache/probeopt``), checks its SHA-256, decodes the EXRs and clamps their negative pixels
(the lossy EXR compression rings around bright sources: e.g. −3894 next to a 2.99e4 sun in
esplanade; the share of negative energy is reported per file) to zero.

The split, fixed before any run: the 6 files that `HDRIPrior(test_files=6)` holds out (the
first by the SHA-256 of their names: forest, hall, lab, park, sunrise, venice; two outdoor
with a sun, one forest, three interiors), written out in `HELD_OUT`, never seen by the
optimizer, and the 12 others for training, on which `design` validates by 3-fold
cross-validation over files (`HDRIPrior.folds`). No setting was tuned on the held-out files.

For each k in 14, 30 and 110: `probeopt.optimize.design` (ShadingLoss with the library's
reconstruction for the prior, `default_reconstruction`: the paper's piecewise-constant one, or
``--reconstruction prior``; the library's anchor λ, `default_anchor`, or ``--anchor``; default
augmentation) against the hand-made designs with k cells (14: 14d and 14d-indoor; 30: the
minimal-energy code, no preset; 110: 110d), all through `compare_designs` on the same
environments: pooled over the held-out files, pooled over the training files (yaw only, no
augmentation) and per held-out file, scored with the design's reconstruction; and pooled over
the held-out files with the other one (piecewise against prior-linear, its estimate fitted on
the training files). Writes ``results.md`` and ``results.json``.

    python experiments/hdri_real.py -o out/hdri-real [--quick] [--cache DIR] [--ks 14 30]
        [--reconstruction piecewise|prior] [--anchor LAMBDA] [--n-train N]
"""

import argparse
import base64
import hashlib
import json
import pathlib
import tarfile
import tempfile
import time
import urllib.request

import jax
import numpy as np

PACKAGE_URL = "https://registry.npmjs.org/@pmndrs/assets/-/assets-1.7.0.tgz"
PACKAGE_SHA256 = "152bd218a3390703f184f0c6ce16e73c8f0a87f32d38530d418a09d33d8208dc"
HELD_OUT = ("forest.exr", "hall.exr", "lab.exr", "park.exr", "sunrise.exr", "venice.exr")
KS = (14, 30, 110)
#: Training environments of each solve (draws of the training files, augmented).
N_TRAIN = 64
_PREFIX = "data:application/exr;base64,"


def fetch_maps(cache: pathlib.Path) -> tuple[pathlib.Path, dict]:
    """The package's maps as EXR files in ``cache/pmndrs-assets-1.7.0``, negatives clamped:
    (folder, {file: {"negative_pixels", "negative_energy_share"}}). Downloads the tarball once
    (checked against `PACKAGE_SHA256`; a mismatch raises ValueError and keeps nothing)."""
    cache = cache.expanduser()
    cache.mkdir(parents=True, exist_ok=True)
    tarball = cache / "pmndrs-assets-1.7.0.tgz"
    if not tarball.is_file():
        with urllib.request.urlopen(PACKAGE_URL, timeout=300) as response:
            data = response.read()
        digest = hashlib.sha256(data).hexdigest()
        if digest != PACKAGE_SHA256:
            raise ValueError(f"{PACKAGE_URL}: SHA-256 {digest}, expected {PACKAGE_SHA256}")
        partial = tarball.with_suffix(".part")
        partial.write_bytes(data)
        partial.replace(tarball)
    elif hashlib.sha256(tarball.read_bytes()).hexdigest() != PACKAGE_SHA256:
        raise ValueError(f"{tarball}: SHA-256 differs from {PACKAGE_SHA256}; delete it")
    folder = cache / "pmndrs-assets-1.7.0"
    stats_path = folder / "negatives.json"
    if stats_path.is_file():
        return folder, json.loads(stats_path.read_text(encoding="utf-8"))
    folder.mkdir(exist_ok=True)
    stats = {}
    with tarfile.open(tarball) as tar:
        for member in sorted(tar.getmembers(), key=lambda m: m.name):
            if not (member.name.startswith("package/hdri/") and member.name.endswith(".exr.js")):
                continue
            text = tar.extractfile(member).read().decode("ascii")
            start = text.index(_PREFIX) + len(_PREFIX)
            payload = base64.b64decode(text[start : text.index("'", start)])
            name = member.name.rsplit("/", 1)[1].removesuffix(".js")
            stats[name] = _write_clamped(payload, folder / name)
    stats_path.write_text(json.dumps(stats, indent=1) + "\n", encoding="utf-8")
    return folder, stats


def _write_clamped(payload: bytes, path: pathlib.Path) -> dict:
    """Decode one EXR, clamp its negative pixels to 0 and write it with probeopt's writer."""
    # probeopt's reader refuses negative radiance (as it should for a user's file), so the
    # package's lossy EXRs are read here with the OpenEXR bindings, once.
    import OpenEXR

    from probeopt.lighting.images import write_hdr_image

    with tempfile.TemporaryDirectory() as tmp:
        raw = pathlib.Path(tmp) / "raw.exr"
        raw.write_bytes(payload)
        channels = OpenEXR.File(str(raw), separate_channels=True).parts[0].channels
        image = np.stack([np.asarray(channels[c].pixels, np.float64) for c in "RGB"], axis=-1)
    negative = image < 0
    share = float(-image[negative].sum() / np.abs(image).sum())
    write_hdr_image(path, np.maximum(image, 0.0).astype(np.float32))
    return {"negative_pixels": int(negative.sum()), "negative_energy_share": share}


def design_key(key, k: int, i: int):
    """The design key of k: by its place in `KS` (so ``--ks 30`` alone repeats the full run's
    k = 30 design, and experiments/hdri_anchor.py validates the same runs), else by `i`."""
    return jax.random.fold_in(key, KS.index(k) if k in KS else i)


def handmade(k: int) -> dict:
    """The hand-made designs with k cells."""
    from probeopt.design import ProbeDesign, minimal_energy_code, preset

    if k == 14:
        return {"14d": preset("14d"), "14d-indoor": preset("14d-indoor")}
    if k == 110:
        return {"110d": preset("110d")}
    return {f"min-energy-{k}": ProbeDesign(minimal_energy_code(k), name=f"min-energy-{k}")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/hdri-real"))
    parser.add_argument("--cache", type=pathlib.Path, default=pathlib.Path("~/.cache/probeopt"))
    parser.add_argument("--quick", action="store_true", help="small sizes (development)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ks", type=int, nargs="+", default=None, help="run only these k")
    parser.add_argument(
        "--reconstruction",
        choices=("piecewise", "prior"),
        default=None,
        help="the reconstruction designed for and scored with (default: the library's, "
        "default_reconstruction); the other is scored too, on the held-out files",
    )
    parser.add_argument(
        "--anchor", type=float, default=None, help="design's anchor λ (default: the library's)"
    )
    parser.add_argument(
        "--n-train",
        type=int,
        default=N_TRAIN,
        help=f"training environments of each solve (default {N_TRAIN}; not with --quick)",
    )
    args = parser.parse_args(argv)
    if args.n_train < 1:
        parser.error(f"--n-train must be a positive integer, got {args.n_train}")
    return run(
        args.output,
        cache=args.cache,
        quick=args.quick,
        seed=args.seed,
        ks=args.ks,
        reconstruction=args.reconstruction,
        anchor=args.anchor,
        n_train=args.n_train,
    )


def run(
    out: pathlib.Path,
    *,
    cache,
    quick=False,
    seed=0,
    ks=None,
    reconstruction=None,
    anchor=None,
    n_train=N_TRAIN,
) -> int:
    jax.config.update("jax_enable_x64", True)
    from probeopt.lighting import HDRIPrior
    from probeopt.lighting.priors import HDRIFold
    from probeopt.model import ShadingLoss, reconstruction_from_name
    from probeopt.optimize import compare_designs, default_anchor, default_reconstruction, design
    from probeopt.sphere import fibonacci_grid

    if quick:
        sizes = dict(n_train=8, n_val=8, steps=5, starts=1)
        n_eval, n_file, grid, resolution, ks = 8, 4, fibonacci_grid(2**11), 32, ks or (14,)
    else:
        sizes = dict(n_train=n_train, n_val=64, steps=100, starts=2)
        n_eval, n_file, grid, resolution, ks = 128, 48, fibonacci_grid(2**13), 256, ks or KS
    started = time.perf_counter()
    folder, negatives = fetch_maps(pathlib.Path(cache))
    prior = HDRIPrior(folder, test_files=list(HELD_OUT), resolution=resolution)
    name = lambda i: prior.paths[i].rsplit("/", 1)[1]
    train_view = HDRIFold(prior, prior.test_files, prior.train_files)
    if reconstruction is None:
        reconstruction = default_reconstruction(prior).name
    anchor = default_anchor(prior) if anchor is None else anchor
    # Designed for and scored with `main`; `other` is scored on the held-out files too. A
    # prior estimate is fitted on `n_fit` draws of the training files (never the held-out ones).
    main = reconstruction_from_name(reconstruction)
    other_name = "prior" if reconstruction == "piecewise" else "piecewise"
    other = reconstruction_from_name(other_name)
    n_fit = 16 if quick else 256
    key = jax.random.key(seed)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for i, k in enumerate(ks):
        t0 = time.perf_counter()
        solution = design(
            prior,
            k,
            key=design_key(key, k, i),
            n_test=n_eval,
            grid=grid,
            loss=ShadingLoss(reconstruction=main),
            anchor=anchor,
            progress=False,
            **sizes,
        )
        seconds = time.perf_counter() - t0
        methods = {"optimized": solution.design, **handmade(k)}
        common = dict(grid=grid, sh_lmax=(), reconstruction=main, n_train=n_fit)
        eval_key = jax.random.fold_in(key, 1000 + i)
        held = compare_designs(methods, prior, key=eval_key, n=n_eval, paired="optimized", **common)
        held_other = compare_designs(
            methods, prior, key=eval_key, n=n_eval, paired="optimized",
            **{**common, "reconstruction": other},
        )  # fmt: skip
        # The training files' view holds the held-out files as its "train" split: a prior
        # estimate scored there is fitted on those (out of sample for the training files).
        train = compare_designs(methods, train_view, key=eval_key, n=n_eval, **common)
        per_file = {}
        for j, f in enumerate(prior.test_files):
            view = HDRIFold(prior, prior.train_files, (f,))
            rows = compare_designs(methods, view, key=jax.random.fold_in(eval_key, j), n=n_file,
                                   **common)  # fmt: skip
            per_file[name(f)] = {r["method"]: r["shading"] for r in rows}
        provenance = solution.design.provenance.to_json()
        results.append(
            {
                "k": k,
                "outcome": provenance["outcome"],
                "start": provenance["start"],
                "cv_loss": solution.cv_loss,
                "cv_presets": provenance["cross_validation"]["preset_means"],
                "cv_starts": provenance["cross_validation"]["start_means"],
                "design_seconds": seconds,
                "anchor": anchor,
                "reconstruction": reconstruction,
                "n_fit": n_fit,
                "held_out": held,
                "held_out_other": {"reconstruction": other_name, "rows": held_other},
                "train": train,
                "per_file": per_file,
            }
        )
        _write(out, prior, results, negatives, sizes, n_eval, n_file, grid.size, started, quick)
    print((out / "results.md").read_text(encoding="utf-8"))
    return 0


def verdicts(results: list) -> list[str]:
    """One line per k: does the optimized design beat every hand-made design on the held-out
    files (pooled shading error)? "met" when it is lower than each and every paired 95 % CI of
    the difference lies below zero; "met on the mean only" when it is lower but some CI
    includes zero; else "NOT met"."""
    lines = []
    for r in results:
        held = {row["method"]: row["shading"] for row in r["held_out"]}
        paired = next(row for row in r["held_out"] if row["method"] == "optimized")["paired"]
        others = {m: v for m, v in held.items() if m != "optimized"}
        lower = all(held["optimized"] < v for v in others.values())
        unsure = [m for m in others if paired[m]["ci"][1] >= 0]
        if not lower:
            verdict = "NOT met"
        elif unsure:
            verdict = (
                "met on the mean only (the paired 95 % CI includes zero against "
                f"{', '.join(unsure)})"
            )
        else:
            verdict = "met (every paired 95 % CI below zero)"
        kept = " (the preset guard kept a preset)" if r["outcome"] == "preset_kept" else ""
        against = ", ".join(f"{m} {100 * v:.2f} %" for m, v in others.items())
        lines.append(
            f"- k = {r['k']}: optimized {100 * held['optimized']:.2f} % against {against} on "
            f"the held-out files: {verdict}{kept}."
        )
    return lines


def _write(out, prior, results, negatives, sizes, n_eval, n_file, grid_size, started, quick):
    from probeopt._atomic import write_text

    name = lambda i: prior.paths[i].rsplit("/", 1)[1]
    phrases = {"piecewise": "piecewise-constant reconstruction", "prior": "prior-linear estimate"}
    main_phrase = phrases[results[0]["reconstruction"]]
    other = results[0]["held_out_other"]["reconstruction"]
    other_phrase = phrases[other]
    train_names = ", ".join(name(i) for i in prior.train_files)
    lines = [
        "# Optimized vs hand-made designs on real maps, held out by file",
        "",
        f"Maps: the 18 Poly Haven maps of @pmndrs/assets 1.7.0 (CC0), negatives clamped. "
        f"Held out (fixed before any run): {', '.join(HELD_OUT)}. Training: {train_names}, "
        f"with 3-fold validation by file inside `design`. Designs: {sizes['n_train']} "
        f"training environments, {sizes['n_val']} per validation fold, {sizes['steps']} Adam "
        f"steps, {sizes['starts']} random starts plus the presets, a {grid_size}-node grid, "
        f"maps at {prior.resolution} rows, default augmentation "
        f"({prior.augmentation.describe()}), anchor λ = {results[0]['anchor']:g}. Shading "
        f"error: relative RMSE of ∫T L̂ over random occluded transport, {main_phrase} (the "
        f"design's own); pooled over {n_eval} draws (random yaw) of the held-out files, of "
        f"the training files (no augmentation), and {n_file} draws per held-out file. The "
        f"last column scores the same designs on the same held-out draws with the "
        f"{other_phrase} (a prior estimate is fitted on "
        f"{results[0]['n_fit']} draws of the training files).",
        "",
        "## Pooled shading error: training files against held-out files",
        "",
        f"| k | method | training files | held-out files | cross-validated (training folds) "
        f"| held-out files, {other} |",
        "| ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        train = {row["method"]: row["shading"] for row in r["train"]}
        held_other = {row["method"]: row["shading"] for row in r["held_out_other"]["rows"]}
        cv = {"optimized": r["cv_loss"], **r["cv_presets"]}
        for row in r["held_out"]:
            m = row["method"]
            c = cv.get(m)
            lines.append(
                f"| {r['k']} | {m} | {100 * train[m]:.2f} % | {100 * row['shading']:.2f} % | "
                f"{'' if c is None else f'{100 * c:.2f} %'} | {100 * held_other[m]:.2f} % |"
            )
    lines += ["", "## Per held-out file (shading error)", ""]
    for r in results:
        methods = [row["method"] for row in r["held_out"]]
        lines += [
            f"k = {r['k']} (outcome {r['outcome']}, start {r['start']}, "
            f"{r['design_seconds']:.0f} s):",
            "",
            "| file | " + " | ".join(methods) + " |",
            "| --- |" + " ---: |" * len(methods),
        ]
        for f, values in r["per_file"].items():
            best = min(values.values())
            cells = [
                (
                    f"**{100 * values[m]:.2f} %**"
                    if values[m] == best
                    else f"{100 * values[m]:.2f} %"
                )
                for m in methods
            ]
            lines.append(f"| {f} | " + " | ".join(cells) + " |")
        wins = sum(
            v["optimized"] < min(x for m, x in v.items() if m != "optimized")
            for v in r["per_file"].values()
        )
        lines += ["", f"Optimized best on {wins} of {len(r['per_file'])} held-out files.", ""]
        held_row = next(row for row in r["held_out"] if row["method"] == "optimized")
        for other, d in held_row.get("paired", {}).items():
            lo, hi = (100 * c for c in d["ci"])
            lines.append(
                f"- paired, optimized − {other}: {100 * d['mean']:+.2f} pp [{lo:+.2f}, "
                f"{hi:+.2f}] 95 % CI, lower in {100 * d['a_better']:.0f} % of {d['n']} draws"
            )
        other_row = next(row for row in r["held_out_other"]["rows"] if row["method"] == "optimized")
        for o, d in other_row.get("paired", {}).items():
            lo, hi = (100 * c for c in d["ci"])
            lines.append(
                f"- paired with the {other_phrase}, optimized − {o}: {100 * d['mean']:+.2f} pp "
                f"[{lo:+.2f}, {hi:+.2f}] 95 % CI"
            )
        lines.append("")
    lines += ["## Targets (issue 16, part 5)", "", *verdicts(results), ""]
    negative = ", ".join(
        f"{f} {100 * s['negative_energy_share']:.2f} %" for f, s in negatives.items()
    )
    lines += [f"Negative energy clamped per file: {negative}.", ""]
    write_text(out / "results.md", "\n".join(lines) + "\n")
    blob = {
        "settings": {
            "quick": quick,
            "held_out": list(HELD_OUT),
            "train_files": [name(i) for i in prior.train_files],
            "sizes": sizes,
            "n_eval": n_eval,
            "n_per_file": n_file,
            "grid_size": grid_size,
            "resolution": prior.resolution,
            "augmentation": prior.augmentation.describe(),
            "anchor": results[0]["anchor"],
            "reconstruction": results[0]["reconstruction"],
            "package": {"url": PACKAGE_URL, "sha256": PACKAGE_SHA256},
            "negatives": negatives,
            "seconds": time.perf_counter() - started,
        },
        "results": results,
    }
    write_text(out / "results.json", json.dumps(blob, indent=1, default=_json) + "\n")


def _json(x):
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


if __name__ == "__main__":
    raise SystemExit(main())
