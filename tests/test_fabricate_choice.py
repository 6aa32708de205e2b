"""The printed geometry chosen by the simulated response (`choose_geometry`, issue 15)."""

import dataclasses

import jax
import numpy as np
import pytest

from probeopt.design import ProbeDesign
from probeopt.fabricate import (
    TARGET_RATIO,
    EnvironmentSet,
    ProbeParameters,
    ShadingCheck,
    build_export,
    choose_geometry,
    shading_check,
)
from probeopt.sphere import fibonacci_grid

# A coarse response grid and few environments keep each search to seconds.
N_GRID = 1500
# A k = 40 design: cells of about 18° radius, which the automatic sizing (a 4.5° margin) makes
# leak 20 % of each patch's response from outside its cell.
K = 40
# No page (`page_albedo=None`): these tests are about the search, on environments whose ground the
# page would hide; the page's own cost is measured in tests/test_response.py.
SMALL = {"sphere_segments": 64, "circle_segments": 12, "page_albedo": None}


def _environments(kind: str, count: int = 6, seed: int = 0):
    """(sky (b, n), sun (b, 3), irradiance (b,)) on the grid, no sun: "windows" is a dim room
    with two bright 15° windows (contrast, where leakage costs most); "smooth" a sky with a
    gentle gradient, whose ideal error is so small that any leakage is many times it."""
    rng = np.random.default_rng(seed)
    w = np.asarray(fibonacci_grid(N_GRID).directions)
    sky, sun = [], []
    for _ in range(count):
        s = rng.normal(size=3)
        s[2] = abs(s[2])
        s /= np.linalg.norm(s)
        if kind == "windows":
            y = np.full(len(w), 0.2)
            for _ in range(2):
                c = rng.normal(size=3)
                y = y + 20.0 * (w @ (c / np.linalg.norm(c)) > np.cos(np.radians(15)))
        else:
            y = 1.0 + 0.5 * w[:, 2] + 0.3 * (w @ s)
        sky.append(y)
        sun.append(s)
    return np.array(sky), np.array(sun), np.zeros(count)


@pytest.fixture(scope="module")
def design():
    return ProbeDesign(fibonacci_grid(K).directions, name="fib40")


def _check(kind):
    """A `ShadingCheck` whose transport is drawn in NumPy (no compilation): 32 clamped cosines
    of random normals, half of them shadowed by a 40° cap about a random direction."""
    rng = np.random.default_rng(1)
    grid = fibonacci_grid(N_GRID)
    w = np.asarray(grid.directions)
    normals = rng.normal(size=(32, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    caps = rng.normal(size=(32, 3))
    caps /= np.linalg.norm(caps, axis=1, keepdims=True)
    shadowed = rng.random(32) < 0.5

    def transport(points):
        cos = np.maximum(normals @ points.T, 0.0)
        hidden = shadowed[:, None] & (caps @ points.T > np.cos(np.radians(40)))
        return np.where(hidden, 0.0, cos), cos

    sky, sun, irradiance = _environments(kind)
    t_sun, u_sun = transport(sun)
    env = EnvironmentSet(sky, sun, irradiance, t_sun.T, u_sun.T)
    t, u = transport(w)
    return ShadingCheck(w, np.asarray(grid.weights), t, u, {kind: env})


def test_check_matches_the_jax_transport():
    """`shading_check` (RandomOccluders) and a check built by hand agree on their common
    contract: transport (M, n) below the unshadowed cosines, which integrate to π."""
    check = shading_check(200, {"smooth": (np.ones((1, 200)), np.eye(3)[2:], np.ones(1))},
                          key=jax.random.key(0), transport=8)  # fmt: skip
    assert check.transport.shape == (8, 200) and np.all(check.transport <= check.unshadowed)
    # Σ_j w_j (n·ω_j)⁺ = π up to the 200-point quadrature (measured within 1 %).
    np.testing.assert_allclose(check.unshadowed @ check.weights, np.pi, rtol=0.02)


def test_choice_beats_the_automatic_sizing(design):
    """Measured: the automatic sizing (r 9 mm, a 0.78 mm) is 1.30x its ideal error on the
    windows; the search's smallest patch (r 3.6 mm, a 0.3 mm) leaks 7 % and is 1.08x, twice it
    1.20x, so the larger patch that meets the target is kept."""
    choice = choose_geometry(design, ProbeParameters(**SMALL), _check("windows"))
    start, chosen = choice.candidates[0], choice.candidates[choice.chosen]
    assert start["worst_ratio"] > TARGET_RATIO  # the automatic sizing misses the target
    assert choice.chosen != 0 and choice.target_met and choice.reason is None
    assert chosen["worst_ratio"] <= TARGET_RATIO < start["worst_ratio"]
    assert chosen["leakage"] < 0.75 * start["leakage"]
    assert chosen["patch_radius_mm"] == max(
        c["patch_radius_mm"] for c in choice.candidates[1:] if c["worst_ratio"] <= TARGET_RATIO
    )
    # The chosen probe is the one scored: its own leakage and sizes.
    assert choice.probe.parameters.patch_radius_mm == chosen["patch_radius_mm"]
    np.testing.assert_allclose(np.mean(choice.response.leakage), chosen["leakage"], rtol=1e-12)


def test_unreachable_target_is_reported(design):
    """On the smooth sky no printable patch in R = 30 mm gets within 1.25x (measured 2.96x at
    the best): the export warns, says why, and records it in tables.json `geometry`."""
    with pytest.warns(UserWarning, match="no printable geometry") as caught:
        result = build_export(
            design,
            parameters=ProbeParameters(**SMALL),
            check=_check("smooth"),
            calibration="white",
        )
    geometry = result.export.tables["geometry"]
    assert geometry["searched"] and geometry["target_met"] is False
    chosen = geometry["candidates"][geometry["chosen"]]
    assert chosen["worst_ratio"] > TARGET_RATIO
    assert all(c["worst_ratio"] > TARGET_RATIO for c in geometry["candidates"] if c["built"])
    assert geometry["reason"] in str(caught[0].message)
    assert "camera_pixels" in geometry["reason"] and "leak" not in geometry["reason"][:10]
    assert result.probe.parameters.patch_radius_mm == chosen["patch_radius_mm"]
    assert result.export.tables["parameters"]["patch_radius_mm"] == chosen["patch_radius_mm"]


def test_camera_bounds_the_patch(design):
    """A coarse camera (100 px across a 60 mm probe) needs a patch of 3 px = 1.8 mm: every
    candidate it allows has at least 3 px, and a kernel that cannot hold it is not built."""
    choice = choose_geometry(
        design, ProbeParameters(camera_pixels=100.0, **SMALL), _check("windows")
    )
    assert len(choice.candidates) > 1
    for c in choice.candidates[1:]:
        assert c["patch_radius_mm"] >= 3 * 60 / 100 - 1e-12
        assert not c["built"] or c["patch_pixels"] >= 3 - 1e-9


def test_check_errors_of_known_responses(design):
    """A probe that sees exactly its cells (M = B, Q = I) reads the ideal error; one that sees
    twice as much (M = 2B) is off until Q = I / 2 undoes it, exactly."""
    from probeopt.fabricate import Response
    from probeopt.fabricate._cells import design_cells

    cells = design_cells(design)
    check = _check("windows")
    owner = np.argmax(check.directions @ cells.directions.T, axis=1)
    cos = np.maximum(check.directions @ cells.normals.T, 0.0).T  # (k, n)
    ideal = check.weights * cos * (owner[None, :] == np.arange(K)[:, None])

    def response(matrix, q):
        zeros = np.zeros(K)
        return Response(matrix, ideal, check.directions, check.weights, zeros, zeros, zeros,
                        q, cells.cosine_integrals, 0, 0.0)  # fmt: skip

    exact = check.errors(response(ideal, np.eye(K)), cells)["windows"]
    assert exact["printed"] == exact["calibrated"] == exact["ideal"] > 0
    doubled = check.errors(response(2 * ideal, np.eye(K) / 2), cells)["windows"]
    assert doubled["printed"] > 2 * doubled["ideal"]
    np.testing.assert_allclose(doubled["calibrated"], doubled["ideal"], rtol=1e-12)
    coarse = Response(ideal[:, :-1], ideal[:, :-1], check.directions[:-1], check.weights[:-1],
                      *([np.zeros(K)] * 3), np.eye(K), cells.cosine_integrals, 0, 0.0)  # fmt: skip
    with pytest.raises(ValueError, match="n_grid=1500"):
        check.errors(coarse, cells)


def test_no_search_when_the_sizing_meets_the_target():
    """14d's automatic sizing leaks 10 % and meets the target on the windows (measured 0.95x):
    nothing is searched. A `calibrate` hook is what the candidates are scored with and carry:
    with Q = I the calibrated error is the printed one."""
    from probeopt.design import preset

    d = preset("14d")
    choice = choose_geometry(d, ProbeParameters(**SMALL), _check("windows"))
    assert choice.candidates[0]["worst_ratio"] <= TARGET_RATIO
    assert len(choice.candidates) == 1 and choice.chosen == 0 and choice.target_met
    plain = choose_geometry(
        d,
        ProbeParameters(**SMALL),
        _check("windows"),
        calibrate=lambda r, cells: dataclasses.replace(r, calibration=np.eye(cells.k)),
    )
    errors = plain.candidates[0]["errors"]["windows"]
    assert (
        errors["calibrated"]
        == errors["printed"]
        != choice.candidates[0]["errors"]["windows"]["calibrated"]
    )
    np.testing.assert_array_equal(plain.response.calibration, np.eye(14))


def test_given_sizes_are_never_searched():
    """With r and a given, even a check does not move them: tables.json says they were kept."""
    from probeopt.design import preset

    sizes = ProbeParameters(kernel_radius_mm=9.0, patch_radius_mm=1.0, **SMALL)
    result = build_export(
        preset("6d"), parameters=sizes, check=_check("windows"), calibration="white"
    )
    geometry = result.export.tables["geometry"]
    assert not geometry["searched"] and geometry["target_met"] is None
    assert "given" in geometry["reason"]
    assert result.probe.parameters.patch_radius_mm == 1.0
