"""probeopt.prt tables: cell geometry, conversion, lookup maps, SH projection, engines, files."""

import json
import os
import stat

import cv2
import jax.numpy as jnp
import jaxtyping
import numpy as np
import pytest
from helpers import ARCORE_FACTORS, sh9_polynomial, threejs_irradiance

from probeopt import prt
from probeopt.design import preset
from probeopt.sphere import equirect_directions, fibonacci_grid, sh_basis, sh_project

TOL_TABLES = {
    # Σ P_{00,i} = |P_i| / (2√π): both exact (Gauss rule on smooth integrands vs closed form).
    "projection_y00": 1e-12,
    # Probe → SH-25 vs sh_project of the piecewise constant L̂ on 2e6 Fibonacci nodes: the
    # grid's error at the cell boundaries, ~N^-1/2 × perimeter ~ 1e-3 of the coefficients.
    "projection_vs_grid": 3e-3,
    # Engine formulas use their published 6-digit constants (0.282095, 0.429043, …).
    "engine_constants_rel": 2e-5,
}


@pytest.fixture(scope="module")
def design():
    return preset("14d")


@pytest.fixture(scope="module")
def tables(design):
    return prt.basis_tables(design, albedo=0.8, lookup_resolution=32)


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_projection_exact(tables, design):
    p = tables.projection
    assert p.shape == (25, design.k)
    np.testing.assert_allclose(
        p[0] * 2 * np.sqrt(np.pi), tables.solid_angles, atol=TOL_TABLES["projection_y00"]
    )
    finer = prt.sh_projection_matrix(np.asarray(design.directions), 4, order=14, levels=3)
    np.testing.assert_allclose(p, finer, atol=1e-12)
    # Against a direct SH projection of the piecewise-constant lighting.
    rng = np.random.default_rng(0)
    radiance = rng.uniform(0.2, 3.0, size=design.k)
    grid = fibonacci_grid(2_000_000)
    cells = np.argmax(np.asarray(grid.directions) @ np.asarray(design.directions).T, axis=1)
    direct = np.asarray(sh_project(jnp.asarray(radiance[cells]), grid, 4))
    scale = np.abs(direct).max()
    np.testing.assert_allclose(p @ radiance, direct, atol=TOL_TABLES["projection_vs_grid"] * scale)
    np.testing.assert_allclose(tables.projection_pinv, np.linalg.pinv(p))


def _sh9_delta(direction, e0):
    return e0 * np.asarray(sh_basis(jnp.asarray(direction), 2))


def _e9(cos_gamma, e0):
    """The SH-9 irradiance of a delta light (addition theorem): Σ_l Â_l (2l+1)/(4π) P_l."""
    p2 = 0.5 * (3 * cos_gamma**2 - 1)
    return e0 * (0.25 + 0.5 * cos_gamma + (np.pi / 4) * (5 / (4 * np.pi)) * p2)


def _l9(cos_gamma, e0):
    """The SH-9 truncation of the delta's radiance: Σ_l (2l+1)/(4π) P_l."""
    p2 = 0.5 * (3 * cos_gamma**2 - 1)
    return e0 * (1 + 3 * cos_gamma + 5 * p2) / (4 * np.pi)


def _arkit_radiance(planar, n):  # SphericalHarmonics3.getBasisAt basis, planar RGB
    x, y, z = n
    basis = np.array([
        0.282095, 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y, 1.092548 * y * z,
        0.315392 * (3 * z * z - 1), 1.092548 * x * z, 0.546274 * (x * x - y * y),
    ])  # fmt: skip
    return np.array([planar[9 * ch : 9 * ch + 9] @ basis for ch in range(3)])


@pytest.mark.parametrize("heading", [0.0, 90.0])
def test_engine_converters_pinned(heading):
    light = _unit([1.0, 1.0, 1.0])  # from ENU North-East-Up
    e0 = np.array([2.0, 1.0, 0.5])  # RGB irradiance normal to the light
    c = _sh9_delta(light, 1.0)[:, None] * e0[None, :]  # (9, 3)
    r = prt.enu_to_gl(heading)
    normals = _unit([[0, 0, 1], [1, 1, 1], [1, 0, 0], [0, -1, 0.3], [-1, -1, -1], [0.2, 0.9, -0.1]])
    three = prt.sh_to_engine(c, "threejs", heading_deg=heading)
    arcore = prt.sh_to_engine(c, "arcore", heading_deg=heading)
    arkit = prt.sh_to_engine(c, "arkit")  # North-fixed: ARKit's frame takes no heading
    filament = prt.sh_to_engine(c, "filament", heading_deg=heading)
    assert three.shape == (9, 3) and arcore.shape == (27,) and arkit.shape == (27,)
    rel = TOL_TABLES["engine_constants_rel"]
    for n in normals:
        gl = r @ n
        cos_gamma = float(n @ light)
        e9 = np.array([_e9(cos_gamma, e) for e in e0])
        np.testing.assert_allclose(threejs_irradiance(three, gl), e9, rtol=rel, atol=1e-6)
        shader = sh9_polynomial((arcore.reshape(9, 3) * ARCORE_FACTORS[:, None]), gl)
        np.testing.assert_allclose(shader, e9 / np.pi, rtol=rel, atol=1e-6)
        np.testing.assert_allclose(sh9_polynomial(filament, gl), e9 / np.pi, rtol=1e-12)
        l9 = np.array([_l9(cos_gamma, e) for e in e0])
        # ARKit's .gravityAndHeading frame: x East, y Up, z South, whatever the heading.
        north_gl = prt.enu_to_gl(0.0) @ n
        np.testing.assert_allclose(_arkit_radiance(arkit, north_gl), l9, rtol=rel, atol=1e-6)


def test_arkit_frame_is_north_fixed():
    """Apple's .gravityAndHeading world frame has x East, y Up, z South ((0, 0, -1) is true
    North), so a light from the North lies along ARKit's -z whatever heading the other engines
    use: the ARKit converter refuses a heading, and the tables' ARKit matrix ignores it."""
    north = _sh9_delta(np.array([0.0, 1.0, 0.0]), 1.0)
    planar = prt.sh_to_engine(np.stack([north] * 3, axis=-1), "arkit")
    k1 = np.sqrt(3 / (4 * np.pi))
    # ARKit's basis (1, y, z, x, ...): a delta along -z has coefficient -K_1 on z, 0 on x and y.
    np.testing.assert_allclose(planar[1:4], [0.0, -k1, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match=r"heading_deg.*arkit.*North"):
        prt.sh_to_engine(north, "arkit", heading_deg=90.0)
    with pytest.raises(ValueError, match="heading_deg"):
        prt.engine_matrix("arkit", heading_deg=-30.0)
    np.testing.assert_array_equal(
        prt.engine_matrix("arkit", heading_deg=0.0), prt.engine_matrix("threejs")
    )
    turned = prt.basis_tables(preset("6d"), lookup_resolution=8, heading_deg=90.0)
    still = prt.basis_tables(preset("6d"), lookup_resolution=8)
    np.testing.assert_array_equal(turned.engines["arkit"], still.engines["arkit"])
    assert not np.allclose(turned.engines["threejs"], still.engines["threejs"])


def test_engine_axes_by_hand():
    k1 = np.sqrt(3 / (4 * np.pi))
    up = prt.sh_to_engine(_sh9_delta(np.array([0.0, 0, 1]), 1.0), "threejs")
    north = prt.sh_to_engine(_sh9_delta(np.array([0.0, 1, 0]), 1.0), "threejs")
    # three.js index 1 ∝ y (GL up), index 2 ∝ z (GL z = South), index 3 ∝ x (East).
    np.testing.assert_allclose(up[1:4], [k1, 0, 0], atol=1e-14)
    np.testing.assert_allclose(north[1:4], [0, -k1, 0], atol=1e-14)
    arcore = prt.sh_to_engine(_sh9_delta(np.array([0.0, 0, 1]), 1.0), "arcore")
    np.testing.assert_allclose(arcore[1:4], [-k1, 0, 0], atol=1e-14)  # Condon–Shortley sign
    # The runtime type check (tests) or the function's own check (ValueError) refuses it.
    with pytest.raises((ValueError, jaxtyping.TypeCheckError), match="engine"):
        prt.sh_to_engine(up, "unity")


def test_tables_engine_matrices(tables):
    radiance = np.linspace(0.5, 2.0, tables.k)
    c = tables.projection @ radiance
    for name in prt.ENGINES:
        np.testing.assert_allclose(
            tables.engines[name] @ radiance, prt.sh_to_engine(c, name), rtol=1e-12, atol=1e-14
        )


def test_cubemap_layout_pinned():
    r = 8
    known = {  # ENU direction: (face, row, col) of the GL spec table
        (1, 0, 0): 0, (-1, 0, 0): 1, (0, 0, 1): 2, (0, 0, -1): 3, (0, -1, 0): 4, (0, 1, 0): 5,
    }  # fmt: skip
    for d, face in known.items():
        f, row, col = prt.direction_to_cubemap(np.array([d], dtype=float), r)
        assert (f[0], row[0], col[0]) == (face, r // 2, r // 2)
    # Orientation inside the faces (GL: t grows with −r_y on the side faces, with r_z on +Y).
    probe = _unit(
        [[1, 0.2, 0.3], [0.3, -0.2, 1]]
    )  # East slightly North and Up; Up slightly East, S
    f, row, col = prt.direction_to_cubemap(probe, r)
    assert f[0] == 0 and row[0] < r // 2 and col[0] >= r // 2  # up → top, north → right (+X)
    assert f[1] == 2 and col[1] >= r // 2 and row[1] >= r // 2  # +Y: east → right, south → down
    dirs = prt.cubemap_directions(r)
    f, row, col = prt.direction_to_cubemap(dirs.reshape(-1, 3), r)
    grid = np.indices((6, r, r)).reshape(3, -1)
    assert np.array_equal(np.stack([f, row, col]), grid)
    turned = prt.cubemap_directions(r, heading_deg=90.0)
    np.testing.assert_allclose(turned[5, r // 2 - 1 : r // 2 + 1, r // 2 - 1 : r // 2 + 1]
                               .mean(axis=(0, 1)), [0.98, 0, 0], atol=0.03)  # fmt: skip


def test_lookup_maps(tables, design):
    d = np.asarray(design.directions)
    eq = np.argmax(np.asarray(equirect_directions(32)) @ d.T, axis=-1)
    assert np.array_equal(tables.equirect, eq)
    up = np.argmax(d @ np.array([0, 0, 1.0]))
    assert tables.cubemap[2, 15, 15] == up and tables.cubemap[2, 16, 16] == up


def test_patch_conversion(tables, design):
    u = prt.linearise(np.array([0, 128, 255]), "srgb")
    np.testing.assert_allclose(u, [0, 0.21586050011389926, 1.0], rtol=1e-12)
    np.testing.assert_allclose(prt.linearise(np.array([128]), 2.2), (128 / 255) ** 2.2)
    # A constant environment L0: S_i = ρ/π L0 C_i, so L_i = L0 (linear capture, exposure 1).
    l0 = np.array([1.5, 1.0, 0.25])
    s = 0.8 / np.pi * tables.cosine_integrals[:, None] * l0[None, :]
    got = prt.patch_coefficients(s, tables.cosine_integrals, albedo=0.8, encoding="linear")
    np.testing.assert_allclose(got, np.broadcast_to(l0, got.shape), rtol=1e-12)
    # The same through an 8-bit sRGB capture with exposure k: v = round(255 OETF(S / k)).
    k = 2.0 * s.max()
    lin = s / k
    srgb = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)
    v = np.round(255 * srgb)
    got8 = prt.patch_coefficients(v, tables.cosine_integrals, albedo=0.8, exposure=k)
    np.testing.assert_allclose(got8, np.broadcast_to(l0, got.shape), rtol=0.03)
    np.testing.assert_allclose(tables.coefficient_scale, np.pi / (0.8 * tables.cosine_integrals))
    kref = prt.exposure_from_reference(np.array([200, 180, 160]), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(kref * prt.linearise(np.array([200, 180, 160]), "srgb"), 1.0)


def test_calibration_and_write(tmp_path, design):
    k = design.k
    q = np.eye(k) + 0.01 * np.random.default_rng(0).standard_normal((k, k))
    np.savez(tmp_path / "response.npz", calibration=q, matrix=np.zeros((k, 3)))
    t = prt.basis_tables(design, calibration=tmp_path, lookup_resolution=16)
    np.testing.assert_array_equal(t.calibration, q)
    s = np.linspace(0.1, 0.5, k)
    got = prt.patch_coefficients(s, t.cosine_integrals, albedo=1.0, encoding="linear",
                                 calibration=t.calibration)  # fmt: skip
    np.testing.assert_allclose(got, np.pi * (q @ s) / t.cosine_integrals)
    with pytest.raises(ValueError, match="calibration"):
        prt.basis_tables(design, calibration=np.eye(3))


def _fabricate_like(design, tables) -> dict:
    """The keys `probeopt.fabricate._export._tables_json` writes."""
    return {
        "schema": "probeopt.tables/1",
        "design": {"name": design.name, "k": design.k},
        "frame": "probe frame: mm, origin at the probe centre",
        "parameters": {"shell_radius_mm": 40.0},
        "cells": [
            {
                "cell": i,
                "direction": [float(x) for x in tables.directions[i]],
                "normal": [float(x) for x in tables.normals[i]],
                "solid_angle_sr": float(tables.solid_angles[i]),
                "cosine_integral_sr": float(tables.cosine_integrals[i]),
                "patch_center_mm": [1.0, 2.0, 3.0],
                "patch_normal": [0.0, 0.0, 1.0],
                "patch_radius_mm": 2.5,
            }
            for i in range(design.k)
        ],
        "margin_bound_deg": 3.0,
        "assembly": {"split_plane_z_mm": 0.0},
        "marker": {"corners_detected": 10},
        "probe_to_marker": np.eye(4).tolist(),
        "checks": {"ok": True},
    }


def test_write_merges_fabricate_tables(tmp_path, design, tables):
    fab = _fabricate_like(design, tables)
    (tmp_path / "tables.json").write_text(json.dumps(fab))
    written = prt.write_tables(tables, tmp_path)
    doc = json.loads((tmp_path / "tables.json").read_text(encoding="utf-8"))
    for key, value in fab.items():
        if key != "cells":
            assert doc[key] == value
    for old, new in zip(fab["cells"], doc["cells"], strict=True):
        assert {**new, **old} == new  # every fabricate field kept, unchanged
        assert len(new["polygon"]) >= 3 and new["coefficient_scale_sr_inv"] > 0
    for key in ("conversion", "lookup", "sh_projection", "engines", "shaders", "arrays"):
        assert key in doc
    with np.load(tmp_path / "tables.npz") as f:
        assert set(doc["arrays"]["names"]) == set(f.files)
        np.testing.assert_allclose(f["projection"], tables.projection)
        off = f["polygon_offsets"]
        np.testing.assert_allclose(f["polygon_vertices"][off[3] : off[4]], tables.polygons[3])
    png = cv2.imread(str(written["cells_equirect.png"]), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint8 and np.array_equal(png, tables.equirect)
    cube = np.load(tmp_path / "cells_cube.npy")
    posy = cv2.imread(str(tmp_path / "cells_cube_posy.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(posy, cube[2]) and np.array_equal(cube, tables.cubemap)
    glsl = (tmp_path / "prt_shading.glsl").read_text(encoding="utf-8")
    hlsl = (tmp_path / "prt_shading.hlsl").read_text(encoding="utf-8")
    for i in range(4 * ((design.k + 3) // 4)):
        assert f"u_probeCoefficients[{i}]" in glsl and f"probeCoefficients[{i}].rgb" in hlsl
    assert "_probe_t3" in glsl and "PROBE_T3" in hlsl and "_probe_t4" not in glsl
    # three.js's GLTFLoader lowercases the glTF names: the GLSL declares exactly those.
    names = doc["shaders"]["attributes"]
    assert names["glsl"] == names["threejs"] == [n.lower() for n in names["gltf"]]
    assert all(f"in vec4 {n};" in glsl for n in names["glsl"])
    # The engines' matrices are in tables.json too, equal to tables.npz's.
    with np.load(tmp_path / "tables.npz") as f:
        for name in prt.ENGINES:
            np.testing.assert_array_equal(
                np.array(doc["engines"]["matrices"][name]), f[f"engine_{name}"]
            )
    # A second write replaces our keys and still keeps fabricate's.
    prt.write_tables(tables, tmp_path)
    assert (
        json.loads((tmp_path / "tables.json").read_text(encoding="utf-8"))["marker"]
        == fab["marker"]
    )
    other = prt.basis_tables(preset("6d"), lookup_resolution=8)
    with pytest.raises(ValueError, match="cells"):
        prt.write_tables(other, tmp_path)
    (tmp_path / "tables.json").write_text(json.dumps({**fab, "schema": "other/1"}))
    with pytest.raises(ValueError, match="schema"):
        prt.write_tables(tables, tmp_path)


def test_lookup_depth_and_shader_limits():
    from probeopt.prt._lookup import lookup_dtype

    assert lookup_dtype(255) == np.uint8 and lookup_dtype(256) == np.uint16
    assert "PROBEOPT_M 56" in prt.glsl_snippet(56)
    with pytest.raises(ValueError, match="at most"):
        prt.hlsl_snippet(57)


@pytest.fixture(scope="module")
def fabricated_6d():
    from probeopt.fabricate import build_export

    # The white-noise Q: the tables are under test, not the prior fit (test_response, slow).
    return build_export(preset("6d"), calibration="white")


def _writes_of(monkeypatch, name: str) -> list:
    """Record every write of a file called ``name`` (through pathlib or `probeopt._atomic`)."""
    import pathlib

    from probeopt import _atomic

    seen = []
    for attr in ("write_text", "write_bytes"):
        original = getattr(pathlib.Path, attr)

        def spy(self, *args, _original=original, **kwargs):
            if self.name == name:
                seen.append(self)
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(pathlib.Path, attr, spy)
    original_atomic = _atomic.write_bytes

    def spy_atomic(path, data):
        if pathlib.Path(path).name == name:
            seen.append(path)
        return original_atomic(path, data)

    monkeypatch.setattr(_atomic, "write_bytes", spy_atomic)
    return seen


def test_complete_export_one_writer(tmp_path, monkeypatch, fabricated_6d):
    from probeopt.prt import _write

    design = preset("6d")
    # Today's two stages: fabricate's folder, then write_tables merging into its tables.json.
    staged = tmp_path / "staged"
    fabricated_6d.export.save(staged)
    printed = fabricated_6d.export.response
    prt.write_tables(prt.basis_tables(design, calibration=staged, response=printed), staged)
    # The complete export, with the probe built above (build_export is minutes for big k).
    monkeypatch.setattr(_write, "build_export", lambda design, **options: fabricated_6d)
    writes = _writes_of(monkeypatch, "tables.json")
    mask = os.umask(0o022)
    try:
        result = prt.export_with_tables(design, tmp_path / "once")
    finally:
        os.umask(mask)
    assert len(writes) == 1, writes  # tables.json is written once, by ProbeExport.save
    once = result.out_dir
    assert sorted(p.name for p in once.iterdir()) == sorted(p.name for p in staged.iterdir())
    assert sorted(result.files) == sorted(p.name for p in once.iterdir())
    text = (once / "tables.json").read_text(encoding="utf-8")
    assert text == (staged / "tables.json").read_text(encoding="utf-8")
    assert json.loads(text) == result.export.tables
    for name in ("tables.npz", "cells_cube.npy", "cells_equirect.png", "prt_shading.glsl"):
        assert (once / name).read_bytes() == (staged / name).read_bytes(), name
    # Every file is an ordinary new file (0o666 & ~umask), not mkstemp's private 0o600.
    for path in once.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path.name


def test_lookup_names_are_files(tmp_path, tables):
    prt.write_tables(tables, tmp_path)
    lookup = json.loads((tmp_path / "tables.json").read_text(encoding="utf-8"))["lookup"]
    names = [
        lookup["equirect"]["png"],
        lookup["equirect"]["npy"],
        *lookup["cubemap"]["png"],
        lookup["cubemap"]["npy"],
    ]
    for name in names:
        assert (tmp_path / name).is_file(), name
    cube = np.load(tmp_path / lookup["cubemap"]["npy"])
    assert cube.shape == (6, lookup["resolution"], lookup["resolution"])


def test_with_tables_refuses_another_design(fabricated_6d, tables):
    with pytest.raises(ValueError, match="cells"):
        prt.with_tables(fabricated_6d.export, tables)  # 14 cells' tables on a 6-cell export


def _apply_tables(arrays, design, readings, s, name):
    """The tables' reconstructions applied as docs/formats.md says an app does (NumPy only)."""
    c = arrays["reconstruction_piecewise"] @ readings
    if name == "prior":
        return arrays["reconstruction_prior"] @ readings, np.zeros(3)
    d = np.asarray(design.directions)
    i = int(np.argmax(d @ s))
    if name == "sun":
        a = arrays["sun_neighbours"][i]
    else:
        a = arrays["sun_prior_reading"][int(np.argmax(arrays["sun_prior_anchors"] @ s)), i]
    cos = np.asarray(design.normals)[i] @ s
    v = np.zeros(len(d))
    # v_i = (n_i·s)⁺ / C_i, and C_i = π / (ρ · scale_i) with the scale on the diagonal.
    v[i] = max(cos, 0.0) * 0.8 * arrays["reconstruction_piecewise"][i, i] / np.pi
    e = (c[i] - a @ c) / (v[i] - a @ v)
    e = np.where(e > 0, e, 0.0)
    x = c - np.outer(v, e)
    x[i] = a @ x
    if name == "sun":
        return x, e
    return arrays["sun_prior_matrix"] @ x, e


def test_reconstruction_tables_apply_like_the_library(design):
    """Applied by the documented formulas, the tables' matrices give what
    `probeopt.model.reconstruct_lighting` gives, for every reconstruction."""
    import jax

    from probeopt.lighting import SunPathPrior
    from probeopt.model import (
        PriorLinear,
        SunAware,
        reconstruct_lighting,
        reconstruction_from_name,
        train_estimator,
    )

    prior = SunPathPrior(47.37, 8.54, dates="2026-06-21", tz="Europe/Zurich")
    estimator = train_estimator(
        design, prior, SunAware(PriorLinear()), fibonacci_grid(1024), key=jax.random.key(0), n=64
    )
    tables = prt.basis_tables(design, albedo=0.8, lookup_resolution=8, estimator=estimator)
    arrays = tables.reconstructions
    assert set(arrays) >= {"reconstruction_piecewise", "sun_neighbours", "sun_prior_matrix"}
    np.testing.assert_allclose(arrays["sun_neighbours"].sum(axis=1), 1.0, rtol=1e-12)
    rng = np.random.default_rng(0)
    s = _unit([0.2, -0.4, 0.9])
    readings = 0.8 / np.pi * tables.cosine_integrals[:, None] * rng.uniform(1, 2, (14, 3))
    i = int(np.argmax(tables.directions @ s))
    readings[i] += 0.8 / np.pi * 500.0 * max(tables.normals[i] @ s, 0.0)
    c = tables.coefficient_scale[:, None] * readings
    for name in ("sun", "sun+prior"):
        got, e = _apply_tables(arrays, design, readings, s, name)
        ref = reconstruct_lighting(
            design,
            c,
            reconstruction=reconstruction_from_name(name),
            sun_direction=s,
            estimator=estimator,
        )
        np.testing.assert_allclose(got, ref.coefficients, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(e, ref.sun_irradiance, rtol=1e-9)
    # The prior's matrix is its estimate with every patch seen (sun excluded in its fit).
    got, _ = _apply_tables(arrays, design, readings, s, "prior")
    w = np.asarray(estimator.matrix(jnp.ones(14, bool)))
    np.testing.assert_allclose(got, w @ c, rtol=1e-9)


# Two neighbouring cells' BGR colours at least this far apart (of 441 for black to white):
# clearly different to the eye.
TOL_PREVIEW_COLOUR_GAP = 60.0


def test_cells_preview_coloured_and_numbered(tmp_path, design, tables):
    written = prt.write_tables(tables, tmp_path)
    doc = json.loads((tmp_path / "tables.json").read_text(encoding="utf-8"))
    assert doc["lookup"]["equirect"]["preview"] == "cells_preview.png"
    preview = cv2.imread(str(written["cells_preview.png"]), cv2.IMREAD_COLOR)
    h = tables.equirect.shape[0]
    scale = preview.shape[0] // h
    assert preview.shape == (scale * h, 2 * scale * h, 3) and scale * h >= 512
    # The index PNG stays exact; the preview is coloured, one distinct colour per cell.
    colours = prt.cell_colours(design.k, tables.equirect)
    assert len({tuple(c) for c in colours}) == design.k
    # Neighbouring cells (sharing a pixel edge in the map) differ clearly in colour.
    eq = tables.equirect
    for a, b in ((eq[:, :-1], eq[:, 1:]), (eq[:-1], eq[1:])):
        pairs = {(i, j) for i, j in zip(a[a != b], b[a != b], strict=True)}
        for i, j in pairs:
            gap = np.linalg.norm(colours[i].astype(float) - colours[j].astype(float))
            assert gap > TOL_PREVIEW_COLOUR_GAP, (i, j)
    big = np.repeat(np.repeat(tables.equirect, scale, axis=0), scale, axis=1)
    painted = (preview == colours[big]).all(axis=-1)
    # Most pixels are their cell's colour (the rest: boundaries and the numbers' labels).
    assert painted.mean() > 0.8
    for i in range(design.k):
        assert painted[big == i].any(), i
    # Each number sits on a dark disk at its cell's direction.
    d = np.asarray(design.directions)
    az = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    el = np.degrees(np.arcsin(d[:, 2]))
    x = ((az + 180) / 360 * preview.shape[1]).astype(int) % preview.shape[1]
    y = np.minimum(((90 - el) / 180 * preview.shape[0]).astype(int), preview.shape[0] - 1)
    assert not painted[y, x].any()
