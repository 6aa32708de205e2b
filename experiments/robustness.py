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
error).

Sun-aware reconstructions (#14), 14d on the same held-out environments, piecewise against sun
and sun+prior (the prior fitted on the prior's training split):

- heading error δ = 0–10°: the reconstruction assumes the sun δ clockwise (seen from above) of
  where it is (`SunAware(heading_error_deg=δ)`, a probe set δ off North); piecewise-constant
  does not use the sun and is the same at every δ.
- a cloud over the sun: the sun's normal irradiance scaled to a fraction f = 0–100 % of the
  clear sky's (the sky left as it is), the reconstruction still told where the sun is.

Writes ``results.md``, ``results.json``, ``error_vs_angle.png`` and ``sun_aware.png``.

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
#: Sun-aware reconstructions: heading errors (degrees) and the sun's fraction of clear.
HEADINGS_DEG = (0.0, 1.0, 2.0, 5.0, 10.0)
SUN_FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)
QUICK_HEADINGS_DEG = (0.0, 10.0)
QUICK_SUN_FRACTIONS = (0.0, 1.0)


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


def sun_figure(headings, fractions, heading: dict, cloud: dict):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 3.0))
    left, right = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for j, name in enumerate(heading):
        left.plot(headings, [100 * v for v in heading[name]], "o-", color=f"C{j}", label=name)
        right.plot(
            [100 * f for f in fractions], [100 * v for v in cloud[name]], "o-", color=f"C{j}"
        )
    left.set_xlabel("heading error δ (degrees)")
    right.set_xlabel("sun irradiance (% of clear)")
    left.set_ylabel("held-out shading error (%)")
    left.set_yscale("log")
    right.set_yscale("log")
    left.legend(fontsize=7)
    fig.suptitle("Sun path, Zürich, 21 June, 14d: sun-aware reconstructions", fontsize=9)
    fig.tight_layout()
    return fig


def sun_aware_study(d, envs, grid, *, train, key, headings, fractions) -> dict:
    """Held-out shading error of `d` under piecewise, sun and sun+prior (fitted on `train`)
    against the heading error and the sun's fraction of clear."""
    import equinox as eqx

    from probeopt.model import PiecewiseConstant, PriorLinear, ShadingLoss, SunAware

    def err(reconstruction, e):
        return float(ShadingLoss(reconstruction=reconstruction)(d, e, grid, key=key))

    piecewise = err(PiecewiseConstant(), envs)
    heading = {"piecewise": [piecewise] * len(headings), "sun": [], "sun+prior": []}
    for delta in headings:
        heading["sun"].append(err(SunAware(heading_error_deg=delta), envs))
        sky = PriorLinear(samples=train)
        heading["sun+prior"].append(err(SunAware(sky, heading_error_deg=delta), envs))
    cloud = {"piecewise": [], "sun": [], "sun+prior": []}
    for f in fractions:
        dimmed = eqx.tree_at(lambda e: e.sun_irradiance, envs, envs.sun_irradiance * f)
        cloud["piecewise"].append(err(PiecewiseConstant(), dimmed))
        cloud["sun"].append(err(SunAware(), dimmed))
        cloud["sun+prior"].append(err(SunAware(PriorLinear(samples=train)), dimmed))
    return {"heading": heading, "cloud": cloud}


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
        headings, fractions = QUICK_HEADINGS_DEG, QUICK_SUN_FRACTIONS
    else:
        headings, fractions = HEADINGS_DEG, SUN_FRACTIONS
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

    t0 = time.perf_counter()
    sun_train = prior.sample(jax.random.fold_in(key, 3), n_train, grid, split="train")
    sun_aware = sun_aware_study(
        methods["14d"],
        envs,
        grid,
        train=sun_train,
        key=eval_key,
        headings=headings,
        fractions=fractions,
    )
    sun_seconds = time.perf_counter() - t0
    save_figure(
        sun_figure(headings, fractions, sun_aware["heading"], sun_aware["cloud"]),
        out / "sun_aware.png",
    )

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
    sun_lines = []
    for title, axis, labels in (
        ("heading", headings, [f"δ = {h:g}°" for h in headings]),
        ("cloud", fractions, [f"sun {100 * f:g} %" for f in fractions]),
    ):
        sun_lines += ["| reconstruction | " + " | ".join(labels) + " |"]
        sun_lines += ["| --- |" + " ---: |" * len(axis)]
        for name, values in sun_aware[title].items():
            sun_lines.append(f"| {name} | " + " | ".join(f"{100 * v:.2f} %" for v in values) + " |")
        sun_lines.append("")
    report_sun = [
        "## Sun-aware reconstructions: heading error and a cloud over the sun",
        "",
        f"14d, the same {n_test} held-out environments; the prior of sun+prior fitted on "
        f"{n_train} training environments. Heading error δ: the reconstruction assumes the sun "
        "δ clockwise of where it is (piecewise does not use the sun). Cloud: the sun's "
        "irradiance scaled to a fraction of clear, the sky unchanged. "
        f"{sun_seconds:.0f} s. Curves: `sun_aware.png`.",
        "",
        *sun_lines,
    ]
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
        "",
        *report_sun,
    ]
    settings = {
        "quick": args.quick,
        "seed": args.seed,
        "angles_deg": list(angles),
        "headings_deg": list(headings),
        "sun_fractions": list(fractions),
        "jitter_deg": JITTER_DEG,
        "n_rotations_train": j_train,
        "n_rotations_eval": j_eval,
        "n_train": n_train,
        "n_test": n_test,
        "steps": steps,
        "grid_size": grid.size,
        "design_seconds": seconds,
        "sun_aware_seconds": sun_seconds,
        "seconds": time.perf_counter() - started,
    }
    text = "\n".join(report) + "\n"
    write_text(out / "results.md", text)
    blob = {"settings": settings, "errors": errors, "gains": gains, "sun_aware": sun_aware}
    write_text(out / "results.json", json.dumps(blob, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
