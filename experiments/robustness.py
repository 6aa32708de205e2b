"""Registration misalignment: how the held-out shading error grows with a rotation error of the
probe (0–5°), and designs optimized to be robust to it.

The probe is physically rotated by R (patch i sees R·P_i with normal R·n_i) while the
reconstruction assumes the nominal design (`probeopt.model.RotationJitter`). At each angle θ the
error is the mean over J random axes (the same axes for every method and angle) of the held-out
`ShadingLoss` on the sun-path prior of Zürich (47.3769 N, 8.5417 E) on 21 June 2026, k = 14.

Methods: the presets 14d, 14d-indoor, 14d-outdoor (for that site and date); ``optimized``
(`probeopt.optimize.design` with `ShadingLoss()`) and ``jitter-optimized`` (the same with
``RotationJitter(ShadingLoss(), JITTER_DEG, J_train)``: rotation vectors uniform in the ball of
radius JITTER_DEG). SH-25 is left out: `probeopt.model.sh_metrics` accepts only a `ShadingLoss`.

Reports the gain of ``jitter-optimized`` over ``optimized`` at each angle (positive: lower
error). Writes ``results.md``, ``results.json`` and ``error_vs_angle.png``.

    python experiments/robustness.py -o out/robustness [--quick]
"""

import argparse
import json
import pathlib
import time

import jax

ZURICH = (47.3769, 8.5417)
DATE = "2026-06-21"
#: The training jitter: rotation vectors uniform in the ball of this radius, degrees.
JITTER_DEG = 5.0


def curve_figure(angles, errors: dict):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0, 3.4))
    ax = fig.add_subplot()
    for j, (name, values) in enumerate(errors.items()):
        style = "o-" if "optimized" in name else "s--"
        ax.plot(angles, [100 * v for v in values], style, color=f"C{j}", label=name)
    ax.set_xlabel("probe rotation error θ (degrees)")
    ax.set_ylabel("held-out shading error (%)")
    ax.set_title("Sun path, Zürich, 21 June: misregistration", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=pathlib.Path, default=pathlib.Path("out/robustness"))
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    from probeopt._atomic import write_text
    from probeopt.design import outdoor_preset, preset
    from probeopt.lighting import SunPathPrior
    from probeopt.model import RotationJitter, ShadingLoss
    from probeopt.optimize import design
    from probeopt.plot import save_figure
    from probeopt.sphere import fibonacci_grid

    if args.quick:
        n_train, n_test, steps, grid = 8, 8, 5, fibonacci_grid(2**12)
        angles, j_train, j_eval = (0.0, 2.0, 5.0), 2, 2
    else:
        n_train, n_test, steps, grid = 64, 128, 120, fibonacci_grid(2**14)
        angles, j_train, j_eval = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0), 6, 16
    key = jax.random.key(args.seed)
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    prior = SunPathPrior(*ZURICH, dates=[DATE])
    shading = ShadingLoss()
    methods = {
        "14d": preset("14d"),
        "14d-indoor": preset("14d-indoor"),
        "14d-outdoor": outdoor_preset(*ZURICH, DATE),
    }
    seconds = {}
    for name, loss in (
        ("optimized", shading),
        ("jitter-optimized", RotationJitter(shading, JITTER_DEG, j_train)),
    ):
        t0 = time.perf_counter()
        # The same key: the same training environments, transport functions and starts.
        solution = design(
            prior,
            14,
            key=jax.random.fold_in(key, 1),
            loss=loss,
            n_train=n_train,
            n_test=n_test,
            steps=steps,
            grid=grid,
            progress=False,
        )
        methods[name] = solution.design
        seconds[name] = time.perf_counter() - t0

    env_key, eval_key = jax.random.split(jax.random.fold_in(key, 2))
    envs = prior.sample(env_key, n_test, grid, split="test")
    errors = {name: [] for name in methods}
    for theta in angles:
        loss = RotationJitter(shading, theta, j_eval, angles="fixed")
        for name, d in methods.items():
            errors[name].append(float(loss(d, envs, grid, key=eval_key)))
    gains = [
        1.0 - j / n for j, n in zip(errors["jitter-optimized"], errors["optimized"], strict=True)
    ]
    save_figure(curve_figure(angles, errors), out / "error_vs_angle.png")

    head = "| method | " + " | ".join(f"θ = {a:g}°" for a in angles) + " |"
    rule = "| --- |" + " ---: |" * len(angles)
    lines = [head, rule]
    for name, values in errors.items():
        lines.append(f"| {name} | " + " | ".join(f"{100 * v:.2f} %" for v in values) + " |")
    lines.append(
        "| gain of jitter-optimized over optimized | "
        + " | ".join(f"{100 * g:+.1f} %" for g in gains)
        + " |"
    )
    report = [
        "# Robustness to probe misregistration",
        "",
        f"Sun-path prior, Zürich (47.3769 N, 8.5417 E), {DATE}, k = 14. Held-out shading error "
        f"on {n_test} environments, each angle θ averaged over {j_eval} random rotation axes "
        f"(the same for every method). Designs optimized on {n_train} environments, {steps} "
        f"steps; jitter-optimized with rotations uniform in the {JITTER_DEG:g}° ball "
        f"({j_train} per step).",
        "",
        "\n".join(lines),
        "",
        "Curve: `error_vs_angle.png`. SH-25 is not shown (`sh_metrics` takes a ShadingLoss only).",
    ]
    settings = {
        "quick": args.quick,
        "seed": args.seed,
        "angles_deg": list(angles),
        "jitter_deg": JITTER_DEG,
        "n_rotations_train": j_train,
        "n_rotations_eval": j_eval,
        "n_train": n_train,
        "n_test": n_test,
        "steps": steps,
        "grid_size": grid.size,
        "design_seconds": seconds,
        "seconds": time.perf_counter() - started,
    }
    text = "\n".join(report) + "\n"
    write_text(out / "results.md", text)
    blob = {"settings": settings, "errors": errors, "gains": gains}
    write_text(out / "results.json", json.dumps(blob, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
