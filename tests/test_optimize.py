"""probeopt.optimize.design: outcomes, determinism, constraints, sharding and acceptance."""

import json
import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
import pytest
from test_model import IndoorPrior, SmoothPrior, SunPathPrior

from probeopt.design import preset, validate_design
from probeopt.lighting.priors import split_key
from probeopt.model import (
    RadianceLoss,
    ShadingLoss,
    design_metrics,
    evaluation_loss,
    prepare_loss,
)
from probeopt.optimize import (
    DesignError,
    Outcome,
    Solution,
    compare_designs,
    default_n_train,
    design,
    paired_difference,
    table_markdown,
)
from probeopt.sphere import fibonacci_grid

TOL_OPTIMIZE = {
    # Sharded vs one device, loss and gradient at a fixed design in float64: the row sums are
    # split in two partial sums, a few ulps of a sum of ~30 terms.
    "sharded_loss": 1e-12,
    # Sharded vs one device after a short design run: float32 training products reorder, the
    # iterates drift by ~1e-7 per step over 10 Adam steps.
    "sharded_design": 1e-4,
    # The brief's acceptance targets, on the test priors (held-out shading error).
    "sun_path_improvement": 0.30,
}

SMALL = dict(n_train=16, n_test=16, steps=12, starts=1, progress=False)


@pytest.fixture(scope="module")
def grid():
    return fibonacci_grid(1024)


@pytest.fixture(scope="module")
def smooth(grid):
    """`design(SmoothPrior(), 6, key=key(0), **SMALL)`, shared by the tests that read it."""
    return design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, **SMALL)


def test_design_returns_a_documented_solution(smooth, grid):
    sol = smooth
    assert isinstance(sol, Solution)
    assert sol.outcome == Outcome.successful
    assert "schedule" in sol.message
    assert sol.history.shape == (12,) and np.all(np.isfinite(sol.history))
    assert sol.history[-1] < sol.history[0]
    for metrics in (sol.train_metrics, sol.test_metrics):
        assert set(metrics) == {"radiance", "shading", "shadow"}
        assert all(np.isfinite(v) and v > 0 for v in metrics.values())
    d = sol.design
    validate_design(d)
    assert d.k == 6 and d.prior == {"type": "test-smooth", "sun_irradiance": 20.0}
    p = d.provenance
    assert p["loss"]["type"] == "ShadingLoss" and p["k"] == 6 and p["steps"] == 12
    assert set(p["versions"]) >= {"probeopt", "jax"}
    assert p["test_metrics"] == sol.test_metrics
    assert [s["name"] for s in sol.starts] == ["6d", "random-0"]
    # The reported metrics are the hard objective of the returned design.
    env_key, transport_key = (
        jax.random.fold_in(jax.random.key(0), 0),
        jax.random.fold_in(jax.random.key(0), 1),
    )
    test_envs = SmoothPrior().sample(env_key, 16, grid, split="test")
    again = design_metrics(
        d, test_envs, grid, key=split_key(transport_key, "test"), shading=evaluation_loss()
    )
    np.testing.assert_allclose(again["shading"], sol.test_metrics["shading"], rtol=1e-12)
    assert p["n_val"] == 128 and set(sol.val_metrics) == set(sol.train_metrics)


def test_same_key_gives_the_same_design_bit_for_bit(smooth, grid):
    a = smooth
    b = design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, **SMALL)
    c = design(SmoothPrior(), 6, key=jax.random.key(8), grid=grid, **SMALL)
    np.testing.assert_array_equal(np.asarray(a.design.directions), np.asarray(b.design.directions))
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(np.asarray(a.design.directions), np.asarray(c.design.directions))


def test_bad_input_is_a_value_error(grid, no_runtime_typecheck):
    key = jax.random.key(0)
    prior = SmoothPrior()
    cases = [
        (dict(k=3), "`k` must be an integer >= 4"),
        (dict(loss="shading"), "`loss` must be a probeopt.model loss"),
        (dict(solver="adam"), "`solver` must be an optimistix minimiser"),
        (dict(progress="yes"), "`progress`"),
        (dict(steps=0), "`steps`"),
        (dict(min_solid_angle_sr=5.0), "`min_solid_angle_sr`"),
        (dict(max_angle_to_normal_deg=120.0), "`max_angle_to_normal_deg`"),
        (dict(anchor=-1.0), "`anchor` must be a finite number >= 0"),
        (dict(anchor=float("nan")), "`anchor`"),
        (dict(anchor="1"), "`anchor`"),
        (dict(k=7, presets=True, starts=0), "no starts"),
    ]
    for kwargs, message in cases:
        args = {**SMALL, "k": 6, **kwargs}
        k = args.pop("k")
        with pytest.raises(ValueError, match=message):
            design(prior, k, key=key, grid=grid, **args)
    with pytest.raises(ValueError, match="`prior`"):
        design("indoor", 6, key=key, grid=grid, **SMALL)


def test_infeasible_constraints_raise_or_report(grid):
    kwargs = {**SMALL, "max_angle_to_normal_deg": 20.0}  # 6 cells cannot fit 20° cones
    with pytest.raises(DesignError, match="fabrication constraints"):
        design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, **kwargs)
    sol = design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, throw=False, **kwargs)
    assert sol.outcome == Outcome.constraint_violated
    assert all(s["outcome"] == "constraint_violated" for s in sol.starts)


def test_progress_callable_and_disabled(smooth, grid, monkeypatch):
    import rich.progress

    def no_bar(*args, **kwargs):
        raise AssertionError("a progress bar was created with progress=False")

    monkeypatch.setattr(rich.progress, "Progress", no_bar)
    seen = []
    kwargs = {**SMALL, "progress": seen.append}
    design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, **kwargs)
    # Each stage without steps is announced before it starts, the steps in between.
    stages = [i for i, s in enumerate(seen) if "stage" in s]
    assert [seen[i]["stage"].split()[0] for i in stages] == [
        "sampling",
        "preparing",
        "choosing",
        "scoring",
    ]
    steps = [s for s in seen if "stage" not in s]
    assert stages[:2] == [0, 1] and stages[2] == 2 + len(steps)
    assert len(steps) == 2 * 12  # two starts (6d and one random) × 12 steps
    assert {s["name"] for s in steps} == {"6d", "random-0"}
    assert all(np.isfinite(s["loss"]) for s in steps)
    design(SmoothPrior(), 6, key=jax.random.key(8), grid=grid, **SMALL)  # progress=False


def test_custom_solver_loss_and_normals(grid):
    solver = optx.OptaxMinimiser(optax.adam(3e-2), rtol=1e-9, atol=1e-9)
    sol = design(
        SmoothPrior(),
        6,
        key=jax.random.key(1),
        grid=grid,
        solver=solver,
        loss=RadianceLoss(),
        optimize_normals=True,
        **SMALL,
    )
    assert sol.outcome == Outcome.max_steps_reached  # a tolerance that 12 steps cannot meet
    normals = np.asarray(sol.design.normals)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-12)
    assert sol.design.provenance["loss"]["type"] == "RadianceLoss"


_SHARDED_SCRIPT = """
import json, os, sys
import jax
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, {tests!r})
import jax.numpy as jnp
import numpy as np
from test_model import SmoothPrior
from probeopt.model import ShadingLoss
from probeopt.optimize import design
from probeopt.optimize._objective import Constraints, Objective
from probeopt.optimize._sharding import shard_rows
from probeopt.sphere import fibonacci_grid

grid = fibonacci_grid(1024)
envs = SmoothPrior().sample(jax.random.key(1), 15, grid)  # odd: the rows need padding
loss = ShadingLoss(n_transport=16)
objective = Objective(Constraints(0.2, 1.4, 0.05), 0.08)
y = {{"p": jnp.asarray(np.random.default_rng(0).standard_normal((6, 3)))}}
def value_and_grad(prepared):
    f = lambda y: objective(y, (prepared, grid, None))[0]
    return jax.jit(jax.value_and_grad(f))(y)
plain = loss.prepare(envs, grid, key=jax.random.key(2), pad_to=2)
v1, g1 = value_and_grad(plain)
sharded = shard_rows(plain)
v2, g2 = value_and_grad(sharded)
sol = design(SmoothPrior(), 6, key=jax.random.key(3), grid=grid, n_train=15, n_test=16,
             steps=12, starts=1, progress=False)
print(json.dumps({{
    "devices": jax.device_count(),
    "rows_sharded": len(sharded.rows.nodes.sharding.device_set),
    "loss_diff": abs(float(v1) - float(v2)),
    "grad_diff": float(jnp.max(jnp.abs(g1["p"] - g2["p"]))),
    "directions": np.asarray(sol.design.directions).tolist(),
    "history": sol.history.tolist(),
}}))
"""


@pytest.mark.slow
def test_sharded_run_matches_one_device(grid):
    tests = str(pathlib.Path(__file__).parent)
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    out = subprocess.run(
        [sys.executable, "-c", _SHARDED_SCRIPT.format(tests=tests)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["devices"] == 2 and result["rows_sharded"] == 2
    assert result["loss_diff"] <= TOL_OPTIMIZE["sharded_loss"]
    assert result["grad_diff"] <= TOL_OPTIMIZE["sharded_loss"]
    # n_train=15 as in the script: one device needs no padding, two devices pad to 16.
    one = design(SmoothPrior(), 6, key=jax.random.key(3), grid=grid, **{**SMALL, "n_train": 15})
    assert jax.device_count() == 1
    np.testing.assert_allclose(
        result["directions"], one.design.directions, atol=TOL_OPTIMIZE["sharded_design"]
    )
    assert len(result["history"]) == 12  # one report per step, not one per device


def _held_out_shading(prior, d, grid, key, n):
    env_key, transport_key = jax.random.fold_in(key, 0), jax.random.fold_in(key, 1)
    envs = prior.sample(env_key, n, grid, split="test")
    t_key = split_key(transport_key, "test")
    # The transport functions `design` reports its test metrics with: like with like.
    return design_metrics(d, envs, grid, key=t_key, shading=evaluation_loss())["shading"]


@pytest.mark.slow
def test_acceptance_sun_path_beats_14d(quick):
    """The brief's target: >= 30 % lower held-out shading error than 14d on a sun-path prior."""
    grid = fibonacci_grid(4096 if quick else 2**14)
    n, steps = (64, 80) if quick else (256, 200)
    key = jax.random.key(11)
    sol = design(
        SunPathPrior(),
        14,
        key=key,
        grid=grid,
        n_train=n,
        n_test=n,
        steps=steps,
        starts=1,
        progress=False,
    )
    baseline = _held_out_shading(SunPathPrior(), preset("14d"), grid, key, n)
    assert sol.test_metrics["shading"] <= (1 - TOL_OPTIMIZE["sun_path_improvement"]) * baseline


@pytest.mark.slow
def test_acceptance_indoor_beats_presets(quick):
    grid = fibonacci_grid(4096 if quick else 2**14)
    n, steps = (64, 80) if quick else (256, 200)
    key = jax.random.key(12)
    sol = design(
        IndoorPrior(),
        14,
        key=key,
        grid=grid,
        n_train=n,
        n_test=n,
        steps=steps,
        starts=1,
        progress=False,
    )
    for name in ("14d", "14d-indoor"):
        baseline = _held_out_shading(IndoorPrior(), preset(name), grid, key, n)
        assert sol.test_metrics["shading"] < baseline, name


@pytest.mark.slow
def test_objective_is_finite_over_100_degenerate_starts(grid):
    """The full objective (loss + fabrication penalty) and its gradient stay finite over 100
    random starts, a third with coincident and a third with near-coincident directions, some
    with zero vectors, for mean-direction and optimised normals."""
    from probeopt.optimize._objective import Constraints, Objective

    envs = SmoothPrior().sample(jax.random.key(0), 4, grid)
    prepared = prepare_loss(ShadingLoss(n_transport=8), envs, grid, key=jax.random.key(1))
    objective = Objective(Constraints(0.2, np.radians(80.0), 0.05), 0.08)
    rng = np.random.default_rng(1)
    p = rng.standard_normal((100, 6, 3))
    p[0::3, 1] = p[0::3, 0]
    p[1::3, 2] = p[1::3, 0] + 1e-10 * rng.standard_normal(p[1::3, 0].shape)
    p[0::7, 4] = 0.0
    p = jnp.asarray(p)
    args = (prepared, grid, None)  # no anchor

    def f(p):
        return objective({"p": p}, args)[0] + objective({"p": p, "q": p[::-1]}, args)[0]

    values, grads = jax.jit(jax.vmap(jax.value_and_grad(f)))(p)
    assert np.all(np.isfinite(np.asarray(values))) and np.all(np.isfinite(np.asarray(grads)))


def test_validation_chooses_the_winner_and_guards_the_best_preset(grid):
    # The winner is the usable start with the lowest validation loss, and no preset scored
    # unchanged beats it there.
    sol = design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, **SMALL)
    assert sol.outcome == Outcome.successful
    usable = [s for s in sol.starts if s["val_loss"] is not None]
    best = min(usable, key=lambda s: s["val_loss"])
    p = sol.design.provenance
    assert p["start"] == best["name"]
    assert sol.design.name == f"optimized-k6-from-{best['name']}"  # says k and the winning start
    assert best["val_loss"] < min(p["presets_val_loss"].values())
    np.testing.assert_allclose(sol.val_metrics["shading"], best["val_loss"], rtol=1e-12)
    # Gradient ascent (a negative step) makes every optimised start worse than where it began:
    # the best preset is returned unchanged, and the outcome says so.
    ascent = optx.OptaxMinimiser(optax.adam(-0.05), rtol=0.0, atol=0.0)
    kept = design(SmoothPrior(), 6, key=jax.random.key(4), grid=grid, solver=ascent, **SMALL)
    assert kept.outcome == Outcome.preset_kept and "preset" in kept.message
    assert kept.design.provenance["start"] == "6d" and kept.design.name == "optimized-k6-from-6d"
    np.testing.assert_array_equal(kept.design.directions, preset("6d").directions)
    assert kept.history.shape == (12,) and kept.history[-1] > kept.history[0]


# -- the anchor: a pull toward each start (issue 16, item 3) ------------------------------------


def test_anchor_term_matches_its_closed_form_and_finite_differences():
    from helpers import check_grad_fd

    from probeopt.optimize import anchor_term
    from probeopt.sphere import safe_normalize

    rng = np.random.default_rng(4)
    k, weight = 6, 0.7
    anchor = safe_normalize(jnp.asarray(rng.standard_normal((k, 3))))
    p = jnp.asarray(rng.standard_normal((k, 3)))
    d = safe_normalize(p)
    # λ (k/4π) mean 2 (1 − d·a): the chord written through the angle between d and a.
    closed = weight * k / (4 * np.pi) * np.mean(2 * (1 - np.sum(np.asarray(d * anchor), -1)))
    np.testing.assert_allclose(float(anchor_term(d, anchor, weight)), closed, rtol=1e-12)
    assert float(anchor_term(anchor, anchor, weight)) == 0.0
    # Through the normalisation d = p/|p|, as the objective uses it.
    check_grad_fd(lambda p: anchor_term(safe_normalize(p), anchor, weight), p, jax.random.key(5))
    g = jax.grad(lambda p: anchor_term(safe_normalize(p), anchor, weight))(anchor)
    # No pull at the start itself (re-normalising a unit vector rounds by an ulp: ~1e-18).
    assert np.max(np.abs(np.asarray(g))) < 1e-15


@pytest.mark.slow
def test_zero_anchor_is_the_objective_without_the_term(grid):
    from probeopt.optimize._objective import Constraints, Objective

    envs = SmoothPrior().sample(jax.random.key(0), 4, grid)
    prepared = prepare_loss(ShadingLoss(n_transport=8), envs, grid, key=jax.random.key(1))
    constraints = Constraints(0.2, np.radians(80.0), 0.05)
    rng = np.random.default_rng(2)
    y = {"p": jnp.asarray(rng.standard_normal((6, 3)))}
    elsewhere = jnp.asarray(rng.standard_normal((6, 3)))
    args = (prepared, grid, elsewhere)
    zero = Objective(constraints, 0.08, anchor=0.0)
    basis = zero.basis(y, grid)
    # Bit for bit: λ = 0 neither reads the anchor nor adds a zero to the sum.
    total, (value, penalty) = zero(y, args)
    assert float(value) == float(prepared(basis))
    assert float(penalty) == float(constraints.penalty(basis, grid))
    assert float(total) == float(prepared(basis) + constraints.penalty(basis, grid))
    pulled, _ = Objective(constraints, 0.08, anchor=2.0)(y, args)
    assert float(pulled) > float(total)  # an anchor away from y costs


def test_zero_anchor_reproduces_the_unanchored_design(smooth, grid):
    # λ = 0 is today's run bit for bit (the shared fixture takes this prior's default, 0).
    sol = design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, anchor=0.0, **SMALL)
    np.testing.assert_array_equal(
        np.asarray(sol.design.directions), np.asarray(smooth.design.directions)
    )
    np.testing.assert_array_equal(sol.history, smooth.history)


@pytest.mark.slow  # two compiled design runs: ~60 s on 2 busy cores
def test_a_large_anchor_keeps_the_design_at_its_start(grid):
    # One random start, no preset guard; `throw=False`: held at a jittered start, a cell may
    # stay below the smallest allowed solid angle, and the design returned is then the start's
    # final iterate all the same. A large λ keeps every direction within a few Adam steps of
    # the start; unanchored, the run moves much farther.
    from probeopt.optimize._starts import random_starts

    key = jax.random.key(0)
    run = {**SMALL, "presets": False, "throw": False}
    start = random_starts(jax.random.fold_in(key, 2), 6, 1)[0][1]
    free = design(SmoothPrior(), 6, key=key, grid=grid, anchor=0.0, **run)
    held = design(SmoothPrior(), 6, key=key, grid=grid, anchor=1e4, **run)
    angle = lambda sol: np.degrees(
        np.arccos(np.clip(np.sum(np.asarray(sol.design.directions) * start, -1), -1, 1))
    )
    lr_deg = np.degrees(0.03 * np.sqrt(4 * np.pi / 6))  # `default_solver`'s first step
    assert held.design.provenance["anchor"] == 1e4
    assert angle(held).max() < 3 * lr_deg, angle(held)
    assert angle(free).max() > 3 * angle(held).max(), (angle(free), angle(held))


def test_default_anchor_is_the_library_policy(map_folder):
    from probeopt.lighting import HDRIPrior
    from probeopt.optimize import DEFAULT_ANCHOR, HDRI_ANCHOR, default_anchor

    assert default_anchor(SmoothPrior()) == DEFAULT_ANCHOR == 0.0
    assert default_anchor(HDRIPrior(map_folder, test_files=2)) == HDRI_ANCHOR >= 0.0


def test_paired_difference_matches_scipy():
    from scipy.stats import ttest_rel

    rng = np.random.default_rng(3)
    a = rng.gamma(2.0, 0.05, 200)
    b = a + rng.normal(0.004, 0.01, 200)
    d = paired_difference(a, b)
    ref = ttest_rel(a, b).confidence_interval(0.95)
    np.testing.assert_allclose(d["ci"], [ref.low, ref.high], rtol=1e-12)
    np.testing.assert_allclose(d["mean"], np.mean(a - b), rtol=1e-12)
    assert d["n"] == 200 and d["a_better"] == np.mean(a < b) and d["ci"][1] < 0
    with pytest.raises(ValueError, match="same length"):
        paired_difference(a, b[:-1])
    with pytest.raises(ValueError, match="`level`"):
        paired_difference(a, b, level=95.0)


def test_compare_designs_reports_paired_differences(grid):
    # A design and its 20° turn about Up, on the same environments and transport functions:
    # the paired mean is exactly the difference of the two rows' shading errors.
    turn = np.radians(20.0)
    rz = np.array([[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]])
    six = preset("6d")
    designs = {"6d": six, "turned": type(six)(np.asarray(six.directions) @ rz.T, name="t")}
    kwargs = dict(key=jax.random.key(5), n=12, grid=grid, sh_lmax=())
    rows = compare_designs(designs, SmoothPrior(), paired="turned", **kwargs)
    by = {r["method"]: r for r in rows}
    d = by["turned"]["paired"]["6d"]
    np.testing.assert_allclose(d["mean"], by["turned"]["shading"] - by["6d"]["shading"], rtol=1e-9)
    assert d["ci"][0] < d["mean"] < d["ci"][1] and d["n"] == 12 and "paired" not in by["6d"]
    table = table_markdown(rows)
    assert (
        "`turned` − `6d`" in table
        and " pp [" in table
        and "95 % CI" in table
        and "of 12 environments" in table
    )
    with pytest.raises(ValueError, match="`paired`"):
        compare_designs(designs, SmoothPrior(), paired="14d", **kwargs)


def test_compare_designs_pairs_with_sh(grid):
    # pair_sh: the paired design against each SH baseline, on the same environments and
    # transport functions, so the paired mean is the difference of the rows' means.
    designs = {"6d": preset("6d")}
    kwargs = dict(key=jax.random.key(5), n=12, grid=grid, sh_lmax=(1, 2))
    rows = compare_designs(designs, SmoothPrior(), paired="6d", pair_sh=True, **kwargs)
    by = {r["method"]: r for r in rows}
    assert set(by["6d"]["paired"]) == {"SH-4", "SH-9"}
    for sh in ("SH-4", "SH-9"):
        d = by["6d"]["paired"][sh]
        # float64 means of the same per-environment values: equal to rounding.
        np.testing.assert_allclose(d["mean"], by["6d"]["shading"] - by[sh]["shading"], rtol=1e-9)
    assert "− `SH-9`:" in table_markdown(rows)
    alone = compare_designs(designs, SmoothPrior(), paired="6d", **kwargs)
    assert next(r for r in alone if r["method"] == "6d")["paired"] == {}


def test_solution_outcome_is_an_enumeration(grid):
    sol = design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, **SMALL)
    assert bool(jnp.asarray(sol.outcome == Outcome.successful))
    assert Outcome[Outcome.nonfinite].startswith("the loss or the design")


def test_library_defaults_are_the_documented_ones(monkeypatch):
    # `design(IndoorPrior(), 14, key=key)` trains as the command line and the README do: 1024
    # rooms and 128 transport functions; other priors train on 256 environments.
    from probeopt.lighting import EnvironmentBatch
    from probeopt.lighting import IndoorPrior as Rooms

    class Stop(Exception):
        pass

    seen = []

    def sample(self, key, n, grid, *, split="train"):
        seen.append((n, split))
        return EnvironmentBatch.without_sun(jnp.ones((n, grid.size, 3)))

    def prepare(self, envs, grid, *, key=None, pad_to=1, real=None):
        seen.append(self.n_transport)
        raise Stop

    monkeypatch.setattr(Rooms, "sample", sample)
    monkeypatch.setattr(ShadingLoss, "prepare", prepare)
    with pytest.raises(Stop):
        design(Rooms(), 14, key=jax.random.key(0), grid=fibonacci_grid(64), progress=False)
    assert seen == [(1024, "train"), (128, "train"), (256, "test"), 128]
    assert default_n_train(Rooms()) == 1024 and default_n_train(SmoothPrior()) == 256


# -- validation by file for an HDRI prior (issue 16) ---------------------------------------------


@pytest.fixture(scope="module")
def map_folder(tmp_path_factory):
    from probeopt.lighting.images import write_hdr_image
    from probeopt.sphere import equirect_directions

    folder = tmp_path_factory.mktemp("maps")
    d = np.asarray(equirect_directions(16))
    for i in range(5):
        tilt = np.array([np.sin(i), np.cos(i), 1.5 + 0.3 * i])
        image = (1.0 + 0.8 * d @ (tilt / np.linalg.norm(tilt)))[..., None] * [1.0, 0.9, 0.8]
        write_hdr_image(folder / f"map{i}.exr", image.astype(np.float32))
    return folder


@pytest.mark.slow
def test_design_validates_on_files_it_did_not_train_on(map_folder, grid, monkeypatch):
    from probeopt.lighting import HDRIPrior
    from probeopt.lighting.priors import HDRIFold

    prior = HDRIPrior(map_folder, test_files=["map4.exr"], resolution=16)
    draws = []
    original = HDRIFold.sample

    def spy(self, key, n, grid, *, split="train"):
        draws.append((self.train_files, self.validation_files, split))
        return original(self, key, n, grid, split=split)

    monkeypatch.setattr(HDRIFold, "sample", spy)
    sol = design(prior, 6, key=jax.random.key(0), grid=grid, folds=2, n_val=8, **SMALL)
    # Two folds, each trained on its own files and validated on the others' only.
    assert {split for _, _, split in draws} == {"train", "test"}
    validated = {v for t, v, split in draws if split == "test"}
    assert len(validated) == 2
    for train, val, _ in draws:
        assert not set(train) & set(val)
        assert prior.test_files[0] not in set(train) | set(val)
    assert sorted(i for v in validated for i in v) == list(prior.train_files)
    cv = sol.design.provenance["cross_validation"]
    assert len(cv["folds"]) == 2 and set(cv["start_means"]) >= {"6d", "random-0"}
    assert sol.cv_loss is not None and "2-fold validation" in sol.validation
    # The cross-validated losses drive the choice: the winner has the lowest (presets guard).
    best = min([*cv["start_means"].values(), *cv["preset_means"].values()])
    assert sol.cv_loss == pytest.approx(best, rel=1e-12)
    assert set(sol.test_metrics) == {"radiance", "shading", "shadow"}


def test_design_without_held_out_files(map_folder, grid):
    from probeopt.lighting import HDRIPrior

    prior = HDRIPrior(map_folder, test_fraction=0, resolution=16)
    sol = design(prior, 6, key=jax.random.key(0), grid=grid, folds=0, n_val=8, **SMALL)
    assert sol.test_metrics is None and sol.cv_loss is None
    assert "no held-out file" in sol.validation and "new draws" in sol.validation
    assert sol.design.provenance["test_metrics"] is None
    with pytest.raises(ValueError, match="`folds` must be 0 or an integer in \\[2, 5\\]"):
        design(prior, 6, key=jax.random.key(0), grid=grid, folds=6, **SMALL)
    with pytest.raises(ValueError, match="`folds` needs an HDRIPrior"):
        design(SmoothPrior(), 6, key=jax.random.key(0), grid=grid, folds=2, **SMALL)


@pytest.mark.slow
def test_a_start_that_fails_a_fold_is_not_chosen(map_folder, grid, monkeypatch):
    import math

    import probeopt.optimize._design as run_module
    from probeopt.lighting import HDRIPrior

    prior = HDRIPrior(map_folder, test_files=["map4.exr"], resolution=16)
    real = run_module.evaluate_candidates
    calls = []

    def first_fold_fails_random_0(names, *args):
        out = real(names, *args)
        calls.append(len(calls))
        if len(calls) == 1:  # the first fold: random-0's design counts as failed there
            out = [c._replace(status="nonfinite", val_loss=math.inf) if c.name == "random-0"
                   else c for c in out]  # fmt: skip
        return out

    monkeypatch.setattr(run_module, "evaluate_candidates", first_fold_fails_random_0)
    sol = design(prior, 6, key=jax.random.key(0), grid=grid, folds=2, n_val=8, **SMALL)
    cv = sol.design.provenance["cross_validation"]
    # Recorded as null (JSON has no inf), and never chosen.
    assert cv["start_means"]["random-0"] is None and cv["starts"]["random-0"][0] is None
    assert sol.design.provenance["start"] != "random-0"
