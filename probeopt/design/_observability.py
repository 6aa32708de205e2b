"""Which patches a camera can see: the camera elevation range a design is photographed from.

A patch is photographed through the same opening through which it sees its cell: by
reciprocity, a distant camera in direction ω (from the probe centre) sees patch i only when ω
lies in its cell P_i, and `capture` refuses views more than `MAX_VIEW_DEG` from the patch
normal (foreshortened disks). Cameras stand above the board, so a design declares the range of
camera elevations it will be photographed from (`CAMERA_ELEVATION_DEG`, 15° and more above the
board plane by default; lower bounds below 0° need a stand that raises the probe above the
camera). Patch i is observable when the views

    V_i = {ω ∈ P_i : elevation(ω) ∈ [lo, hi], n_i·ω ≥ cos MAX_VIEW_DEG}

span at least `OBSERVABLE_MIN_SR` (about a cone of 3.2° radius, room to place the camera).

The ideal probe's |V_i| is measured here on a fine Fibonacci grid; the printed probe's, by
casting rays through its shell, by `probeopt.fabricate` (its export reports both).
"""

import math
from collections.abc import Sequence

import numpy as np
from jaxtyping import ArrayLike, Float

#: Camera elevations (degrees above the board plane, seen from the probe centre) a design is
#: photographed from unless it says otherwise: 15° and more, a handheld phone above a table.
CAMERA_ELEVATION_DEG = (15.0, 90.0)
#: The largest angle between a patch normal and the view direction that capture accepts, degrees.
MAX_VIEW_DEG = 65.0
#: The smallest view set |V_i| that makes a patch observable, sr (a cone of ~3.2° radius).
OBSERVABLE_MIN_SR = 0.01
#: Nodes of the Fibonacci grid that `observable_solid_angles` integrates on (3.2e-4 sr each).
OBSERVABILITY_GRID_SIZE = 2**15


def check_camera_elevation(value: Sequence[float]) -> tuple[float, float]:
    """(lo, hi) in degrees with −90 ≤ lo < hi ≤ 90; `ValueError` naming `camera_elevation_deg`."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"`camera_elevation_deg` must be a pair (lo, hi) of degrees, got {value!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and -90.0 <= lo < hi <= 90.0):
        raise ValueError(
            f"`camera_elevation_deg` must satisfy -90 <= lo < hi <= 90 degrees, got {value!r}"
        )
    return lo, hi


def view_mask(
    directions: Float[np.ndarray, "n 3"], camera_elevation_deg: Sequence[float]
) -> np.ndarray:
    """Whether each unit direction (ENU) lies in the camera elevation range, (n,) bool."""
    lo, hi = check_camera_elevation(camera_elevation_deg)
    z = np.asarray(directions)[:, 2]
    return (z >= math.sin(math.radians(lo))) & (z <= math.sin(math.radians(hi)))


def observable_solid_angles(
    directions: Float[ArrayLike, "k 3"],
    normals: Float[ArrayLike, "k 3"],
    camera_elevation_deg: Sequence[float] = CAMERA_ELEVATION_DEG,
    *,
    max_view_deg: float = MAX_VIEW_DEG,
    grid_size: int = OBSERVABILITY_GRID_SIZE,
) -> Float[np.ndarray, " k"]:
    """|V_i| in sr for the ideal probe: the solid angle of the camera directions from which
    patch i is seen through its cell, within the elevation range and `max_view_deg` of its
    normal (see the module docstring). Integrated on a `grid_size`-node Fibonacci grid."""
    from ..sphere import fibonacci_grid

    d = np.asarray(directions, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    grid = fibonacci_grid(grid_size)
    omega = np.asarray(grid.directions, dtype=np.float64)
    weight = 4.0 * math.pi / grid_size
    owner = np.argmax(omega @ d.T, axis=1)
    seen = view_mask(omega, camera_elevation_deg)
    seen &= np.einsum("nx,nx->n", omega, n[owner]) >= math.cos(math.radians(max_view_deg))
    return weight * np.bincount(owner[seen], minlength=d.shape[0]).astype(np.float64)


def observability_report(
    directions: Float[ArrayLike, "k 3"],
    normals: Float[ArrayLike, "k 3"],
    camera_elevation_deg: Sequence[float] = CAMERA_ELEVATION_DEG,
    *,
    view_solid_angles_sr: Float[ArrayLike, " k"] | None = None,
) -> dict:
    """The JSON report of which patches the camera range sees: `camera_elevation_deg`,
    `max_view_deg`, `min_view_sr`, per cell `view_solid_angle_sr` and `observable`, and the
    `unobservable` cells. `view_solid_angles_sr` defaults to the ideal probe's
    (`observable_solid_angles`); the export passes the printed probe's."""
    lo, hi = check_camera_elevation(camera_elevation_deg)
    if view_solid_angles_sr is None:
        view_solid_angles_sr = observable_solid_angles(directions, normals, (lo, hi))
    views = np.asarray(view_solid_angles_sr, dtype=np.float64)
    ok = views >= OBSERVABLE_MIN_SR
    return {
        "camera_elevation_deg": [lo, hi],
        "max_view_deg": MAX_VIEW_DEG,
        "min_view_sr": OBSERVABLE_MIN_SR,
        "cells": [
            {"cell": i, "view_solid_angle_sr": float(v), "observable": bool(o)}
            for i, (v, o) in enumerate(zip(views, ok, strict=True))
        ],
        "unobservable": [int(i) for i in np.flatnonzero(~ok)],
    }


def observability_summary(report: dict) -> str:
    """One line for a person: which patches the camera range of `observability_report` misses
    and what follows from it."""
    lo, hi = report["camera_elevation_deg"]
    k, missed = len(report["cells"]), report["unobservable"]
    cameras = f"cameras {lo:g}° to {hi:g}° above the board"
    if not missed:
        return f"all {k} patches can be photographed from {cameras}"
    return (
        f"{len(missed)} of {k} patches ({', '.join(map(str, missed))}) cannot be photographed "
        f"from {cameras}: capture estimates them from the prior and flags them; design with "
        "--observable (or a stand and a lower --camera-elevation) to see every patch"
    )
