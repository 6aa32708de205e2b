"""probeopt.optimize: design a probe's partition for a lighting prior (`design`), with the
outcome and metrics in a `Solution`."""

from ._compare import METRICS as METRICS
from ._compare import N_HELD_OUT as N_HELD_OUT
from ._compare import SH_BASELINES as SH_BASELINES
from ._compare import compare_designs as compare_designs
from ._compare import paired_difference as paired_difference
from ._compare import table_markdown as table_markdown
from ._defaults import DEFAULT_ANCHOR as DEFAULT_ANCHOR
from ._defaults import DEFAULT_FOLDS as DEFAULT_FOLDS
from ._defaults import DEFAULT_GRID_SIZE as DEFAULT_GRID_SIZE
from ._defaults import DEFAULT_STEPS as DEFAULT_STEPS
from ._defaults import DEFAULT_TEST as DEFAULT_TEST
from ._defaults import DEFAULT_TRAIN as DEFAULT_TRAIN
from ._defaults import DEFAULT_VAL as DEFAULT_VAL
from ._defaults import ESTIMATOR_GRID_SIZE as ESTIMATOR_GRID_SIZE
from ._defaults import ESTIMATOR_TRAIN as ESTIMATOR_TRAIN
from ._defaults import HDRI_ANCHOR as HDRI_ANCHOR
from ._defaults import INDOOR_TRAIN as INDOOR_TRAIN
from ._defaults import default_anchor as default_anchor
from ._defaults import default_folds as default_folds
from ._defaults import default_n_train as default_n_train
from ._defaults import default_reconstruction as default_reconstruction
from ._defaults import default_solver as default_solver
from ._defaults import estimator_grid as estimator_grid
from ._design import design as design
from ._dispatch import synchronous_cpu_dispatch as synchronous_cpu_dispatch
from ._objective import PENALTY_WEIGHT as PENALTY_WEIGHT
from ._objective import Constraints as Constraints
from ._objective import anchor_term as anchor_term
from ._outcome import DesignError as DesignError
from ._outcome import Outcome as Outcome
from ._solution import Solution as Solution

synchronous_cpu_dispatch()  # before the first computation (`_dispatch.py`)
