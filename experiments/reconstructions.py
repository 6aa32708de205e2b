"""Reconstructions beyond piecewise-constant (#14): the held-out shading error of every
reconstruction, the sun's irradiance, held-out rooms and hidden patches, against the targets.

Cases (every error is `design_metrics`' "shading": the mean over held-out environments of the
`evaluation_loss(ShadingLoss(reconstruction=R))` relative RMSE, per environment through
`shading_per_environment`; every prior estimate is fitted on the prior's "train" split and
scored on its "test" split, `PriorLinear(samples=train)`):

1. Zürich (47.37 N, 8.54 E), 21 June, clear skies (`SunPathPrior(..., tz="Europe/Zurich")`):
   designs 14d, 6d and the outdoor preset of that site and date, under piecewise, sun, prior
   and sun+prior. Targets: sun-aware (sun and sun+prior) <= `SUN_TARGET` with 14d and 6d.
2. The sun's irradiance: per held-out Zürich environment, the readings (exact cosine
   integrals, what a printed probe is calibrated with) with `READING_NOISE` multiplicative
   Gaussian noise per patch and channel, reconstructed by `reconstruct_lighting(SunAware(),
   sun_direction=true)`: median and 95th percentile of |Ê/E − 1| in luminance (an
   environment without a sun term counts as |0/E − 1| = 1). Target: median and 95th
   percentile <= `E_SUN_TARGET`, for `SunAware()` and `SunAware(PriorLinear())` (that sky
   regressed on the other cells by the prior's sun-conditioned moments, `train_estimator`;
   not in --quick); and `SunAware()` without reading noise (what the sky estimated in the
   sun's cell costs alone).
   2b. The same on skies of another model, clear CIE standard general skies
   (`CIE_CLEAR_SKIES`, `cie_skies`), with section 2's estimates (no target; sun+prior also
   without its sun-conditioned moments).
3. Held-out rooms (`IndoorPrior()`): designs 14d-indoor, 14d and an optimized k = 14 design
   (none is committed in the repository: `probeopt.optimize.design` on the indoor prior with
   the library defaults; not run in --quick, whose test must stay under a minute: even a
   two-step design compiles for minutes), piecewise against prior, with the paired 95 % CI.
   Target: prior >= `PRIOR_GAIN_TARGET` lower than piecewise.
4. Hidden patches: 14d with its downward patches (normals z < 0) hidden, rooms and Zürich,
   `ShadingLoss(reconstruction=PriorLinear(samples=...), hidden=...)`, the estimate fitted on
   n = `HIDDEN_TRAIN` samples, on the same samples' RGB channels as rows (each channel as a
   grey environment: three times the rows, the colour spread of lamps against daylight), and
   in-sample (fitted on the scored environments themselves: the best linear estimate from
   the seen readings, a bound no estimator fitted elsewhere reaches). Target: hidden <=
   `HIDDEN_RATIO_TARGET` × full view, at the library's training size.

Sizes are the library's (`DEFAULT_GRID_SIZE`, `default_n_train`, `DEFAULT_TEST`,
`EVAL_TRANSPORT`), --quick uses the `QUICK_*` ones. Writes ``results.md`` and
``results.json``.

    python experiments/reconstructions.py -o out/reconstructions [--quick]
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np

ZURICH = (47.37, 8.54)
DATE = "2026-06-21"
TZ = "Europe/Zurich"
#: Targets of issue #14 (relative errors).
SUN_TARGET = {"14d": 0.03, "6d": 0.05}
E_SUN_TARGET = 0.03
PRIOR_GAIN_TARGET = 0.10
HIDDEN_RATIO_TARGET = 1.5
#: Section 2b's skies of another model: the clear types of the CIE standard general sky (ISO
#: 15469:2004 / CIE S 011/E:2003), (a, b, c, d, e) of the gradation φ(Z) = 1 + a exp(b / cos Z)
#: and the indicatrix f(χ) = 1 + c (exp(dχ) − exp(dπ/2)) + e cos²χ: 11 white-blue sky with a
#: distinct solar corona, 12 the CIE standard clear sky (low turbidity), 13 clear, polluted.
CIE_CLEAR_SKIES = {
    11: (-1.0, -0.55, 10.0, -3.0, 0.45),
    12: (-1.0, -0.32, 10.0, -3.0, 0.45),
    13: (-1.0, -0.32, 16.0, -3.0, 0.30),
}
#: The hidden-patch study's training sizes, as multiples of the library's indoor training size
#: (with each prior's own default size added).
HIDDEN_TRAIN_FACTORS = (0.25, 1, 4)
#: --quick: small sizes (CI).
QUICK_GRID = 2**10
QUICK_TRAIN = 16
QUICK_TEST = 16  # = QUICK_TRAIN: one compiled room sampler for both splits


def first(envs, n: int):
    """The first `n` environments of a batch (sample i depends on (key, split, i) only, so
    they are the batch a draw of `n` would give)."""
    return jax.tree.map(lambda a: a[:n], envs)


def channel_rows(envs):
    """Each RGB channel of `envs` as a grey environment (3b environments; the luminance of a
    grey environment is its channel, the luminance weights summing to 1)."""
    import jax.numpy as jnp

    from probeopt.lighting import EnvironmentBatch

    def grey(a):
        return jnp.concatenate([jnp.repeat(a[..., c : c + 1], 3, axis=-1) for c in range(3)])

    return EnvironmentBatch(
        grey(envs.radiance),
        jnp.concatenate([envs.sun_direction] * 3),
        grey(envs.sun_irradiance),
    )


def reconstructions(train) -> dict:
    """Every reconstruction of `RECONSTRUCTIONS`, the prior ones fitted on `train`."""
    from probeopt.model import RECONSTRUCTIONS, PiecewiseConstant, PriorLinear, SunAware

    made = [
        PiecewiseConstant(),
        SunAware(),
        PriorLinear(samples=train),
        SunAware(PriorLinear(samples=train)),
    ]
    out = {r.name: r for r in made}
    if tuple(out) != RECONSTRUCTIONS:
        raise RuntimeError(f"reconstructions {tuple(out)} differ from {RECONSTRUCTIONS}")
    return out


def errors(design, envs, grid, key, reconstruction, hidden=()) -> np.ndarray:
    """ε_e per held-out environment (mean: `design_metrics`' "shading")."""
    from probeopt.model import ShadingLoss, evaluation_loss, shading_per_environment

    loss = evaluation_loss(ShadingLoss(reconstruction=reconstruction, hidden=hidden))
    return shading_per_environment(design, envs, grid, key=key, loss=loss)


def release_programs() -> None:
    """Drop the compiled programs of the sections before (`jax.clear_caches`). A full run
    compiles several hundred; all alive at once, their code sections exceed the Linux
    default of 65530 memory maps per process, and LLVM aborts ("Unable to allocate section
    memory") 13 minutes in."""
    jax.clear_caches()


def verdict(ok: bool | None) -> str:
    return "not run" if ok is None else "**met**" if ok else "**not met**"


def pct(x: float, digits: int = 2) -> str:
    return f"{100 * x:.{digits}f} %"


def sun_irradiance_errors(
    design, envs, grid, key, reconstruction, *, noise: float, estimator=None
) -> dict:
    """|Ê/E − 1| (luminance) per environment from readings with relative Gaussian `noise`
    through `reconstruction` (sun-aware) with the true sun direction; `estimator` for one with
    a prior."""
    import jax.numpy as jnp

    from probeopt.lighting.images import LUMA  # the losses' luminance weights
    from probeopt.model import probe_coefficients, reconstruct_lighting

    c = np.asarray(probe_coefficients(design, envs, grid, cosine_integrals="exact"))
    eps = np.asarray(jax.random.normal(key, c.shape, jnp.float64))
    readings = c * (1.0 + noise * eps)
    luma = np.asarray(LUMA)
    suns = np.asarray(envs.sun_direction)
    truth = np.asarray(envs.sun_irradiance) @ luma
    ratio, detected = [], []
    for e in range(envs.size):
        out = reconstruct_lighting(
            design,
            readings[e],
            reconstruction=reconstruction,
            sun_direction=suns[e],
            estimator=estimator,
        )
        ratio.append(float(out.sun_irradiance @ luma) / truth[e])
        detected.append(out.sun_detected)
    ratio = np.asarray(ratio)
    err = np.abs(ratio - 1.0)
    return {
        "median": float(np.median(err)),
        "p95": float(np.percentile(err, 95)),
        "max": float(err.max()),
        "median_signed": float(np.median(ratio - 1.0)),
        "detected": int(np.sum(detected)),
        "n": int(envs.size),
    }


def irradiance_table(label: str, cases: dict) -> list[str]:
    """The Markdown rows of `sun_irradiance_errors` results, {case: {reconstruction: ...}}."""
    lines = [
        f"| {label} | reconstruction | median | 95th percentile | max | median Ê/E − 1 | "
        "sun detected |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for case, by in cases.items():
        for r, v in by.items():
            lines.append(
                f"| {case} | {r} | {pct(v['median'])} | {pct(v['p95'])} | {pct(v['max'])} | "
                f"{100 * v['median_signed']:+.2f} % | {v['detected']} of {v['n']} |"
            )
    return lines


def cie_skies(envs, grid, sky_type: int):
    """`envs` with the sky above the horizon replaced by CIE standard general sky `sky_type`
    (`CIE_CLEAR_SKIES`) for the same sun, scaled to the same luminance integral and mean
    colour; the ground and the sun are kept."""
    import jax.numpy as jnp

    from probeopt.lighting import EnvironmentBatch
    from probeopt.lighting.images import LUMA

    a, b, c, d, e = CIE_CLEAR_SKIES[sky_type]
    luma = jnp.asarray(LUMA, envs.radiance.dtype)
    w = grid.directions  # (n, 3)
    up = w[:, 2] > 0
    cos_zenith = jnp.clip(w[:, 2], 1e-3, 1.0)
    gradation = 1.0 + a * jnp.exp(b / cos_zenith)  # (n,)
    chi = jnp.arccos(jnp.clip(envs.sun_direction @ w.T, -1.0, 1.0))  # (b, n)
    indicatrix = 1.0 + c * (jnp.exp(d * chi) - jnp.exp(d * jnp.pi / 2)) + e * jnp.cos(chi) ** 2
    shape = jnp.where(up[None, :], indicatrix * gradation[None, :], 0.0)  # (b, n)
    sky = jnp.where(up[None, :, None], envs.radiance, 0.0)
    power = (sky * grid.weights[None, :, None]).sum(axis=1)  # (b, 3)
    scale = (power @ luma) / (shape @ grid.weights)  # (b,)
    colour = power / (power @ luma)[:, None]  # (b, 3), luminance 1
    cie = (scale[:, None] * shape)[..., None] * colour[:, None, :]
    radiance = jnp.where(up[None, :, None], cie, envs.radiance)
    return EnvironmentBatch(radiance, envs.sun_direction, envs.sun_irradiance)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "-o", "--output", type=pathlib.Path, default=pathlib.Path("out/reconstructions")
    )
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    from probeopt._atomic import write_text
    from probeopt.design import outdoor_preset, preset
    from probeopt.lighting import IndoorPrior, SunPathPrior
    from probeopt.model import (
        EVAL_TRANSPORT,
        READING_NOISE,
        LinearEstimator,
        PriorLinear,
        SunAware,
        train_estimator,
    )
    from probeopt.optimize import (
        DEFAULT_GRID_SIZE,
        DEFAULT_TEST,
        INDOOR_TRAIN,
        default_n_train,
        design,
        paired_difference,
    )
    from probeopt.sphere import fibonacci_grid

    started = time.perf_counter()
    grid = fibonacci_grid(QUICK_GRID if args.quick else DEFAULT_GRID_SIZE)
    n_test = QUICK_TEST if args.quick else DEFAULT_TEST
    quick_train = QUICK_TRAIN if args.quick else None

    def n_train(prior) -> int:
        return quick_train or default_n_train(prior)

    # --quick fits the hidden-patch study's prior at the training size alone, without the
    # RGB-row and in-sample variants (each a new compilation).
    hidden_sizes = [] if args.quick else [round(f * INDOOR_TRAIN) for f in HIDDEN_TRAIN_FACTORS]
    key = jax.random.key(args.seed)
    # One transport key for every score: every comparison is paired on the same T_m.
    t_key = jax.random.fold_in(key, 0)
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    report = [
        "# Reconstructions beyond piecewise-constant",
        "",
        f"Held-out shading error (relative RMSE of ∫T L̂, {EVAL_TRANSPORT} transport functions) "
        f"on a Fibonacci grid of {grid.size} directions; prior estimates fitted on the prior's "
        "train split, scored on its test split. Seed "
        f"{args.seed}{', --quick sizes' if args.quick else ''}.",
        "",
    ]
    results, targets, seconds = {}, [], {}

    def target(name: str, ok: bool, numbers: str) -> None:
        targets.append(
            {"target": name, "met": None if ok is None else bool(ok), "numbers": numbers}
        )

    # 1. Zürich, clear skies: every reconstruction on three designs.
    t0 = time.perf_counter()
    sunpath = SunPathPrior(*ZURICH, dates=DATE, tz=TZ)
    n_sun = n_train(sunpath)
    k_train, k_test = jax.random.split(jax.random.fold_in(key, 1))
    sun_train_all = sunpath.sample(k_train, max([n_sun, *hidden_sizes]), grid, split="train")
    sun_train = first(sun_train_all, n_sun)
    sun_test = sunpath.sample(k_test, n_test, grid, split="test")
    designs = {
        "14d": preset("14d"),
        "6d": preset("6d"),
        "14d-outdoor": outdoor_preset(*ZURICH, DATE, tz=TZ),
    }
    recs = reconstructions(sun_train)
    zurich = {
        d: {r: errors(designs[d], sun_test, grid, t_key, rec) for r, rec in recs.items()}
        for d in designs
    }
    seconds["zurich"] = time.perf_counter() - t0
    lines = ["| design | " + " | ".join(recs) + " |", "| --- |" + " ---: |" * len(recs)]
    for d, by in zurich.items():
        lines.append(f"| {d} | " + " | ".join(pct(v.mean()) for v in by.values()) + " |")
    report += [
        f"## 1. Zürich ({ZURICH[0]} N, {ZURICH[1]} E), {DATE}, clear skies",
        "",
        f"{n_sun} training and {n_test} held-out environments; {seconds['zurich']:.0f} s.",
        "",
        *lines,
        "",
    ]
    for d, limit in SUN_TARGET.items():
        for r in ("sun", "sun+prior"):
            v = float(zurich[d][r].mean())
            target(f"Zürich {d} {r} <= {pct(limit, 0)}", v <= limit, pct(v))
    results["zurich"] = {
        "n_train": n_sun,
        "n_test": n_test,
        "seconds": seconds["zurich"],
        "shading": {d: {r: float(v.mean()) for r, v in by.items()} for d, by in zurich.items()},
    }

    release_programs()
    # 2. The sun's irradiance from noisy readings.
    t0 = time.perf_counter()
    e_sun, fitted_sun = {}, {}
    for d, dd in designs.items():
        noise_key = jax.random.fold_in(key, 2)  # the same noise for both reconstructions
        e_sun[d] = {
            "sun": sun_irradiance_errors(
                dd, sun_test, grid, noise_key, SunAware(), noise=READING_NOISE
            ),
            # Without reading noise: what the sky estimate in the sun's cell costs alone.
            "sun, no reading noise": sun_irradiance_errors(
                dd, sun_test, grid, noise_key, SunAware(), noise=0.0
            ),
        }
        if not args.quick:
            sun_prior = SunAware(PriorLinear())
            fitted = train_estimator(
                dd, sunpath, sun_prior, grid, key=jax.random.fold_in(key, 5), n=n_sun
            )
            e_sun[d]["sun+prior"] = sun_irradiance_errors(
                dd, sun_test, grid, noise_key, sun_prior, noise=READING_NOISE, estimator=fitted
            )
            fitted_sun[d] = fitted
    seconds["e_sun"] = time.perf_counter() - t0
    lines = irradiance_table("design", e_sun)
    report += [
        "## 2. The sun's irradiance: error of Ê/E (luminance), true sun direction",
        "",
        f"The error |Ê/E − 1| on {n_test} held-out Zürich environments, readings with "
        f"{pct(READING_NOISE, 0)} multiplicative Gaussian noise per patch and channel (exact "
        "cosine integrals), through `reconstruct_lighting`, for sun (`SunAware()`) and "
        "sun+prior (`SunAware(PriorLinear())`, the sun-path default, fitted by "
        f"`train_estimator` on {n_sun} training environments, its sky in the sun's cell read "
        "with the sun-conditioned moments `SunMoments`); sun without reading noise shows "
        "the error of the sky estimated in the sun's cell alone; "
        f"{seconds['e_sun']:.0f} s.",
        "",
        *lines,
        "",
    ]
    for d in SUN_TARGET:
        for r in ("sun", "sun+prior"):
            if r not in e_sun[d]:
                continue
            v = e_sun[d][r]
            numbers = f"median {pct(v['median'])}, 95th percentile {pct(v['p95'])}"
            for q, label in (("median", "median"), ("p95", "95th percentile")):
                target(
                    f"E_sun {d} {r}: {label} of Ê/E error <= {pct(E_SUN_TARGET, 0)}",
                    v[q] <= E_SUN_TARGET,
                    numbers,
                )
    results["e_sun"] = {"noise": READING_NOISE, "seconds": seconds["e_sun"], "designs": e_sun}

    release_programs()
    # 2b. The same on skies of another model (CIE), the estimates still fitted on Preetham's.
    t0 = time.perf_counter()
    e_cie = {}
    for d in ("14d", "6d"):
        noise_key = jax.random.fold_in(key, 6)
        for t in CIE_CLEAR_SKIES:
            envs = cie_skies(sun_test, grid, t)
            by = {
                "sun": sun_irradiance_errors(
                    designs[d], envs, grid, noise_key, SunAware(), noise=READING_NOISE
                )
            }
            if d in fitted_sun:
                est = fitted_sun[d]
                for name, e in (
                    ("sun+prior", est),
                    # The same estimate without its sun-conditioned moments.
                    (
                        "sun+prior, pooled moment",
                        LinearEstimator(
                            est.second_moment, est.cross_moment, est.shrinkage, est.noise
                        ),
                    ),
                ):
                    by[name] = sun_irradiance_errors(
                        designs[d],
                        envs,
                        grid,
                        noise_key,
                        SunAware(PriorLinear()),
                        noise=READING_NOISE,
                        estimator=e,
                    )
            e_cie[f"{d}, CIE type {t}"] = by
    seconds["e_sun_cie"] = time.perf_counter() - t0
    lines = irradiance_table("design, sky", e_cie)
    report += [
        "## 2b. The sun's irradiance on skies of another model",
        "",
        "As section 2, on the same held-out suns, with each sky above the horizon replaced by "
        "a clear CIE standard general sky (ISO 15469; types 11–13, `CIE_CLEAR_SKIES`) of the "
        "same luminance integral and colour; the prior estimates are section 2's, fitted on "
        "the Preetham skies of the prior, so this measures how they carry to a sky model "
        f"they were not fitted on (no target); {seconds['e_sun_cie']:.0f} s.",
        "",
        *lines,
        "",
    ]
    results["e_sun_cie"] = {"noise": READING_NOISE, "seconds": seconds["e_sun_cie"], "cases": e_cie}

    release_programs()
    # 3. Held-out rooms.
    t0 = time.perf_counter()
    indoor = IndoorPrior()
    n_rooms = n_train(indoor)
    k_train, k_test = jax.random.split(jax.random.fold_in(key, 3))
    room_train_all = indoor.sample(k_train, max([n_rooms, *hidden_sizes]), grid, split="train")
    room_train = first(room_train_all, n_rooms)
    room_test = indoor.sample(k_test, n_test, grid, split="test")
    seconds["rooms_sampling"] = time.perf_counter() - t0
    room_designs = {"14d-indoor": preset("14d-indoor"), "14d": preset("14d")}
    optimized = None
    if not args.quick:
        t1 = time.perf_counter()
        solution = design(indoor, 14, key=jax.random.fold_in(key, 4), progress=False)
        room_designs["optimized"] = solution.design
        used = solution.design.provenance
        optimized = {
            "n_train": used["n_train"],
            "n_val": used["n_val"],
            "n_test": used["n_test"],
            "steps": used["steps"],
            "outcome": used["outcome"],
            "start": used["start"],
            "seconds": time.perf_counter() - t1,
            "directions": np.asarray(solution.design.directions).tolist(),
        }
    prior_rec = PriorLinear(samples=room_train)
    rooms = {}
    for d, dd in room_designs.items():
        pw = errors(dd, room_test, grid, t_key, recs["piecewise"])
        pr = errors(dd, room_test, grid, t_key, prior_rec)
        rooms[d] = {"piecewise": pw, "prior": pr, "paired": paired_difference(pr, pw)}
    seconds["rooms"] = time.perf_counter() - t0
    lines = [
        "| design | piecewise | prior | gain | prior − piecewise (95 % CI) | prior lower in |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for d, v in rooms.items():
        pw, pr, p = float(v["piecewise"].mean()), float(v["prior"].mean()), v["paired"]
        lines.append(
            f"| {d} | {pct(pw)} | {pct(pr)} | {pct(1 - pr / pw, 1)} | "
            f"{100 * p['mean']:+.2f} pp [{100 * p['ci'][0]:+.2f}, {100 * p['ci'][1]:+.2f}] | "
            f"{pct(p['a_better'], 0)} |"
        )
        target(
            f"rooms {d}: prior >= {pct(PRIOR_GAIN_TARGET, 0)} lower than piecewise",
            1 - pr / pw >= PRIOR_GAIN_TARGET,
            f"{pct(pw)} → {pct(pr)} ({pct(1 - pr / pw, 1)} lower)",
        )
    if optimized is None:
        about = "the optimized design is not run in --quick"
        target(
            f"rooms optimized: prior >= {pct(PRIOR_GAIN_TARGET, 0)} lower than piecewise",
            None,
            "not run (--quick)",
        )
    else:
        about = (
            f"the optimized design: `probeopt.optimize.design(IndoorPrior(), 14)` with the "
            f"library defaults ({optimized['n_train']} training rooms, {optimized['n_val']} "
            f"validation, {optimized['steps']} steps; "
            f"winner `{optimized['start']}`, outcome {optimized['outcome']}, "
            f"{optimized['seconds']:.0f} s)"
        )
    report += [
        "## 3. Held-out rooms (`IndoorPrior()`), piecewise against prior",
        "",
        f"{n_rooms} training and {n_test} held-out rooms ({seconds['rooms_sampling']:.0f} s to "
        f"draw); {about}; {seconds['rooms']:.0f} s in all.",
        "",
        *lines,
        "",
    ]
    results["rooms"] = {
        "n_train": n_rooms,
        "n_test": n_test,
        "seconds": seconds["rooms"],
        "optimized": optimized,
        "shading": {
            d: {
                "piecewise": float(v["piecewise"].mean()),
                "prior": float(v["prior"].mean()),
                "paired": v["paired"],
            }
            for d, v in rooms.items()
        },
    }

    release_programs()
    # 4. Hidden patches: 14d with its downward patches hidden.
    t0 = time.perf_counter()
    d14 = designs["14d"]
    hidden = tuple(int(i) for i in np.flatnonzero(np.asarray(d14.normals)[:, 2] < 0))
    hidden_cases = {
        "rooms": (room_train_all, room_test, n_rooms),
        "Zürich": (sun_train_all, sun_test, n_sun),
    }
    lines = [
        "| case | prior fitted on | full view | downward hidden | ratio |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    hidden_results = {}
    for case, (train_all, test, n_default) in hidden_cases.items():
        fits = {
            f"{n} samples": PriorLinear(samples=first(train_all, n))
            for n in sorted({*hidden_sizes, n_default})
        }
        if not args.quick:
            fits[f"{n_default} samples, RGB rows"] = PriorLinear(
                samples=channel_rows(first(train_all, n_default))
            )
            fits["in-sample (bound)"] = PriorLinear()
        rows = {}
        for label, rec in fits.items():
            full = float(errors(d14, test, grid, t_key, rec).mean())
            part = float(errors(d14, test, grid, t_key, rec, hidden).mean())
            rows[label] = {"full": full, "hidden": part, "ratio": part / full}
            lines.append(f"| {case} | {label} | {pct(full)} | {pct(part)} | {part / full:.2f}× |")
        pw_hidden = float(errors(d14, test, grid, t_key, recs["piecewise"], hidden).mean())
        lines.append(f"| {case} | piecewise (unseen cells 0) | | {pct(pw_hidden)} | |")
        v = rows[f"{n_default} samples"]
        target(
            f"hidden {case}: prior hidden <= {HIDDEN_RATIO_TARGET:g}× full view "
            f"({n_default} training samples)",
            v["ratio"] <= HIDDEN_RATIO_TARGET,
            f"{pct(v['hidden'])} vs {pct(v['full'])} = {v['ratio']:.2f}×",
        )
        hidden_results[case] = {"fits": rows, "piecewise_hidden": pw_hidden}
    seconds["hidden"] = time.perf_counter() - t0
    report += [
        f"## 4. Hidden patches: 14d with its {len(hidden)} downward patches {list(hidden)} hidden",
        "",
        f"PriorLinear fitted on the first n of the same training draws; {n_test} held-out "
        f"environments; {seconds['hidden']:.0f} s.",
        "",
        *lines,
        "",
    ]
    results["hidden"] = {"patches": list(hidden), "sizes": hidden_sizes, "cases": hidden_results}

    total = time.perf_counter() - started
    lines = ["| target | verdict | numbers |", "| --- | --- | --- |"]
    lines += [f"| {t['target']} | {verdict(t['met'])} | {t['numbers']} |" for t in targets]
    report += ["## Targets", "", *lines, "", f"Total {total:.0f} s.", ""]
    settings = {
        "quick": args.quick,
        "seed": args.seed,
        "grid_size": grid.size,
        "n_test": n_test,
        "n_transport": EVAL_TRANSPORT,
        "seconds": seconds | {"total": total},
    }
    text = "\n".join(report)
    blob = {"settings": settings, "targets": targets, **results}
    write_text(out / "results.md", text)
    write_text(out / "results.json", json.dumps(blob, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
