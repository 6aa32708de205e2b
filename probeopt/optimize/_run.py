"""The checked arguments of a `design` run, and what follows from them alone (`Run`)."""

import math
import operator
from typing import Any, NamedTuple

import optimistix as optx

from ..design import check_camera_elevation
from ..lighting import AbstractPrior, HDRIPrior
from ..model import AbstractLoss, ShadingLoss, default_temperature
from ..sphere import SphereGrid, fibonacci_grid
from ._defaults import (
    DEFAULT_GRID_SIZE,
    default_anchor,
    default_folds,
    default_n_train,
    default_reconstruction,
    default_solver,
)
from ._objective import Constraints


def _int(name: str, value: Any, minimum: int) -> int:
    try:
        as_int = operator.index(value)
    except TypeError:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}") from None
    if as_int < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return as_int


class Run(NamedTuple):
    """The checked arguments of a run, and what follows from them alone."""

    k: int
    loss: AbstractLoss
    solver: optx.AbstractMinimiser
    default_solver: bool
    n_train: int
    n_val: int
    n_test: int
    grid: SphereGrid
    starts: int
    presets: bool
    min_solid_angle_sr: float
    max_angle_to_normal_deg: float
    optimize_normals: bool
    steps: int
    temperature: float
    constraints: Constraints
    folds: int
    has_test: bool
    camera_elevation_deg: tuple[float, float]
    observable: bool
    #: Every split is scored padded to this many environments: one compiled program per loss.
    batch: int
    anchor: float


def checked(
    prior, k, loss, solver, n_train, n_val, n_test, grid, starts, presets,
    min_solid_angle_sr, max_angle_to_normal_deg, optimize_normals, steps, folds,
    camera_elevation_deg, observable, anchor,
) -> Run:  # fmt: skip
    if not isinstance(prior, AbstractPrior):
        raise ValueError(f"`prior` must be an AbstractPrior, got {type(prior).__name__}")
    k = _int("k", k, 4)
    loss = ShadingLoss(reconstruction=default_reconstruction(prior)) if loss is None else loss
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
    n_train = _int("n_train", default_n_train(prior) if n_train is None else n_train, 1)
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
    camera_elevation_deg = check_camera_elevation(camera_elevation_deg)
    if not isinstance(observable, bool):
        raise ValueError(f"`observable` must be True or False, got {observable!r}")
    if folds is None:
        folds = default_folds(prior)
    elif not isinstance(prior, HDRIPrior) and folds != 0:
        raise ValueError(f"`folds` needs an HDRIPrior (folds of its files), got folds={folds!r}")
    elif folds != 0:
        n_files = len(prior.train_files)
        if isinstance(folds, bool) or not isinstance(folds, int) or not 2 <= folds <= n_files:
            raise ValueError(
                f"`folds` must be 0 or an integer in [2, {n_files}] (the prior's training "
                f"files), got {folds!r}"
            )
    anchor = default_anchor(prior) if anchor is None else anchor
    if (
        isinstance(anchor, bool)
        or not isinstance(anchor, int | float)
        or not math.isfinite(anchor)
        or anchor < 0
    ):
        raise ValueError(f"`anchor` must be a finite number >= 0, got {anchor!r}")
    has_test = not isinstance(prior, HDRIPrior) or prior.has_test_files
    spacing = math.sqrt(4 * math.pi / grid.size)
    constraints = Constraints(
        float(min_solid_angle_sr),
        math.radians(max_angle_to_normal_deg),
        spacing,
        camera_elevation_deg if observable else None,
    )
    return Run(
        k, loss, solver, default, n_train, n_val, n_test, grid, starts, presets,
        float(min_solid_angle_sr), float(max_angle_to_normal_deg), optimize_normals, steps,
        default_temperature(grid.size), constraints, folds, has_test, camera_elevation_deg,
        observable, max(n_train, n_val, n_test if has_test else 0), float(anchor),
    )  # fmt: skip
