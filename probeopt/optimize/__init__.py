"""probeopt.optimize: design a probe's partition for a lighting prior (`design`), with the
outcome and metrics in a `Solution`."""

from ._compare import EVAL_TRANSPORT as EVAL_TRANSPORT
from ._compare import METRICS as METRICS
from ._compare import compare_designs as compare_designs
from ._compare import evaluation_loss as evaluation_loss
from ._compare import paired_difference as paired_difference
from ._compare import shading_per_environment as shading_per_environment
from ._compare import table_markdown as table_markdown
from ._design import DEFAULT_GRID_SIZE as DEFAULT_GRID_SIZE
from ._design import default_solver as default_solver
from ._design import design as design
from ._objective import PENALTY_WEIGHT as PENALTY_WEIGHT
from ._objective import Constraints as Constraints
from ._outcome import DesignError as DesignError
from ._outcome import Outcome as Outcome
from ._solution import Solution as Solution
