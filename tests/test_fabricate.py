"""Printable geometry: every part a watertight manifold volume, tunnels disjoint with walls of
the minimum thickness, patches open, atomic export, 3MF materials, the marker board."""

import dataclasses
import json
import math
import os
import re
import stat

import cv2
import jax
import numpy as np
import pytest
import trimesh

from probeopt.design import ProbeDesign, preset
from probeopt.fabricate import (
    TABLES_SCHEMA,
    FabricationError,
    ProbeExport,
    ProbeParameters,
    build_probe,
    export_probe,
    read_3mf_materials,
)

TOL_FAB = {
    # manifold3d's min_gap vs the closed-form wall bound δ_ij + δ_ji (exact for the N-gon patch):
    # never below it; above it by a few % where the two patches' points nearest the bisector
    # plane do not face each other across it (the slab is then wider than the bound).
    "wall_below_bound_rel": 1e-6,
    "wall_above_bound_rel": 0.03,
    # The printed page: points are mm × 72/25.4, written with 4 decimals.
    "pdf_points": 1e-3,
}


def _check_parts(probe):
    for name in ("kernel", "shell_top", "shell_bottom"):
        solid = getattr(probe.solids, name)
        mesh = probe.meshes[name]
        assert solid.status().name == "NoError", name
        assert len(solid.decompose()) == 1, name
        assert mesh.is_watertight and mesh.is_volume, name
        assert mesh.volume > 0
    p = probe.parameters
    assert probe.checks["min_wall_between_tunnels_mm"] >= p.min_wall_mm * (1 - 1e-9)
    assert probe.checks["min_shell_wall_mm"] >= p.min_wall_mm
    assert probe.checks["patch_open_fraction_min"] == 1.0
    assert probe.checks["tunnel_overlap_mm3"] <= 1e-6 * p.shell_radius_mm**3


@pytest.mark.parametrize("name", ["6d", "14d", "14d-indoor"])
def test_presets_build(name):
    probe = build_probe(preset(name))
    _check_parts(probe)
    # the stem never cuts a tunnel: it is part of the bottom shell, which lies outside them
    assert probe.solids.stem_direction[2] <= -0.5
    assert probe.parameters.patch_radius_mm > 0.3


@pytest.mark.slow
def test_preset_110d_builds(quick):
    params = ProbeParameters(sphere_segments=64, circle_segments=12) if quick else None
    _check_parts(build_probe(preset("110d"), params))


def _random_designs(count, key):
    designs = []
    ks = [6, 12, 24, 40, 60]
    for index, k in enumerate(jax.random.split(key, count)):
        n = ks[index % len(ks)]
        x = np.asarray(jax.random.normal(k, (n, 3)))
        if index % 2 == 0:  # a jittered Fibonacci set: well spread, should build
            i = np.arange(n) + 0.5
            z = 1 - 2 * i / n
            phi = np.pi * (3 - np.sqrt(5)) * i
            base = np.stack(
                [np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z], 1
            )
            x = base + 0.08 * x
        try:
            design = ProbeDesign(
                x / np.linalg.norm(x, axis=1, keepdims=True), name=f"random{index}"
            )
        except ValueError:  # all in one hemisphere: not a design at all
            continue
        designs.append(design)
    return designs


@pytest.mark.slow
def test_random_designs_build_or_refuse(quick):
    built = 0
    for design in _random_designs(3 if quick else 20, jax.random.key(7)):
        try:
            probe = build_probe(design, ProbeParameters(sphere_segments=64))
        except FabricationError as e:
            message = str(e)
            assert message and "\n" not in message
            continue
        _check_parts(probe)
        built += 1
    assert built >= 2  # the jittered Fibonacci sets are buildable


def test_wall_thickness_measured_matches_bound():
    probe = build_probe(
        preset("14d-indoor"), ProbeParameters(kernel_radius_mm=7.0, patch_radius_mm=2.0)
    )
    measured = probe.checks["min_wall_between_tunnels_mm"]
    bound = probe.checks["wall_between_tunnels_bound_mm"]
    assert measured >= bound * (1 - TOL_FAB["wall_below_bound_rel"])
    assert measured <= bound * (1 + TOL_FAB["wall_above_bound_rel"])


def test_kernel_face_inradius_closed_form():
    from probeopt.fabricate._kernel import unit_kernel

    # normals = directions: the inradius about n_i is min_j tan(θ_ij / 2) over neighbour faces
    d = np.asarray(preset("14d").directions)
    kernel = unit_kernel(d)
    theta = np.arccos(np.clip(d @ d.T, -1, 1)) + np.eye(len(d)) * 10
    expected = np.tan(np.minimum(theta.min(axis=1), np.pi - 1e-9) / 2)
    np.testing.assert_allclose(kernel.inradius, expected, rtol=1e-9)
    cube = unit_kernel(np.concatenate([np.eye(3), -np.eye(3)]))
    assert math.isclose(cube.circumradius, math.sqrt(3), rel_tol=1e-12)
    assert len(cube.vertices) == 8


@pytest.mark.parametrize(
    "kwargs",
    [
        {"shell_radius_mm": -1.0},
        {"patch_radius_mm": 0.0},
        {"clearance_mm": -0.1},
        {"kernel_radius_mm": 30.0, "shell_radius_mm": 30.0},
        {"kernel_radius_mm": float("nan")},
    ],
)
def test_bad_parameters_refused(kwargs):
    with pytest.raises(FabricationError) as info:
        ProbeParameters(**kwargs)
    assert "\n" not in str(info.value)


def test_patch_too_large_refused_with_nearest(tmp_path):
    design = preset("14d")
    params = ProbeParameters(kernel_radius_mm=9.0, patch_radius_mm=6.0)
    out = tmp_path / "probe"
    with pytest.raises(FabricationError) as info:
        export_probe(design, out, parameters=params)
    assert "\n" not in str(info.value) and "try a <=" in str(info.value)
    assert not out.exists() and list(tmp_path.iterdir()) == []  # no partial files
    nearest = info.value.nearest
    assert nearest is not None and nearest.patch_radius_mm < 6.0
    _check_parts(build_probe(design, nearest))


def test_kernel_too_large_refused():
    with pytest.raises(FabricationError, match="shell wall"):
        build_probe(preset("6d"), ProbeParameters(kernel_radius_mm=20.0))


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "probe"
    return export_probe(preset("6d"), out, response=False)


def test_export_files_and_tables(exported):
    out = exported.out_dir
    for name in (
        "kernel.stl",
        "shell_top.stl",
        "shell_bottom.stl",
        "base.stl",
        "probe.3mf",
        "tables.json",
        "marker.png",
        "marker.pdf",
        "preview.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert not (out / "response.json").exists()
    for name in ("kernel", "shell_top", "shell_bottom", "base"):
        mesh = trimesh.load(out / f"{name}.stl")
        assert mesh.is_watertight and mesh.is_volume
    tables = json.loads((out / "tables.json").read_text(encoding="utf-8"))
    assert tables["schema"] == TABLES_SCHEMA
    assert len(tables["cells"]) == 6
    cell = tables["cells"][0]
    for key in (
        "direction",
        "normal",
        "solid_angle_sr",
        "cosine_integral_sr",
        "patch_center_mm",
        "patch_normal",
    ):
        assert key in cell
    # 6d: each cell is a cube face, |P_i| = 4π/6
    assert math.isclose(cell["solid_angle_sr"], 4 * math.pi / 6, rel_tol=1e-9)
    r = tables["parameters"]["kernel_radius_mm"]
    np.testing.assert_allclose(cell["patch_center_mm"], r * np.asarray(cell["normal"]), atol=1e-9)
    pose = np.asarray(tables["probe_to_marker"])
    rot = pose[:3, :3]
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(rot), 1.0)
    # the foot lands on the board plane (z = 0) at the board centre; Up is −z of the board
    foot = np.asarray(tables["assembly"]["foot_mm"])
    board = pose @ np.append(foot, 1.0)
    marker = tables["marker"]
    centre = np.array(marker["squares"]) * marker["square_mm"] / 2
    np.testing.assert_allclose(board[:3], [*centre, 0.0], atol=1e-9)
    np.testing.assert_allclose(rot @ [0, 0, 1], [0, 0, -1], atol=1e-12)


def test_3mf_two_named_materials(exported):
    path = exported.out_dir / "probe.3mf"
    scene = trimesh.load(path)
    assert sorted(scene.geometry) == ["base", "kernel", "shell_bottom", "shell_top"]
    assert all(g.is_watertight for g in scene.geometry.values())
    # The base is printed white, like the kernel: the page under the probe stays white.
    assert read_3mf_materials(path) == {
        "kernel": "kernel",
        "shell_top": "shell",
        "shell_bottom": "shell",
        "base": "kernel",
    }
    import zipfile

    model = zipfile.ZipFile(path).read("3D/3dmodel.model").decode()
    assert re.search(r'name="kernel" displaycolor="#FFFFFF', model)
    assert re.search(r'name="shell" displaycolor="#141414', model)


def test_marker_page_shows_the_footprint_off_the_markers(exported):
    """The page marks the foot's outline at the board centre (where probe_to_marker puts the
    foot) and the shell's outline about the point under the probe centre, in grey, and
    leaves every ChArUco corner detectable."""
    from probeopt.fabricate._marker import MARKER_MM, SQUARE_MM, SQUARES, corner_count

    tables = json.loads((exported.out_dir / "tables.json").read_text(encoding="utf-8"))
    marker = tables["marker"]
    fp = marker["footprint"]
    np.testing.assert_allclose(
        fp["foot_centre_mm"], [SQUARES[0] * SQUARE_MM / 2, SQUARES[1] * SQUARE_MM / 2], atol=1e-9
    )
    pose = np.array(tables["probe_to_marker"])
    np.testing.assert_allclose(fp["under_probe_centre_mm"], pose[:2, 3], atol=1e-9)
    image = cv2.imread(str(exported.out_dir / "marker.png"), cv2.IMREAD_GRAYSCALE)
    origin = np.array(marker["board_origin_on_page_mm"])

    def on_marker(xy):
        cell = np.floor(xy / SQUARE_MM)
        centre = (cell + 0.5) * SQUARE_MM
        return (cell.sum() % 2 == 1) and np.all(np.abs(xy - centre) <= MARKER_MM / 2 + 0.5)

    # Grey where the shell's outline crosses a black square or a margin, never on a marker.
    t = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    ring = np.array(fp["under_probe_centre_mm"]) + fp["shell_radius_mm"] * np.stack(
        [np.cos(t), np.sin(t)], axis=1
    )
    drawn = [image[tuple(np.round((xy + origin) * 10 - 0.5).astype(int)[::-1])] for xy in ring]
    kept = np.array([not on_marker(xy) for xy in ring])
    grey = (np.array(drawn) > 40) & (np.array(drawn) < 215)
    assert grey[kept].mean() > 0.5  # anti-aliased 3-px lines: most samples land on grey
    assert not grey[~kept].any()
    board = cv2.aruco.CharucoBoard(
        SQUARES, SQUARE_MM, MARKER_MM, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
    )
    _, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(image)
    assert len(ids) == corner_count() == marker["corners_detected"]


def test_marker_detected_and_true_scale(exported):
    from probeopt.fabricate._marker import corner_count

    image = cv2.imread(str(exported.out_dir / "marker.png"), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (2970, 2100)  # A4 at 10 px/mm
    board = cv2.aruco.CharucoBoard(
        (6, 8), 30.0, 21.0, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
    )
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(image)
    assert ids is not None and len(ids) >= corner_count() - 4
    # corner positions at true scale: board corner (30, 30) mm + the page margin, at 10 px/mm
    origin = np.array([15.0, 28.5])
    expected = (board.getChessboardCorners()[ids.ravel(), :2] + origin) * 10 - 0.5
    np.testing.assert_allclose(corners.reshape(-1, 2), expected, atol=1.5)
    pdf = (exported.out_dir / "marker.pdf").read_bytes()
    box = re.search(rb"/MediaBox \[0 0 ([\d.]+) ([\d.]+)\]", pdf)
    assert abs(float(box[1]) - 210 * 72 / 25.4) < TOL_FAB["pdf_points"]
    assert abs(float(box[2]) - 297 * 72 / 25.4) < TOL_FAB["pdf_points"]
    start = int(re.search(rb"startxref\n(\d+)", pdf)[1])
    assert pdf[start:].startswith(b"xref")
    for match in re.finditer(rb"(\d{10}) 00000 n", pdf):
        assert re.match(rb"\d+ 0 obj", pdf[int(match[1]) :])
    # The page image fills the MediaBox exactly (its `cm` matrix is the page in points), so a
    # length of n pixels prints as n / 10 mm at 100 %.
    cm = re.search(rb"q ([\d.]+) 0 0 ([\d.]+) 0 0 cm /Im0 Do Q", pdf)
    assert abs(float(cm[1]) - 210 * 72 / 25.4) < TOL_FAB["pdf_points"]
    assert abs(float(cm[2]) - 297 * 72 / 25.4) < TOL_FAB["pdf_points"]
    assert re.search(rb"/Width 2100 /Height 2970 ", pdf)


def test_marker_scale_bar_exact(exported):
    from probeopt.fabricate._marker import PRINT_NOTE, SCALE_BAR_MM

    image = cv2.imread(str(exported.out_dir / "marker.png"), cv2.IMREAD_GRAYSCALE)
    bar = exported.export.tables["marker"]["scale_bar_mm"]
    assert bar == {"left": 55.0, "right": 155.0, "top": 276.0, "length": SCALE_BAR_MM}
    assert SCALE_BAR_MM == 100.0 and "100 %" in PRINT_NOTE and "ruler" in PRINT_NOTE
    # The bar's 2 mm strip at 10 px/mm: its dark pixels span exactly 1000 columns = 100 mm.
    top = int(bar["top"] * 10)
    strip = image[top : top + 20]
    dark = np.flatnonzero((strip < 128).all(axis=0))
    assert dark[0] == 550 and dark[-1] == 1549
    # ... and nothing dark touches the strip's rows just outside its ends.
    assert (image[top : top + 20, 540:550] == 255).all()
    assert (image[top : top + 20, 1550:1560] == 255).all()
    # The 10 blocks alternate black and white along the middle row of the strip.
    middle = strip[10, 550:1550].reshape(10, 100)[:, 10:90]
    assert [bool((b < 128).all()) for b in middle] == [True, False] * 5
    # The bar lies in the margin below the board (the board ends at 28.5 + 240 mm).
    assert bar["top"] > 268.5 + 3


def test_existing_folder_refused_then_forced(tmp_path):
    out = tmp_path / "probe"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(FileExistsError):
        export_probe(preset("6d"), out, response=False)
    assert (out / "keep.txt").exists()
    result = export_probe(preset("6d"), out, response=False, force=True)
    assert not (out / "keep.txt").exists() and (out / "kernel.stl").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["probe"]  # no staging left behind
    assert result.out_dir == out


def test_export_file_modes(exported):
    # mkstemp makes private 0o600 files; an export's files are ordinary new ones.
    mask = os.umask(0)
    os.umask(mask)
    for path in exported.out_dir.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask, path.name


def test_probe_export_round_trip(exported, tmp_path):
    export = exported.export
    assert list(export.names) == list(exported.files)
    loaded = ProbeExport.load(exported.out_dir)
    assert loaded.tables == export.tables and loaded.response is None
    assert loaded.name == "6d" and loaded.k == 6 and dict(loaded.files) == {}
    assert np.array_equal(loaded.marker, export.marker)
    assert np.array_equal(loaded.preview, export.preview)
    for part in ("kernel", "shell_top", "shell_bottom", "base"):
        # STL stores float32 triangles: the loaded mesh is the written one, triangle by triangle.
        written = np.asarray(export.meshes[part].triangles, dtype=np.float32)
        assert np.array_equal(np.asarray(loaded.meshes[part].triangles, np.float32), written)
    extra = dataclasses.replace(loaded, files={"notes.txt": b"kept"})
    extra.save(tmp_path / "again")
    again = ProbeExport.load(tmp_path / "again")
    assert again.tables == export.tables and dict(again.files) == {"notes.txt": b"kept"}
    for name in ("tables.json", "marker.png", "marker.pdf", "preview.png", "kernel.stl"):
        assert (tmp_path / "again" / name).read_bytes() == (exported.out_dir / name).read_bytes()
    assert read_3mf_materials(tmp_path / "again" / "probe.3mf") == read_3mf_materials(
        exported.out_dir / "probe.3mf"
    )


def test_export_without_a_base_still_loads(exported, tmp_path):
    """A folder written before the mount had a base (no base.stl) loads, and saves as it was."""
    import shutil

    old = tmp_path / "old"
    shutil.copytree(exported.out_dir, old)
    (old / "base.stl").unlink()
    loaded = ProbeExport.load(old)
    assert "base" not in loaded.meshes and "base.stl" not in loaded.names
    assert loaded.parts == ("kernel", "shell_top", "shell_bottom")
    loaded.save(tmp_path / "again")
    assert not (tmp_path / "again" / "base.stl").exists()
    assert "base" not in read_3mf_materials(tmp_path / "again" / "probe.3mf")


def test_probe_export_refuses_bad_content(exported, tmp_path):
    export = exported.export
    with pytest.raises(ValueError, match="schema"):
        dataclasses.replace(export, tables={**export.tables, "schema": "other/1"})
    with pytest.raises(ValueError, match="kernel"):
        dataclasses.replace(export, meshes={"shell_top": None, "shell_bottom": None})
    with pytest.raises(ValueError, match=r"tables\.json"):
        dataclasses.replace(export, files={"tables.json": b"{}"})
    with pytest.raises(ValueError, match=r"no tables\.json"):
        ProbeExport.load(tmp_path)


@pytest.fixture(scope="module")
def berlin_afternoon():
    # The 14d-outdoor design of issue 20: Berlin, 21 June, 14–18 h. Its cells along the sun path
    # are too small for the default 60 mm probe.
    from probeopt.design import outdoor_preset

    return outdoor_preset(52.52, 13.405, "2026-06-21", hours=(14.0, 18.0), tz="Europe/Berlin")


def _sized(design, parameters):
    from probeopt.fabricate._cells import design_cells
    from probeopt.fabricate._kernel import unit_kernel
    from probeopt.fabricate._sizing import limits, size_parameters

    cells = design_cells(design)
    return size_parameters(limits(cells, unit_kernel(cells.normals), parameters))


@pytest.mark.slow
def test_too_big_for_the_shell_names_the_radius_that_fits(berlin_afternoon):
    with pytest.raises(FabricationError, match=r"it fits with `shell_radius_mm` 36 ") as caught:
        _sized(berlin_afternoon, ProbeParameters())
    assert caught.value.nearest.shell_radius_mm == 36.0
    # 36 mm is the smallest whole millimetre that fits.
    assert _sized(berlin_afternoon, ProbeParameters(shell_radius_mm=36.0)).patch_radius_mm >= 0.3
    with pytest.raises(FabricationError):
        _sized(berlin_afternoon, ProbeParameters(shell_radius_mm=35.0))
    # With automatic sizing of the shell (the CLI without --radius-mm) it takes that radius.
    grown = _sized(berlin_afternoon, ProbeParameters(auto_shell_radius=True))
    assert grown.shell_radius_mm == 36.0 and grown.auto_shell_radius
    # A design that fits keeps the radius it was given.
    assert _sized(preset("14d"), ProbeParameters(auto_shell_radius=True)).shell_radius_mm == 30.0


def test_stem_geometry_and_note():
    from probeopt.fabricate._stem import stem_geometry, stem_note

    tilt = math.radians(40.0)
    v = np.array([math.sin(tilt), 0.0, -math.cos(tilt)])  # leaning East
    g = stem_geometry(v, 50.0 * v)
    assert g["stem_tilt_deg"] == pytest.approx(40.0)
    assert g["stem_azimuth_deg"] == pytest.approx(90.0)
    assert g["foot_offset_mm"] == pytest.approx(50.0 * math.sin(tilt))
    note = stem_note(v, 50.0 * v)
    assert note.startswith("The stem leans 40° from straight down towards E (azimuth 90°)")
    assert "32 mm to the side" in note and "Voronoi vertex" in note


def test_export_explains_the_stem(exported):
    assembly = exported.export.tables["assembly"]
    v = np.array(assembly["stem_direction"])
    assert assembly["stem_tilt_deg"] == pytest.approx(math.degrees(math.acos(-v[2])))
    foot = np.array(assembly["foot_mm"])
    assert assembly["foot_offset_mm"] == pytest.approx(math.hypot(foot[0], foot[1]))
    assert f"{assembly['stem_tilt_deg']:.0f}° from straight down" in assembly["stem_note"]
    # preview.png: the exploded parts, then the side view of the stem beside them.
    preview = exported.export.preview
    assert preview.shape[1] > 640  # render_preview's width, plus the side view
    assert "sizing_note" not in exported.export.tables  # 6d fits at the default radius


def test_page_albedo_is_checked_or_none():
    """`page_albedo` is ρ_b in [0, 1], or None for a probe with no page under it."""
    assert ProbeParameters(page_albedo=None).page_albedo is None
    assert ProbeParameters(page_albedo=0.0).page_albedo == 0.0
    for bad in (1.5, -0.1):
        with pytest.raises(FabricationError, match="`page_albedo` must be in"):
            ProbeParameters(page_albedo=bad)
