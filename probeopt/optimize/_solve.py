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


def _init(
    objective: Objective, solver: optx.AbstractMinimiser, y: PyTree, args: tuple, structs: tuple
) -> Any:
    f_struct, aux_struct = structs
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


def _structs(objective, y0, prepared, grid) -> tuple[Any, Any]:
    """The objective's (value, aux) shapes for one start: traced once here (the loss is the
    costliest thing to trace), then handed to both compiled programs as static arguments."""
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), y0)
    with jax.numpy_dtype_promotion("standard"):
        return eqx.filter_eval_shape(objective, one, (prepared, grid, one["p"]))


@eqx.filter_jit
def _begin(objective, solver, y0, prepared, grid, structs):
    """Every start's initial `_Carry`: the solver's `init` and `terminate` at y0. `structs`:
    the objective's (value, aux) shapes (`_structs`), traced once for both programs."""

    def one(y0):
        # Each start is its own anchor (`Objective.anchor`): the pull is toward where it began.
        args = (prepared, grid, y0["p"])
        with jax.numpy_dtype_promotion("standard"):
            state = _init(objective, solver, y0, args, structs)
            terminate, result = _terminate(objective, solver, y0, args, state)
        value = jnp.full((), jnp.nan, structs[0].dtype)
        dynamic = eqx.filter(state, eqx.is_array)
        return _Carry(y0, jnp.array(0), dynamic, terminate, result, value, jnp.array(False))

    return jax.lax.map(one, y0)


def _aux_at_iterate(solver: optx.AbstractMinimiser) -> bool:
    """Whether `solver.step`'s aux is the objective's at the iterate it steps from (an
    `optx.OptaxMinimiser` evaluates the value and gradient there, and nowhere else): then one
    more step at the final iterate, its update thrown away, gives the hard training loss there
    from the loop's own program, and no second copy of the loss is compiled for it."""
    return isinstance(solver, optx.OptaxMinimiser)


def _finished(carry: _Carry, max_steps: Int[Array, ""]) -> Bool[Array, ""]:
    return jnp.invert(_running(carry)) | (carry.steps >= max_steps)


@eqx.filter_jit
def _advance(objective, solver, carry, anchors, prepared, grid, structs, max_steps, chunk):
    """Every start moved on by at most `chunk` steps (`lax.map`, one start after the other, not
    `vmap`: the loss's segment sums and its nearest-cell search are per design, and batched they
    run 10-15x slower than three designs in turn). Returns the new carry, the steps each start
    took, each step's aux (loss, penalty), (starts, chunk) with NaN past the steps taken, and
    whether each start is done; a start that is done has its hard training loss in the carry:
    the aux of one more step whose update is dropped (`_aux_at_iterate`), else one evaluation
    of the loss."""
    evaluate_in_loop = _aux_at_iterate(solver)

    def one(carry, anchor):
        args = (prepared, grid, anchor)
        with jax.numpy_dtype_promotion("standard"):
            # The state's static part, as `init` builds it (only traced: nothing of it runs).
            state = _init(objective, solver, carry.y, args, structs)
            static = eqx.filter(state, eqx.is_array, inverse=True)
            record = jax.tree.map(
                lambda s: jnp.full((chunk, *s.shape), jnp.nan, s.dtype), structs[1]
            )

            def going(loop):
                i, c, _ = loop
                finished = _finished(c, max_steps)
                more = (i < chunk) & jnp.invert(finished)
                if evaluate_in_loop:  # and the step that reads a finished start's final loss
                    more = more | (finished & jnp.invert(c.evaluated))
                return more

            def step(loop):
                i, c, record = loop
                state = eqx.combine(static, c.state)
                y, state, aux = solver.step(objective, c.y, args, {}, state, frozenset())
                # As in `optx.minimise`: the new state judged with the iterate it stepped from.
                terminate, result = _terminate(objective, solver, c.y, args, state)
                state = eqx.filter(state, eqx.is_array)
                # A finished start's step (`evaluate_in_loop` only) only reads the loss at its
                # final iterate: its update is dropped.
                final = _finished(c, max_steps)
                keep = lambda old, new: jnp.where(final, old, new)
                c = _Carry(
                    jax.tree.map(keep, c.y, y),
                    keep(c.steps, c.steps + 1),
                    jax.tree.map(keep, c.state, state),
                    keep(c.terminate, terminate),
                    optx.RESULTS.where(final, c.result, result),
                    jnp.where(final, aux[0].astype(c.value.dtype), c.value),
                    final,
                )
                at = jnp.where(final, chunk, i)  # out of range: dropped
                record = jax.tree.map(lambda r, a: r.at[at].set(a, mode="drop"), record, aux)
                return i + jnp.where(final, 0, 1), c, record

            taken, carry, record = jax.lax.while_loop(going, step, (jnp.array(0), carry, record))
        done = _finished(carry, max_steps)
        if evaluate_in_loop:
            return carry, taken, record, done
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
    structs = _structs(objective, y0, prepared, grid)
    carry = _begin(objective, solver, y0, prepared, grid, structs)
    limit = jnp.asarray(max_steps)
    while True:
        carry, taken, record, done = _advance(
            objective, solver, carry, y0["p"], prepared, grid, structs, limit, chunk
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
