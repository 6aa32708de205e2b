"""probeopt.optimize._solve: the chunked solve against `optx.minimise`, and the persistent
compilation cache a second design run starts from."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
import pytest
from test_model import SmoothPrior

from probeopt.design import preset
from probeopt.model import ShadingLoss, prepare_loss
from probeopt.optimize import default_solver
from probeopt.optimize._objective import Constraints, Objective
from probeopt.optimize._solve import solve
from probeopt.sphere import fibonacci_grid

TOL_SOLVE = {
    # The chunked solve runs the solver's own init/step/terminate on the same objective, so the
    # iterates and per-step losses match `optx.minimise` to the last bit on one machine; the
    # tolerance only allows XLA to fuse the loop body differently in the two programs.
    "iterates": 1e-12,
}

K, STEPS, CHUNK = 6, 9, 4  # steps 1-4, 5-8 and 9: the last chunk partial


@pytest.fixture(scope="module")
def problem():
    """A k = 6 objective with the anchor on (each start's own), the prepared loss of
    tests/test_optimize.py's small sizes, and three starts: the 6d preset, a random set and
    one that is not finite."""
    grid = fibonacci_grid(1024)
    envs = SmoothPrior().sample(jax.random.key(0), 4, grid)
    prepared = prepare_loss(ShadingLoss(n_transport=8), envs, grid, key=jax.random.key(1))
    objective = Objective(Constraints(0.2, np.radians(80.0), 0.05), 0.08, "strict", 0.1)
    rng = np.random.default_rng(3)
    random = rng.standard_normal((K, 3))
    broken = np.asarray(preset("6d").directions).copy()
    broken[2, 0] = np.nan  # a start that is not finite stops at once, as `nonfinite`
    p = jnp.asarray(np.stack([np.asarray(preset("6d").directions), random, broken]))
    return objective, prepared, grid, {"p": p}


def _reference(objective, solver, y0, prepared, grid, max_steps):
    """Each start solved on its own by `optx.minimise`: (final iterates, results, final aux)."""
    out = []
    for i in range(y0["p"].shape[0]):
        y = {"p": y0["p"][i]}
        with jax.numpy_dtype_promotion("standard"):
            sol = optx.minimise(
                objective,
                solver,
                y,
                (prepared, grid, y["p"]),
                has_aux=True,
                max_steps=max_steps,
                throw=False,
            )
        out.append(sol)
    return out


@pytest.mark.parametrize(
    "solver",
    [
        default_solver(K, STEPS),  # tolerance 0: runs out of steps
        # Steps of 0.05 then of 1e-8: it meets its tolerance at step 7, inside the second chunk.
        optx.OptaxMinimiser(
            optax.sgd(optax.piecewise_constant_schedule(0.05, {5: 2e-7})), rtol=1e-3, atol=1e-3
        ),
    ],
    ids=["schedule", "tolerance"],
)
def test_chunked_solve_matches_optx_minimise(problem, solver):
    objective, prepared, grid, y0 = problem
    recorded = [[] for _ in range(3)]
    recorders = [lambda loss, penalty, h=h: h.append((loss, penalty)) for h in recorded]
    solved = solve(objective, solver, y0, prepared, grid, STEPS, recorders, chunk=CHUNK)
    reference = _reference(objective, solver, y0, prepared, grid, STEPS)
    tol = TOL_SOLVE["iterates"]
    for i, sol in enumerate(reference):
        np.testing.assert_allclose(solved.y["p"][i], sol.value["p"], rtol=tol, atol=tol)
        assert bool(solved.ran_out[i]) == bool(
            sol.result == optx.RESULTS.nonlinear_max_steps_reached
        )
        assert bool(solved.converged[i]) == bool(sol.result == optx.RESULTS.successful)
        steps = int(sol.stats["num_steps"])
        assert len(recorded[i]) == steps
        if steps:  # the last step's (loss, penalty) is the aux `optx.minimise` returns
            np.testing.assert_allclose(recorded[i][-1], np.asarray(sol.aux), rtol=tol, atol=0)
    # Start 0 and 1 ran; start 2 (NaN) stopped before its first step.
    assert [len(h) for h in recorded][2] == 0 and not solved.converged[2]
    assert not solved.ran_out[2]
    if solver.rtol == 0:
        assert solved.ran_out[:2].all() and [len(h) for h in recorded][:2] == [STEPS, STEPS]
        # Step 9 above is a chunk's first; the last step of the first chunk is the loss of the
        # run stopped there (`optx.minimise` with max_steps = CHUNK reports it).
        for i, sol in enumerate(_reference(objective, solver, y0, prepared, grid, CHUNK)[:2]):
            np.testing.assert_allclose(recorded[i][CHUNK - 1], np.asarray(sol.aux), rtol=tol)
    else:  # it converged inside a chunk, before the step budget
        assert solved.converged[:2].all() and CHUNK < len(recorded[0]) < STEPS
    # The hard training loss at the final iterate, as the objective reports it there.
    for i in range(3):
        y = {"p": jnp.asarray(solved.y["p"][i])}
        np.testing.assert_allclose(
            solved.values[i], float(prepared(objective.basis(y, grid))), rtol=tol
        )


def test_final_loss_of_a_solver_that_steps_elsewhere(problem):
    # Not an OptaxMinimiser: its step's aux need not be the loss at the iterate it steps from,
    # so the solve evaluates the final iterate's hard loss on its own (the other branch).
    objective, prepared, grid, y0 = problem
    solver = optx.GradientDescent(learning_rate=0.05, rtol=1e-3, atol=1e-3)
    solved = solve(objective, solver, y0, prepared, grid, STEPS, [lambda *_: None] * 3, chunk=CHUNK)
    tol = TOL_SOLVE["iterates"]
    for i, sol in enumerate(_reference(objective, solver, y0, prepared, grid, STEPS)):
        np.testing.assert_allclose(solved.y["p"][i], sol.value["p"], rtol=tol, atol=tol)
        y = {"p": jnp.asarray(solved.y["p"][i])}
        np.testing.assert_allclose(
            solved.values[i], float(prepared(objective.basis(y, grid))), rtol=tol
        )


_TWICE = """
import json, logging, sys
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
hits, misses = [], []

class Listen(logging.Handler):
    def emit(self, record):
        text = record.getMessage()
        if "compilation cache hit for" in text:
            hits.append(text.split("'")[1])
        elif "COMPILATION CACHE MISS for" in text:
            misses.append(text.split("'")[1])

compiler = logging.getLogger("jax._src.compiler")  # logs each cache hit and miss at DEBUG
compiler.setLevel(logging.DEBUG)
compiler.addHandler(Listen())
sys.path.insert(0, sys.argv[2])
from test_model import SmoothPrior
from probeopt.optimize import design
from probeopt.sphere import fibonacci_grid
sol = design(SmoothPrior(), 6, key=jax.random.key(0), grid=fibonacci_grid(512), n_train=8,
             n_val=8, n_test=8, steps=3, starts=1, progress=False)
print(json.dumps({"hits": hits, "misses": misses, "history": sol.history.tolist()}))
"""


@pytest.mark.slow
def test_a_second_design_run_compiles_no_solve(tmp_path):
    # Two processes on one fresh cache folder: the first compiles the solve and writes it to
    # the cache (JAX refuses to persist a program with host callbacks), the second loads it.
    cache = tmp_path / "cache"
    tests = os.path.dirname(__file__)
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}

    def run():
        out = subprocess.run(
            [sys.executable, "-c", _TWICE, str(cache), tests],
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
            check=True,
        )
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, second = run(), run()
    solve_programs = {"jit__begin", "jit__advance"}
    assert solve_programs <= set(first["misses"]), first["misses"]
    assert solve_programs <= set(second["hits"]), second["hits"]
    # No program of a design compiles again: none has a host callback.
    assert second["misses"] == [], second["misses"]
    assert second["history"] == first["history"]
