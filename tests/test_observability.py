"""Which patches a camera can photograph (issue 15): the ideal view sets against an independent
quadrature, the design file's camera range, the printed probe's rays, and the optimizer's
observability constraint."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from probeopt.design import (
    CAMERA_ELEVATION_DEG,
    MAX_VIEW_DEG,
    OBSERVABLE_MIN_SR,
    ProbeDesign,
    design_from_json,
    design_to_json,
    observability_report,
    observability_summary,
    observable_solid_angles,
    preset,
)
from probeopt.model import cell_basis
from probeopt.optimize._objective import Constraints
from probeopt.optimize._select import check_design
from probeopt.sphere import fibonacci_grid

TOL_OBSERVABILITY = {
    # |V_i| on the 2^15-node Fibonacci grid against a 2000 × 4000 lat-long midpoint sum: a
    # boundary-cell error of O(spacing · perimeter), ~1e-3 sr.
    "view_sr": 4e-3,
    # The printed probe sees its cell and at most the margin beyond (rays through the shell).
    "printed_minus_ideal_sr": 0.05,
}


def _latlong_views(design: ProbeDesign, camera, rows: int = 2000) -> np.ndarray:
    """|V_i| by a midpoint sum on an equal-angle lat-long grid: nothing shared with the
    Fibonacci grid of `observable_solid_angles`."""
    el = (np.arange(rows) + 0.5) / rows * np.pi - np.pi / 2
    az = (np.arange(2 * rows) + 0.5) / (2 * rows) * 2 * np.pi
    el, az = np.meshgrid(el, az, indexing="ij")
    w = (np.pi / rows) ** 2 * np.cos(el)
    omega = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], -1)
    omega, w, el = omega.reshape(-1, 3), w.reshape(-1), el.reshape(-1)
    d, n = np.asarray(design.directions), np.asarray(design.normals)
    owner = np.argmax(omega @ d.T, axis=1)
    lo, hi = np.radians(camera)
    seen = (el >= lo) & (el <= hi)
    seen &= np.einsum("nx,nx->n", omega, n[owner]) >= math.cos(math.radians(MAX_VIEW_DEG))
    return np.bincount(owner[seen], weights=w[seen], minlength=d.shape[0])


@pytest.mark.parametrize("name", ["6d", "14d", "14d-indoor"])
@pytest.mark.parametrize("camera", [CAMERA_ELEVATION_DEG, (-20.0, 60.0)])
def test_view_sets_match_an_independent_quadrature(name, camera):
    design = preset(name)
    got = observable_solid_angles(design.directions, design.normals, camera)
    np.testing.assert_allclose(
        got, _latlong_views(design, camera), atol=TOL_OBSERVABILITY["view_sr"]
    )


def test_six_cells_closed_form():
    # The octahedral 6d: the top cell is wholly within 65° of its normal and above 15°
    # (its corners sit at 54.7° from +z, elevation 35.3°), the bottom one wholly below.
    design = preset("6d")
    views = observable_solid_angles(design.directions, design.normals)
    top = int(np.argmax(np.asarray(design.directions)[:, 2]))
    bottom = int(np.argmin(np.asarray(design.directions)[:, 2]))
    assert views[top] == pytest.approx(4 * math.pi / 6, abs=TOL_OBSERVABILITY["view_sr"])
    assert views[bottom] == 0.0
    report = observability_report(design.directions, design.normals)
    assert report["unobservable"] == [bottom]
    assert report["camera_elevation_deg"] == list(CAMERA_ELEVATION_DEG)
    assert f"1 of 6 patches ({bottom})" in observability_summary(report)


def test_14d_patches_below_the_board_are_reported():
    design = preset("14d")
    report = observability_report(design.directions, design.normals)
    below = np.flatnonzero(np.asarray(design.directions)[:, 2] < 0)
    # Every unobservable patch looks below the board; cameras at 15°+ see none of 9–13.
    assert set(report["unobservable"]) <= set(below.tolist())
    assert len(report["unobservable"]) >= 5
    # A stand and a camera range reaching below the horizon make every patch observable.
    low = observability_report(design.directions, design.normals, (-90.0, 90.0))
    assert low["unobservable"] == []


def test_design_file_keeps_the_camera_range():
    design = ProbeDesign(preset("14d").directions, camera_elevation_deg=(-10.0, 70.0))
    obj = design_to_json(design)
    assert obj["camera_elevation_deg"] == [-10.0, 70.0]
    assert design_from_json(obj).camera_elevation_deg == (-10.0, 70.0)
    del obj["camera_elevation_deg"]
    assert design_from_json(obj).camera_elevation_deg == CAMERA_ELEVATION_DEG
    for bad in ([10.0], [50.0, 20.0], [-100.0, 10.0], "15", [True, 90]):
        with pytest.raises(ValueError, match="camera_elevation_deg"):
            design_from_json({**obj, "camera_elevation_deg": bad})


def test_constraint_penalises_unobservable_cells_and_descends():
    grid = fibonacci_grid(4096)
    spacing = math.sqrt(4 * math.pi / grid.size)
    required = Constraints(0.2 * 4 * math.pi / 6, math.radians(80.0), spacing, (15.0, 90.0))
    free = Constraints(0.2 * 4 * math.pi / 6, math.radians(80.0), spacing)
    tau = 1.5 * spacing

    def term(d):
        return required.unobserved(cell_basis(d, None, grid, tau), grid)

    six = jnp.asarray(preset("6d").directions)
    assert float(term(six)) > 0.0
    assert float(free.unobserved(cell_basis(six, None, grid, tau), grid)) == 0.0
    # Descent on the term alone (steps of 0.02 rad for the fastest generator) lifts the bottom
    # cell's top into the camera range.
    d = six
    step = jax.jit(jax.grad(term))
    for _ in range(150):
        g = step(d)
        d = d - 0.02 * g / jnp.max(jnp.linalg.norm(g, axis=1))
        d = d / jnp.linalg.norm(d, axis=1, keepdims=True)
    assert float(term(d)) < 0.01 * float(term(six))
    status, n = check_design(np.asarray(d, np.float64), None, required)
    views = observable_solid_angles(np.asarray(d), n)
    assert status == "successful" and np.all(views >= OBSERVABLE_MIN_SR), views
    assert check_design(np.asarray(six, np.float64), None, required)[0] == "constraint_violated"
    assert check_design(np.asarray(six, np.float64), None, free)[0] == "successful"


def test_printed_probe_sees_what_the_ideal_one_sees():
    from probeopt.fabricate import build_export

    result = build_export(preset("6d"), response=False)
    report = result.export.tables["observability"]
    ideal = observability_report(preset("6d").directions, preset("6d").normals)
    assert report["unobservable"] == ideal["unobservable"]
    for cell in report["cells"]:
        excess = cell["view_solid_angle_sr"] - cell["ideal_view_solid_angle_sr"]
        assert (
            -TOL_OBSERVABILITY["view_sr"] <= excess <= TOL_OBSERVABILITY["printed_minus_ideal_sr"]
        )
