"""What it costs to photograph every patch (issue 15): k = 14 designs with and without the
observability constraint, scored as a camera above the board would read them.

Cameras stand 15° and more above the board (`probeopt.design.CAMERA_ELEVATION_DEG`); patches
outside `observable_solid_angles` are never read. For each prior (indoor rooms; the sun path at
Zürich, 47.3769 N 8.5417 E, on 21 June) and design — the k = 14 presets, the optimized design
(`probeopt.optimize.design`, default loss) and the optimized design with `observable=True` —
the held-out shading error with

- every patch read (what the partition alone could give; no camera reads the hidden ones),
- only the observable patches read, the others filled by the prior's linear estimate
  (`PriorLinear`, or `SunAware(PriorLinear())` for the sun path, fitted on the prior's train
  split): what capture delivers (`probeopt.capture.readings_reconstruction`).

256 held-out environments, 512 transport functions, the same for every design (paired).
Writes ``observability.md`` and ``observability.json``.

    python experiments/observability.py -o out/observability [--quick]
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np

ZURICH = (47.3769, 8.5417, "2026-06-21")


def errors(designs: dict, prior, reconstruction, *, key, n_test: int, n_train: int) -> dict:
    """{design: {"all read": ε, "observable read": ε, "unobservable": [cells]}}."""
    from probeopt.design import observability_report
    from probeopt.model import ShadingLoss, evaluation_loss, shading_per_environment
    from probeopt.optimize import DEFAULT_GRID_SIZE
    from probeopt.sphere import fibonacci_grid

    grid = fibonacci_grid(DEFAULT_GRID_SIZE)
    env_key, transport_key = jax.random.split(key)
    envs = prior.sample(env_key, n_test, grid, split="test")
    train = prior.sample(jax.random.fold_in(key, 1), n_train, grid, split="train")
    fitted = reconstruction.fitted_on(train)
    out = {}
    for name, d in designs.items():
        hidden = tuple(
            observability_report(d.directions, d.normals, d.camera_elevation_deg)["unobservable"]
        )
        row = {"unobservable": list(hidden)}
        for label, mask in (("all read", ()), ("observable read", hidden)):
            loss = evaluation_loss(ShadingLoss(reconstruction=fitted, hidden=mask))
            e = shading_per_environment(d, envs, grid, key=transport_key, loss=loss)
            row[label] = float(np.mean(e))
        out[name] = row
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, required=True)
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke test)")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    from probeopt._atomic import write_text
    from probeopt.design import outdoor_preset, preset
    from probeopt.lighting import IndoorPrior, SunPathPrior
    from probeopt.model import PriorLinear, SunAware
    from probeopt.optimize import design

    quick = args.quick
    n_test, n_train = (16, 32) if quick else (256, 256)
    sizes = dict(steps=20, n_train=16, n_val=8, n_test=8, starts=1) if quick else {}
    lat, lon, day = ZURICH
    priors = {
        "indoor": (IndoorPrior(), PriorLinear(), ["14d", "14d-indoor"]),
        "sun path, Zürich 21 June": (
            SunPathPrior(lat, lon, dates=[day]),
            SunAware(PriorLinear()),
            ["14d", "14d-indoor", "14d-outdoor"],
        ),
    }
    results, seconds = {}, {}
    for label, (prior, reconstruction, names) in priors.items():
        start = time.perf_counter()
        designs = {}
        for name in names:
            designs[name] = outdoor_preset(lat, lon, day) if name == "14d-outdoor" else preset(name)
        key = jax.random.key(0)
        made = design(prior, 14, key=key, progress=False, **sizes)
        designs["optimized"] = made.design
        seen = design(prior, 14, key=key, progress=False, observable=True, throw=False, **sizes)
        designs["optimized, observable"] = seen.design
        results[label] = {
            "outcome_observable": seen.message,
            "rows": errors(
                designs, prior, reconstruction, key=jax.random.key(1), n_test=n_test,
                n_train=n_train,
            ),
        }  # fmt: skip
        seconds[label] = time.perf_counter() - start

    lines = [
        "# Observability: every patch photographed, or the hidden ones estimated",
        "",
        "Held-out shading error, k = 14, cameras 15° to 90° above the board. *all read*: every "
        "patch's reading (no camera gives it); *observable read*: the patches a camera sees, "
        "the rest filled by the prior's linear estimate (what capture delivers).",
        "",
    ]
    for label, result in results.items():
        lines += [
            f"## {label}",
            "",
            "| design | unobservable patches | all read | observable read |",
            "| --- | --- | ---: | ---: |",
        ]
        for name, row in result["rows"].items():
            hidden = ", ".join(map(str, row["unobservable"])) or "none"
            lines.append(
                f"| {name} | {hidden} | {100 * row['all read']:.2f} % | "
                f"{100 * row['observable read']:.2f} % |"
            )
        lines += ["", f"Observable design: {result['outcome_observable']}.", ""]
    args.output.mkdir(parents=True, exist_ok=True)
    write_text(args.output / "observability.md", "\n".join(lines))
    doc = {"quick": quick, "n_test": n_test, "n_train": n_train, "results": results,
           "seconds": seconds}  # fmt: skip
    write_text(args.output / "observability.json", json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
