"""The optimiser's defaults: the training grid, the solver and how many environments a prior
trains on. The command line and the experiments read them from here."""

import math

import optax
import optimistix as optx

from ..lighting import AbstractPrior, HDRIPrior, IndoorPrior, SunPathPrior
from ..model import AbstractReconstruction, PiecewiseConstant, PriorLinear, SunAware

#: The default training grid: 2^14 Fibonacci nodes (1.6° spacing).
DEFAULT_GRID_SIZE = 2**14
#: Training environments: procedural rooms vary far more than one site's sun path. With 256
#: rooms a k = 14 design fitted them (training error 9.6 %) but gained only 0.4 points held out
#: over 14d-indoor; with 1024 it gained 0.8 points (experiments/design_tables.py).
DEFAULT_TRAIN = 256
INDOOR_TRAIN = 1024
#: Validation environments, drawn from the training stream with their own key: they choose the
#: winning start and guard the best unchanged preset.
DEFAULT_VAL = 128
#: Held-out environments behind a `Solution`'s test metrics.
DEFAULT_TEST = 256
#: Optimiser steps per start.
DEFAULT_STEPS = 200


def default_n_train(prior: AbstractPrior) -> int:
    """The number of training environments `design` draws from `prior` unless told:
    `INDOOR_TRAIN` (1024) for the `IndoorPrior`, `DEFAULT_TRAIN` (256) for every other prior."""
    # A policy of the optimiser's, not a property of the lighting: it is tuned on how well
    # designs generalise, so it lives here rather than as a field every prior must carry.
    return INDOOR_TRAIN if isinstance(prior, IndoorPrior) else DEFAULT_TRAIN


#: Folds of an HDRI prior's training files that choose the winner and guard the presets: each
#: start is solved once per fold (on the other folds' files) and once on every training file,
#: so a run costs (folds + 1) solves. Three folds keep the cost at 4 solves while every fold
#: still holds out a third of the files.
DEFAULT_FOLDS = 3


def default_folds(prior: AbstractPrior) -> int:
    """The file folds `design` validates on unless told: for an `HDRIPrior` with at least two
    training files, min(`DEFAULT_FOLDS`, its training files); else 0 (validation on new draws
    of the training stream: the other priors have no files to hold out)."""
    if isinstance(prior, HDRIPrior) and len(prior.train_files) >= 2:
        return min(DEFAULT_FOLDS, len(prior.train_files))
    return 0


#: The pull of a design toward its start (`design`'s `anchor`, λ in loss units per squared mean
#: cell spacing; `anchor_term`): none for the indoor and sun-path priors, whose validation
#: draws come from the distribution the design trains on.
DEFAULT_ANCHOR = 0.0
#: λ for an `HDRIPrior`, whose held-out files are new maps rather than new draws: also none.
#: On the 3 file folds of the 12 training maps of experiments/hdri_real.py (k = 14, 100 steps;
#: experiments/hdri_anchor.py) the cross-validated loss of the chosen design rose with λ:
#: 13.96 % at 0, 14.24 % at 0.03, 15.44 % at 0.1, 16.04 % at 0.3 (the best unchanged preset,
#: 14d-indoor, 16.15 %): the pull holds the winning start back more than it saves. At k = 110:
#: 6.15 % at 0, 6.14 % at 0.1 (a tie), 6.26 % at 0.3 (110d unchanged: 6.48 %).
HDRI_ANCHOR = 0.0


def default_anchor(prior: AbstractPrior) -> float:
    """The `anchor` λ `design` uses unless told: `HDRI_ANCHOR` for an `HDRIPrior`,
    `DEFAULT_ANCHOR` (0, no pull) for every other prior."""
    return HDRI_ANCHOR if isinstance(prior, HDRIPrior) else DEFAULT_ANCHOR


def default_solver(k: int, steps: int) -> optx.OptaxMinimiser:
    """Adam over `steps` with a cosine-decayed step of 0.03 mean cell spacings √(4π/k) (rad)
    down to 5 % of it. The hard objective is piecewise constant on the grid, so solvers that
    line-search on its value (BFGS) stall; Adam uses only the (straight-through) gradient.
    The tolerances are 0: the schedule runs to the end, which counts as success."""
    lr = 0.03 * math.sqrt(4 * math.pi / k)
    schedule = optax.cosine_decay_schedule(lr, steps, alpha=0.05)
    return optx.OptaxMinimiser(optax.adam(schedule), rtol=0.0, atol=0.0)


def default_reconstruction(prior: AbstractPrior) -> AbstractReconstruction:
    """The reconstruction a design is made and scored for unless told: for a `SunPathPrior`,
    `SunAware(PriorLinear())`, the sun as a light from the SPA and the prior's estimate of the
    sky, which won on held-out skies (Zürich 21 June, 14d: 0.78 % shading error, against 1.80 %
    for `SunAware()` and 41 % for `PiecewiseConstant()`; experiments/reconstructions.py); the
    paper's `PiecewiseConstant()` for every other prior."""
    if isinstance(prior, SunPathPrior):
        return SunAware(PriorLinear())
    return PiecewiseConstant()


#: The grid the prior estimate of a finished design is fitted on (`estimator_grid`): 2^12
#: Fibonacci nodes (3.2° spacing), 4× coarser than the training grid. The estimate needs second
#: moments of k ≤ 110 coefficients, not a design's fine cell boundaries; at 2^12 a 14-cell fit on
#: 256 samples takes ~10 s for a sun-path prior and ~80 s for the indoor rooms on 2 cores.
ESTIMATOR_GRID_SIZE = 2**12
#: Prior samples the estimate of a finished design is fitted on (`probeopt reconstruct`, the
#: main job's export): `DEFAULT_TRAIN`, for every prior (1024 rooms would take 5 minutes).
ESTIMATOR_TRAIN = DEFAULT_TRAIN


def estimator_grid():
    """`fibonacci_grid(ESTIMATOR_GRID_SIZE)`."""
    from ..sphere import fibonacci_grid

    return fibonacci_grid(ESTIMATOR_GRID_SIZE)
