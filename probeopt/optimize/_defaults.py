"""The optimiser's defaults: the training grid and the solver."""

import math

import optax
import optimistix as optx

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
