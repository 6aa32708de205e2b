"""The simulated response: rays through the real meshes, margins, leakage, calibration."""

import dataclasses
import json
import math

import jax
import numpy as np
import pytest
import trimesh

from probeopt.design import preset
from probeopt.fabricate import RESPONSE_SCHEMA, calibration_matrix, export_probe, ray_intersector
from probeopt.fabricate._cells import distance_outside_cell

TOL_RESP = {
    # Embree intersects in float32: a ray grazing a tunnel wall may go either way within
    # ~1e-5 mm × 60 mm; escaping directions may exceed the margin by that (radians, ~1e-4°).
    "margin_float32_deg": 0.01,
    # Q = A⁻¹ for M = A·B is an exact linear solve (the ridge term is 1e-10 of the trace).
    "calibration_inverse": 1e-6,
}


@pytest.fixture(scope="module")
def exported_14d(tmp_path_factory):
    out = tmp_path_factory.mktemp("response") / "probe14d"
    return export_probe(preset("14d"), out)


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
    data = np.load(exported_14d.out_dir / "response.npz")
    matrix, ideal, q = data["matrix"], data["ideal"], data["calibration"]
    omega = data["directions"]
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
        assert np.array_equal(getattr(loaded, field.name), getattr(simulated, field.name))
    # response.json is a function of the Response (and the tables' bound), so a re-save is equal.
    bound = exported_14d.export.tables["margin_bound_deg"]
    assert response_json(loaded, bound) == exported_14d.response
    assert ProbeExport.load(exported_14d.out_dir).response.ideal.shape == (14, 6000)
    with pytest.raises(ValueError, match="probe response"):
        load_response(exported_14d.out_dir / "missing")
