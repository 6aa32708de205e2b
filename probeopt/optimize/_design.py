"""`design`: optimise a probe's partition for a lighting prior.

A run has five stages, each a function below: check the arguments (`checked`, in `_run`), draw the
environments and transport keys of each split (`_sample`), solve every start at once
(`_solve_starts`), choose the winner on validation (`_choose`, or by file folds:
`_cross_validate`) and report its metrics and provenance in a `Solution` (`_assemble`)."""

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import PRNGKeyArray

from ..design import CAMERA_ELEVATION_DEG, Metadata, ProbeDesign
from ..lighting import AbstractPrior, EnvironmentBatch, HDRIPrior
from ..lighting.priors import split_key
from ..model import (
    AbstractLoss,
    RadianceLoss,
    ShadingLoss,
    design_metrics,
    evaluation_loss,
    prepare_loss,
)
from ..sphere import SphereGrid
from ._defaults import (
    DEFAULT_STEPS,
    DEFAULT_TEST,
    DEFAULT_VAL,
)
from ._objective import Objective
from ._outcome import USABLE, DesignError, Outcome
from ._progress import Reporter
from ._provenance import key_json, versions
from ._run import Run, checked
from ._select import Candidate, evaluate_candidates, evaluate_presets, select
from ._sharding import device_count, shard_rows
from ._solution import Solution
from ._solve import solve
from ._starts import preset_starts, random_starts
from ._validation import finite, finite_tree, validation_note


def _unit_rows(x):
    x = np.asarray(x, dtype=np.float64)
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return x / norm


def _verdict(ran_out: bool, converged: bool, default: bool) -> str:
    """The solver's verdict on one start: the default schedule (tolerances 0) running out is
    its success; a user's solver running out did not meet its own tolerance."""
    if ran_out:
        return "successful" if default else "max_steps_reached"
    return "successful" if converged else "nonfinite"


class _Splits(NamedTuple):
    """The environments of each split and the keys of their transport functions."""

    train: EnvironmentBatch
    val: EnvironmentBatch
    test: EnvironmentBatch | None
    train_transport: PRNGKeyArray
    val_transport: PRNGKeyArray
    test_transport: PRNGKeyArray


class _Solved(NamedTuple):
    """Every start's final iterate: unit directions (and normals), hard training loss (inf
    where not finite), the solver's verdict and the loss history."""

    directions: np.ndarray
    normals: np.ndarray | None
    values: np.ndarray
    verdicts: list[str]
    histories: list[list[float]]


def _start_list(key: PRNGKeyArray, run: Run) -> list[tuple[str, np.ndarray, bool]]:
    """(name, directions, is_preset) of every start: the k-matching presets, then the random
    starts."""
    out = [(name, d, True) for name, d in (preset_starts(run.k) if run.presets else [])]
    out += [
        (name, d, False) for name, d in random_starts(jax.random.fold_in(key, 2), run.k, run.starts)
    ]
    if not out:
        raise ValueError(f"no starts: `starts` is 0 and no preset has k = {run.k} directions")
    return out


def _sample(prior: AbstractPrior, key: PRNGKeyArray, run: Run, *, fold: bool = False) -> _Splits:
    """The splits of a run; for a `fold` (an `HDRIFold`) the validation environments are its
    held-out files (its "test" split) and there is no test split."""
    env_key, transport_key = jax.random.fold_in(key, 0), jax.random.fold_in(key, 1)
    train = prior.sample(env_key, run.n_train, run.grid, split="train")
    if fold:
        val = prior.sample(jax.random.fold_in(key, 3), run.n_val, run.grid, split="test")
    else:
        # Validation: the training stream of the prior (a held-out test split stays untouched)
        # under its own key, so the samples are independent of the training ones.
        val = prior.sample(jax.random.fold_in(key, 3), run.n_val, run.grid, split="train")
    has_test = run.has_test and not fold
    return _Splits(
        train,
        val,
        prior.sample(env_key, run.n_test, run.grid, split="test") if has_test else None,
        split_key(transport_key, "train"),
        jax.random.fold_in(transport_key, 2),
        split_key(transport_key, "test"),
    )


def _solve_starts(run: Run, splits: _Splits, start_list: list, reporter: Reporter) -> _Solved:
    """Minimise the training loss from every start at once."""
    # The training products run in float32: half the memory traffic of float64, and the loss
    # is needed to ~1e-6 only. Metrics are evaluated on the original (float64) samples.
    train = splits.train
    train32 = EnvironmentBatch(
        jnp.asarray(train.radiance, jnp.float32), train.sun_direction, train.sun_irradiance
    )
    prepared = prepare_loss(
        run.loss, train32, run.grid, key=splits.train_transport, pad_to=device_count()
    )
    prepared = shard_rows(prepared)
    objective = Objective(
        run.constraints, run.temperature, jax.config.jax_numpy_dtype_promotion, run.anchor
    )

    histories: list[list[float]] = [[] for _ in start_list]
    recorders = [reporter.start(i, name, histories[i]) for i, (name, _, _) in enumerate(start_list)]
    d0 = jnp.asarray(np.stack([d for _, d, _ in start_list]))
    y0 = {"p": d0, "q": d0} if run.optimize_normals else {"p": d0}
    y, ran_out, converged, values = solve(
        objective, run.solver, y0, prepared, run.grid, run.steps, recorders
    )
    verdicts = [
        _verdict(bool(r), bool(c), run.default_solver)
        for r, c in zip(ran_out, converged, strict=True)
    ]
    return _Solved(
        _unit_rows(y["p"]),
        _unit_rows(y["q"]) if run.optimize_normals else None,
        np.where(np.isfinite(values), values, np.inf),
        verdicts,
        histories,
    )


def held_out(loss: AbstractLoss, train: EnvironmentBatch) -> AbstractLoss:
    """`loss` with its reconstruction's prior estimate fitted on the training environments
    (scores on validation and test environments are then out of sample)."""
    if isinstance(loss, ShadingLoss | RadianceLoss):
        return dataclasses.replace(loss, reconstruction=loss.reconstruction.fitted_on(train))
    return loss  # a wrapped loss (RotationJitter) fits on the environments it scores


def _validate(
    run: Run, splits: _Splits, start_list: list, solved: _Solved
) -> tuple[list[Candidate], list[Candidate]]:
    """Every start's final design checked exactly and scored on the validation environments,
    and the unchanged presets scored there too: (candidates, presets)."""
    # Validation estimates the shading error with many transport functions, a prior estimate
    # fitted on the training environments.
    scoring = held_out(run.loss, splits.train)
    scoring = evaluation_loss(scoring) if isinstance(scoring, ShadingLoss) else scoring
    validation = prepare_loss(
        scoring, splits.val, run.grid, key=splits.val_transport, batch_to=run.batch
    )
    names = [name for name, _, _ in start_list]
    candidates = evaluate_candidates(
        names,
        solved.directions,
        solved.normals,
        solved.values,
        solved.verdicts,
        validation,
        run.grid,
        run.temperature,
        run.constraints,
    )
    kept = evaluate_presets(start_list, validation, run.grid, run.temperature, run.constraints)
    return candidates, kept


def _cross_validate(
    prior: HDRIPrior, key: PRNGKeyArray, run: Run, start_list: list, reporter: Reporter
) -> dict[str, Any]:
    """Validation by file: for each fold of the prior's training files, solve every start on
    the other folds' files and score its design, and each unchanged preset, on the fold's own
    files. Returns each start's and preset's loss per fold and their means (a start's mean is
    inf when its design failed on any fold)."""
    folds = prior.folds(run.folds)
    starts: dict[str, list[float]] = {name: [] for name, _, _ in start_list}
    presets: dict[str, list[float]] = {}
    for j, fold in enumerate(folds):
        splits = _sample(fold, jax.random.fold_in(key, 100 + j), run, fold=True)
        reporter.stage(
            f"fold {j + 1} of {len(folds)}: solving every start on the other folds' files"
        )
        solved = _solve_starts(run, splits, start_list, reporter)
        candidates, kept = _validate(run, splits, start_list, solved)
        for c in candidates:
            starts[c.name].append(c.val_loss if c.status in USABLE else math.inf)
        for c in kept:
            presets.setdefault(c.name, []).append(c.val_loss)
    mean = lambda v: float(np.mean(v)) if np.all(np.isfinite(v)) else math.inf
    return {
        "folds": [[prior.paths[i] for i in f.validation_files] for f in folds],
        "starts": starts,
        "presets": {name: v for name, v in presets.items() if len(v) == len(folds)},
        "start_means": {name: mean(v) for name, v in starts.items()},
        "preset_means": {name: mean(v) for name, v in presets.items() if len(v) == len(folds)},
    }


def _choose(
    run: Run, splits: _Splits, start_list: list, solved: _Solved, cv: dict | None
) -> tuple[str, int, np.ndarray, np.ndarray | None, list[Candidate], list[Candidate]]:
    """Check every start exactly and pick the winner on validation: (outcome, start index,
    directions, normals, candidates, kept presets). With `cv` (validation by file) a start's
    and a preset's validation loss is their mean loss on the files each fold held out."""
    candidates, kept = _validate(run, splits, start_list, solved)
    if cv is not None:
        candidates = [c._replace(val_loss=cv["start_means"][c.name]) for c in candidates]
        kept = [
            c._replace(val_loss=cv["preset_means"][c.name])
            for c in kept
            if c.name in cv["preset_means"]
        ]
    chosen = select(candidates, kept)
    if chosen is not None:
        return chosen.status, chosen.index, chosen.directions, chosen.normals, candidates, kept
    # No start is usable: report the most telling failure on the first start as it began.
    statuses = [c.status for c in candidates]
    order = ("constraint_violated", "invalid_partition", "nonfinite")
    status = next((s for s in order if s in statuses), "nonfinite")
    violated = [c for c in candidates if c.status == "constraint_violated"]
    if violated:
        closest = min(violated, key=lambda c: c.train_loss)
        return status, closest.index, closest.directions, closest.normals, candidates, kept
    return status, 0, np.asarray(start_list[0][1]), None, candidates, kept


def _assemble(
    prior: AbstractPrior,
    key: PRNGKeyArray,
    run: Run,
    splits: _Splits,
    start_list: list,
    solved: _Solved,
    chosen: tuple,
    cv: dict | None,
) -> Solution:
    """The winner's metrics on every split, its provenance and the `Solution`."""
    status, i, d, n, candidates, kept = chosen
    loss, k = held_out(run.loss, splits.train), run.k
    if isinstance(loss, ShadingLoss):
        shading = evaluation_loss(loss)
    else:
        shading = evaluation_loss(ShadingLoss(channels=loss.channels))
    radiance = loss if isinstance(loss, RadianceLoss) else RadianceLoss(channels=loss.channels)
    # "optimized-14d" read as "optimized from the 14d preset": the name says k and the start.
    name = f"optimized-k{k}-from-{start_list[i][0]}"
    provisional = ProbeDesign(d, n, name=name)

    def metrics(envs, transport):
        return design_metrics(
            provisional,
            envs,
            run.grid,
            key=transport,
            shading=shading,
            radiance=radiance,
            batch_to=run.batch,
        )

    train_metrics = metrics(splits.train, splits.train_transport)
    val_metrics = metrics(splits.val, splits.val_transport)
    test_metrics = None if splits.test is None else metrics(splits.test, splits.test_transport)
    # A preset start and the design optimised from it share the start's name.
    means = None if cv is None else cv["preset_means" if status == "preset_kept" else "start_means"]
    cv_loss = None if means is None else finite(means[start_list[i][0]])
    validation = validation_note(prior, run.folds)
    summaries = tuple(
        Metadata(
            {
                "name": c.name,
                "train_loss": finite(c.train_loss),
                "val_loss": finite(c.val_loss),
                "outcome": c.status,
            }
        )
        for c in candidates
    )
    provenance = {
        "built_by": "probeopt.optimize.design",
        "versions": versions(),
        "loss": loss.describe(),
        "key": key_json(key),
        "k": k,
        "steps": run.steps,
        "n_train": run.n_train,
        "n_val": run.n_val,
        "n_test": run.n_test,
        "grid_size": run.grid.size,
        "temperature_rad": run.temperature,
        "start": start_list[i][0],
        "starts": [dict(s) for s in summaries],
        "presets_val_loss": {c.name: c.val_loss for c in kept},
        "validation": validation,
        "folds": run.folds,
        # A start whose design failed a fold scores inf: JSON records it as null.
        "cross_validation": finite_tree(cv),
        "optimize_normals": run.optimize_normals,
        "anchor": run.anchor,
        "observable": run.observable,
        "min_solid_angle_sr": run.min_solid_angle_sr,
        "max_angle_to_normal_deg": run.max_angle_to_normal_deg,
        "outcome": status,
        "train_metrics": train_metrics,
        "val_metrics": val_metrics,
        "test_metrics": test_metrics,
    }
    result_design = ProbeDesign(
        provisional.directions,
        provisional.normals,
        name=name,
        prior=prior.describe(),
        provenance=provenance,
        camera_elevation_deg=run.camera_elevation_deg,
    )
    return Solution(
        result_design,
        getattr(Outcome, status),
        np.asarray(solved.histories[i]),
        train_metrics,
        val_metrics,
        test_metrics,
        summaries,
        validation,
        cv_loss,
    )


def design(
    prior: AbstractPrior,
    k: int,
    *,
    key: PRNGKeyArray,
    loss: AbstractLoss | None = None,
    solver: optx.AbstractMinimiser | None = None,
    n_train: int | None = None,
    n_val: int = DEFAULT_VAL,
    n_test: int = DEFAULT_TEST,
    grid: SphereGrid | None = None,
    starts: int = 2,
    presets: bool = True,
    min_solid_angle_sr: float | None = None,
    max_angle_to_normal_deg: float = 80.0,
    optimize_normals: bool = False,
    camera_elevation_deg: Sequence[float] = CAMERA_ELEVATION_DEG,
    observable: bool = False,
    steps: int = DEFAULT_STEPS,
    folds: int | None = None,
    anchor: float | None = None,
    progress: bool | Callable[[dict], None] = True,
    throw: bool = True,
) -> Solution:
    """Optimise the partition of a k-patch shading probe for the lighting `prior`.

    Minimises the hard `loss` (default `ShadingLoss()`: the relative RMSE of diffuse shading
    under 128 random occluded transport functions) over `n_train` environments drawn from
    `prior` onto `grid`, from several starts: every preset with k directions (when
    `presets`) and `starts` randomly rotated and jittered Fibonacci sets. Each start runs the
    loop of `optx.minimise` with `solver` (default `default_solver(k, steps)`, Adam) for at most
    `steps` steps (in compiled chunks, the progress reported between them) on
    d_i = p_i/|p_i|, with the straight-through gradient and a fabrication penalty (see
    `Constraints`). The normals are the cells' mean directions, or optimised too with
    `optimize_normals`.

    The winner is chosen on `n_val` validation environments (drawn from the training stream
    with their own key, and their own transport functions), not on the training loss: among
    the starts whose final design meets the constraints exactly (closed forms), the one with
    the lowest validation loss. Each preset start is also scored unchanged; when none of the
    optimised designs beats the best of them on validation, that preset is returned as it is
    (outcome `preset_kept`), so a run never returns a design worse on validation than the
    best preset it started from. The winner's metrics on the training, validation and
    `n_test` held-out environments (split "test", fresh transport functions) are reported.

    New draws of the same files cannot show that a design fits those files, so an
    `HDRIPrior` is validated by file (`folds`, default `default_folds(prior)`: 3): its
    training files are cut into folds (`HDRIPrior.folds`); for each fold every start is
    solved on the other folds' files and its design, and every preset, is scored on the
    fold's own files (random yaw, no augmentation). A start's validation loss is its mean
    over the folds, a preset's too, and the winner and the preset guard use these. The
    design returned is the chosen start solved on all training files (checked exactly
    again): the folds choose the procedure, and all the files train it. A run costs
    (folds + 1) solves. The held-out files (`test_files` / `test_fraction` of the prior) are
    never seen; with none (`test_fraction=0`) `test_metrics` is None.

    **Arguments:**

    - `prior`: an `AbstractPrior`. `k`: the number of patches, >= 4.
    - `key`: a JAX PRNG key; the same key gives the same design, bit for bit on one machine.
    - `loss`: an `AbstractLoss` (`ShadingLoss(...)` or `RadianceLoss(...)`); default
      `ShadingLoss(reconstruction=default_reconstruction(prior))`: designed for the reconstruction
      that will be used (the sun as a light for a sun-path prior). A prior estimate
      (`PriorLinear`) is fitted on the environments it trains on; for validation and the test
      metrics it is fitted on the training environments.
    - `solver`: an `optx.AbstractMinimiser` such as `optx.OptaxMinimiser(optax.adam(1e-2),
      rtol=1e-6, atol=1e-6)`.
    - `n_train`, `n_val`, `n_test`: environments for training, for choosing the winner and for
      the held-out metrics. `n_train=None` takes `default_n_train(prior)`: 1024 rooms for the
      `IndoorPrior`, 256 environments for the others (what the command line uses).
    - `grid`: the quadrature grid (default `fibonacci_grid(2**14)`).
    - `starts`: the number of random starts; `presets`: whether the k-matching presets start.
    - `min_solid_angle_sr`: the smallest allowed cell, sr (default 20 % of the mean, 0.8π/k).
    - `max_angle_to_normal_deg`: the largest allowed angle between a cell and its patch normal,
      degrees, in (0, 90].
    - `optimize_normals`: optimise the patch normals as well.
    - `camera_elevation_deg`: (lo, hi), the camera elevations in degrees the probe will be
      photographed from, recorded in the design (`probeopt.design.CAMERA_ELEVATION_DEG`).
    - `observable`: require every patch to be observable from that range
      (`probeopt.design.observable_solid_angles`): a penalty during the solve and an exact
      check after it, so presets with patches facing below the range are not kept.
    - `folds`: file folds for an `HDRIPrior` (0: validate on new draws of the training files;
      2 … training files); None takes `default_folds(prior)`. Other priors take 0 only.
    - `steps`: the step budget per start.
    - `anchor`: λ >= 0, the weight of a pull of each start's directions toward the start
      itself (for a preset start, the preset): λ (k/4π) mean_i |d_i − d⁰_i|² is added to the
      objective (`anchor_term`: loss units per squared mean cell spacing, so a design whose
      every direction moved one spacing √(4π/k) pays λ). It trades training fit for staying
      near a design known to generalise. None takes `default_anchor(prior)`; 0 turns it off
      (the objective is then exactly the loss + fabrication penalty). Normals optimised with
      `optimize_normals` are not anchored.
    - `progress`: True for a progress bar on stderr (on a terminal), False for none, or a
      callable that gets a dict per step and one per stage without steps (see `Reporter`).
    - `throw`: raise `DesignError` when the outcome is a failure; else return it in `outcome`.

    Environment rows are split across all devices (`jax.devices()`) when there are several.
    """
    run = checked(
        prior, k, loss, solver, n_train, n_val, n_test, grid, starts, presets,
        min_solid_angle_sr, max_angle_to_normal_deg, optimize_normals, steps, folds,
        camera_elevation_deg, observable, anchor,
    )  # fmt: skip
    start_list = _start_list(key, run)
    reporter = Reporter(progress, run.steps)  # validates `progress` before any work
    try:
        cv = None
        if run.folds:
            reporter.stage(f"validating the starts by file ({run.folds} folds)")
            cv = _cross_validate(prior, key, run, start_list, reporter)
        reporter.stage(
            f"sampling {run.n_train} training, {run.n_val} validation and {run.n_test} "
            "held-out environments"
        )
        splits = _sample(prior, key, run)
        reporter.stage(f"preparing the loss and compiling the optimizer ({run.steps} steps next)")
        solved = _solve_starts(run, splits, start_list, reporter)
        reporter.stage(f"choosing the winner on {run.n_val} validation environments")
        chosen = _choose(run, splits, start_list, solved, cv)
        reporter.stage(f"scoring the winner on {run.n_test} held-out environments")
        solution = _assemble(prior, key, run, splits, start_list, solved, chosen, cv)
    finally:
        reporter.close()
    if throw and chosen[0] not in USABLE:
        raise DesignError(f"design failed: {Outcome[solution.outcome]}")
    return solution
