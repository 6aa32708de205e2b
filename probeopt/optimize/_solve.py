"""The solve of every start, in chunks of steps with the progress reported between them.

`optx.minimise` runs a solver's `init`, then its `step` while its `terminate` (and a finite
iterate) says go on, for at most `max_steps` steps, in one compiled loop. `solve` runs the same
loop cut into chunks: one compiled call (`_advance`) moves every start on by at most
`CHUNK_STEPS` steps and returns each step's (loss, penalty), which the host hands to the
progress display before the next call. No compiled program calls back to the host, so JAX's
persistent compilation cache keeps them (it refuses programs with host callbacks) and a second
run loads the solve instead of compiling it. The iterates, verdicts and per-step losses are
those of `optx.minimise` (tests/test_solve.py compares them).
"""

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int, PyTree

from ..model import AbstractPrepared
from ..sphere import SphereGrid
from ._objective import Objective

#: Steps per compiled call. A call costs ~4 ms beyond its steps (dispatch, the transfer of the
#: losses, the checks at the chunk's end), a step of a k = 14 design 12-35 ms per start (quick to
#: default sizes), so 10 steps keep that under 1 % while the display still moves every 0.5-1.4 s
#: for 4 starts (1 step: 8 %; experiments/benchmarks/bench_chunk.py, README 2026-12-24).
CHUNK_STEPS = 10


class _Carry(NamedTuple):
    """One start's place in its solve (stacked over the starts): the iterate, the steps taken,
    the solver state's arrays, the solver's `terminate` and result, and the hard training loss
    at the final iterate (`value`, once `evaluated`)."""

    y: PyTree[Array]
    steps: Int[Array, ""]
    state: PyTree[Array]
    terminate: Bool[Array, ""]
    result: optx.RESULTS
    value: Float[Array, ""]
    evaluated: Bool[Array, ""]


class Endpoints(NamedTuple):
    """Every start's final iterate (host arrays), whether its solver ran out of steps or
    stopped on its own tolerance, and the hard training loss there."""

    y: dict[str, np.ndarray]
    ran_out: np.ndarray
    converged: np.ndarray
    values: np.ndarray


def _init(objective: Objective, solver: optx.AbstractMinimiser, y: PyTree, args: tuple) -> Any:
    f_struct, aux_struct = eqx.filter_eval_shape(objective, y, args)
    return solver.init(objective, y, args, {}, f_struct, aux_struct, frozenset())


def _terminate(objective, solver, y, args, state) -> tuple[Bool[Array, ""], optx.RESULTS]:
    """The stopping rule of `optx.minimise`: the solver's own, and a non-finite iterate stops
    the solve as `nonfinite`."""
    terminate, result = solver.terminate(objective, y, args, {}, state, frozenset())
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(y)]))
    return terminate, optx.RESULTS.where(finite, result, optx.RESULTS.nonfinite)


def _running(carry: _Carry) -> Bool[Array, ""]:
    return jnp.invert(carry.terminate) & (carry.result == optx.RESULTS.successful)


# optax's Adam raises a float to its int32 step count, which strict promotion refuses: the solver
# runs under standard promotion, the objective under the caller's own (`Objective.promotion`).


@eqx.filter_jit
def _begin(objective, solver, y0, prepared, grid):
    """Every start's initial `_Carry`: the solver's `init` and `terminate` at y0."""

    def one(y0):
        # Each start is its own anchor (`Objective.anchor`): the pull is toward where it began.
        args = (prepared, grid, y0["p"])
        with jax.numpy_dtype_promotion("standard"):
            state = _init(objective, solver, y0, args)
            terminate, result = _terminate(objective, solver, y0, args, state)
        f_struct = eqx.filter_eval_shape(objective, y0, args)[0]
        value = jnp.full((), jnp.nan, f_struct.dtype)
        dynamic = eqx.filter(state, eqx.is_array)
        return _Carry(y0, jnp.array(0), dynamic, terminate, result, value, jnp.array(False))

    return jax.lax.map(one, y0)


@eqx.filter_jit
def _advance(objective, solver, carry, anchors, prepared, grid, max_steps, chunk):
    """Every start moved on by at most `chunk` steps (`lax.map`, one start after the other, not
    `vmap`: the loss's segment sums and its nearest-cell search are per design, and batched they
    run 10-15x slower than three designs in turn). Returns the new carry, the steps each start
    took, each step's aux (loss, penalty), (starts, chunk) with NaN past the steps taken, and
    whether each start is done; a start that is done has its hard training loss in the carry."""

    def one(carry, anchor):
        args = (prepared, grid, anchor)
        with jax.numpy_dtype_promotion("standard"):
            # The state's static part, as `init` builds it (only traced: nothing of it runs).
            static = eqx.filter(_init(objective, solver, carry.y, args), eqx.is_array, inverse=True)
            aux_struct = eqx.filter_eval_shape(objective, carry.y, args)[1]
            record = jax.tree.map(
                lambda s: jnp.full((chunk, *s.shape), jnp.nan, s.dtype), aux_struct
            )

            def going(loop):
                i, c, _ = loop
                return (i < chunk) & _running(c) & (c.steps < max_steps)

            def step(loop):
                i, c, record = loop
                state = eqx.combine(static, c.state)
                y, state, aux = solver.step(objective, c.y, args, {}, state, frozenset())
                # As in `optx.minimise`: the new state judged with the iterate it stepped from.
                terminate, result = _terminate(objective, solver, c.y, args, state)
                record = jax.tree.map(lambda r, a: r.at[i].set(a), record, aux)
                state = eqx.filter(state, eqx.is_array)
                c = c._replace(
                    y=y, steps=c.steps + 1, state=state, terminate=terminate, result=result
                )
                return i + 1, c, record

            taken, carry, record = jax.lax.while_loop(going, step, (jnp.array(0), carry, record))
        done = jnp.invert(_running(carry)) | (carry.steps >= max_steps)
        value = jax.lax.cond(
            done & jnp.invert(carry.evaluated),
            lambda: prepared(objective.basis(carry.y, grid)).astype(carry.value.dtype),
            lambda: carry.value,
        )
        return carry._replace(value=value, evaluated=done), taken, record, done

    return jax.lax.map(lambda c: one(*c), (carry, anchors))


def solve(
    objective: Objective,
    solver: optx.AbstractMinimiser,
    y0: PyTree[Float[Array, "starts k 3"]],
    prepared: AbstractPrepared,
    grid: SphereGrid,
    max_steps: int,
    recorders: Sequence[Callable[[float, float], None]],
    *,
    chunk: int = CHUNK_STEPS,
) -> Endpoints:
    """Minimise `objective` from every start in `y0` ({"p": (starts, k, 3)}, and "q"), each
    anchored at its own "p", with `solver` for at most `max_steps` steps, as `optx.minimise`
    would; `recorders[i](loss, penalty)` is called after each of start i's steps, a chunk of
    at most `chunk` steps at a time."""
    carry = _begin(objective, solver, y0, prepared, grid)
    limit = jnp.asarray(max_steps)
    while True:
        carry, taken, record, done = _advance(
            objective, solver, carry, y0["p"], prepared, grid, limit, chunk
        )
        taken, (losses, penalties), done = jax.device_get((taken, record, done))
        for i, recorder in enumerate(recorders):
            for j in range(int(taken[i])):
                recorder(float(losses[i, j]), float(penalties[i, j]))
        if np.all(done):
            break
    y, terminate, successful, values = jax.device_get(
        (carry.y, carry.terminate, carry.result == optx.RESULTS.successful, carry.value)
    )
    # What `optx.minimise` reports as nonlinear_max_steps_reached and as successful.
    ran_out = successful & ~terminate
    return Endpoints(y, ran_out, successful & terminate, values)
