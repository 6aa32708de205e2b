"""The simulated response: rays through the real meshes, margins, leakage, calibration."""

import dataclasses
import json
import math

import jax
import numpy as np
import pytest
import trimesh

from probeopt.design import preset
from probeopt.fabricate import (
    READ_FRACTION,
    RESPONSE_SCHEMA,
    calibration_matrix,
    export_probe,
    ray_intersector,
)
from probeopt.fabricate._cells import distance_outside_cell

TOL_RESP = {
    # Embree intersects in float32: a ray grazing a tunnel wall may go either way within
    # ~1e-5 mm × 60 mm; escaping directions may exceed the margin by that (radians, ~1e-4°).
    "margin_float32_deg": 0.01,
    # Q = A⁻¹ for M = A·B is an exact linear solve (the ridge term is 1e-10 of the trace).
    "calibration_inverse": 1e-6,
    # Two equal-area samplings of the same disk (256 sunflower points against 4000 uniform
    # random ones): the visible fraction differs by the random one's σ ≈ 0.5/√4000 ≈ 0.008.
    "direct_sun": 0.03,
    # The page term against Monte Carlo over cosine-weighted rays (20000 per patch): a few
    # per cent of the term, plus the grid's 2.6° nodes in the response's own sum.
    "page_sun_rel": 0.15,
    # Σ_j w_j (ω_j·z)⁺ on the 6000-node Fibonacci grid against π (quadrature, ~1e-3).
    "hemisphere": 5e-3,
}


@pytest.fixture(scope="module")
def exported_14d(tmp_path_factory):
    out = tmp_path_factory.mktemp("response") / "probe14d"
    # The white-noise Q keeps the fixture fast; the export's default prior fit is
    # `test_export_fits_q_on_the_check_priors` (slow).
    return export_probe(preset("14d"), out, calibration="white")


def test_embree_engine_present():
    assert trimesh.ray.has_embree
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    assert isinstance(ray_intersector([trimesh.creation.box()]), RayMeshIntersector)


def test_response_files(exported_14d):
    out = exported_14d.out_dir
    report = json.loads((out / "response.json").read_text(encoding="utf-8"))
    assert report["schema"] == RESPONSE_SCHEMA
    assert len(report["patches"]) == 14
    for patch in report["patches"]:
        assert set(patch) >= {"cell", "leakage", "loss", "margin_deg"}
        assert 0 < patch["leakage"] < 0.5
        # every patch point sees all of P_i (the tunnel is D_i ⊕ cone(P_i)): nothing is lost
        assert abs(patch["loss"]) < 1e-9
    data = np.load(out / "response.npz")
    assert data["matrix"].shape == (14, report["grid"]["n"])
    assert data["calibration"].shape == (14, 14)
    # the ideal response sums to the exact cosine integrals (quadrature on 6000 points)
    np.testing.assert_allclose(data["ideal"].sum(axis=1), data["cosine_integrals"], rtol=0.02)


def test_default_margin_14d_within_5_degrees(exported_14d):
    summary = exported_14d.response["summary"]
    assert summary["margin_deg_max"] <= 5.0
    assert summary["margin_deg_max"] > 0.5  # the patch does see a little outside its cell


def _random_cell_directions(d, i, count, key, normal, min_cos):
    """Rejection sampling of directions in P_i with n_i·ω > min_cos."""
    x = np.array(jax.random.normal(key, (count * 20, 3)))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    x = x[(np.argmax(x @ d.T, axis=1) == i) & (x @ normal > min_cos)]
    return x[:count]


def test_rays_from_patch_centres(exported_14d):
    probe = exported_14d.probe
    cells = probe.cells
    engine = ray_intersector([probe.meshes["shell_top"], probe.meshes["shell_bottom"]])
    margins = [p["margin_deg"] for p in exported_14d.response["patches"]]
    key = jax.random.key(3)
    for i in range(cells.k):
        key, k1, k2 = jax.random.split(key, 3)
        n = cells.normals[i]
        origin = probe.solids.patch_centres[i] + 1e-3 * n
        inside = _random_cell_directions(cells.directions, i, 400, k1, n, 0.05)
        blocked = engine.intersects_any(np.tile(origin, (len(inside), 1)), inside)
        assert 1 - blocked.mean() >= 0.99
        # random directions of the whole front hemisphere: every escaping one is within margin
        x = np.array(jax.random.normal(k2, (20000, 3)))
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        x = x[x @ n > 0]
        escaped = x[~engine.intersects_any(np.tile(origin, (len(x), 1)), x)]
        others = np.delete(cells.directions, i, axis=0)
        far = np.degrees(
            distance_outside_cell(escaped, cells.polygons[i], cells.directions[i], others)
        )
        assert far.max() <= margins[i] + TOL_RESP["margin_float32_deg"]
        assert far.max() > 0  # some light does leak in from beyond the cell's edge


def test_distance_outside_cell_reference():
    # 6d: the +z cell is the square |x|, |y| ≤ z; the direction at azimuthal angle 0 and polar
    # angle 45° + δ lies δ outside it (the edge is the great circle x = z)
    d = np.concatenate([np.eye(3), -np.eye(3)])
    from probeopt.design import ProbeDesign
    from probeopt.fabricate._cells import design_cells

    cells = design_cells(ProbeDesign(d))
    for delta in (0.0, 0.1, 0.3):
        t = math.pi / 4 + delta
        omega = np.array([[math.sin(t), 0.0, math.cos(t)]])
        got = distance_outside_cell(omega, cells.polygons[2], d[2], np.delete(d, 2, axis=0))
        assert math.isclose(got[0], delta, abs_tol=1e-12)


def test_calibration_matrix_inverts_a_mixing():
    rng = np.random.default_rng(0)
    ideal = np.abs(rng.normal(size=(5, 300)))
    weights = np.full(300, 4 * np.pi / 300)
    mix = np.eye(5) + 0.1 * rng.normal(size=(5, 5))
    q = calibration_matrix(mix @ ideal, ideal, weights)
    np.testing.assert_allclose(q, np.linalg.inv(mix), atol=TOL_RESP["calibration_inverse"])
    np.testing.assert_allclose(calibration_matrix(ideal, ideal, weights), np.eye(5), atol=1e-6)


def test_calibration_lowers_reconstruction_error(exported_14d):
    # On its page: the probe reads M_b L; the ideal probe sees the ground below the horizon,
    # here the ground Q assumes (albedo a_g, lit by the sky), so B L = B_g L.
    r = exported_14d.export.response
    matrix, ideal, q = r.on_page, r.ideal, r.calibration
    omega = r.directions
    h = r.weights * np.maximum(omega[:, 2], 0.0)
    rng = np.random.default_rng(1)
    raw, calibrated = [], []
    for _ in range(40):
        # a smooth random environment: a sky gradient plus three random Phong-like lobes
        lobes = rng.normal(size=(3, 3))
        lobes /= np.linalg.norm(lobes, axis=1, keepdims=True)
        radiance = (
            0.5
            + 0.3 * omega[:, 2]
            + sum(
                rng.uniform(0.5, 2.0) * np.clip(omega @ c, 0, None) ** rng.uniform(2, 20)
                for c in lobes
            )
        )
        radiance = np.where(omega[:, 2] >= 0, radiance, r.ground_albedo / np.pi * (h @ radiance))
        target = ideal @ radiance
        measured = matrix @ radiance
        raw.append(np.linalg.norm(measured - target) / np.linalg.norm(target))
        calibrated.append(np.linalg.norm(q @ measured - target) / np.linalg.norm(target))
    assert np.mean(calibrated) < 0.7 * np.mean(raw)
    assert np.median(np.asarray(calibrated) / np.asarray(raw)) < 1.0


def test_response_read_back(exported_14d):
    from probeopt.fabricate import ProbeExport, load_response
    from probeopt.fabricate._folder import response_json

    simulated = exported_14d.export.response
    loaded = load_response(exported_14d.out_dir)
    for field in dataclasses.fields(simulated):
        if field.name == "sunlight":  # built from the meshes, which the export holds
            continue
        assert np.array_equal(getattr(loaded, field.name), getattr(simulated, field.name))
    assert loaded.sunlight is None
    assert ProbeExport.load(exported_14d.out_dir).response.sunlight is not None
    # response.json is a function of the Response (and the tables' bound), so a re-save is equal.
    bound = exported_14d.export.tables["margin_bound_deg"]
    assert response_json(loaded, bound) == exported_14d.response
    assert ProbeExport.load(exported_14d.out_dir).response.ideal.shape == (14, 6000)
    with pytest.raises(ValueError, match="probe response"):
        load_response(exported_14d.out_dir / "missing")


def _direction(azimuth_deg, elevation_deg):
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)])


def _cells_above(export):
    d = np.array([c["direction"] for c in export.tables["cells"]])
    n = np.array([c["normal"] for c in export.tables["cells"]])
    return d, n


def test_exact_sun_against_brute_force(exported_14d):
    """m_s direct: (n·s)⁺ × the read disk's visible fraction, against 4000 random points of
    the disk a photo reads (radius `READ_FRACTION` · a)."""
    export = exported_14d.export
    r, probe = export.response, exported_14d.probe
    engine = ray_intersector([export.meshes["shell_top"], export.meshes["shell_bottom"]])
    d, n = _cells_above(export)
    rng = np.random.default_rng(3)
    # The generator of an upper cell, and a direction 1° outside its edge with a neighbour.
    i = int(np.argmax(d[:, 2]))
    j = int(np.argsort(-(d @ d[i]))[1])
    mid = d[i] + d[j]
    mid /= np.linalg.norm(mid)
    outside = mid + np.radians(1.0) * (d[j] - d[i]) / np.linalg.norm(d[j] - d[i])
    for s in (d[i], outside / np.linalg.norm(outside)):
        exact = r.sun_response(s, part="direct")
        for p in (i, j):
            read = READ_FRACTION * probe.parameters.patch_radius_mm
            rho = read * np.sqrt(rng.uniform(size=4000))
            t = rng.uniform(0, 2 * np.pi, 4000)
            e1, e2 = probe.solids.patch_frames[p]
            pts = probe.solids.patch_centres[p] + rho[:, None] * (
                np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2
            )
            pts = pts + 1e-3 * n[p]
            free = ~engine.intersects_any(pts, np.broadcast_to(s, pts.shape))
            reference = max(float(n[p] @ s), 0.0) * free.mean()
            assert abs(exact[p] - reference) < TOL_RESP["direct_sun"]
    # Deep inside its own cell the sun is seen whole, and not at all by a far patch.
    deep = r.sun_response(d[i], part="direct")
    assert deep[i] == pytest.approx(float(n[i] @ d[i]), abs=1e-12)
    assert deep[int(np.argmin(d @ d[i]))] == 0.0


def test_page_sun_against_monte_carlo(exported_14d):
    """The page's reflection of the sun into a downward patch, against Monte Carlo: cosine-
    weighted rays from random disk points, through the tunnel, to the page, shadow toward s."""
    export = exported_14d.export
    r, probe = export.response, exported_14d.probe
    meshes = export.meshes
    shell = ray_intersector([meshes["shell_top"], meshes["shell_bottom"]])
    every = ray_intersector([meshes[p] for p in ("kernel", "shell_top", "shell_bottom")])
    _, n = _cells_above(export)
    z0 = float(export.tables["assembly"]["foot_plane_z_mm"])
    s = _direction(200.0, 40.0)
    m_page = r.sun_response(s, part="page")
    p = int(np.argmin(n[:, 2]))  # the patch facing most downward sees most page
    assert m_page[p] > 0.02
    rng = np.random.default_rng(4)
    count = 20000
    rho = READ_FRACTION * probe.parameters.patch_radius_mm * np.sqrt(rng.uniform(size=count))
    t = rng.uniform(0, 2 * np.pi, count)
    e1, e2 = probe.solids.patch_frames[p]
    pts = probe.solids.patch_centres[p] + rho[:, None] * (
        np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2
    )
    pts = pts + 1e-3 * n[p]
    # cosine-weighted directions about n_p: pdf cos/π, so E[f] = (1/π) ∫ f cos dω
    u1, u2 = rng.uniform(size=count), rng.uniform(size=count)
    local = np.stack(
        [
            np.sqrt(u1) * np.cos(2 * np.pi * u2),
            np.sqrt(u1) * np.sin(2 * np.pi * u2),
            np.sqrt(1 - u1),
        ],
        axis=1,
    )
    dirs = local[:, :1] * e1 + local[:, 1:2] * e2 + local[:, 2:] * n[p]
    free = ~shell.intersects_any(pts, dirs)
    down = free & (dirs[:, 2] < 0)
    tt = (z0 - pts[down, 2]) / dirs[down, 2]
    x = pts[down] + tt[:, None] * dirs[down] + np.array([0.0, 0.0, 1e-3])
    lit = ~every.intersects_any(x, np.broadcast_to(s, x.shape))
    # m_page = ρ_b/π s_z ∫ vis_page(ω) lit (n·ω) dω = ρ_b s_z E[vis lit] (π from the pdf)
    reference = r.page_albedo * s[2] * lit.sum() / count
    assert m_page[p] == pytest.approx(reference, rel=TOL_RESP["page_sun_rel"])


def test_page_grid_closed_forms(exported_14d):
    from probeopt.fabricate import Page

    export = exported_14d.export
    r = export.response
    every = ray_intersector([export.meshes[p] for p in ("kernel", "shell_top", "shell_bottom")])
    foot = np.array(export.tables["assembly"]["foot_mm"])
    page = Page.build(
        every, foot[2], foot[:2], 30.0, r.directions, r.weights, n_radii=6, n_azimuths=8
    )
    # Unoccluded page under a uniform sky L = 1: E = ∫ (ω·z)⁺ dω = π.
    assert page.irradiance[-1].sum() == pytest.approx(np.pi, rel=TOL_RESP["hemisphere"])
    # The probe hides sky from the page near its foot, and less farther out.
    near, far = page.irradiance[: len(page.azimuths)].sum(1), page.irradiance[-2].sum()
    assert near.max() < far <= page.irradiance[-1].sum() + 1e-12
    # Interpolation: a partition of unity, exact at the grid's own points.
    from probeopt.fabricate._page import page_points

    pts = page_points(page.height, page.centre, page.radii, page.azimuths)
    a = page.interpolate(pts[17:18])
    assert a.sum() == pytest.approx(1.0) and a[17] == pytest.approx(1.0)
    rng = np.random.default_rng(5)
    xy = page.centre + rng.normal(scale=40.0, size=(50, 2))
    x = np.column_stack([xy, np.full(50, page.height)])
    assert page.interpolate(x).sum() == pytest.approx(50.0)


def test_ideal_probe_signature_is_the_closed_form():
    """M = B, no page, Q = I: v = (n·s)⁺ [s ∈ P] / C at a grid node (the closed form)."""
    from probeopt.design import preset as design_preset
    from probeopt.fabricate import Response
    from probeopt.model import ideal_sun_signature
    from probeopt.partition import nearest_cell
    from probeopt.sphere import fibonacci_grid

    design = design_preset("14d")
    grid = fibonacci_grid(2000)
    omega = np.asarray(grid.directions, np.float64)
    w = np.asarray(grid.weights, np.float64)
    d, nrm = np.asarray(design.directions), np.asarray(design.normals)
    owner = np.asarray(nearest_cell(omega, d))
    ideal = w * np.maximum(omega @ nrm.T, 0).T * (owner[None] == np.arange(14)[:, None])
    c = ideal.sum(axis=1)
    zeros = np.zeros(14)
    r = Response(ideal, ideal, omega, w, zeros, zeros, zeros, np.eye(14), c, 0, 0.0)
    s = omega[123]
    expected = np.asarray(ideal_sun_signature(design, s, cosine_integrals=c))
    np.testing.assert_allclose(r.sun_signature(s), expected, atol=1e-12)
    assert r.calibration_for(np.arange(14) != 3).shape == (13, 13)


def _mixed_response(rng, n: int, k: int, spread: float):
    """(response, mix, ideal): a `Response` on n random directions whose matrix is an exact
    mixing `mix` (I + spread · N(0, 1)) of a random ideal basis, without page or sun."""
    from probeopt.fabricate import Response

    omega = rng.normal(size=(n, 3))
    omega /= np.linalg.norm(omega, axis=1, keepdims=True)
    w = np.full(n, 4 * np.pi / n)
    ideal = np.abs(rng.normal(size=(k, n))) * w
    mix = np.eye(k) + spread * rng.normal(size=(k, k))
    zeros = np.zeros(k)
    r = Response(mix @ ideal, ideal, omega, w, zeros, zeros, zeros, np.eye(k), zeros + 1, 0, 0.0)
    return r, mix, ideal


def test_prior_fit_inverts_a_mixing_and_refits_subsets():

    rng = np.random.default_rng(6)
    n, k = 400, 5
    r, mix, ideal = _mixed_response(rng, n, k, 0.1)
    w = np.asarray(r.weights)
    samples = np.abs(rng.normal(size=(50, n)))
    fitted = r.fitted_on(samples)
    assert fitted.calibration_fit == "prior"
    np.testing.assert_allclose(fitted.calibration, np.linalg.inv(mix), atol=1e-6)
    # A subset refits on the same statistics: least squares of the seen rows alone.
    seen = np.array([True, False, True, True, False])
    read = samples @ (mix @ ideal)[seen].T
    want = samples @ ideal[seen].T
    mu = (
        0.01
        * np.trace((samples @ (mix @ ideal).T).T @ (samples @ (mix @ ideal).T))
        / np.trace(((mix @ ideal) / w) @ (mix @ ideal).T)
    )
    g = read.T @ read + mu * (((mix @ ideal)[seen] / w) @ (mix @ ideal)[seen].T)
    x = want.T @ read + mu * ((ideal[seen] / w) @ (mix @ ideal)[seen].T)
    np.testing.assert_allclose(fitted.calibration_for(seen), x @ np.linalg.inv(g), atol=1e-8)
    with pytest.raises(ValueError, match="radiance"):
        r.fitted_on(samples[:, :10])


def test_version_1_response_still_reads(exported_14d, tmp_path):
    """A probeopt.response/1 folder (no page, white-noise Q of M) reads as before."""
    import shutil

    from probeopt.fabricate import load_response

    folder = tmp_path / "old"
    shutil.copytree(exported_14d.out_dir, folder)
    doc = json.loads((folder / "response.json").read_text(encoding="utf-8"))
    doc["schema"] = "probeopt.response/1"
    doc.pop("page")
    doc["calibration"].pop("fit")
    (folder / "response.json").write_text(json.dumps(doc), encoding="utf-8")
    with np.load(folder / "response.npz") as data:
        keep = {name: data[name] for name in data.files if name != "page"}
    np.savez(folder / "response.npz", **keep)
    old = load_response(folder)
    assert old.page is None and old.calibration_fit == "white"
    assert np.array_equal(old.on_page, old.matrix)
    assert np.array_equal(old.target, old.ideal)
    s = _direction(30.0, 50.0)
    j = int(np.argmax(old.directions @ s))
    np.testing.assert_allclose(old.sun_response(s), old.matrix[:, j] / old.weights[j])


def test_ground_target_and_with_ground(exported_14d):
    """B_g: B above the horizon, a_g/π G_i h_j below; a uniform sky L = 1 over a ground of
    albedo a_g (L_g = a_g/π · π = a_g) gives B_g L = B L exactly."""
    r = exported_14d.export.response
    z = r.directions[:, 2]
    for albedo in (0.2, 0.85):
        g = r.with_ground(albedo)
        assert g.ground_albedo == albedo and g.calibration_fit == "white"
        sky = np.ones(len(z))
        # the ideal probe over that ground: the sky's horizontal irradiance Σ h_j = π (grid)
        e_h = float((r.weights * np.maximum(z, 0)) @ sky)
        radiance = np.where(z >= 0, 1.0, albedo / np.pi * e_h)
        np.testing.assert_allclose(g.target @ sky, r.ideal @ radiance, rtol=1e-12)
    assert not np.allclose(r.with_ground(0.2).calibration, r.with_ground(0.85).calibration)
    with pytest.raises(ValueError, match="albedo"):
        r.with_ground(1.5)


def test_prior_calibration_scales_samples_and_records_them():
    """`prior_calibration` (the export's fit): each sample scaled by 1 / |B L_n| is the same
    least squares as `fitted_on` of the scaled samples (aim "samples"), and Q still inverts an
    exact mixing; the record says what was fitted on."""
    from probeopt.fabricate import prior_calibration

    rng = np.random.default_rng(3)
    n, k = 300, 4
    r, mix, ideal = _mixed_response(rng, n, k, 0.2)
    # Samples of very different brightness, one of them dark (dropped: |B L| = 0).
    samples = np.abs(rng.normal(size=(40, n))) * rng.uniform(0.1, 100.0, size=(40, 1))
    samples[0] = 0.0
    fitted = prior_calibration(r, samples, source="check")
    assert fitted.calibration_fit == "prior"
    assert fitted.calibration_priors == {"source": "check", "samples": 39, "priors": None}
    np.testing.assert_allclose(fitted.calibration, np.linalg.inv(mix), atol=1e-6)
    scaled = samples[1:] / np.linalg.norm(samples[1:] @ ideal.T, axis=1, keepdims=True)
    np.testing.assert_allclose(
        fitted.calibration, r.fitted_on(scaled, aim="samples").calibration, rtol=1e-10
    )


@pytest.mark.slow
def test_export_fits_q_on_the_check_priors(tmp_path):
    """The default export (14d records no prior): Q fitted on 256 samples of each of the
    check's priors, recorded in response.json and read back with G and X (about 2.5 min: the
    rooms' samples)."""
    from probeopt.fabricate import CALIBRATION_SAMPLES, load_response

    export_probe(preset("14d"), tmp_path / "p")
    doc = json.loads((tmp_path / "p" / "response.json").read_text(encoding="utf-8"))
    fit = doc["calibration"]
    assert fit["fit"] == "prior" and fit["priors"]["source"] == "check"
    assert [p["kind"] for p in fit["priors"]["priors"]] == ["sunpath", "indoor"]
    assert fit["priors"]["samples"] <= 2 * CALIBRATION_SAMPLES
    back = load_response(tmp_path / "p")
    assert back.calibration_fit == "prior" and back.normal_matrix is not None
    np.testing.assert_allclose(back.calibration_for(), back.calibration)
