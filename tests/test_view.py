"""probeopt view: the web page in a real browser (headless Chromium, SwiftShader WebGL) against
the reference renderer, and the command's one-line errors."""

import json
import shutil

import cv2
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from browser import Chromium, chromium_path
from helpers import read_glb

from probeopt import view
from probeopt._cli import main
from probeopt.capture import given_sun, save_lighting
from probeopt.design import ProbeDesign, preset, save_design
from probeopt.lighting import EnvMap, save_envmap
from probeopt.model import ReconstructedLighting
from probeopt.prt import eotf
from probeopt.render import Camera, make_view, render_vertex_prt, scene_from_mesh, tonemap
from probeopt.sphere import equirect_directions

#: The page's PRT canvas against the reference renderer's image of the same per-vertex PRT
#: (`render_vertex_prt`), both 8-bit sRGB(ACES(k L)): the mean relative error of the display
#: luminance over lit pixels. Sky only, the two differ by 8-bit rounding and float32
#: interpolation (measured 0.1 %); with the sun, by the shadow map's edges against one shadow
#: ray per pixel (measured below 1 %). 3 % leaves room for another GPU's rounding and still
#: fails for display values 10 % brighter or SH-9 in place of the transport (asserted below).
TOLERANCE = 0.03
#: Lit pixels: display luminance above this (8-bit sRGB ≈ 13); dark ones have no scale.
LIT = 0.004
#: Pixels this close to a silhouette are left out: a triangle edge falls on either side of a
#: pixel centre by float rounding in the rasteriser and the ray caster alike.
EDGE_PIXELS = 2
SIZE = (160, 120)
ALBEDO = 0.7

needs_chromium = pytest.mark.skipif(
    chromium_path() is None,
    reason="no chromium on PATH: the browser tests need Debian's chromium "
    "(apt-get install chromium; .ci/run installs it through .ci/install-browser)",
)


def _sky(height: int = 32) -> EnvMap:
    """A coloured sky brighter towards the zenith and the East, a dark ground."""
    d = np.asarray(equirect_directions(height), dtype=np.float64)
    up = np.clip(d[..., 2:3], 0.0, 1.0)
    east = np.clip(d[..., 0:1], 0.0, 1.0) ** 4
    radiance = 0.05 + up * [0.4, 0.5, 0.8] + east * [3.0, 2.4, 1.6]
    return EnvMap(jnp.asarray(radiance, dtype=jnp.float32))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    save_design(preset("14d"), folder / "14d.json")
    trimesh.creation.icosphere(3).export(folder / "ball.ply")
    save_envmap(folder / "sky.npy", _sky())
    return folder


def _view(files, out, lighting_args, design="14d.json", quiet=True):
    args = ["view", files / design, *lighting_args, "--mesh", files / "ball.ply",
            "--size", f"{SIZE[0]}x{SIZE[1]}", "--rays", "32", "--spp", "1",
            "-o", out, *(["--quiet"] if quiet else [])]  # fmt: skip
    assert main([str(a) for a in args]) == 0
    return out


@pytest.fixture(scope="module")
def sky_page(files):
    # With progress on (bars only on a terminal): the ground truth's passes report through it.
    return _view(files, files / "sky", ["--env", files / "sky.npy"], quiet=False)


#: A sun-path prior's record (Zürich, midsummer), for a design with a time slider.
SUNPATH = {"kind": "sunpath", "latitude": 47.37, "longitude": 8.54, "dates": ["2026-06-21"],
           "hours": None, "tz": "UTC"}  # fmt: skip


@pytest.fixture(scope="module")
def sun_page(files, sky_page):
    # A sun-path design and a captured lighting: the sky's cells as the first page's probe
    # read them, and a sun.
    base = preset("14d")
    design = ProbeDesign(base.directions, base.normals, name="14d-sunpath", prior=SUNPATH)
    save_design(design, files / "sunpath.json")
    document = json.loads((sky_page / "lighting.json").read_text(encoding="utf-8"))
    c = np.array([cell["radiance"] for cell in document["cells"]])
    sun = given_sun(120.0, 35.0)
    lit = ReconstructedLighting(c, np.zeros(len(c), bool), sun.direction,
                                np.array([6.0, 5.5, 5.0]), True, {"name": "sun"})  # fmt: skip
    save_lighting(files / "sun.json", design, lit, sun=sun)
    return _view(files, files / "sun", ["--lighting", files / "sun.json"], design="sunpath.json")


def _reference(page) -> tuple[np.ndarray, np.ndarray]:
    """The reference renderer's image of `page`'s per-vertex PRT, computed here from the files
    the page reads (its glTF's transport, lighting.json, viewer.json's camera and exposure),
    and the pixels it compares (the scene's, away from silhouettes)."""
    config = json.loads((page / "viewer.json").read_text(encoding="utf-8"))
    lighting = json.loads((page / "lighting.json").read_text(encoding="utf-8"))
    scene = scene_from_mesh(page.parent / "ball.ply", albedo=ALBEDO, ground_albedo=ALBEDO)
    v = make_view(scene, camera=Camera(**config["camera"]["enu"]), size=SIZE)
    doc, accessor = read_glb(page / "transport.glb")
    attributes = doc["meshes"][0]["primitives"][0]["attributes"]
    q = doc["meshes"][0]["extras"]["probeopt"]["attributes"]
    t = np.concatenate([accessor(attributes[f"_PROBE_T{i}"]) for i in range(q)], axis=1)
    k = doc["meshes"][0]["extras"]["probeopt"]["m"]
    sun = view.lighting_sun(lighting)
    image = render_vertex_prt(
        v,
        t[:, :k].astype(np.float64),
        view.lighting_coefficients(lighting),
        sun_direction=None if sun is None else sun[0],
        sun_irradiance=None if sun is None else sun[1],
    )
    kernel = np.ones((2 * EDGE_PIXELS + 1,) * 2, np.uint8)
    inside = cv2.erode(v.surface.astype(np.uint8), kernel).astype(bool)
    return tonemap(image, config["exposure"]), inside


def _luminance(image: np.ndarray) -> np.ndarray:
    linear = eotf(image / 255.0, "srgb")
    return linear @ np.array([0.2126, 0.7152, 0.0722])


def mean_relative_error(shot: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> float:
    """Mean |Y_shot − Y_ref| / Y_ref over the lit pixels of `mask` (display luminance Y)."""
    ys, yr = _luminance(shot), _luminance(reference)
    lit = mask & (yr > LIT)
    assert lit.sum() > 0.3 * mask.sum()  # the comparison covers most of the scene
    return float(np.mean(np.abs(ys - yr)[lit] / yr[lit]))


def _browse(
    page, canvases=("prt",), *, slider=None, path="index.html?test"
) -> tuple[dict, list[str], dict]:
    """Load `page` in headless Chromium (served on localhost, ?test: the canvases at their
    pixel size, no antialiasing); returns the page's report, the console's errors and a
    screenshot of each canvas (RGB uint8), and with `slider` = i also of the PRT canvas once
    the sun-path slider is moved to step i (as "slider")."""
    server = view.viewer_server(page, port=0)
    view.serve_in_thread(server)
    try:
        with Chromium(1200, 900) as browser:
            browser.open(f"http://{view.HOST}:{server.server_address[1]}/{path}")
            browser.wait_for("window.probeoptViewer && window.probeoptViewer.ready")
            report = browser.evaluate("window.probeoptViewer")
            shots = {}
            for name in canvases:
                rect = browser.evaluate(
                    f"(() => {{ const r = document.getElementById('{name}')"
                    ".getBoundingClientRect(); return {x: r.x, y: r.y, width: r.width, "
                    "height: r.height}; })()"
                )
                assert (rect["width"], rect["height"]) == SIZE or path != "index.html?test"
                png = np.frombuffer(browser.screenshot(rect), np.uint8)
                shots[name] = cv2.imdecode(png, cv2.IMREAD_COLOR)[..., ::-1]
            if slider is not None:
                browser.evaluate(
                    "(() => { const s = document.getElementById('slider'); "
                    f"s.value = '{slider}'; s.dispatchEvent(new Event('input')); }})()"
                )
                browser.evaluate("new Promise((r) => requestAnimationFrame(() => r(1)))")
                png = np.frombuffer(browser.screenshot(rect), np.uint8)
                shots["slider"] = cv2.imdecode(png, cv2.IMREAD_COLOR)[..., ::-1]
                report = browser.evaluate("window.probeoptViewer")
            errors = browser.console_errors()
    finally:
        server.shutdown()
        server.server_close()
    return report, errors, shots


@needs_chromium
def test_page_matches_the_reference_renderer(sky_page):
    report, console, shots = _browse(sky_page, ("prt", "sh"))
    assert report == {"ready": True, "errors": []}
    assert console == []
    reference, mask = _reference(sky_page)
    error = mean_relative_error(shots["prt"], reference, mask)
    assert error <= TOLERANCE, f"PRT page vs reference renderer: {error:.2%}"
    # The reference PNG the page shows is the same image.
    png = cv2.imread(str(sky_page / "reference_prt.png"))[..., ::-1]
    assert np.array_equal(png, reference)
    # The comparison can fail: for display values 10 % brighter, and for the SH-9 canvas (three.js's
    # LightProbe: no visibility, no shadows) in place of the transport.
    brighter = np.clip(np.round(reference * 1.1), 0, 255).astype(np.uint8)
    assert mean_relative_error(brighter, reference, mask) > TOLERANCE
    assert mean_relative_error(shots["sh"], reference, mask) > TOLERANCE


@needs_chromium
def test_page_with_a_captured_sun_and_its_shadow(sun_page):
    config = json.loads((sun_page / "viewer.json").read_text(encoding="utf-8"))
    steps = config["sun_path"]
    assert 2 <= len(steps) <= view.SUN_PATH_STEPS
    assert all(step["elevation_deg"] > -1.0 for step in steps)  # daylight (refraction)
    report, console, shots = _browse(sun_page, slider=0)
    assert report == {"ready": True, "errors": []}
    assert console == []
    reference, mask = _reference(sun_page)
    error = mean_relative_error(shots["prt"], reference, mask)
    assert error <= TOLERANCE, f"PRT + sun page vs reference renderer: {error:.2%}"
    # The slider's first step is the sunrise: the shading and the shadow change.
    assert mean_relative_error(shots["slider"], reference, mask) > TOLERANCE
    # The lighting file is the page's as given.
    assert (sun_page / "lighting.json").read_bytes() == (sun_page.parent / "sun.json").read_bytes()


@needs_chromium
def test_page_reports_shader_errors(sky_page, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(sky_page, broken)
    glsl = broken / "probe" / "prt_shading.glsl"
    glsl.write_text(glsl.read_text(encoding="utf-8") + "\nthis is not GLSL;\n", encoding="utf-8")
    report, _, _ = _browse(broken, ())
    assert report["ready"] and any("shader" in e for e in report["errors"])


def test_server_is_loopback_only_and_types_modules(tmp_path):
    # ES modules load only with a JavaScript MIME type; the server binds 127.0.0.1 alone.
    import urllib.request

    (tmp_path / "a.js").write_text("export const a = 1;\n", encoding="utf-8")
    server = view.viewer_server(tmp_path, port=0)
    view.serve_in_thread(server)
    try:
        host, port = server.server_address[:2]
        assert host == "127.0.0.1" == view.HOST
        with urllib.request.urlopen(f"http://{host}:{port}/a.js", timeout=10) as reply:
            assert reply.headers["Content-Type"].startswith("text/javascript")
            assert reply.headers["Cache-Control"] == "no-store"
            assert reply.read() == b"export const a = 1;\n"
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.parametrize(
    ("extra", "expect"),
    [
        ([], "give one lighting"),
        (["--env", "sky.npy", "--prior", "indoor"], "got --env and --prior"),
        (["--lighting", "missing.json"], "--lighting 'missing.json' does not exist"),
        (["--lighting", "14d.json"], "is not a probeopt.lighting/1 file"),
        (["--env", "sky.npy", "--mesh", "nowhere.ply"], "--mesh 'nowhere.ply' is neither"),
        (["--env", "sky.npy", "--albedo", "1.5"], "--albedo: expected a number > 0 and < 1"),
        (["--lighting", "14d.json", "--reconstruction", "sun"], "--reconstruction applies"),
    ],
)
def test_view_errors_are_one_line(files, capsys, monkeypatch, extra, expect):
    monkeypatch.chdir(files)
    code = main(["view", "14d.json", *extra, "-o", "out"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("probeopt:"), err
    assert expect in err
    assert not (files / "out").exists()


def test_three_is_vendored_as_pinned():
    # The committed three.js matches VENDOR.json and the pin, with its licence.
    from probeopt.view import vendor

    assert vendor.check() == []
    licence = (vendor.three_folder() / "LICENSE").read_text(encoding="utf-8")
    assert "MIT" in licence and "three.js authors" in licence
    source = (vendor.three_folder() / "build" / "three.module.min.js").read_text(encoding="utf-8")
    assert f'"{view.THREE_VERSION.split(".")[1]}"' in source[:400]  # its REVISION, "170"


#: The docs' three.js example, run as a page of its own in a viewer folder: it reports like the
#: viewer (window.probeoptViewer) and draws one frame with the folder's camera.
SNIPPET_PAGE = """<!doctype html><html><head><meta charset="utf-8"><link rel="icon" href="data:,">
<script type="importmap">{"imports": {"three": "./three/build/three.module.min.js",
"three/addons/": "./three/examples/jsm/"}}</script></head>
<body style="margin:0"><canvas id="snippet"></canvas><script type="module">
const report = { ready: false, errors: [] };
window.probeoptViewer = report;
const consoleError = console.error.bind(console);
console.error = (...a) => { report.errors.push(a.join(" ")); consoleError(...a); };
try {
  const scene = new THREE.Scene();
  SNIPPET
  const renderer = new THREE.WebGLRenderer({ canvas: document.getElementById("snippet") });
  renderer.setPixelRatio(1);
  renderer.setSize(WIDTH, HEIGHT);
  renderer.shadowMap.enabled = true;
  renderer.toneMapping = THREE.ACESFilmicToneMapping;
  const config = await get("viewer.json");
  renderer.toneMappingExposure = config.exposure;
  const view = config.camera;
  const camera = new THREE.PerspectiveCamera(view.fov_deg, WIDTH / HEIGHT, 0.1, 100);
  camera.position.fromArray(view.position);
  camera.lookAt(new THREE.Vector3().fromArray(view.target));
  renderer.render(scene, camera);
  const error = renderer.getContext().getError();
  if (error) report.errors.push(`WebGL error ${error}`);
} catch (error) { report.errors.push(String(error.stack || error)); }
report.ready = true;
</script></body></html>"""


@needs_chromium
def test_the_docs_threejs_example_runs(sky_page, tmp_path):
    import re
    from pathlib import Path

    docs = Path(__file__).parent.parent / "docs" / "viewer.md"
    snippet = re.search(r"```js\n(.*?)```", docs.read_text(encoding="utf-8"), re.S).group(1)
    assert len(snippet.strip().splitlines()) <= 30  # a short example
    imports, body = snippet.split("const get", 1)
    page = SNIPPET_PAGE.replace('<script type="module">', '<script type="module">\n' + imports)
    page = page.replace("SNIPPET", "const get" + body)
    page = page.replace("WIDTH", str(SIZE[0])).replace("HEIGHT", str(SIZE[1]))
    folder = tmp_path / "snippet"
    shutil.copytree(sky_page, folder)
    (folder / "snippet.html").write_text(page, encoding="utf-8")
    report, console, shots = _browse(folder, ("snippet",), path="snippet.html")
    assert report == {"ready": True, "errors": []}
    assert console == []
    _, mask = _reference(sky_page)
    assert _luminance(shots["snippet"])[mask].mean() > LIT  # it drew the lit mesh
