"""`design`: optimise a probe's partition for a lighting prior."""

import importlib.metadata
import math
import operator
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
from jaxtyping import PRNGKeyArray

from ..design import Metadata, ProbeDesign
from ..lighting import AbstractPrior, EnvironmentBatch
from ..lighting.priors import split_key
from ..model import AbstractLoss, RadianceLoss, ShadingLoss, default_temperature
from ..model._evaluate import design_metrics
from ..sphere import SphereGrid, fibonacci_grid
from ._compare import evaluation_loss
from ._objective import Constraints, Objective, register, unregister
from ._outcome import USABLE, DesignError, Outcome
from ._progress import Reporter
from ._select import evaluate_candidates, evaluate_presets, select
from ._sharding import device_count, shard_rows
from ._solution import Solution
from ._starts import preset_starts, random_starts

#: The default training grid: 2^14 Fibonacci nodes (1.6° spacing).
DEFAULT_GRID_SIZE = 2**14


def default_solver(k: int, steps: int) -> optx.OptaxMinimiser:
    """Adam over `steps` with a cosine-decayed step of 0.03 mean cell spacings √(4π/k) (rad)
    down to 5 % of it. The hard objective is piecewise constant on the grid, so solvers that
    line-search on its value (BFGS) stall; Adam uses only the (straight-through) gradient.
    The tolerances are 0: the schedule runs to the end, which counts as success."""
    lr = 0.03 * math.sqrt(4 * math.pi / k)
    schedule = optax.cosine_decay_schedule(lr, steps, alpha=0.05)
    return optx.OptaxMinimiser(optax.adam(schedule), rtol=0.0, atol=0.0)


def _int(name: str, value: Any, minimum: int) -> int:
    try:
        as_int = operator.index(value)
    except TypeError:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}") from None
    if as_int < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return as_int


def _key_json(key: PRNGKeyArray) -> list[int]:
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return np.asarray(key).ravel().tolist()


def _versions() -> dict[str, str]:
    def version(name):
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "unknown"

    return {name: version(name) for name in ("probeopt", "jax", "equinox", "optimistix")}


@eqx.filter_jit
def _solve(objective, solver, y0, prepared, grid, tokens, max_steps):
    """All starts at once (vmapped): the environment rows are read once per step for every
    start, which is what bounds a step's time. Returns the final iterates, the solver results
    and the hard training loss at each final iterate."""

    def one(y0, token):
        args = (prepared, grid, token)
        sol = optx.minimise(
            objective, solver, y0, args, has_aux=True, max_steps=max_steps, throw=False
        )
        value = prepared(objective.basis(sol.value, grid))
        return sol.value, sol.result, value

    return jax.vmap(one)(y0, tokens)


@eqx.filter_jit
def _prepare(loss, envs, grid, key, pad_to=1):
    """`loss.prepare` as one compiled program (eagerly, each of its many small operations
    would compile on its own for every batch shape)."""
    return loss.prepare(envs, grid, key=key, pad_to=pad_to)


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


def design(
    prior: AbstractPrior,
    k: int,
    *,
    key: PRNGKeyArray,
    loss: AbstractLoss | None = None,
    solver: optx.AbstractMinimiser | None = None,
    n_train: int = 256,
    n_val: int = 128,
    n_test: int = 256,
    grid: SphereGrid | None = None,
    starts: int = 2,
    presets: bool = True,
    min_solid_angle_sr: float | None = None,
    max_angle_to_normal_deg: float = 80.0,
    optimize_normals: bool = False,
    steps: int = 200,
    progress: bool | Callable[[dict], None] = True,
    throw: bool = True,
) -> Solution:
    """Optimise the partition of a k-patch shading probe for the lighting `prior`.

    Minimises the hard `loss` (default `ShadingLoss()`: the relative RMSE of diffuse shading
    under random occluded transport) over `n_train` environments drawn from `prior` onto
    `grid`, from several starts: every preset with k directions (when `presets`) and `starts`
    randomly rotated and jittered Fibonacci sets. Each start runs `optx.minimise` with `solver`
    (default `default_solver(k, steps)`, Adam) for at most `steps` steps on d_i = p_i/|p_i|,
    with the straight-through gradient and a fabrication penalty (see `Constraints`). The
    normals are the cells' mean directions, or optimised too with `optimize_normals`.

    The winner is chosen on `n_val` validation environments (drawn from the training stream
    with their own key, and their own transport functions), not on the training loss: among
    the starts whose final design meets the constraints exactly (closed forms), the one with
    the lowest validation loss. Each preset start is also scored unchanged; when none of the
    optimised designs beats the best of them on validation, that preset is returned as it is
    (outcome `preset_kept`), so a run never returns a design worse on validation than the
    best preset it started from. The winner's metrics on the training, validation and
    `n_test` held-out environments (split "test", fresh transport functions) are reported.

    **Arguments:**

    - `prior`: an `AbstractPrior`. `k`: the number of patches, >= 4.
    - `key`: a JAX PRNG key; the same key gives the same design, bit for bit on one machine.
    - `loss`: an `AbstractLoss` (`ShadingLoss(...)` or `RadianceLoss(...)`).
    - `solver`: an `optx.AbstractMinimiser` such as `optx.OptaxMinimiser(optax.adam(1e-2),
      rtol=1e-6, atol=1e-6)`.
    - `n_train`, `n_val`, `n_test`: environments for training, for choosing the winner and for
      the held-out metrics.
    - `grid`: the quadrature grid (default `fibonacci_grid(2**14)`).
    - `starts`: the number of random starts; `presets`: whether the k-matching presets start.
    - `min_solid_angle_sr`: the smallest allowed cell, sr (default 20 % of the mean, 0.8π/k).
    - `max_angle_to_normal_deg`: the largest allowed angle between a cell and its patch normal,
      degrees, in (0, 90].
    - `optimize_normals`: optimise the patch normals as well.
    - `steps`: the step budget per start.
    - `progress`: True for a progress bar on stderr, False for none, or a callable that gets a
      dict per step (see `Reporter`).
    - `throw`: raise `DesignError` when the outcome is a failure; else return it in `outcome`.

    Environment rows are split across all devices (`jax.devices()`) when there are several.
    """
    if not isinstance(prior, AbstractPrior):
        raise ValueError(f"`prior` must be an AbstractPrior, got {type(prior).__name__}")
    k = _int("k", k, 4)
    loss = ShadingLoss() if loss is None else loss
    if not isinstance(loss, AbstractLoss):
        raise ValueError(
            "`loss` must be a probeopt.model loss such as ShadingLoss() or RadianceLoss(), "
            f"got {loss!r}"
        )
    steps = _int("steps", steps, 1)
    if solver is None:
        solver = default_solver(k, steps)
        default = True
    elif isinstance(solver, optx.AbstractMinimiser):
        default = False
    else:
        raise ValueError(
            "`solver` must be an optimistix minimiser such as "
            f"optx.OptaxMinimiser(optax.adam(1e-2), rtol=1e-6, atol=1e-6), got {solver!r}"
        )
    n_train = _int("n_train", n_train, 1)
    n_val = _int("n_val", n_val, 1)
    n_test = _int("n_test", n_test, 1)
    starts = _int("starts", starts, 0)
    grid = fibonacci_grid(DEFAULT_GRID_SIZE) if grid is None else grid
    if not isinstance(grid, SphereGrid):
        raise ValueError(f"`grid` must be a SphereGrid, got {type(grid).__name__}")
    if min_solid_angle_sr is None:
        min_solid_angle_sr = 0.2 * 4 * math.pi / k
    if not 0 < min_solid_angle_sr < 4 * math.pi / k:
        raise ValueError(
            f"`min_solid_angle_sr` must be in (0, 4π/k) = (0, {4 * math.pi / k:.4g}), "
            f"got {min_solid_angle_sr!r}"
        )
    if not 0 < max_angle_to_normal_deg <= 90:
        raise ValueError(
            f"`max_angle_to_normal_deg` must be in (0, 90], got {max_angle_to_normal_deg!r}"
        )
    start_list = [(name, d, True) for name, d in (preset_starts(k) if presets else [])]
    start_list += [
        (name, d, False) for name, d in random_starts(jax.random.fold_in(key, 2), k, starts)
    ]
    if not start_list:
        raise ValueError(f"no starts: `starts` is 0 and no preset has k = {k} directions")
    reporter = Reporter(progress, steps)  # validates `progress` before any work

    temperature = default_temperature(grid.size)
    spacing = math.sqrt(4 * math.pi / grid.size)
    constraints = Constraints(
        float(min_solid_angle_sr), math.radians(max_angle_to_normal_deg), spacing
    )
    env_key, transport_key = jax.random.fold_in(key, 0), jax.random.fold_in(key, 1)
    train_envs = prior.sample(env_key, n_train, grid, split="train")
    # Validation: the training stream of the prior (a held-out test split stays untouched)
    # under its own key, so the samples are independent of the training ones.
    val_envs = prior.sample(jax.random.fold_in(key, 3), n_val, grid, split="train")
    test_envs = prior.sample(env_key, n_test, grid, split="test")
    train_transport = split_key(transport_key, "train")
    val_transport = jax.random.fold_in(transport_key, 2)
    # The training products run in float32: half the memory traffic of float64, and the loss
    # is needed to ~1e-6 only. Metrics are evaluated on the original (float64) samples.
    train32 = EnvironmentBatch(
        jnp.asarray(train_envs.radiance, jnp.float32),
        train_envs.sun_direction,
        train_envs.sun_irradiance,
    )
    prepared = _prepare(loss, train32, grid, train_transport, device_count())
    prepared = shard_rows(prepared)
    objective = Objective(constraints, temperature)

    histories: list[list[float]] = [[] for _ in start_list]
    tokens = [
        register(reporter.start(i, name, histories[i])) for i, (name, _, _) in enumerate(start_list)
    ]
    try:
        d0 = jnp.asarray(np.stack([d for _, d, _ in start_list]))
        y0 = {"p": d0, "q": d0} if optimize_normals else {"p": d0}
        y, result, values = _solve(
            objective, solver, y0, prepared, grid, jnp.asarray(tokens), steps
        )
        y, values = jax.device_get((y, values))
        ran_out = np.asarray(result == optx.RESULTS.nonlinear_max_steps_reached)
        converged = np.asarray(result == optx.RESULTS.successful)
    finally:
        for token in tokens:
            unregister(token)
        reporter.close()

    directions = _unit_rows(y["p"])
    normals = _unit_rows(y["q"]) if optimize_normals else None
    values = np.where(np.isfinite(values), values, np.inf)
    verdicts = [
        _verdict(bool(r), bool(c), default) for r, c in zip(ran_out, converged, strict=True)
    ]
    # Validation and metrics estimate the shading error with many transport functions.
    shading = evaluation_loss(loss if isinstance(loss, ShadingLoss) else None)
    scoring = shading if isinstance(loss, ShadingLoss) else loss
    validation = _prepare(scoring, val_envs, grid, val_transport)
    names = [name for name, _, _ in start_list]
    candidates = evaluate_candidates(
        names, directions, normals, values, verdicts, validation, grid, temperature, constraints
    )
    kept = evaluate_presets(start_list, validation, grid, temperature, constraints)
    chosen = select(candidates, kept)
    if chosen is None:
        # No start is usable: report the most telling failure on the first start as it began.
        statuses = [c.status for c in candidates]
        order = ("constraint_violated", "invalid_partition", "nonfinite")
        status = next((s for s in order if s in statuses), "nonfinite")
        violated = [c for c in candidates if c.status == "constraint_violated"]
        if violated:
            closest = min(violated, key=lambda c: c.train_loss)
            i, d, n = closest.index, closest.directions, closest.normals
        else:
            i, d, n = 0, np.asarray(start_list[0][1]), None
    else:
        status, i, d, n = chosen.status, chosen.index, chosen.directions, chosen.normals
    name = start_list[i][0]
    history = np.asarray(histories[i])

    if not isinstance(loss, ShadingLoss):
        shading = evaluation_loss(ShadingLoss(channels=loss.channels))
    radiance = loss if isinstance(loss, RadianceLoss) else RadianceLoss(channels=loss.channels)
    provisional = ProbeDesign(d, n, name=f"optimized-{k}d")

    def metrics(envs, transport):
        return design_metrics(
            provisional, envs, grid, key=transport, shading=shading, radiance=radiance
        )

    train_metrics = metrics(train_envs, train_transport)
    val_metrics = metrics(val_envs, val_transport)
    test_metrics = metrics(test_envs, split_key(transport_key, "test"))

    def finite(x):
        return x if math.isfinite(x) else None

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
    preset_losses = {c.name: c.val_loss for c in kept}
    provenance = {
        "built_by": "probeopt.optimize.design",
        "versions": _versions(),
        "loss": loss.describe(),
        "key": _key_json(key),
        "k": k,
        "steps": steps,
        "n_train": n_train,
        "n_val": n_val,
        "n_test": n_test,
        "grid_size": grid.size,
        "temperature_rad": temperature,
        "start": name,
        "starts": [dict(s) for s in summaries],
        "presets_val_loss": preset_losses,
        "optimize_normals": optimize_normals,
        "min_solid_angle_sr": float(min_solid_angle_sr),
        "max_angle_to_normal_deg": float(max_angle_to_normal_deg),
        "outcome": status,
        "train_metrics": train_metrics,
        "val_metrics": val_metrics,
        "test_metrics": test_metrics,
    }
    result_design = ProbeDesign(
        provisional.directions,
        provisional.normals,
        name=f"optimized-{k}d",
        prior=prior.describe(),
        provenance=provenance,
    )
    solution = Solution(
        result_design,
        getattr(Outcome, status),
        history,
        train_metrics,
        val_metrics,
        test_metrics,
        summaries,
    )
    if throw and status not in USABLE:
        raise DesignError(f"design failed: {Outcome[solution.outcome]}")
    return solution
