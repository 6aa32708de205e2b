"""The command line: results, and one-line errors with exit code 2 that leave no files."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.spatial
from helpers import random_directions
from test_design import BAD_FILES

from probeopt._cli import main
from probeopt.design import SCHEMA

SUNPATH = ["--prior", "sunpath", "--lat", "47.3769", "--lon", "8.5417", "--date", "2026-06-21"]


def run(capsys, *argv):
    code = main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_preset_then_info_json(tmp_path, capsys):
    path = tmp_path / "d.json"
    assert run(capsys, "preset", "14d", "-o", path)[0] == 0
    code, out, _ = run(capsys, "info", path, "--json")
    assert code == 0
    info = json.loads(out)
    assert info["k"] == 14 and len(info["cells"]) == 14
    assert set(info["cells"][0]) == {
        "direction",
        "normal",
        "solid_angle_sr",
        "cosine_integral_sr",
        "max_angle_to_normal_deg",
    }
    total = sum(c["solid_angle_sr"] for c in info["cells"])
    assert abs(total - 4 * np.pi) < 1e-9  # the bound
    assert abs(info["total_solid_angle_sr"] - 4 * np.pi) < 1e-9


def test_info_table(tmp_path, capsys):
    path = tmp_path / "d.json"
    run(capsys, "preset", "6d", "-o", path)
    code, out, _ = run(capsys, "info", path)
    assert code == 0 and "k = 6" in out and len(out.splitlines()) == 8


@pytest.mark.parametrize("k", [4, 5, 13, 41, 97, 200])
def test_hand_written_random_designs_match_scipy(tmp_path, capsys, k):
    rng = np.random.default_rng(100 + k)
    d = random_directions(rng, k)
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"schema": SCHEMA, "directions": d.tolist()}))
    code, out, _ = run(capsys, "info", path, "--json")
    assert code == 0
    areas = [c["solid_angle_sr"] for c in json.loads(out)["cells"]]
    # 1e-9: the acceptance bound.
    np.testing.assert_allclose(
        areas, scipy.spatial.SphericalVoronoi(d).calculate_areas(), atol=1e-9
    )


def test_info_cosine_integrals_match_brute_force(tmp_path, capsys):
    """C_i from `info` against an independent Monte Carlo-free quadrature written here in numpy:
    a Fibonacci grid of 2^21 points, each assigned to its nearest direction."""
    rng = np.random.default_rng(7)
    d = random_directions(rng, 23)
    n = random_directions(rng, 23)
    n = (d + 0.8 * n) / np.linalg.norm(d + 0.8 * n, axis=-1, keepdims=True)  # tilted normals
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"schema": SCHEMA, "directions": d.tolist(), "normals": n.tolist()}))
    code, out, err = run(capsys, "info", path, "--json")
    assert code == 0, err
    c = np.array([cell["cosine_integral_sr"] for cell in json.loads(out)["cells"]])
    m = 2**21
    i = np.arange(m) + 0.5
    z = 1 - 2 * i / m
    phi = np.pi * (3 - np.sqrt(5)) * i
    w = np.stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z], -1)
    brute = np.zeros(23)
    for chunk in np.array_split(np.arange(m), 16):
        cell = np.argmax(w[chunk] @ d.T, axis=1)
        cos = np.maximum(np.sum(w[chunk] * n[cell], axis=1), 0.0)
        np.add.at(brute, cell, cos * 4 * np.pi / m)
    # Boundary pixels dominate the quadrature error: ~ perimeter × spacing (~2.4e-3 rad) / 2.
    np.testing.assert_allclose(c, brute, atol=2e-3)


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_invalid_design_files_exit_2(tmp_path, capsys, case):
    obj, _ = BAD_FILES[case]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(obj))
    for argv in (["info", path], ["plot", path, "-o", tmp_path / "p.png"]):
        code, _, err = run(capsys, *argv)
        assert code == 2
        assert str(path) in _one_line_error(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]  # no output left behind


def test_usage_errors_exit_2(tmp_path, capsys):
    cases = [
        ["preset", "7d", "-o", tmp_path / "x.json"],
        ["preset", "14d"],
        ["preset", "14d", "-o", tmp_path / "no" / "such" / "dir.json"],
        ["info", tmp_path / "missing.json"],
        ["plot", tmp_path / "missing.json", "-o", tmp_path / "p.png"],
        ["bogus"],
    ]
    for argv in cases:
        code, _, err = run(capsys, *argv)
        assert code == 2, argv
        _one_line_error(err)
    assert list(tmp_path.iterdir()) == []


def test_plot_writes_png(tmp_path, capsys):
    design = tmp_path / "d.json"
    run(capsys, "preset", "14d-indoor", "-o", design)
    code, _, err = run(capsys, "plot", design, "-o", tmp_path / "p.png")
    assert code == 0, err
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _, err = run(capsys, "plot", design, "-o", tmp_path / "p.gif")
    assert code == 2 and ".png" in _one_line_error(err)


@pytest.mark.slow
def test_design_main_job(tmp_path, capsys):
    out = tmp_path / "job"
    # The sun-path prior samples fastest; the default (indoor) is exercised by the Quick start.
    small = [*SUNPATH, "--k", "6", "--steps", "3", "--n-train", "4", "--n-test", "4"]
    code, stdout, err = run(capsys, "design", "-o", out, "--json", *small)
    assert code == 0, err
    summary = json.loads(stdout)
    for name in summary["files"]:
        assert (out / name).is_file(), name
    assert {
        "design.json",
        "evaluation.md",
        "partition.png",
        "loss_history.png",
        "export/probe.3mf",
        "export/tables.json",
    } <= set(summary["files"])
    assert [r["method"] for r in summary["rows"]][-1] == "SH-25"
    tables = json.loads((out / "export" / "tables.json").read_text(encoding="utf-8"))
    assert tables["schema"] == "probeopt.tables/1" and len(tables["cells"]) == 6
    design = json.loads((out / "design.json").read_text(encoding="utf-8"))
    assert design["prior"]["kind"] == "sunpath" and "seed" in json.dumps(design["provenance"])
    # The evaluation says that its table is the ideal basis, and how much the print leaks.
    report = (out / "evaluation.md").read_text(encoding="utf-8")
    response = json.loads((out / "export" / "response.json").read_text(encoding="utf-8"))
    leak = response["summary"]["leakage_max"]
    assert "ideal basis" in report and f"{100 * leak:.1f} % at most" in report
    code, _, err = run(capsys, "design", "-o", out, *small)
    assert code == 2 and "--force" in _one_line_error(err)


def test_export_cli(tmp_path, capsys):
    design = tmp_path / "d.json"
    run(capsys, "preset", "6d", "-o", design)
    # --calibration white keeps this fast; the default prior fit is test_response's (slow).
    code, out, err = run(
        capsys, "export", design, "-o", tmp_path / "probe", "--json", "--calibration", "white"
    )
    assert code == 0, err
    summary = json.loads(out)
    fit = json.loads((tmp_path / "probe" / "response.json").read_text(encoding="utf-8"))
    assert fit["calibration"]["fit"] == "white" and fit["calibration"]["priors"] is None
    parts = {"kernel.stl", "shell_top.stl", "shell_bottom.stl", "base.stl", "probe.3mf"}
    assert parts <= set(summary["files"])
    # The PRT tables sit beside the geometry, merged into the same tables.json.
    assert {"tables.npz", "cells_equirect.png", "prt_shading.glsl"} <= set(summary["files"])
    tables = json.loads((tmp_path / "probe" / "tables.json").read_text(encoding="utf-8"))
    assert {"sh_projection", "engines", "conversion"} <= set(tables)
    assert {"patch_center_mm", "polygon"} <= set(tables["cells"][0])
    # The kernel's material, matte white PLA, is declared and converts readings (issue 15).
    assert tables["conversion"]["albedo"] == tables["parameters"]["kernel_albedo"] == 0.8
    # 6d's automatic sizing leaks little: its geometry is kept, not searched (issue 15).
    assert not tables["geometry"]["searched"] and not summary["geometry"]["searched"]
    assert tables["geometry"]["reason"].startswith("kept"), tables["geometry"]
    scale = np.pi / (0.8 * np.asarray([c["cosine_integral_sr"] for c in tables["cells"]]))
    np.testing.assert_allclose([c["coefficient_scale_sr_inv"] for c in tables["cells"]], scale)
    bad = [
        ["--kernel-albedo", "0"],
        ["--kernel-albedo", "1.5"],
        ["--radius-mm", "-5"],
        ["--radius-mm", "10", "--kernel-radius-mm", "12"],
        ["--radius-mm", "30", "--patch-radius-mm", "20"],
        ["--min-wall-mm", "nan"],
        ["--camera-pixels", "0"],
        ["--camera-pixels", "5"],
        ["--camera-pixels", "many"],
        ["--page-albedo", "1.5"],
    ]
    for options in bad:
        code, _, err = run(capsys, "export", design, "-o", tmp_path / "bad", "--quiet", *options)
        assert code == 2, options
        line = _one_line_error(err)
        named = ("--kernel-albedo", "--camera-pixels", "--page-albedo")
        assert options[0] not in named or options[0] in line, line
        assert not (tmp_path / "bad").exists()
    code, _, err = run(capsys, "export", design, "-o", tmp_path / "probe")
    assert code == 2 and "--force" in _one_line_error(err)


def test_installed_script_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    proc = subprocess.run(
        [sys.executable, "-m", "probeopt._cli", "info", str(bad)],
        capture_output=True,
        text=True,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
        check=False,
    )
    assert proc.returncode == 2
    assert "not valid JSON" in _one_line_error(proc.stderr)


# --- solar --------------------------------------------------------------------------------

SPA_EXAMPLE = [
    "--lat", "39.742476", "--lon", "-105.1786", "--elevation", "1830.14",
    "--pressure", "820", "--temperature", "11", "--delta-t", "67",
]  # fmt: skip


def test_sun_json_reproduces_the_spa_worked_example(capsys):
    code, out, err = run(
        capsys, "sun", *SPA_EXAMPLE, "--time", "2003-10-17T12:30:30-07:00", "--json"
    )
    assert code == 0, err
    (row,) = json.loads(out)
    assert row["time"] == "2003-10-17T19:30:30Z"
    # Reda & Andreas (2004), Table A5.1, printed to 6 decimals.
    assert abs(row["apparent_zenith"] - 50.111622) < 1e-6
    assert abs(row["azimuth"] - 194.340241) < 1e-6
    assert set(row) >= {"zenith", "apparent_elevation", "elevation", "equation_of_time",
                        "declination", "hour_angle", "direction"}  # fmt: skip
    np.testing.assert_allclose(np.linalg.norm(row["direction"]), 1.0, atol=1e-12)


def test_sun_table_over_a_day(capsys):
    code, out, _ = run(capsys, "sun", "--lat", "47.3769", "--lon", "8.5417", "--date",
                       "2026-06-21", "--step", "60")  # fmt: skip
    assert code == 0 and len(out.strip().splitlines()) == 1 + 24


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--lat", "95", "--lon", "0", "--date", "2026-01-01"], "latitude"),
        (["--lat", "45", "--lon", "0", "--time", "2026-01-01T00:00"], "no UTC offset"),
        (["--lat", "45", "--lon", "0", "--time", "yesterday"], "ISO-8601"),
        (["--lat", "45", "--lon", "0", "--time", "7000-01-01T00:00Z"], "-2000..6000"),
        (["--lat", "45", "--lon", "0", "--time", "2000-01-01T00:00Z", "--pressure", "0"],
         "pressure"),
        (["--lat", "45", "--lon", "0"], "--time"),
        (["--lat", "45", "--lon", "0", "--date", "2026-02-30"], "date"),
    ],
)  # fmt: skip
def test_sun_bad_input(capsys, argv, message):
    code, _, err = run(capsys, "sun", *argv)
    assert code == 2
    assert message in _one_line_error(err)


def test_outdoor_preset_cli_and_plot(tmp_path, capsys):
    path = tmp_path / "o.json"
    code, _, err = run(capsys, "preset", "14d-outdoor", "--lat", "47.3769", "--lon", "8.5417",
                       "--date", "2026-06-21", "-o", path)  # fmt: skip
    assert code == 0, err
    design = json.loads(path.read_text(encoding="utf-8"))
    assert design["prior"]["kind"] == "sunpath" and len(design["directions"]) == 14
    assert run(capsys, "plot", path, "-o", tmp_path / "o.png")[0] == 0
    code, _, err = run(capsys, "preset", "14d-outdoor", "--lat", "78", "--lon", "15",
                       "--date", "2026-12-21", "-o", tmp_path / "night.json")  # fmt: skip
    assert code == 2 and "no daylight" in _one_line_error(err)
    code, _, err = run(capsys, "preset", "14d-outdoor", "--lat", "47", "-o", tmp_path / "x.json")
    assert code == 2 and "--lon" in _one_line_error(err)
    code, _, err = run(capsys, "preset", "14d", "--lat", "47", "-o", tmp_path / "x.json")
    assert code == 2 and "only applies" in _one_line_error(err)
    assert not (tmp_path / "night.json").exists() and not (tmp_path / "x.json").exists()


# --- lighting, optimize, evaluate, render ---------------------------------------------------


def test_sky_writes_a_map_with_the_sun_where_the_spa_puts_it(tmp_path, capsys):
    from probeopt.lighting import load_envmap
    from probeopt.solar import sun_position

    path = tmp_path / "sky.exr"
    time = "2026-06-21T10:00:00Z"
    argv = ["sky", "--lat", "47.3769", "--lon", "8.5417", "--time", time, "--height", "64"]
    assert run(capsys, *argv, "-o", path)[0] == 0
    radiance = np.asarray(load_envmap(path).radiance).sum(axis=-1)
    row, col = np.unravel_index(np.argmax(radiance), radiance.shape)
    sun = sun_position(time, 47.3769, 8.5417)
    az = (float(sun.azimuth) + 180.0) % 360.0 - 180.0
    expected = (90.0 - float(sun.apparent_elevation)) / 180 * 64 - 0.5, (az + 180) / 360 * 128 - 0.5
    assert abs(row - expected[0]) <= 1 and abs(col - expected[1]) <= 1
    code, _, err = run(capsys, *argv, "-o", tmp_path / "sky.png")
    assert code == 2 and ".exr" in _one_line_error(err)


def test_prior_preview(tmp_path, capsys):
    code, _, err = run(capsys, "prior", "preview", *SUNPATH, "-n", "2", "-o", tmp_path / "g.png")
    assert code == 0, err
    assert (tmp_path / "g.png").stat().st_size > 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--prior", "sunpath", "--lat", "47"], "--lon"),
        (["--prior", "sunpath", "--lat", "47", "--lon", "8"], "--date"),
        (["--prior", "indoor", "--lat", "47"], "only applies"),
        (["--prior", "indoor", "--hdri", "x"], "only applies"),
        (["--prior", "hdri"], "--hdri"),
        (["--prior", "moon"], "expected one of indoor, sunpath, hdri"),
    ],
)
def test_prior_options_errors(tmp_path, capsys, argv, message):
    code, _, err = run(capsys, "prior", "preview", *argv, "-o", tmp_path / "g.png")
    assert code == 2 and message in _one_line_error(err)
    assert not (tmp_path / "g.png").exists()


def test_hdri_folder_without_maps(tmp_path, capsys):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "notes.txt").write_text("no maps here")
    argv = ["--prior", "hdri", "--hdri", tmp_path / "maps", "--k", "6"]
    code, _, err = run(capsys, "optimize", *argv, "-o", tmp_path / "d.json")
    assert code == 2 and "maps" in _one_line_error(err)


def test_cli_defaults_are_the_librarys(tmp_path, monkeypatch):
    # With no options, `probeopt design` asks `probeopt.optimize.design` for exactly what a
    # Python user calling design(IndoorPrior(), 14, key=...) gets: no size or loss of its own.
    import inspect

    import equinox as eqx
    import jax

    import probeopt.optimize
    from probeopt.lighting import IndoorPrior

    class Stop(Exception):
        pass

    calls = []
    signature = inspect.signature(probeopt.optimize.design)

    def capture(prior, k, **kwargs):
        calls.append(signature.bind(prior, k, **kwargs))
        raise Stop

    monkeypatch.setattr(probeopt.optimize, "design", capture)
    with pytest.raises(Stop):
        main(["design", "-o", str(tmp_path / "job"), "--quiet"])
    with pytest.raises(Stop):
        probeopt.optimize.design(IndoorPrior(), 14, key=jax.random.key(0))
    cli, library = calls
    for bound in calls:
        bound.apply_defaults()
    differ = {"key", "progress", "n_test"}  # the seed's key; no bar; the job's own small n_test
    for name, value in library.arguments.items():
        if name not in differ:
            assert eqx.tree_equal(cli.arguments[name], value), name


def test_design_error_exits_2_on_one_line(tmp_path, capsys, monkeypatch):
    import probeopt.optimize
    from probeopt.optimize import DesignError, Outcome

    def failing(*args, **kwargs):
        raise DesignError(f"design failed: {Outcome[Outcome.constraint_violated]}")

    monkeypatch.setattr(probeopt.optimize, "design", failing)
    code, _, err = run(
        capsys, "optimize", *SUNPATH, "--k", "6", "--quiet", "-o", tmp_path / "d.json"
    )
    line = _one_line_error(err)
    assert code == 2 and line.startswith("probeopt:") and "fabrication constraints" in line
    assert not (tmp_path / "d.json").exists()


@pytest.mark.slow
def test_optimize_then_evaluate(tmp_path, capsys):
    out = tmp_path / "opt.json"
    small = ["--k", "6", "--steps", "3", "--n-train", "4", "--quiet"]
    code, _, err = run(capsys, "optimize", *SUNPATH, *small, "--camera-elevation", "5", "-o", out)
    assert code == 0, err
    design = json.loads(out.read_text(encoding="utf-8"))
    assert design["prior"]["kind"] == "sunpath" and len(design["directions"]) == 6
    assert design["camera_elevation_deg"] == [5.0, 90.0]
    preset_path = tmp_path / "6d.json"
    run(capsys, "preset", "6d", "-o", preset_path)
    # Without --prior, evaluate uses the prior recorded in the optimized design.
    code, stdout, err = run(capsys, "evaluate", out, preset_path, "-n", "4", "--json")
    assert code == 0, err
    rows = json.loads(stdout)["rows"]
    assert [r["method"] for r in rows][-1] == "SH-25" and len(rows) == 3
    for r in rows:
        assert all(np.isfinite(r[m]) and r[m] >= 0 for m in ("radiance", "shading", "shadow"))
    # The first design is paired with the others and with SH (as in the main job's table),
    # and the output says which prior it used: the one recorded in the first file.
    assert set(rows[0]["paired"]) == {"6d", "SH-25"}
    assert json.loads(stdout)["prior_source"] == f"recorded in {str(out)!r}"
    code, stdout, err = run(capsys, "evaluate", out, preset_path, "-n", "4")
    assert code == 0 and "understood: sun-path prior" in err and "recorded in" in err, err
    head = stdout.splitlines()[0]
    assert "4 held-out samples of the sun-path prior" in head and str(out) in head, head
    assert "Paired differences" in stdout and "`6d`" in stdout and "`SH-25`" in stdout, stdout
    assert " pp [" in stdout
    # One design alone is still paired, with SH.
    code, stdout, err = run(capsys, "evaluate", out, "-n", "4")
    assert code == 0 and "− `SH-25`:" in stdout, stdout
    code, _, err = run(capsys, "evaluate", preset_path, "-n", "4")
    assert code == 2 and "--prior" in _one_line_error(err)
    code, _, err = run(capsys, "optimize", *SUNPATH, "--k", "3", "-o", tmp_path / "x.json")
    assert code == 2 and "--k" in _one_line_error(err)
    assert not (tmp_path / "x.json").exists()


def test_render(tmp_path, capsys):
    design = tmp_path / "6d.json"
    run(capsys, "preset", "6d", "-o", design)
    argv = ["render", design, "--scene", "poles", *SUNPATH, "--spp", "2", "--size", "24x24"]
    code, _, err = run(capsys, *argv, "--quiet", "-o", tmp_path / "r")
    assert code == 0, err
    assert (tmp_path / "r" / "comparison.png").is_file()
    assert (tmp_path / "r" / "metrics.json").is_file()
    code, _, err = run(capsys, "render", design, "-o", tmp_path / "r2")
    assert code == 2 and "--env" in _one_line_error(err)
    code, _, err = run(capsys, "render", design, "--scene", tmp_path / "nope.obj", *SUNPATH,
                       "--quiet", "-o", tmp_path / "r3")  # fmt: skip
    assert code == 2 and "nope.obj" in _one_line_error(err)
    assert not (tmp_path / "r2").exists() and not (tmp_path / "r3").exists()


def test_render_reconstruction_flag(tmp_path, capsys):
    # --reconstruction: comma-separated or repeated, one render per design and name, the
    # piecewise one under the design's own name; one with a prior needs --prior.
    design = tmp_path / "6d.json"
    run(capsys, "preset", "6d", "-o", design)
    argv = ["render", design, "--scene", "poles", *SUNPATH, "--spp", "2", "--size", "24x24",
            "--rays", "8", "--quiet", "--json"]  # fmt: skip
    code, out, err = run(capsys, *argv, "--reconstruction", "piecewise,sun",
                         "--reconstruction", "sun", "-o", tmp_path / "r")  # fmt: skip
    assert code == 0, err
    assert list(json.loads(out)["metrics"]) == ["6d", "6d (sun)", "SH-25"]
    info = json.loads((tmp_path / "r" / "metrics.json").read_text(encoding="utf-8"))["info"]
    assert info["reconstructions"]["6d (sun)"]["reconstruction"]["name"] == "sun"
    sky = tmp_path / "sky.exr"
    from probeopt.lighting.images import write_hdr_image

    write_hdr_image(sky, np.ones((8, 16, 3), np.float32))
    for value in ("prior", "sun,sun+prior"):
        code, out, err = run(capsys, "render", design, "--env", sky, "--reconstruction", value,
                             "-o", tmp_path / "bad")  # fmt: skip
        line = _one_line_error(err)
        assert code == 2 and line.startswith("probeopt") and "--prior" in line, line
        assert "--reconstruction" in line and out == ""
    code, _, err = run(capsys, *argv, "--reconstruction", "sun,,prior", "-o", tmp_path / "bad")
    assert code == 2 and "--reconstruction" in _one_line_error(err)
    assert not (tmp_path / "bad").exists()


def test_render_camera_flags(tmp_path, capsys):
    from probeopt.lighting.images import write_hdr_image

    design, sky = tmp_path / "6d.json", tmp_path / "sky.exr"
    run(capsys, "preset", "6d", "-o", design)
    write_hdr_image(sky, np.ones((8, 16, 3), np.float32))
    argv = ["render", design, "--env", sky, "--spp", "1", "--rays", "4", "--size", "12x8",
            "--quiet"]  # fmt: skip
    camera = ["--camera-position", "3,-4,2", "--camera-target", "0,0,0.5", "--fov", "25"]
    code, _, err = run(capsys, *argv, *camera, "-o", tmp_path / "r")
    assert code == 0, err
    info = json.loads((tmp_path / "r" / "metrics.json").read_text(encoding="utf-8"))["info"]
    assert info["camera"] == {
        "position": [3.0, -4.0, 2.0],
        "look_at": [0.0, 0.0, 0.5],
        "up": [0.0, 0.0, 1.0],
        "fov_deg": 25.0,
        "width": 12,
        "height": 8,
    }
    bad = [
        ("--camera-position", "1,2"),
        ("--camera-target", "0,0,nan"),
        ("--camera-up", "up"),
        ("--fov", "180"),
        ("--fov", "0"),
        ("--camera-target", "3,-4,2"),  # where the eye is
        ("--camera-up", "3,-4,1.5"),  # along the viewing direction
    ]
    for flag, value in bad:
        code, _, err = run(capsys, *argv, *camera, flag, value, "-o", tmp_path / "bad")
        line = _one_line_error(err)
        assert code == 2 and line.startswith("probeopt") and flag in line, (flag, value, line)
    assert not (tmp_path / "bad").exists()
    # --help states the default camera and its frame.
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--camera-position X,Y,Z" in text and "--fov DEG" in text
    assert "ENU (x East, y North, z Up)" in text and "azimuth 160 deg" in text


def test_bad_environment_files_exit_2(tmp_path, capsys):
    from probeopt.lighting.images import write_hdr_image

    good = np.ones((8, 16, 3), np.float32)
    write_hdr_image(tmp_path / "good.exr", good)
    data = (tmp_path / "good.exr").read_bytes()
    cases = {
        "truncated.exr": data[: len(data) // 2],
        "garbage.hdr": b"not an image at all",
        "notes.png": b"\x89PNG\r\n\x1a\n",
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
    write_hdr_image(tmp_path / "square.exr", np.ones((8, 8, 3), np.float32))
    design = tmp_path / "6d.json"
    run(capsys, "preset", "6d", "-o", design)
    for name in [*cases, "square.exr"]:
        code, _, err = run(capsys, "render", design, "--env", tmp_path / name, "--quiet",
                           "-o", tmp_path / "out")  # fmt: skip
        assert code == 2, name
        assert name in _one_line_error(err)
        folder = tmp_path / "maps"
        folder.mkdir(exist_ok=True)
        (folder / name).write_bytes((tmp_path / name).read_bytes())
        code, _, err = run(capsys, "prior", "preview", "--prior", "hdri", "--hdri", folder,
                           "-n", "1", "-o", tmp_path / "g.png")  # fmt: skip
        assert code == 2, name
        _one_line_error(err)
        (folder / name).unlink()
    assert not (tmp_path / "out").exists() and not (tmp_path / "g.png").exists()


def test_evaluate_defaults_are_the_librarys(tmp_path, capsys, monkeypatch):
    # Without -n and --sh, `probeopt evaluate` passes neither: compare_designs' own defaults
    # (N_HELD_OUT environments, SH_BASELINES) are the only statement of them.
    import probeopt.optimize

    class Stop(Exception):
        pass

    calls = []

    def capture(designs, prior, **kwargs):
        calls.append(kwargs)
        raise Stop

    design = tmp_path / "6d.json"
    run(capsys, "preset", "6d", "-o", design)
    monkeypatch.setattr(probeopt.optimize, "compare_designs", capture)
    with pytest.raises(Stop):
        main(["evaluate", str(design), "--prior", "indoor"])
    with pytest.raises(Stop):
        main(["evaluate", str(design), "--prior", "indoor", "-n", "8", "--sh", "9"])
    assert set(calls[0]) == {"key", "paired", "pair_sh"}  # one design: paired with SH
    assert calls[0]["paired"] == "6d" and calls[0]["pair_sh"] is True
    assert calls[1]["n"] == 8 and list(calls[1]["sh_lmax"]) == [2]


def test_plot_draws_the_sun_path_of_a_date_range_prior(tmp_path, capsys):
    # A design whose sun-path prior names its days as a range (`--dates A..B`) has no `dates`
    # list: the plot rebuilds the prior from its record (it crashed on list(None) before).
    import jax

    jax.config.update("jax_enable_x64", True)
    from probeopt.design import ProbeDesign, preset, save_design
    from probeopt.lighting import SunPathPrior

    prior = SunPathPrior(
        52.52, 13.405, date_range=("2026-06-01", "2026-06-03"), hours=(14, 18), tz="Europe/Berlin"
    )
    assert prior.describe()["dates"] is None
    base = preset("14d")
    path = tmp_path / "berlin.json"
    save_design(ProbeDesign(base.directions, base.normals, prior=prior.describe()), path)
    assert main(["plot", str(path), "-o", str(tmp_path / "berlin.png")]) == 0
    assert (tmp_path / "berlin.png").stat().st_size > 10_000


_ZURICH_NOON = ["--lat", "47.3769", "--lon", "8.5417", "--time", "2026-06-21T11:00Z"]


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["sun", "--lat", "10", "--lon", "500", "--time", "2026-06-21T12:00Z"], "--lon"),
        (["design", "-o", "{out}", "--k", "3", "--quiet"], "--k"),
        (["design", "-o", "{out}", "--anchor", "-1", "--quiet"], "--anchor"),
        (["optimize", "--k", "6", "--anchor", "inf", "-o", "{out}.json"], "--anchor"),
        (["sky", *_ZURICH_NOON, "--turbidity", "50", "-o", "{out}.exr"], "--turbidity"),
        (["sky", *_ZURICH_NOON, "--ground-albedo", "5", "-o", "{out}.exr"], "--ground-albedo"),
    ],
)
def test_out_of_range_values_are_refused_up_front(tmp_path, capsys, argv, flag):
    # One line starting `probeopt`, naming the flag, exit 2, before any work is announced.
    argv = [a.format(out=tmp_path / "job") for a in argv]
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("probeopt") and flag in lines[0], lines
    assert "optimizing" not in captured.err + captured.out
    assert not list(tmp_path.iterdir())


def test_hours_need_a_zone(tmp_path, capsys):
    # "14-18" names different instants in every zone: --hours without --tz is refused, with
    # the flags named, before any sun path is computed.
    argv = ["--lat", "52.52", "--lon", "13.405", "--date", "2026-06-21", "--hours", "14-18"]
    code, _, err = run(capsys, "preset", "14d-outdoor", *argv, "-o", tmp_path / "o.json")
    line = _one_line_error(err)
    assert code == 2 and "--hours" in line and "--tz" in line
    code, _, err = run(
        capsys, "optimize", "--prior", "sunpath", *argv, "--k", "6", "-o", tmp_path / "d.json"
    )
    assert code == 2 and "--tz" in _one_line_error(err)
    assert not list(tmp_path.iterdir())


def test_anchor_flag_reaches_design_and_unset_is_the_library_default():
    from probeopt._cli import _build_parser
    from probeopt._cli._options import _design_anchor

    parser = _build_parser()
    optimize = ["optimize", "--prior", "indoor", "--k", "6", "-o", "d.json"]
    for command in (optimize, ["design", "-o", "job"]):
        assert _design_anchor(parser.parse_args([*command, "--anchor", "0.25"])) == {"anchor": 0.25}
        assert _design_anchor(parser.parse_args(command)) == {}  # design() takes its default


def test_keep_orientation_turns_the_random_yaw_off(tmp_path):
    import numpy as np

    from probeopt._cli import _build_parser
    from probeopt._cli._options import _prior_from_args
    from probeopt.lighting import EnvMap, save_envmap

    save_envmap(tmp_path / "site.exr", EnvMap(np.ones((8, 16, 3), np.float32)))
    base = ["prior", "preview", "--prior", "hdri", "--hdri", str(tmp_path), "-o", "g.png"]
    parse = _build_parser().parse_args
    assert _prior_from_args(parse(base)).random_yaw
    assert not _prior_from_args(parse([*base, "--keep-orientation"])).random_yaw
    with pytest.raises(Exception, match="--keep-orientation only applies to --prior hdri"):
        _prior_from_args(
            parse(["prior", "preview", "--prior", "indoor", "--keep-orientation", "-o", "g"])
        )


#: Every command that reads environment maps, with the arguments it needs besides the maps.
MAP_COMMANDS = {
    "design": ["design", "-o", "out"],
    "optimize": ["optimize", "--k", "6", "-o", "d.json"],
    "evaluate": ["evaluate", "d.json"],
    "prior preview": ["prior", "preview", "-o", "g.png"],
    "render": ["render", "d.json", "-o", "out"],
}


def _sun_map(height=32):
    """A dim map with one bright pixel at (azimuth 30°, elevation 40°), in probeopt's layout,
    and that pixel centre's direction (closed form)."""
    import numpy as np

    from probeopt.lighting import EnvMap

    image = np.full((height, 2 * height, 3), 0.05, np.float32)
    r, c = int((90.0 - 40.0) / 180.0 * height), int((30.0 + 180.0) / 360.0 * 2 * height)
    image[r, c] = 5e4
    az = np.radians(360.0 * (c + 0.5) / (2 * height) - 180.0)
    el = np.radians(90.0 - 180.0 * (r + 0.5) / height)
    return EnvMap(image), np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


@pytest.mark.parametrize("command", list(MAP_COMMANDS))
def test_every_map_command_takes_the_libraries_conventions(tmp_path, capsys, command):
    from probeopt._cli import _build_parser
    from probeopt.lighting.images import CONVENTIONS

    argv = [*MAP_COMMANDS[command], "--prior", "hdri", "--hdri", str(tmp_path)]
    for convention in CONVENTIONS:
        args = _build_parser().parse_args([*argv, "--convention", convention])
        assert args.convention == convention
    code, _, err = run(capsys, *argv, "--convention", "maya")
    assert code == 2 and "--convention" in _one_line_error(err) and "blender" in err
    assert not list(tmp_path.iterdir())


def test_convention_blender_reads_the_sun_where_probeopt_has_it(tmp_path, capsys):
    import numpy as np

    from probeopt._cli import _build_parser
    from probeopt._cli._options import _prior_from_args
    from probeopt.lighting import save_envmap

    env, direction = _sun_map()
    (tmp_path / "p").mkdir()
    (tmp_path / "b").mkdir()
    save_envmap(tmp_path / "p" / "site.exr", env)
    save_envmap(tmp_path / "b" / "site.exr", env, convention="blender")
    parse = _build_parser().parse_args
    base = ["prior", "preview", "--prior", "hdri", "--keep-orientation", "-o", "g.png"]
    suns = {}
    for name, folder, extra in (
        ("probeopt", "p", []),
        ("blender", "b", ["--convention", "blender"]),
        ("misread", "b", []),
    ):
        prior = _prior_from_args(parse([*base, "--hdri", str(tmp_path / folder), *extra]))
        suns[name] = np.asarray(prior.describe()["suns"][0]["direction"])
    np.testing.assert_array_equal(suns["blender"], suns["probeopt"])
    # A one-pixel sun: its centroid is the pixel centre, to float32 rounding.
    np.testing.assert_allclose(suns["blender"], direction, atol=1e-6)
    # Without --convention the Blender file is read a quarter-turn off (90° of azimuth).
    azimuth = lambda d: np.degrees(np.arctan2(d[0], d[1]))
    assert azimuth(suns["blender"]) - azimuth(suns["misread"]) == pytest.approx(90.0, abs=1e-4)
    assert prior.describe()["convention"] == "probeopt"
    with pytest.raises(Exception, match=r"--convention only applies to --prior hdri"):
        _prior_from_args(parse(["prior", "preview", "--prior", "indoor", "--convention",
                                "blender", "-o", "g.png"]))  # fmt: skip


def test_render_env_is_read_in_the_given_convention(tmp_path, capsys, monkeypatch):
    import probeopt.lighting

    class Stop(Exception):
        pass

    seen = {}

    def fake_load(path, **kwargs):
        seen.update(path=path, **kwargs)
        raise Stop

    monkeypatch.setattr(probeopt.lighting, "load_envmap", fake_load)
    design = tmp_path / "d.json"
    run(capsys, "preset", "6d", "-o", design)
    argv = ["render", design, "--env", tmp_path / "m.exr", "-o", tmp_path / "out", "--quiet"]
    with pytest.raises(Stop):
        main(list(map(str, [*argv, "--convention", "threejs"])))
    assert seen == {"path": tmp_path / "m.exr", "convention": "threejs"}
    code, _, err = run(capsys, *argv, "--hdri-units", "absolute")
    assert code == 2 and "--hdri-units only applies to --prior hdri" in _one_line_error(err)


def test_lossy_maps_warn_once_and_say_relative(tmp_path, capsys):
    import numpy as np

    from probeopt.lighting.images import NEGATIVE_TOLERANCE

    env, _ = _sun_map(16)
    image = np.array(env.radiance)
    image[12, 3, 0] = -0.5 * NEGATIVE_TOLERANCE * float(image.max())  # ringing: clamped
    maps = tmp_path / "maps"
    maps.mkdir()
    np.save(maps / "lossy.npy", image)  # .npy is read when named, not from a folder
    np.save(maps / "signed.npy", -image)
    gallery = tmp_path / "g.png"
    argv = ["prior", "preview", "--prior", "hdri", "-n", "1", "--height", "8", "-o", gallery]
    code, _, err = run(capsys, *argv, "--hdri", maps / "lossy.npy")
    assert code == 0 and gallery.is_file()
    lines = [line for line in err.strip().splitlines() if "warning" in line]  # no stage lines
    assert len(lines) == 1 and lines[0].startswith("probeopt: warning: "), err
    assert "lossy.npy" in lines[0] and "clamped 1 small negative values" in lines[0]
    # Real negatives are refused, the file named.
    code, _, err = run(capsys, *argv, "--force", "--hdri", maps / "signed.npy")
    assert code == 2 and "signed.npy" in _one_line_error(err) and "negative" in err


def test_design_file_and_echo_say_relative_units(tmp_path, capsys):
    from probeopt._cli._optimize import _prior_line
    from probeopt.lighting import HDRIPrior, save_envmap

    env, _ = _sun_map(16)
    save_envmap(tmp_path / "site.exr", env)
    prior = HDRIPrior(tmp_path / "site.exr", resolution=8)
    assert prior.describe()["units"] == "relative"
    assert "relative units" in _prior_line(prior)
    calibrated = HDRIPrior(tmp_path / "site.exr", resolution=8, units="absolute")
    assert "absolute units" in _prior_line(calibrated)
    # The flag sets the library's option; the design file records `describe()` whole
    # (probeopt.optimize.design: prior=prior.describe()).
    from probeopt._cli import _build_parser
    from probeopt._cli._options import _prior_from_args

    base = ["optimize", "--k", "6", "-o", "d.json", "--prior", "hdri", "--hdri", str(tmp_path)]
    parse = _build_parser().parse_args
    assert _prior_from_args(parse(base)).describe()["units"] == "relative"
    assert _prior_from_args(parse([*base, "--hdri-units", "absolute"])).units == "absolute"
    code, _, err = run(capsys, "optimize", "--k", "6", "-o", tmp_path / "d.json", "--prior",
                       "indoor", "--hdri-units", "absolute")  # fmt: skip
    assert code == 2 and "--hdri-units only applies" in _one_line_error(err)


def test_render_without_openexr_fails_up_front(tmp_path, capsys, monkeypatch):
    # A plain install without the [hdr] extra: render refuses before any work, names the
    # package and the install command, and leaves nothing behind.
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "OpenEXR" else find_spec(name, *a),
    )
    design = tmp_path / "6d.json"
    run(capsys, "preset", "6d", "-o", design)
    out = tmp_path / "render"
    code, _, err = run(capsys, "render", design, "--scene", "poles", "--prior", "indoor", "-o", out)
    line = _one_line_error(err)
    assert code == 2 and "OpenEXR" in line and "probeopt[hdr]" in line, line
    assert not out.exists()


def test_progress_bars_leave_stdout_to_the_results(capsys):
    # `--json` output must parse: a bar draws on stderr, and only on a terminal (here, under
    # capture, neither stream gets a byte, not even the bar's closing newline).
    from probeopt._progress import progress_bar

    with progress_bar(True, 3, "work") as advance:
        advance(3)
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


def test_design_says_what_it_understood():
    # The echo names the site, the days, the clock hours with their zone and the sample counts
    # (the library's where no flag is given), before any optimisation starts.
    import jax

    jax.config.update("jax_enable_x64", True)
    from probeopt._cli import _build_parser
    from probeopt._cli._optimize import _prior_line, _sizes_line
    from probeopt._cli._options import _prior_from_args
    from probeopt.optimize import INDOOR_TRAIN

    argv = ["design", "-o", "x", "--prior", "sunpath", "--lat", "52.52", "--lon", "13.405"]
    argv += ["--dates", "2026-06-01..2026-06-03", "--hours", "14-18", "--tz", "Europe/Berlin"]
    args = _build_parser().parse_args([*argv, "--n-val", "7"])
    prior = _prior_from_args(args)
    line = _prior_line(prior)
    for part in ("52.52° N", "13.405° E", "2026-06-01..2026-06-03", "14-18 h", "Europe/Berlin"):
        assert part in line, (part, line)
    sizes = _sizes_line(args, prior, None)
    assert "k = 14: 256 training, 7 validation and 256 held-out" in sizes, sizes
    indoor = _build_parser().parse_args(["design", "-o", "x"])
    assert f"{INDOOR_TRAIN} training" in _sizes_line(indoor, _prior_from_args(indoor), 32)


def test_the_site_preset_follows_the_prior_window():
    # With --dates and --hours, the main job's 14d-outdoor is built for the first day and the
    # same clock window (it was missing, or ignored --hours), and the note says which.
    import jax

    jax.config.update("jax_enable_x64", True)
    from probeopt._cli import _build_parser
    from probeopt._cli._optimize import _comparison_presets
    from probeopt.design import outdoor_preset

    argv = ["design", "-o", "x", "--prior", "sunpath", "--lat", "52.52", "--lon", "13.405"]
    argv += ["--dates", "2026-06-01..2026-08-31", "--hours", "14-18", "--tz", "Europe/Berlin"]
    presets, notes = _comparison_presets(_build_parser().parse_args(argv), 14)
    want = outdoor_preset(52.52, 13.405, "2026-06-01", hours=(14.0, 18.0), tz="Europe/Berlin")
    np.testing.assert_array_equal(presets["14d-outdoor"].directions, want.directions)
    assert notes == [
        "`14d-outdoor`: the paper's sun-path design for 2026-06-01, 14-18 h Europe/Berlin."
    ]


def test_unwritable_output_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    # Checked up front (root passes any permission check, so the denial is simulated).
    import os

    monkeypatch.setattr(os, "access", lambda path, mode: False)
    code, _, err = run(capsys, "design", "-o", tmp_path / "job", "--quiet")
    line = _one_line_error(err)
    assert code == 2 and "cannot write in" in line and str(tmp_path) in line, line
    assert not list(tmp_path.iterdir())


def _option_actions(parser, prefix=()):
    """(argv prefix, action) of every option of every subcommand, nested ones included."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _option_actions(sub, (*prefix, name))
        elif action.option_strings and (action.type is not None or action.choices):
            yield prefix, action


def test_cli_contract_every_typed_option_refuses_a_malformed_value(tmp_path, capsys):
    # For every subcommand and every option that takes a number or one of a set: a malformed
    # value exits 2 with one line that starts with `probeopt`, names the flag as typed, and
    # leaves no output behind (argparse refuses it before the command runs).
    from probeopt._cli import _build_parser

    checked = 0
    for prefix, action in _option_actions(_build_parser()):
        if action.type is not None and getattr(action.type, "__name__", "") in {"_path", "str"}:
            continue
        # Every count and bounded number declares its range in its type (`_integer`,
        # `_number`), so that argparse refuses it before the command runs; raw int/float
        # would let "-1" through to the work.
        assert action.type not in (int, float), (prefix, action.option_strings)
        values = ["not-a-value"]
        if action.type is not None and getattr(action.type, "__name__", "") != "_sh_list":
            values.append("nan")
        values += [v for v in [getattr(action.type, "out_of_range", None)] if v is not None]
        for value in values:
            for flag in action.option_strings:
                code, out, err = run(capsys, *prefix, f"{flag}={value}")
                line = _one_line_error(err)
                assert code == 2 and line.startswith("probeopt: ") and flag in line, (
                    prefix,
                    flag,
                    value,
                    line,
                )
                assert "usage:" not in err and out == ""
                checked += 1
    assert checked >= 250  # every typed option, as typed, of every command (260 today)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv, words",
    [
        (["design", "--k", "x"], ["--k", "whole number", "'x'"]),
        (["design", "--prior", "attic"], ["--prior", "indoor, sunpath, hdri", "'attic'"]),
        (["preset", "14d"], ["-o/--output"]),
        (["design", "--no-such-flag"], ["--no-such-flag"]),
        (["optimize", "--k"], ["--k", "value"]),
        (["bogus"], ["command", "'bogus'"]),
    ],
)
def test_argparse_errors_are_one_project_line(capsys, argv, words):
    code, out, err = run(capsys, *argv)
    line = _one_line_error(err)
    assert code == 2 and out == "" and line.startswith("probeopt: "), line
    assert "usage:" not in err and "error:" not in line, line
    for word in words:
        assert word in line, (word, line)


def test_help_still_works(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["design", "--help"])
    assert exit_.value.code == 0 and "--n-train" in capsys.readouterr().out


def _single_file_commands(tmp_path):
    design = tmp_path / "d.json"
    assert main(["preset", "6d", "-o", str(design)]) == 0
    return design, {
        "preset": lambda out: ["preset", "6d", "-o", out],
        "plot": lambda out: ["plot", design, "-o", out],
    }


def test_an_existing_output_file_needs_force(tmp_path, capsys):
    # One rule for every command: an existing output file (or non-empty folder) is refused
    # unless --force, before any work; with --force it is replaced.
    design, commands = _single_file_commands(tmp_path)
    for name, argv in commands.items():
        out = tmp_path / f"{name}.{'png' if name == 'plot' else 'json'}"
        out.write_bytes(b"mine")
        code, _, err = run(capsys, *argv(out))
        line = _one_line_error(err)
        assert code == 2 and "--force" in line and str(out) in line, line
        assert out.read_bytes() == b"mine"
        code, _, err = run(capsys, *argv(out), "--force")
        assert code == 0, err
        assert out.read_bytes() != b"mine"
    folder = tmp_path / "export"
    folder.mkdir()
    (folder / "mine.txt").write_text("x")
    code, _, err = run(capsys, "export", design, "-o", folder, "--quiet")
    assert code == 2 and "--force" in _one_line_error(err)


@pytest.mark.parametrize(
    "argv",
    [
        ["preset", "6d", "-o", "{missing}/d.json"],
        ["plot", "{design}", "-o", "{missing}/p.png"],
        ["export", "{design}", "-o", "{missing}/probe", "--quiet"],
        ["design", "-o", "{missing}/job", "--quiet"],
        ["optimize", "--prior", "indoor", "--k", "6", "-o", "{missing}/d.json"],
        ["sky", "--lat", "1", "--lon", "1", "--time", "2026-06-21T12:00Z", "-o", "{missing}/s.hdr"],
        ["prior", "preview", "--prior", "indoor", "-o", "{missing}/g.png"],
    ],
)
def test_a_missing_output_folder_is_refused_for_every_command(tmp_path, capsys, argv):
    # The other half of the rule: the folder that holds an output must exist (never created).
    design = tmp_path / "d.json"
    assert main(["preset", "6d", "-o", str(design)]) == 0
    missing = tmp_path / "no" / "such"
    argv = [a.format(missing=missing, design=design) for a in argv]
    code, out, err = run(capsys, *argv)
    line = _one_line_error(err)
    assert code == 2 and "does not exist" in line and str(missing) in line and out == "", line
    assert not (tmp_path / "no").exists()


def test_ctrl_c_ends_cleanly_with_130(tmp_path):
    # SIGINT in the middle of the optimizer (XLA running a chunk of steps, or between two): exit
    # 130, the one line, no traceback or crash, and no output or staging file left behind.
    import signal

    out = tmp_path / "d.json"
    argv = ["optimize", *SUNPATH, "--k", "6", "--steps", "100000", "--n-train", "4"]
    # A background job may start with SIGINT ignored; a user's terminal never does: the
    # child puts Python's own handler back before it runs the command line as its script.
    script = (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv[0] = 'probeopt'; runpy.run_module('probeopt._cli', run_name='__main__')"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script, *argv, "--n-val", "4", "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        encoding="utf-8",
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
    )
    try:
        first = proc.stderr.readline()  # the "understood:" line: parsing is done, work begins
        assert first.startswith("probeopt: understood:"), first
        import time

        time.sleep(3.0)  # into sampling, compiling or the steps; any of them must stop cleanly
        proc.send_signal(signal.SIGINT)
        stdout, rest = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, (proc.returncode, rest)
    # The stage lines it had reached (a pipe gets them), then the one line.
    lines = rest.strip().splitlines()
    assert lines[-1] == "probeopt: interrupted" and "Traceback" not in rest, rest
    assert all(line.startswith("probeopt: ") for line in lines), rest
    assert stdout == "" and list(tmp_path.iterdir()) == []


def test_ctrl_c_inside_a_finalizer_still_ends_with_the_one_line(tmp_path):
    # Ctrl-C can land where Python cannot raise it (XLA's gc callback, a __del__): Python would
    # print "Exception ignored in ..." and lose it. The script's unraisable hook ends the run
    # with the one line and 130 instead, and removes staging files (CI caught the gc case).
    script = (
        "import sys, threading\n"
        "from probeopt._cli._interrupt import watch_interrupts\n"
        "from probeopt._atomic import atomic_path\n"
        "watch_interrupts(threading.Event())\n"
        "class Finalizer:\n"
        "    def __del__(self):\n"
        "        raise KeyboardInterrupt\n"
        f"with atomic_path({str(tmp_path / 'out.txt')!r}) as staged:\n"
        "    open(staged, 'w').write('half')\n"
        "    Finalizer()\n"
        "    print('not reached')\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, encoding="utf-8"
    )
    assert proc.returncode == 130, (proc.returncode, proc.stderr)
    assert proc.stderr.strip().splitlines() == ["probeopt: interrupted"], proc.stderr
    assert proc.stdout == "" and list(tmp_path.iterdir()) == []


def test_progress_events_reach_a_callable_and_the_display():
    # The optimizer's stages reach a caller's callable as {"stage": ...}; the display draws
    # stages and steps (here on a console that is not a terminal: nothing is written).
    import io

    from rich.console import Console
    from rich.progress import Progress

    from probeopt._progress import StepDisplay, progress_columns
    from probeopt.optimize._progress import Reporter

    events = []
    reporter = Reporter(events.append, steps=2)
    reporter.stage("sampling")
    reporter.start(0, "random-0", [])(0.5, 0.0)
    assert events == [
        {"stage": "sampling"},
        {"start": 0, "name": "random-0", "step": 1, "steps": 2, "loss": 0.5, "penalty": 0.0},
    ]
    progress = Progress(*progress_columns(), console=Console(file=io.StringIO(), width=100))
    display = StepDisplay(progress)
    for event in events:
        display(event)
    assert [t.description for t in progress.tasks] == ["start 0 (random-0)"]
    assert progress.tasks[0].completed == 1
    display.close()


_SUN = ["--prior", "sunpath", "--lat", "47.4", "--lon", "8.5"]


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["sun", "--lat", "1", "--lon", "1", "--time", "garbage"], "--time"),
        (["sun", "--lat", "1", "--lon", "1", "--date", "garbage"], "--date"),
        (
            ["preset", "14d-outdoor", "--lat", "1", "--lon", "1", "--date", "x", "-o", "{o}.json"],
            "--date",
        ),
        (["optimize", *_SUN, "--date", "2026-06-21", "--hours", "x", "--tz", "UTC"], "--hours"),
        (["optimize", *_SUN, "--date", "2026-06-21", "--hours", "9-17", "--tz", "Mars/X"], "--tz"),
        (["optimize", *_SUN, "--dates", "2026-06-21"], "--dates"),
        (
            ["optimize", *_SUN, "--date", "2026-06-21", "--camera-elevation", "x"],
            "--camera-elevation",
        ),
        (
            ["optimize", *_SUN, "--date", "2026-06-21", "--camera-elevation", "50,20"],
            "--camera-elevation",
        ),
        (
            ["optimize", *_SUN, "--date", "2026-06-21", "--camera-elevation", "10,20,30"],
            "--camera-elevation",
        ),
        (["sky", "--lat", "1", "--lon", "1", "--time", "garbage", "-o", "{o}.exr"], "--time"),
    ],
)
def test_cli_contract_text_options(tmp_path, capsys, argv, flag):
    # Options whose text the command parses itself: the one line names the flag as typed,
    # not the library's argument name.
    argv = [a.format(o=tmp_path / "out") for a in argv]
    if argv[0] == "optimize":
        argv += ["--k", "6", "-o", str(tmp_path / "out.json")]
    code, out, err = run(capsys, *argv)
    line = _one_line_error(err)
    assert code == 2 and line.startswith("probeopt") and flag in line, line
    assert "`" + flag.removeprefix("--") + "`" not in line and out == ""
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["design", "optimize", "evaluate"])
def test_reconstruction_flag_refuses_unknown_names_before_work(tmp_path, capsys, command):
    design = tmp_path / "6d.json"
    run(capsys, "preset", "6d", "-o", design)
    argv = {
        "design": ["design", "-o", tmp_path / "job"],
        "optimize": ["optimize", "--k", "6", "-o", tmp_path / "d.json"],
        "evaluate": ["evaluate", design],
    }[command]
    code, out, err = run(capsys, *argv, "--prior", "indoor", "--reconstruction", "smooth")
    assert code == 2 and not out
    line = _one_line_error(err)
    assert line.startswith("probeopt") and "--reconstruction" in line and "sun+prior" in line
    assert not (tmp_path / "job").exists() and not (tmp_path / "d.json").exists()


@pytest.fixture(scope="module")
def cli_maps(tmp_path_factory):
    from probeopt.lighting.images import write_hdr_image
    from probeopt.sphere import equirect_directions

    folder = tmp_path_factory.mktemp("cli_maps")
    d = np.asarray(equirect_directions(16))
    for i in range(4):
        image = (1.2 + d[..., :1] * np.cos(i) + d[..., 1:2] * np.sin(i)) * [1.0, 0.9, 0.8]
        write_hdr_image(folder / f"m{i}.exr", image.astype(np.float32))
    return folder


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--test-fraction", "1.5"], "probeopt: --test-fraction"),
        (["--test-fraction", "-0.5"], "probeopt: --test-fraction"),
        (["--test-files", "moon.exr"], "probeopt: --test-files: no file named 'moon.exr'"),
        (["--test-files", "4"], "probeopt: --test-files must be a count in [0, 3]"),
        (["--test-files", "1", "--test-fraction", "0"], "probeopt: give --test-files or"),
    ],
)
def test_hdri_split_flags_errors(cli_maps, tmp_path, capsys, flags, message):
    argv = ["--prior", "hdri", "--hdri", cli_maps, *flags, "--k", "6"]
    code, _, err = run(capsys, "optimize", *argv, "-o", tmp_path / "d.json")
    assert code == 2 and _one_line_error(err).startswith(message)
    assert not (tmp_path / "d.json").exists()
    if message.endswith("--test-fraction"):
        return  # refused while parsing, whatever the prior
    code, _, err = run(
        capsys, "optimize", "--prior", "indoor", "--k", "6", *flags, "-o", tmp_path / "d.json"
    )
    assert code == 2 and "only applies to --prior hdri" in _one_line_error(err)


@pytest.mark.slow
@pytest.mark.parametrize("held_out", ["0", "m3.exr"])
def test_optimize_hdri_reports_train_and_held_out_files(cli_maps, tmp_path, capsys, monkeypatch,
                                                        held_out):  # fmt: skip
    import probeopt.optimize
    from probeopt.sphere import fibonacci_grid

    real = probeopt.optimize.design
    # The library's run at test sizes: a coarse grid and few held-out samples.
    monkeypatch.setattr(
        probeopt.optimize,
        "design",
        lambda *a, **kw: real(*a, **{**kw, "grid": fibonacci_grid(512), "n_test": 8}),
    )
    small = ["--k", "6", "--steps", "3", "--n-train", "8", "--n-val", "8"]
    argv = ["--prior", "hdri", "--hdri", cli_maps, "--test-files", held_out, *small]
    code, out, err = run(capsys, "optimize", *argv, "-o", tmp_path / "d.json")
    assert code == 0, err
    assert "training-file errors: shading" in out
    if held_out == "0":
        assert "no held-out file (every map trains), so no held-out error" in out
        assert "all 4 files train" in err
    else:
        assert "held-out-file errors: shading" in out and "3-fold validation" in out
        assert "cross-validated loss" in out
    code, out, _ = run(capsys, "optimize", *argv, "--json", "-o", tmp_path / "e.json")
    summary = json.loads(out)
    assert (summary["test"] is None) == (held_out == "0") and summary["validation"]


@pytest.mark.slow
def test_export_too_big_for_the_given_radius_names_the_flag(tmp_path, capsys):
    # Issue 20: 14d-outdoor for a Berlin summer afternoon does not fit at R = 30 mm. With
    # --radius-mm given, the one-line error names the flag and the value that fits; without it,
    # the export raises the radius (tests/test_fabricate.py checks the sizing itself).
    design = tmp_path / "d.json"
    argv = ["--lat", "52.52", "--lon", "13.405", "--date", "2026-06-21", "--hours", "14-18"]
    code, _, err = run(
        capsys, "preset", "14d-outdoor", *argv, "--tz", "Europe/Berlin", "-o", design
    )
    assert code == 0, err
    out = tmp_path / "out"
    code, _, err = run(capsys, "export", design, "-o", out, "--radius-mm", "30", "--quiet")
    line = _one_line_error(err)
    assert code == 2 and "it fits with --radius-mm 36 (a 72 mm probe)" in line
    assert not (tmp_path / "out").exists()
    from probeopt._cli import _build_parser as _parser
    from probeopt._cli._options import _parameters

    given = _parser().parse_args(["export", str(design), "-o", "x", "--radius-mm", "31"])
    assert not _parameters(given).auto_shell_radius
    default = _parser().parse_args(["export", str(design), "-o", "x"])
    assert _parameters(default).auto_shell_radius


def test_compilation_cache_folder(monkeypatch, tmp_path):
    """The command line's persistent compilation cache: $PROBEOPT_JAX_CACHE (or off), else the
    XDG cache folder, else ~/.cache."""
    from probeopt._jax_cache import CACHE_ENV, compilation_cache_dir

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "c"))
    assert compilation_cache_dir() == tmp_path / "c"
    for off in ("0", "off", ""):
        monkeypatch.setenv(CACHE_ENV, off)
        assert compilation_cache_dir() is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compilation_cache_dir() == tmp_path / "xdg" / "probeopt" / "jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert compilation_cache_dir() == tmp_path / "home" / ".cache" / "probeopt" / "jax"


def test_compile_tally_counts_a_new_program_once():
    """`CompileTally` (bench_design's and --compile-report's split): a program never seen before
    is one XLA compilation with its tracing; running it again compiles nothing."""
    import time

    import jax
    import jax.numpy as jnp

    from probeopt._jax_cache import CompileTally

    tally = CompileTally()
    # A constant of its own: a program no earlier run left in the persistent cache.
    scale = 1.0 + (time.time_ns() % 10**9) * 1e-12
    f, x = jax.jit(lambda x: jnp.sin(x) * scale), jnp.arange(3.0)
    before = tally.snapshot()
    f(x).block_until_ready()
    first = tally.since(before)
    assert first.programs == 1 and first.xla_s > 0 and first.trace_s > 0
    assert first.compile_s == first.xla_s + first.trace_s
    again = tally.snapshot()
    f(x).block_until_ready()
    assert tally.since(again) == (0, 0.0, 0.0, 0)


def test_activity_turns_the_optimizers_stages_into_lines(capsys):
    # A pipe or a log file gets every stage as one line, the optimizer's own stages too (they
    # used to reach only a terminal's spinner); the steps draw nothing there; --quiet and
    # --json silence it all.
    import argparse

    from probeopt._cli._activity import Activity

    with Activity(argparse.Namespace(quiet=False)) as activity:
        activity.steps({"stage": "sampling 4 environments"})
        activity.steps({"start": 0, "name": "random-0", "step": 1, "steps": 2, "loss": 0.5,
                        "penalty": 0.0})  # fmt: skip
        with activity.counter("frames", 2) as advance:
            advance(2)
    assert capsys.readouterr() == ("", "probeopt: sampling 4 environments\n")
    for quiet in (argparse.Namespace(quiet=True), argparse.Namespace(json=True)):
        with Activity(quiet) as activity:
            assert activity.steps is False
            activity.say("a stage")
        assert capsys.readouterr() == ("", "")


def _long_commands(tmp_path):
    """argv of the commands whose stages may take seconds (without -o), at tiny sizes."""
    import trimesh

    from probeopt.capture import Readings, save_readings
    from probeopt.design import preset, save_design

    save_design(preset("6d"), tmp_path / "d.json")
    trimesh.creation.icosphere(0).export(tmp_path / "s.ply")
    save_readings(tmp_path / "r.json", Readings(0.8, np.ones((6, 3))))
    d = str(tmp_path / "d.json")
    sky = ["--lat", "52.5", "--lon", "13.4", "--time", "2026-06-21T12:00Z"]
    return {
        "transport": (["transport", d, str(tmp_path / "s.ply"), "--rays", "4"], "", "transport"),
        "reconstruct": (
            ["reconstruct", d, "--readings", str(tmp_path / "r.json")],
            ".json",
            "reconstructing",
        ),
        "sky": (["sky", *sky, "--height", "4"], ".hdr", "clear sky"),
        "prior preview": (
            ["prior", "preview", "--prior", "indoor", "-n", "1", "--height", "4"],
            ".png",
            "sampling 1 environment of",
        ),
    }


@pytest.mark.parametrize(
    "command",
    ["transport", "reconstruct", "sky", pytest.param("prior preview", marks=pytest.mark.slow)],
)
def test_long_commands_show_their_stages_unless_quiet(tmp_path, capsys, command):
    # Every command with a stage longer than a moment shows it through the one display
    # (`probeopt._cli._activity.Activity`): a line per stage on a pipe, none under --quiet.
    argv, suffix, words = _long_commands(tmp_path)[command]
    code, _, err = run(capsys, *argv, "-o", tmp_path / f"loud{suffix}")
    assert code == 0, err
    lines = err.strip().splitlines()
    assert lines and all(line.startswith("probeopt: ") for line in lines), err
    assert any(words in line for line in lines), err
    code, _, err = run(capsys, *argv, "-o", tmp_path / f"quiet{suffix}", "--quiet")
    assert code == 0 and err == "", err


def test_the_estimate_of_the_main_job_is_its_measured_time():
    # The "estimated time" model reproduces the main job's measured wall time (the README's,
    # `MAIN_JOB_S`) within 30 % (the model's stated accuracy), from the same sizes the
    # command line passes: the library's defaults.
    import jax

    jax.config.update("jax_enable_x64", True)
    from probeopt._cli import _build_parser
    from probeopt._cli._estimate import MAIN_JOB_S, optimize_seconds
    from probeopt._cli._optimize import _after_optimize_seconds, _comparison_presets, _sizes
    from probeopt._cli._options import _prior_from_args, _reconstruction
    from probeopt.optimize import N_HELD_OUT

    args = _build_parser().parse_args(["design"])
    prior = _prior_from_args(args)
    reconstruction, _ = _reconstruction(args, prior)
    presets, _ = _comparison_presets(args, args.k)
    seconds = optimize_seconds("indoor", *_sizes(args, prior, 32)) + _after_optimize_seconds(
        prior, reconstruction, N_HELD_OUT, len(presets) + 2, args.k
    )
    assert abs(seconds / MAIN_JOB_S - 1) < 0.3, seconds


def test_a_stage_with_an_estimate_shows_its_eta():
    # A stage without steps (sampling, the evaluation) shows the ETA of its estimated
    # duration, marked "~" as a guess; without an estimate, the elapsed time only.
    import io

    from rich.console import Console
    from rich.progress import Progress

    from probeopt._progress import StepDisplay, progress_columns

    progress = Progress(*progress_columns(), console=Console(file=io.StringIO(), width=100))
    display = StepDisplay(progress)
    display({"stage": "evaluating", "expected_s": 3600.0})
    (task,) = progress.tasks
    times = progress.columns[-1].render(task).plain
    assert ", ETA ~" in times and times.endswith(("59:59", "1:00:00")), times
    display({"stage": "exporting"})
    (task,) = progress.tasks
    assert "ETA" not in progress.columns[-1].render(task).plain
    display.close()


def test_the_optimizers_stages_carry_their_estimates():
    # The optimizer's own stages (sampling, preparing, choosing, scoring: design's progress
    # events) reach the display with the estimate's seconds for them, so their spinners show
    # an ETA; the estimate of the whole run is the same terms' sum.
    import argparse

    from probeopt._cli._activity import Activity
    from probeopt._cli._estimate import STARTS, STARTUP_S, STEP_S, optimize_seconds, stage_seconds

    activity = Activity(argparse.Namespace(quiet=False))
    shown = []
    activity._display = shown.append
    activity.note = lambda message: None
    activity.estimates = stage_seconds("indoor", 64, 32, 16, 100)
    for stage in ("sampling 112 environments", "preparing the loss", "exporting"):
        activity.steps({"stage": stage})
    assert [e["expected_s"] for e in shown] == [
        activity.estimates["sampling"],
        activity.estimates["preparing"],
        None,
    ]
    assert all(v > 0 for v in activity.estimates.values())
    total = STARTUP_S + sum(activity.estimates.values()) + STEP_S * STARTS * 100
    assert optimize_seconds("indoor", 64, 32, 16, 100) == total
