"""`probeopt reconstruct`: readings (probeopt.readings/1) → lighting (probeopt.lighting/1 + sky
EXR), the sun in the probe frame, the printed probe's sun signature, and EXIF capture times.

Readings are synthesized from known skies with `probeopt.model.measure` on a 4096-node
Fibonacci grid (albedo 0.8): a sun-path prior sample, and a Preetham sky with the ESRA sun at
the SPA's position for a given instant, site and probe heading.
"""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import ARCORE_FACTORS, sh9_polynomial, threejs_irradiance

from probeopt._cli import main
from probeopt.capture import (
    CaptureError,
    Readings,
    load_readings,
    photos_time,
    probe_sun,
    save_readings,
)
from probeopt.design import preset, save_design
from probeopt.lighting import EnvironmentBatch, SunPathPrior, load_envmap
from probeopt.lighting.outdoor import outdoor_environment
from probeopt.model import (
    ideal_sun_signature,
    load_estimator,
    measure,
    reconstruction_from_name,
    save_estimator,
    train_estimator,
)
from probeopt.sphere import (
    direction_to_azel,
    equirect_directions,
    equirect_solid_angles,
    fibonacci_grid,
    sh_basis,
)

ALBEDO = 0.8
SITE = (47.3769, 8.5417)
#: A June morning at the site (the sun ~47° up in the East-south-east) and a night instant.
MORNING, NIGHT = "2026-06-21T08:00:00Z", "2026-06-21T23:00:00Z"
HEADING = 30.0
TOL = {
    # Sun irradiance: the sun's cell's sky is estimated from its 3 nearest seen neighbours
    # (`SunAware`); the rest of the error is the 4096-node quadrature of the readings against
    # the exact cosine integrals of the reconstruction. Measured 2.3 % (prior sample) and
    # ~1 % (clear Preetham sky) in luminance; "within a few %" is the acceptance.
    "sun_rel": 0.05,
    # Per channel the blue errs most: the sky the neighbours estimate is bluest (measured
    # 2.3 %, 3.0 %, 6.0 % in R, G, B on the prior sample).
    "sun_rel_channel": 0.08,
    # The SPA against pvlib's own SPA: both implement Reda & Andreas; 0.01° is far above
    # their float64 difference and far below any probe's cell size.
    "spa_deg": 0.01,
    # SH-9 of the piecewise sky: exact cell projection against a 256×128 pixel quadrature of
    # the sky map (pixels straddling cell edges; ~1 % of the constant term).
    "sh_rel": 0.02,
    # Each engine's shader irradiance from its SH-9 against the sky map's exact irradiance:
    # the order-2 truncation of the cosine lobe (Ramamoorthi & Hanrahan 2001: ~1-3 % for
    # natural lighting); 0.7 % at most measured here.
    "engine_irradiance_rel": 0.02,
}


@pytest.fixture(scope="module")
def grid():
    return fibonacci_grid(4096)


@pytest.fixture(scope="module")
def work(tmp_path_factory, grid):
    """d.json (14d), and readings: a sun-path prior sample (prior.json, with its sun) and a
    clear sky at MORNING seen by a probe at HEADING (clear.json)."""
    root = tmp_path_factory.mktemp("reconstruct")
    design = preset("14d")
    save_design(design, root / "d.json")
    prior = SunPathPrior(*SITE, dates="2026-06-21")
    env = prior.sample(jax.random.key(7), 1, grid, split="test")
    s = np.asarray(measure(design, env, grid, albedo=ALBEDO))[0]
    save_readings(root / "prior.json", Readings(ALBEDO, s))
    az, el = direction_to_azel(env.sun_direction[0])
    truth = {
        "prior": {
            "azimuth": math.degrees(float(az)),
            "elevation": math.degrees(float(el)),
            "irradiance": np.asarray(env.sun_irradiance[0]),
        }
    }
    sun = probe_sun(np.datetime64(MORNING[:-1], "us"), *SITE, heading_deg=HEADING)
    outdoor = outdoor_environment(jnp.asarray(sun.direction))
    batch = EnvironmentBatch(
        outdoor.radiance(grid.directions)[None],
        outdoor.sun.direction[None],
        outdoor.sun.irradiance[None],
    )
    s = np.asarray(measure(design, batch, grid, albedo=ALBEDO))[0]
    save_readings(root / "clear.json", Readings(ALBEDO, s))
    truth["clear"] = {"irradiance": np.asarray(outdoor.sun.irradiance), "sun": sun}
    return root, truth


def _check_irradiance(got, true):
    rec709 = np.array([0.2126, 0.7152, 0.0722])
    assert abs(rec709 @ got / (rec709 @ true) - 1) < TOL["sun_rel"], (got, true)
    np.testing.assert_allclose(got, true, rtol=TOL["sun_rel_channel"])


def _run(capsys, *argv):
    code = main(["reconstruct", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def _outputs(path):
    return sorted(p.name for p in path.parent.glob(path.stem + "*"))


def test_sun_given_in_probe_frame(work, capsys, tmp_path):
    root, truth = work
    t = truth["prior"]
    out = tmp_path / "l.json"
    code, stdout, err = _run(
        capsys, root / "d.json", "--readings", root / "prior.json",
        "--sun-azimuth", t["azimuth"], "--sun-elevation", t["elevation"], "-o", out,
    )  # fmt: skip
    assert code == 0, err
    assert "understood:" in err and "--reconstruction sun" in err
    assert "irradiance" in stdout and "estimated cells" in stdout
    doc = json.loads(out.read_text())
    assert doc["schema"] == "probeopt.lighting/1" and doc["reconstruction"]["name"] == "sun"
    sun = doc["sun"]
    assert sun["detected"]
    _check_irradiance(sun["irradiance"], t["irradiance"])
    # The sun's cell is the one estimated (its sky from its neighbours); the rest are read.
    cell = int(np.argmax(np.asarray(preset("14d").directions) @ np.asarray(sun["direction"])))
    assert [c["cell"] for c in doc["cells"] if c["estimated"]] == [cell]
    # The sky map: the project's equirect layout, piecewise constant on the cells, no sun.
    env = load_envmap(out.parent / doc["sky_map"])
    assert env.radiance.shape == (128, 256, 3)
    radiance = np.asarray([c["radiance"] for c in doc["cells"]])
    image = np.asarray(env.radiance, np.float64)
    d = np.asarray(equirect_directions(128))
    owner = np.argmax(d @ np.asarray(preset("14d").directions).T, axis=-1)
    np.testing.assert_allclose(image, np.maximum(radiance, 0)[owner], rtol=1e-6)  # float32
    # The sun is out of the sky: its cell's radiance is a fraction of the raw coefficient
    # c_i* = π S_i* / (ρ C_i*), which holds the sun's E (n·s)/C ≈ 10× the sky.
    from probeopt.partition import cell_cosine_integrals, voronoi_topology

    design = preset("14d")
    c_int = cell_cosine_integrals(
        design.directions, design.normals, voronoi_topology(np.asarray(design.directions))
    )
    raw = load_readings(root / "prior.json").coefficients(np.asarray(c_int))
    assert np.all(radiance[cell] < 0.2 * raw[cell])
    # SH-9 (the exact cell projection) against a pixel quadrature of the map.
    w = np.asarray(equirect_solid_angles(128)).reshape(-1)
    y = np.asarray(sh_basis(jnp.asarray(d.reshape(-1, 3)), 2))
    sh_map = (y * w[:, None]).T @ image.reshape(-1, 3)
    sh9 = np.asarray(doc["sh9"])
    assert np.abs(sh9 - sh_map).max() < TOL["sh_rel"] * np.abs(sh9[0]).max()
    # Engines: three.js/ARCore point at the sun in the GL frame (x East, y Up, z South).
    s = np.asarray(sun["direction"])
    gl = [s[0], s[2], -s[1]]
    light = doc["engines"]["threejs"]["directional_light"]
    np.testing.assert_allclose(light["position"], gl, atol=1e-12)
    np.testing.assert_allclose(np.asarray(light["color"]) * light["intensity"], sun["irradiance"])
    np.testing.assert_allclose(doc["engines"]["filament"]["sun"]["direction"], -np.asarray(gl))
    np.testing.assert_allclose(doc["engines"]["arcore"]["main_light_direction"], gl)
    assert len(doc["engines"]["arcore"]["ambient_spherical_harmonics"]) == 27


def test_engines_shade_the_sky_map(work, capsys, tmp_path):
    root, truth = work
    t = truth["prior"]
    out = tmp_path / "e.json"
    code, _, err = _run(
        capsys, root / "d.json", "--readings", root / "prior.json",
        "--sun-azimuth", t["azimuth"], "--sun-elevation", t["elevation"], "-o", out,
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads(out.read_text())
    image = np.asarray(load_envmap(out.parent / doc["sky_map"]).radiance, np.float64)
    d = np.asarray(equirect_directions(128)).reshape(-1, 3)
    w = np.asarray(equirect_solid_angles(128)).reshape(-1)
    engines = doc["engines"]
    filament = engines["filament"]["indirect_light"]
    rng = np.random.default_rng(0)
    for n in rng.normal(size=(8, 3)):
        n /= np.linalg.norm(n)
        exact = ((np.maximum(d @ n, 0) * w)[:, None] * image.reshape(-1, 3)).sum(axis=0)
        gl = np.array([n[0], n[2], -n[1]])
        got = {
            # three.js returns E; Filament and the ARCore sample return E/π.
            "threejs": threejs_irradiance(np.asarray(engines["threejs"]["light_probe_sh"]), gl),
            "filament": np.pi * sh9_polynomial(np.asarray(filament["irradiance_sh"]), gl),
            "arcore": np.pi
            * sh9_polynomial(
                ARCORE_FACTORS[:, None]
                * np.asarray(engines["arcore"]["ambient_spherical_harmonics"]).reshape(9, 3),
                gl,
            ),
        }
        for name, e in got.items():
            np.testing.assert_allclose(e, exact, rtol=TOL["engine_irradiance_rel"], err_msg=name)


def test_sun_from_time_site_heading(work, capsys, tmp_path):
    pvlib = pytest.importorskip("pvlib")
    import pandas as pd

    root, truth = work
    out = tmp_path / "clear.json"
    code, _stdout, err = _run(
        capsys, root / "d.json", "--readings", root / "clear.json", "--time", MORNING,
        "--lat", SITE[0], "--lon", SITE[1], "--heading", HEADING, "-o", out,
    )  # fmt: skip
    assert code == 0, err
    sun = json.loads(out.read_text())["sun"]
    spa = pvlib.solarposition.get_solarposition(pd.DatetimeIndex([MORNING]), *SITE)
    true_az, elevation = float(spa["azimuth"].iloc[0]), float(spa["apparent_elevation"].iloc[0])
    assert abs(sun["elevation_deg"] - elevation) < TOL["spa_deg"]
    # The probe's north mark points HEADING east of North: a true azimuth A is A − HEADING.
    assert abs(sun["azimuth_deg"] - (true_az - HEADING)) < TOL["spa_deg"]
    a, e = math.radians(true_az - HEADING), math.radians(elevation)
    expect = [math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)]
    np.testing.assert_allclose(sun["direction"], expect, atol=math.radians(TOL["spa_deg"]))
    assert sun["detected"] and sun["source"]["heading_deg"] == HEADING
    np.testing.assert_allclose(sun["irradiance"], truth["clear"]["irradiance"], rtol=TOL["sun_rel"])


def test_sun_below_the_horizon_is_no_sun_term(work, capsys, tmp_path):
    root, _ = work
    out = tmp_path / "night.json"
    code, stdout, err = _run(
        capsys, root / "d.json", "--readings", root / "clear.json", "--time", NIGHT,
        "--lat", SITE[0], "--lon", SITE[1], "--heading", HEADING, "-o", out,
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["sun"]["detected"] is False and doc["sun"]["irradiance"] == [0.0, 0.0, 0.0]
    assert "below the horizon" in doc["sun"]["note"] and "below the horizon" in stdout
    assert doc["engines"]["threejs"]["directional_light"] is None
    assert doc["engines"]["filament"]["sun"] is None
    assert not any(c["estimated"] for c in doc["cells"])


#: The tests' estimate training size and grid: tiny, and one size for every test, so the
#: programs that fit a design's estimate compile once for the file (test speed only).
TINY_TRAIN, TINY_GRID = 16, 1024


def _tiny_estimator(design, name, path, grid):
    """A probeopt.estimator/2 file fitted on `TINY_TRAIN` sun-path samples (fast, for the
    CLI's use)."""
    reconstruction = reconstruction_from_name(name)
    prior = SunPathPrior(*SITE, dates="2026-06-21")
    estimator = train_estimator(
        design, prior, reconstruction, grid, key=jax.random.key(0), n=TINY_TRAIN
    )
    save_estimator(
        path, estimator, design, reconstruction=reconstruction.describe(), prior=prior.describe()
    )


@pytest.fixture(scope="module")
def estimators(work):
    root, _ = work
    small = fibonacci_grid(TINY_GRID)
    _tiny_estimator(preset("14d"), "sun+prior", root / "sunprior.estimator.json", small)
    _tiny_estimator(preset("6d"), "sun+prior", root / "6d.estimator.json", small)
    return root


def test_prior_reconstruction_with_estimator(work, estimators, capsys, tmp_path):
    root, truth = work
    t = truth["prior"]
    out = tmp_path / "p.json"
    code, _stdout, err = _run(
        capsys, root / "d.json", "--readings", root / "prior.json", "--reconstruction",
        "sun+prior", "--estimator", root / "sunprior.estimator.json",
        "--sun-azimuth", t["azimuth"], "--sun-elevation", t["elevation"], "-o", out,
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["reconstruction"]["name"] == "sun+prior" and doc["sun"]["detected"]
    # A 16-sample estimate: only the order of magnitude is at stake here.
    np.testing.assert_allclose(doc["sun"]["irradiance"], t["irradiance"], rtol=0.3)
    assert all(c["radiance"] is not None for c in doc["cells"])
    assert not (tmp_path / "p.estimator.json").exists()  # given, not trained


def test_trains_and_saves_its_estimator(work, capsys, tmp_path, monkeypatch):
    import probeopt.optimize as policy

    # The library's training size, made tiny through its own constants (test speed only).
    monkeypatch.setattr(policy, "ESTIMATOR_TRAIN", TINY_TRAIN)
    monkeypatch.setattr(policy, "ESTIMATOR_GRID_SIZE", TINY_GRID)
    root, _ = work
    out = tmp_path / "t.json"
    code, _stdout, err = _run(
        capsys, root / "d.json", "--readings", root / "clear.json", "--reconstruction", "prior",
        "--time", MORNING, "--lat", SITE[0], "--lon", SITE[1], "--heading", HEADING, "-o", out,
    )  # fmt: skip
    assert code == 0, err
    assert "sun-path prior at 47.3769° N 8.5417° E, 2026-06-21" in err
    saved = tmp_path / "t.estimator.json"
    _, header = load_estimator(saved, preset("14d"))
    assert header["prior"]["kind"] == "sunpath" and header["reconstruction"]["name"] == "prior"
    doc = json.loads(out.read_text())
    assert doc["estimator"] == saved.name
    # The prior reconstruction has no sun term; the file says so.
    assert doc["sun"]["detected"] is False and "no sun term" in doc["sun"]["note"]
    again = tmp_path / "again.json"
    code, _, err = _run(
        capsys, root / "d.json", "--readings", root / "clear.json", "--reconstruction", "prior",
        "--estimator", saved, "-o", again,
    )  # fmt: skip
    assert code == 0, err
    redo = json.loads(again.read_text())
    np.testing.assert_allclose(
        [c["radiance"] for c in redo["cells"]], [c["radiance"] for c in doc["cells"]]
    )


def test_trains_for_the_prior_the_design_records(work, capsys, tmp_path, monkeypatch):
    import probeopt.optimize as policy

    monkeypatch.setattr(policy, "ESTIMATOR_TRAIN", TINY_TRAIN)
    monkeypatch.setattr(policy, "ESTIMATOR_GRID_SIZE", TINY_GRID)
    root, truth = work
    recorded = SunPathPrior(-33.9, 18.4, dates="2026-12-21").describe()
    design = json.loads((root / "d.json").read_text())
    (tmp_path / "site.json").write_text(json.dumps({**design, "prior": recorded}))
    t = truth["prior"]
    out = tmp_path / "s.json"
    code, _, err = _run(
        capsys, tmp_path / "site.json", "--readings", root / "prior.json", "--reconstruction",
        "sun+prior", "--sun-azimuth", t["azimuth"], "--sun-elevation", t["elevation"], "-o", out,
    )  # fmt: skip
    assert code == 0, err
    assert "the prior the design records" in err and "-33.9° N 18.4° E" in err
    _, header = load_estimator(tmp_path / "s.estimator.json")
    assert header["prior"]["latitude"] == -33.9 and header["reconstruction"]["name"] == "sun+prior"


def test_no_json_without_its_sky_map(work, capsys, tmp_path, monkeypatch):
    import probeopt.lighting

    def fail(path, env, **kwargs):
        raise OSError(f"disk full writing {path}")

    monkeypatch.setattr(probeopt.lighting, "save_envmap", fail)
    root, _ = work
    out = tmp_path / "l.json"
    code, _, err = _run(capsys, root / "d.json", "--readings", root / "prior.json", "-o", out)
    lines = err.strip().splitlines()  # the echo and the stage lines, then the one error
    assert code == 2 and "disk full" in lines[-1] and sum("disk full" in x for x in lines) == 1
    assert list(tmp_path.iterdir()) == []


def test_lighting_file_keeps_negative_estimates_out_of_the_map(tmp_path):
    """A cell estimate below 0 (a prior's linear estimate may dip there): kept in the cells
    and the SH, 0 in the sky map, listed in `negative_cells`; unknown cells are null and black."""
    from probeopt.capture import save_lighting
    from probeopt.model import ReconstructedLighting

    design = preset("6d")
    c = np.full((6, 3), 2.0)
    c[1] = [-0.5, 1.0, 1.0]
    c[4] = np.nan
    lighting = ReconstructedLighting(
        c, np.zeros(6, bool), None, np.zeros(3), False, {"name": "prior", "noise": 0.01}
    )
    doc = save_lighting(tmp_path / "n.json", design, lighting, height=16)
    assert doc["negative_cells"] == [1] and doc["unknown_cells"] == [4]
    assert doc["cells"][1]["radiance"] == [-0.5, 1.0, 1.0] and doc["cells"][4]["radiance"] is None
    assert doc["sun"] is None and doc["engines"]["threejs"]["directional_light"] is None
    image = np.asarray(load_envmap(tmp_path / doc["sky_map"]).radiance)
    owner = np.argmax(np.asarray(equirect_directions(16)) @ np.asarray(design.directions).T, -1)
    assert np.all(image[owner == 1] == [0.0, 1.0, 1.0])
    assert np.all(image[owner == 4] == 0) and np.all(image[owner == 0] == 2.0)
    # The SH are those of the estimate itself (negative channel included), cells exactly.
    from probeopt.prt import sh_projection_matrix

    p = sh_projection_matrix(np.asarray(design.directions), 2)
    np.testing.assert_allclose(doc["sh9"], p @ np.nan_to_num(c), atol=1e-12)
    assert json.loads((tmp_path / "n.json").read_text()) == doc


def _bad_readings(root):
    good = json.loads((root / "prior.json").read_text())
    cases = {}
    short = dict(good, cells=good["cells"][:13])
    cases["short.json"] = short
    negative = json.loads(json.dumps(good))
    negative["cells"][3]["radiance"] = [0.1, -0.2, 0.3]
    cases["negative.json"] = negative
    beyond = json.loads(json.dumps(good))
    beyond["cells"][13]["cell"] = 14
    cases["beyond.json"] = beyond
    for name, data in cases.items():
        (root / name).write_text(json.dumps(data))


BAD = {
    # case: (extra argv, readings file, what the one line must name)
    "wrong length": ([], "short.json", "13 entries"),
    "negative reading": ([], "negative.json", "cell 3 `radiance`"),
    "cell beyond k": ([], "beyond.json", "got 14"),
    "heading missing": (
        ["--reconstruction", "sun", "--time", MORNING, "--lat", "47", "--lon", "8"],
        "prior.json",
        "a heading missing for a sun-aware request",
    ),
    "time without site": (["--time", MORNING], "prior.json", "--time"),
    "sun-aware without sun": (["--reconstruction", "sun"], "prior.json", "needs the sun"),
    "unknown reconstruction": (["--reconstruction", "splines"], "prior.json", "'splines'"),
    "other design's estimator": (
        [
            "--reconstruction",
            "sun+prior",
            "--estimator",
            "6d.estimator.json",
            "--sun-azimuth",
            "90",
            "--sun-elevation",
            "30",
        ],
        "prior.json",
        "6d",
    ),
    "estimator for another reconstruction": (
        ["--reconstruction", "prior", "--estimator", "sunprior.estimator.json"],
        "prior.json",
        "fitted for --reconstruction sun+prior",
    ),
    "naive time": (
        ["--time", "2026-06-21T08:00:00", "--lat", "47", "--lon", "8", "--heading", "0"],
        "prior.json",
        "no UTC offset",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_and_no_output(work, estimators, capsys, tmp_path, case):
    root, _ = work
    _bad_readings(root)
    extra, readings, named = BAD[case]
    extra = [str(root / a) if a.endswith(".estimator.json") else a for a in extra]
    out = tmp_path / "bad.json"
    code, _stdout, err = _run(
        capsys, root / "d.json", "--readings", root / readings, *extra, "-o", out
    )
    assert code == 2, (case, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("probeopt"), err
    assert named in lines[0], lines[0]
    assert "understood" not in err  # refused before any work
    assert _outputs(out) == []


# --- the printed probe's sun signature -------------------------------------------------------


def test_printed_probe_from_its_export(work, capsys, tmp_path):
    """An export folder: its design, its calibration and its response's sun signature. The
    readings are the printed patches' (`probeopt.render.probe_readings`: the sun through the
    shell leaks into the neighbours of its cell, here near a three-cell junction)."""
    from probeopt.fabricate import ProbeExport, export_probe
    from probeopt.lighting import EnvMap
    from probeopt.render import Lighting, probe_readings

    _, truth = work
    export_probe(preset("14d"), tmp_path / "export", calibration="white")
    response = ProbeExport.load(tmp_path / "export").response
    sun = truth["clear"]["sun"]
    outdoor = outdoor_environment(jnp.asarray(sun.direction))
    env = EnvMap(jnp.maximum(outdoor.radiance(equirect_directions(128)), 0.0))
    s = probe_readings(response, Lighting(env, outdoor.sun), albedo=ALBEDO)
    save_readings(tmp_path / "printed.json", Readings(ALBEDO, s))
    out = tmp_path / "printed-lighting.json"
    code, _, err = _run(
        capsys, tmp_path / "export", "--readings", tmp_path / "printed.json", "--time", MORNING,
        "--lat", SITE[0], "--lon", SITE[1], "--heading", HEADING, "-o", out,
    )  # fmt: skip
    assert code == 0, err
    assert "printed probe" in err
    doc = json.loads(out.read_text())
    assert doc["sun"]["detected"]
    # Measured 1.1 %, 1.8 %, 4.6 % (R, G, B).
    _check_irradiance(doc["sun"]["irradiance"], np.asarray(outdoor.sun.irradiance))


def _ideal_response(design, n):
    """A `Response` whose matrix is the ideal one (every patch sees exactly its cell)."""
    from probeopt.fabricate import Response, calibration_matrix
    from probeopt.partition import cell_cosine_integrals, nearest_cell, voronoi_topology

    g = fibonacci_grid(n)
    omega, w = np.asarray(g.directions), np.asarray(g.weights)
    owner = nearest_cell(omega, np.asarray(design.directions))
    normals = np.asarray(design.normals)
    ideal = w * np.maximum(normals @ omega.T, 0) * (owner[None] == np.arange(design.k)[:, None])
    c = np.asarray(
        cell_cosine_integrals(
            design.directions, design.normals, voronoi_topology(np.asarray(design.directions))
        )
    )
    k = design.k
    return Response(
        ideal, ideal, omega, w, np.zeros(k), np.zeros(k), np.zeros(k),
        calibration_matrix(ideal, ideal, w), c, 0, 0.0,
    )  # fmt: skip


def test_sun_signature_of_an_ideal_response_is_the_ideal_one():
    design = preset("14d")
    n = 6000
    response = _ideal_response(design, n)
    rng = np.random.default_rng(0)
    spacing = math.sqrt(4 * math.pi / n)  # the grid's node spacing, rad
    d = np.asarray(design.directions)
    for i in range(design.k):
        # Well inside cell i: 20° from its generator towards a random direction, at most.
        s = d[i] + 0.3 * rng.normal(size=3)
        s /= np.linalg.norm(s)
        if np.argmax(d @ s) != i:
            continue
        v = response.sun_signature(s)
        ideal = ideal_sun_signature(design, s)
        assert np.argmax(v) == np.argmax(ideal) == i
        # Off the sun's cell: nothing (M = B, Q = I up to the calibration's ridge).
        assert np.abs(np.delete(v, i)).max() < 1e-6 * v[i]
        # At the node nearest the sun instead of the sun: |Δ(n·s)| <= the node's distance.
        assert abs(v[i] - ideal[i]) <= spacing * 1.0 / response.cosine_integrals[i]
    # Unseen patches: the refitted calibration gives them no signature.
    seen = np.ones(design.k, bool)
    seen[[0, 5]] = False
    v = response.sun_signature(d[2], seen=seen)
    assert v[0] == v[5] == 0 and v[2] > 0


# --- EXIF capture time ------------------------------------------------------------------------


def _jpeg(path, stamp=None, offset=None):
    from PIL import Image

    image = Image.new("RGB", (16, 16), (100, 120, 140))
    exif = Image.Exif()
    ifd = exif.get_ifd(0x8769)
    if stamp is not None:
        ifd[36867] = stamp
    if offset is not None:
        ifd[36881] = offset
    image.save(path, exif=exif)


def test_exif_time(tmp_path):
    _jpeg(tmp_path / "a.jpg", "2026:06:21 10:00:00", "+02:00")
    _jpeg(tmp_path / "b.jpg", "2026:06:21 10:02:00", "+02:00")
    _jpeg(tmp_path / "c.jpg", "2026:06:21 10:04:00", "+02:00")
    t, note = photos_time([tmp_path / "a.jpg", tmp_path / "b.jpg", tmp_path / "c.jpg"])
    assert t == np.datetime64("2026-06-21T08:02:00", "us")
    assert "3 photo(s)" in note and "2026-06-21T08:00:00Z .. 2026-06-21T08:04:00Z" in note
    _jpeg(tmp_path / "west.jpg", "2026:06:21 04:00:00", "-07:00")
    assert photos_time([tmp_path / "west.jpg"])[0] == np.datetime64("2026-06-21T11:00", "us")
    _jpeg(tmp_path / "naive.jpg", "2026:06:21 10:00:00")
    with pytest.raises(CaptureError, match="no OffsetTimeOriginal"):
        photos_time([tmp_path / "naive.jpg"])
    _jpeg(tmp_path / "none.jpg")
    with pytest.raises(CaptureError, match="no photo carries an EXIF DateTimeOriginal"):
        photos_time([tmp_path / "none.jpg"])


# --- the readings file ------------------------------------------------------------------------


def test_readings_round_trip_and_validation(tmp_path):
    s = np.abs(np.random.default_rng(1).normal(size=(6, 3)))
    s[2] = np.nan
    save_readings(tmp_path / "r.json", Readings(0.8, s))
    back = load_readings(tmp_path / "r.json", k=6)
    np.testing.assert_array_equal(back.radiance, s)
    assert back.albedo == 0.8 and list(back.seen) == [True, True, False, True, True, True]
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["cells"][2] == {"cell": 2, "radiance": None}

    def bad(change, match):
        data = json.loads(json.dumps(doc))
        change(data)
        (tmp_path / "x.json").write_text(json.dumps(data))
        with pytest.raises(ValueError, match=match) as err:
            load_readings(tmp_path / "x.json", k=6)
        assert "x.json" in str(err.value)

    bad(lambda d: d.update(schema="probeopt.coefficients/1"), "`schema`")
    bad(lambda d: d.update(albedo=0), "`albedo`")
    bad(lambda d: d.update(albedo=1.2), "`albedo`")
    bad(lambda d: d["cells"][1].update(cell=0), "appears twice")
    bad(lambda d: d["cells"][1].update(radiance=[1, 2]), "cell 1 `radiance`")
    bad(lambda d: d["cells"][1].update(radiance=[1, "2", 3]), "cell 1 `radiance`")
    bad(lambda d: d["cells"].pop(), "5 entries")
    # The coefficients: c = π S / (ρ C), NaN where unseen.
    c = back.coefficients(np.full(6, 2.0))
    np.testing.assert_allclose(c[0], np.pi * s[0] / (0.8 * 2.0))
    assert np.isnan(c[2]).all()
