"""Choosing the design a run returns: the exact checks of every start's final iterate, its loss
on held-out validation environments, and the guard that keeps the best preset when no
optimised start beats it there."""

import math
from typing import NamedTuple

import numpy as np

from ..design import OBSERVABLE_MIN_SR, ProbeDesign, observable_solid_angles
from ..model import AbstractPrepared, score_design
from ..sphere import SphereGrid
from ._objective import Constraints
from ._outcome import USABLE

# A closed-form check may exceed the penalised limits by this much (grid resolution).
_ANGLE_TOLERANCE_DEG = 0.5
_SOLID_ANGLE_TOLERANCE = 0.02


def check_design(
    d: np.ndarray, n_opt: np.ndarray | None, constraints: Constraints
) -> tuple[str, np.ndarray | None]:
    """The exact (closed-form) design of an iterate: (status, normals). With a required camera
    range, every patch must also be observable from it (`observable_solid_angles`)."""
    from ..partition import (
        cell_solid_angles,
        max_angle_to_normal,
        mean_directions,
        voronoi_topology,
    )

    if not np.all(np.isfinite(d)):
        return "nonfinite", None
    try:
        topology = voronoi_topology(d)
    except ValueError:
        return "invalid_partition", None
    n = n_opt if n_opt is not None else np.asarray(mean_directions(d, topology), np.float64)
    if not np.all(np.isfinite(n)):
        return "nonfinite", None
    omega = np.asarray(cell_solid_angles(d, topology))
    angle = np.degrees(np.asarray(max_angle_to_normal(d, n, topology)))
    feasible = np.all(
        omega >= constraints.min_solid_angle_sr * (1 - _SOLID_ANGLE_TOLERANCE)
    ) and np.all(angle <= math.degrees(constraints.max_angle_rad) + _ANGLE_TOLERANCE_DEG)
    if feasible and constraints.camera_elevation_deg is not None:
        views = observable_solid_angles(d, n, constraints.camera_elevation_deg)
        feasible = bool(np.all(views >= OBSERVABLE_MIN_SR))
    return ("successful" if feasible else "constraint_violated"), n


def _hard_loss(prepared, directions, normals, grid, temperature):
    design = ProbeDesign(directions, normals)
    # The metrics' program, not the value's: validation and the winner's metrics compile once.
    metrics = score_design(prepared, design, grid, temperature=temperature, output="metrics")
    return metrics[prepared.metric]


class Candidate(NamedTuple):
    """One design a run may return: a start's final iterate, or a preset start itself."""

    name: str
    status: str
    directions: np.ndarray
    normals: np.ndarray | None
    train_loss: float
    val_loss: float
    index: int  # the start it came from


def evaluate_candidates(
    names: list[str],
    directions: np.ndarray,
    normals: np.ndarray | None,
    train_losses: np.ndarray,
    statuses: list[str],
    validation: AbstractPrepared,
    grid: SphereGrid,
    temperature: float,
    constraints: Constraints,
) -> list[Candidate]:
    """Check every start's iterate exactly and score the usable ones on `validation` (the hard
    loss with the closed-form normals the returned design will have); `statuses` holds the
    solver's verdict per start ("successful", "max_steps_reached" or "nonfinite")."""
    out = []
    for i, name in enumerate(names):
        status, n = "nonfinite", None
        if statuses[i] != "nonfinite" and np.isfinite(train_losses[i]):
            status, n = check_design(
                directions[i], None if normals is None else normals[i], constraints
            )
            if status == "successful":
                status = statuses[i]
        val = math.inf
        if status in USABLE:
            val = float(_hard_loss(validation, directions[i], n, grid, temperature))
        out.append(Candidate(name, status, directions[i], n, float(train_losses[i]), val, i))
    return out


def evaluate_presets(
    starts: list[tuple[str, np.ndarray, bool]],
    validation: AbstractPrepared,
    grid: SphereGrid,
    temperature: float,
    constraints: Constraints,
) -> list[Candidate]:
    """The preset starts unchanged (closed-form mean-direction normals), scored on
    `validation`; those that fail the constraints are left out."""
    out = []
    for i, (name, d, is_preset) in enumerate(starts):
        if not is_preset:
            continue
        status, n = check_design(d, None, constraints)
        if status != "successful":
            continue
        val = float(_hard_loss(validation, d, n, grid, temperature))
        out.append(Candidate(name, "preset_kept", d, n, math.nan, val, i))
    return out


def select(candidates: list[Candidate], presets: list[Candidate]) -> Candidate | None:
    """The usable candidate with the lowest validation loss (ties to the earlier start); the
    best unchanged preset instead when it is at least as good on validation. None when no
    candidate is usable."""
    usable = [c for c in candidates if c.status in USABLE and math.isfinite(c.val_loss)]
    best = min(usable, key=lambda c: c.val_loss, default=None)
    fallback = min(presets, key=lambda c: c.val_loss, default=None)
    if fallback is not None and (best is None or fallback.val_loss <= best.val_loss):
        return fallback
    return best
