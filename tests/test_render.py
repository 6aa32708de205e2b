"""The reference renderer: camera conventions, Monte Carlo ground truth (exactness and the
1/√spp rate), PRT closed forms, convergence with k, determinism, output files, bad input."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from probeopt.design import preset
from probeopt.lighting import EnvMap, SunPathPrior
from probeopt.lighting.images import read_hdr_image
from probeopt.lighting.outdoor import AnalyticSun
from probeopt.model import CellBasis
from probeopt.partition import cell_cosine_integrals, voronoi_topology
from probeopt.render import (
    Camera,
    Lighting,
    as_lighting,
    make_view,
    measured_probe_coefficients,
    pixel_transport,
    relative_rmse,
    render_comparison,
    render_ground_truth,
    render_vertex_prt,
    scene_from_mesh,
    sun_facing_and_visible,
)
from probeopt.render._environment import bilinear_lookup
from probeopt.render._gbuffer import background_image
from probeopt.render._scene import _assemble, poles_scene
from probeopt.sphere import equirect_directions, equirect_lookup, fibonacci_grid

TOL_RENDER = {
    # Cosine-weighted sampling of a constant sky over an unoccluded plane has zero variance:
    # every sample returns ρL; only float32 storage of the map and summation rounding remain.
    "constant_sky": 1e-6,
    # Disk sampling of the 0.265° sun: a sample's (n·ω) differs from (n·s) by up to
    # tan θ · 0.0046 ≈ 0.3 % (θ = 30°); the mean of 1728 samples has a standard error of
    # ~1e-4 and the disk average itself differs from (n·s) by O(r²) ≈ 1e-5.
    "sun_cone_mean": 5e-4,
    # Unoccluded probe transport is the exact C_i(n)/π (cell-exact estimator with V ≡ 1).
    "unoccluded_prt": 1e-9,
    # ...versus a 200 000-point Fibonacci quadrature of ρ/π ∫ L̂ (n·ω)⁺: O(N^-1/2 · perimeter).
    "unoccluded_quadrature": 2e-3,
    # Fitted slope of log RMSE vs log spp: −0.5 for an unbiased estimator; the reference's own
    # noise (1024 spp) and the few spp values leave about ±0.12.
    "mc_rate": 0.12,
    # NumPy bilinear twin of equirect_lookup: the same arithmetic in float64.
    "lookup_twin": 1e-9,
    # Shadow centre on a ring, degrees: MC's shadow is sharp (the 0.27° sun radius, 0.5° ring
    # steps, a 48-gon pole); PRT's is the occluded part of the sun's cell, whose centroid is
    # off the sun by a fraction of the 110d cell radius (~11°).
    "shadow_azimuth_mc": 0.5,
    "shadow_azimuth_prt": 4.0,
    # Barycentric interpolation of a function linear in position is exact on planar triangles:
    # float64 rounding of the barycentrics of hits on 1e0-sized triangles.
    "vertex_linear": 1e-9,
    # Integrated ring darkness vs the shadow's angular width (relative): the faceted pole,
    # 0.5° ring steps and the cell's spread of elevations (its shadow lengths) at ~5 %.
    "shadow_mass": 0.1,
}


@pytest.fixture(scope="module")
def ground_only():
    """An empty ground plane (side 8) seen from above by a 24 × 24 camera."""
    scene = _assemble(
        [],
        ground_half=4.0,
        ground_albedo=0.6,
        smooth_objects=False,
        camera=Camera((0.0, -1.0, 3.0), (0.0, 0.0, 0.0), fov_deg=30.0),
        name="ground",
    )
    return make_view(scene, size=(24, 24))


@pytest.fixture(scope="module")
def poles_view():
    return make_view(poles_scene(), size=(16, 16))


@pytest.fixture(scope="module")
def sunny():
    """A sky map with a horizon gradient and a sun at elevation 35°, azimuth 120°."""
    d = np.asarray(equirect_directions(32))
    sky = (0.2 + 0.8 * np.clip(d[..., 2:3], 0.0, 1.0)) * np.array([0.6, 0.8, 1.0])
    el, az = np.deg2rad(35.0), np.deg2rad(120.0)
    s = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
    return Lighting(EnvMap(sky), AnalyticSun(jnp.asarray(s), jnp.asarray([800.0, 700.0, 600.0])))


def test_camera_conventions():
    camera = Camera((0.0, 0.0, 0.0), (0.0, 5.0, 0.0), fov_deg=60.0, width=33, height=21)
    _, d = camera.rays()
    np.testing.assert_allclose(d[10, 16], [0.0, 1.0, 0.0], atol=1e-12)  # centre looks North
    assert d[0, 16, 2] > 0 > d[-1, 16, 2]  # image up is +z
    assert d[10, -1, 0] > 0 > d[10, 0, 0]  # East is on the right
    # The environment seen at the image centre is the map's North (its centre column).
    north = np.zeros((16, 32, 3))
    north[:, 15:17] = 1.0  # the two columns either side of azimuth 0
    lighting = Lighting(EnvMap(north), AnalyticSun(jnp.asarray([0.0, 0, 1]), jnp.zeros(3)))
    empty = make_view(
        _assemble(
            [], ground_half=1.0, ground_albedo=0.5, smooth_objects=False, camera=camera, name="g"
        ),
        size=(33, 21),
        camera=Camera((0.0, 0.0, 10.0), (0.0, 5.0, 10.0), fov_deg=60.0),
    )
    assert not empty.gbuffer.hit.any()
    image = background_image(empty.gbuffer, lighting, sun_disk=False)
    assert image[10, 16, 0] > 0.9 and image[10, 0, 0] < 0.1


def test_camera_rejects_bad_input():
    with pytest.raises(ValueError, match="fov_deg"):
        Camera((0, 0, 0), (0, 1, 0), fov_deg=180.0)
    with pytest.raises(ValueError, match="parallel"):
        Camera((0, 0, 0), (0, 0, 1))


def test_camera_replace_and_describe():
    camera = Camera((1.0, 2.0, 3.0), (0.0, 0.0, 1.0), fov_deg=35.0, width=20, height=10)
    described = camera.describe()
    assert described == {
        "position": [1.0, 2.0, 3.0],
        "look_at": [0.0, 0.0, 1.0],
        "up": [0.0, 0.0, 1.0],
        "fov_deg": 35.0,
        "width": 20,
        "height": 10,
    }
    json.dumps(described)  # plain values
    rebuilt = Camera(**described)
    np.testing.assert_array_equal(rebuilt.rays()[1], camera.rays()[1])
    moved = camera.replace(look_at=(0.0, 0.0, 0.0), fov_deg=50.0)
    assert moved.describe() == {**described, "look_at": [0.0, 0.0, 0.0], "fov_deg": 50.0}
    with pytest.raises(ValueError, match="differ"):
        camera.replace(look_at=camera.position)
    assert camera.resized(8, 6).describe() == {**described, "width": 8, "height": 6}


def test_mesh_scene_default_camera_is_the_documented_one(tmp_path):
    """`scene_from_mesh`'s docstring: look at (0, 0, h/2) from azimuth 160°, elevation 30°, at
    1.25·size / tan 20°, fov 40°, up +z; for size 2 from (2.03, −5.59, h/2 + 3.43)."""
    import trimesh

    path = tmp_path / "tall.obj"
    trimesh.creation.box((1.0, 1.0, 4.0)).export(path)
    scene = scene_from_mesh(path)  # scaled to size 2: height h = 2
    camera = scene.camera.describe()
    np.testing.assert_allclose(camera["look_at"], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(camera["position"], [2.03, -5.59, 1.0 + 3.43], atol=5e-3)
    offset = np.subtract(camera["position"], camera["look_at"])
    azimuth = np.degrees(np.arctan2(offset[0], offset[1]))
    elevation = np.degrees(np.arcsin(offset[2] / np.linalg.norm(offset)))
    np.testing.assert_allclose([azimuth, elevation], [160.0, 30.0], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(offset), 2.5 / np.tan(np.radians(20.0)))
    assert camera["up"] == [0.0, 0.0, 1.0] and camera["fov_deg"] == 40.0


def test_bilinear_twin_matches_equirect_lookup(getkey):
    image = np.asarray(jax.random.uniform(getkey(), (8, 16, 3)))
    d = np.array(jax.random.normal(getkey(), (500, 3)))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ref = np.asarray(equirect_lookup(jnp.asarray(image), jnp.asarray(d)))
    np.testing.assert_allclose(bilinear_lookup(image, d), ref, atol=TOL_RENDER["lookup_twin"])


def test_mc_constant_sky_and_sun_on_open_plane(ground_only, getkey):
    rho, sky = 0.6, np.array([1.0, 2.0, 3.0])
    hit = ground_only.gbuffer.hit
    assert hit.all()
    lighting = Lighting(
        EnvMap.constant(sky, 8), AnalyticSun(jnp.asarray([0.0, 0, 1]), jnp.zeros(3))
    )
    image = render_ground_truth(ground_only, lighting, spp=4, key=getkey())
    np.testing.assert_allclose(
        image.reshape(-1, 3),
        np.broadcast_to(rho * sky, (hit.size, 3)),
        rtol=TOL_RENDER["constant_sky"],
    )
    s = np.array([0.3, -0.4, np.sqrt(1 - 0.25)])
    e_sun = np.array([500.0, 400.0, 300.0])
    dark = Lighting(
        EnvMap.constant([0.0, 0.0, 0.0], 8), AnalyticSun(jnp.asarray(s), jnp.asarray(e_sun))
    )
    image = render_ground_truth(ground_only, dark, spp=3, key=getkey())
    expected = rho / np.pi * e_sun * s[2]
    values = image.reshape(-1, 3)
    np.testing.assert_allclose(values.mean(axis=0), expected, rtol=TOL_RENDER["sun_cone_mean"])
    np.testing.assert_allclose(values, np.broadcast_to(expected, values.shape), rtol=1e-2)


def test_mc_converges_at_inverse_sqrt_rate(poles_view, sunny):
    reference = render_ground_truth(poles_view, sunny, spp=1024, key=jax.random.key(99))
    spps = np.array([4, 16, 64])
    errors = []
    for i, spp in enumerate(spps):
        runs = [
            render_ground_truth(poles_view, sunny, spp=int(spp), key=jax.random.key(10 * i + j))
            for j in range(3)
        ]
        errors.append(np.sqrt(np.mean([(r - reference)[poles_view.surface] ** 2 for r in runs])))
    slope = np.polyfit(np.log(spps), np.log(errors), 1)[0]
    assert abs(slope + 0.5) < TOL_RENDER["mc_rate"], slope


def test_mc_is_deterministic(poles_view, sunny):
    a = render_ground_truth(poles_view, sunny, spp=4, key=jax.random.key(3), bounces=1)
    b = render_ground_truth(poles_view, sunny, spp=4, key=jax.random.key(3), bounces=1)
    c = render_ground_truth(poles_view, sunny, spp=4, key=jax.random.key(4), bounces=1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_interreflections_add_light(poles_view, sunny):
    direct = render_ground_truth(poles_view, sunny, spp=64, key=jax.random.key(5))
    bounced = render_ground_truth(poles_view, sunny, spp=64, key=jax.random.key(5), bounces=2)
    surface = poles_view.surface
    assert np.mean(bounced[surface]) > np.mean(direct[surface])


def test_prt_unoccluded_ground_is_the_closed_form(ground_only, getkey):
    design = preset("14d")
    coefficients = np.asarray(jax.random.uniform(getkey(), (design.k, 3)))
    transport = pixel_transport(
        ground_only.scene,
        ground_only.tracer,
        ground_only.gbuffer,
        (CellBasis(design),),
        n_directions=16,
        key=getkey(),
    )
    rendered = transport.radiance(0, coefficients)
    up = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 1.0]), (design.k, 3))
    c = np.asarray(
        cell_cosine_integrals(
            design.directions, up, voronoi_topology(np.asarray(design.directions))
        )
    )
    rho = 0.6
    closed = rho / np.pi * c @ coefficients
    np.testing.assert_allclose(
        rendered, np.broadcast_to(closed, rendered.shape), rtol=TOL_RENDER["unoccluded_prt"]
    )
    # Independently: ρ/π ∫ L̂(ω)(n·ω)⁺ dω by quadrature of the reconstruction.
    grid = fibonacci_grid(200_000)
    w = np.asarray(grid.directions)
    cell = np.argmax(w @ np.asarray(design.directions).T, axis=1)
    quad = (
        rho
        / np.pi
        * np.sum(
            (4 * np.pi / len(w)) * np.maximum(w[:, 2], 0)[:, None] * coefficients[cell], axis=0
        )
    )
    np.testing.assert_allclose(closed, quad, rtol=TOL_RENDER["unoccluded_quadrature"])


def test_vertex_prt_interpolates_and_shades_the_sun(poles_view, sunny):
    # Per-vertex values linear in position, T(v) = A p(v) + b, interpolate to A x + b at each hit
    # x (what a GPU's interpolation gives); the sun term is ρ/π Ê (n·s)⁺ V, V by shadow rays.
    view = poles_view
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(3, 4)), rng.normal(size=4)
    t = np.asarray(view.scene.mesh.vertices) @ a + b
    c = rng.normal(size=(4, 3))
    g = view.gbuffer
    got = render_vertex_prt(view, t, c).reshape(-1, 3)[g.hit]
    expect = g.albedo[g.hit][:, None] * ((g.points[g.hit] @ a + b) @ c)
    np.testing.assert_allclose(got, expect, rtol=0, atol=TOL_RENDER["vertex_linear"])
    assert np.all(render_vertex_prt(view, t, c).reshape(-1, 3)[~g.hit] == 0)
    e = np.asarray(sunny.sun.irradiance, dtype=np.float64)
    s = np.asarray(sunny.sun.direction, dtype=np.float64)
    with_sun = render_vertex_prt(view, t, c, sun_direction=s, sun_irradiance=e)
    cos, visible = sun_facing_and_visible(g, sunny, view.tracer)
    sun = (g.albedo[g.hit] / np.pi * cos * visible)[:, None] * e
    np.testing.assert_allclose(with_sun.reshape(-1, 3)[g.hit] - got, sun, rtol=1e-12, atol=1e-12)
    assert 0 < visible.sum() < len(visible)  # both lit and shadowed pixels are checked
    with pytest.raises(ValueError, match="one row per vertex"):
        render_vertex_prt(view, t[:-1], c)


def test_simulated_ideal_response_matches_ideal_coefficients(sunny):
    from probeopt.fabricate import Response

    design = preset("14d")
    grid = fibonacci_grid(20_000)
    w = np.asarray(grid.directions)
    weights = np.asarray(grid.weights)
    d, n = np.asarray(design.directions), np.asarray(design.normals)
    owner = np.argmax(w @ d.T, axis=1)
    ideal = weights[None] * np.maximum(n @ w.T, 0) * (owner[None] == np.arange(design.k)[:, None])
    zeros = np.zeros(design.k)
    response = Response(
        matrix=ideal,
        ideal=ideal,
        directions=w,
        weights=weights,
        leakage=zeros,
        loss=zeros,
        margin_deg=zeros,
        calibration=np.eye(design.k),
        cosine_integrals=ideal.sum(axis=1),
        rays=0,
        seconds=0.0,
    )
    simulated = measured_probe_coefficients(design, sunny, response=response)
    exact = measured_probe_coefficients(design, sunny)
    # The sun's column is the one node nearest the sun: its weight·cos differs from the exact
    # (n_i·s) by the node's offset (≤ 1°), a few per cent of the sun's cell.
    np.testing.assert_allclose(simulated, exact, rtol=0.05)


def test_comparison_writes_its_files(tmp_path):
    # Convergence with k is tests/test_prt_convergence.py (experiments/prt_convergence.py).
    prior = SunPathPrior(47.4, 8.5, dates="2024-06-21", hours=(7.0, 11.0), tz="Europe/Zurich")
    grid = fibonacci_grid(4096)
    envs = prior.sample(jax.random.key(1), 1, grid)
    # The comparison entry point and its files (one small design, to keep it quick).
    result = render_comparison(
        [preset("6d")],
        "poles",
        as_lighting(envs, grid=grid, height=32),
        spp=16,
        size=(24, 24),
        key=jax.random.key(0),
        include_sh=True,
        n_directions=32,
    )
    assert result.methods == ("ground truth", "6d", "SH-25")
    paths = result.write(tmp_path)
    exr = read_hdr_image(paths["6d.exr"])
    np.testing.assert_allclose(exr, np.maximum(result.images["6d"], 0).astype(np.float32))
    report = json.loads(paths["metrics.json"].read_text(encoding="utf-8"))
    assert set(report["metrics"]) == {"6d", "SH-25"}
    # The camera used, at the rendered size: the scene's default, recorded in full.
    assert report["info"]["camera"] == poles_scene().camera.resized(24, 24).describe()
    assert paths["comparison.png"].stat().st_size > 0
    rmse = relative_rmse(result.images["6d"], result.images["ground truth"], result.surface)
    assert rmse == pytest.approx(result.metrics["6d"]["relative_rmse"])


def test_bad_input_is_a_value_error(tmp_path):
    bad = tmp_path / "broken.obj"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match="mesh"):
        scene_from_mesh(bad)
    with pytest.raises(ValueError, match="mesh"):
        scene_from_mesh(tmp_path / "missing.ply")
    with pytest.raises(ValueError, match="width = 2"):
        as_lighting(EnvMap(np.ones((8, 8, 3))))
    square = tmp_path / "square.npy"
    np.save(square, np.ones((8, 8, 3), np.float32))
    with pytest.raises(ValueError, match="twice as wide"):
        as_lighting(str(square))
    with pytest.raises(ValueError, match="environment"):
        as_lighting(np.ones((8, 16, 3)))


def test_mitsuba_agrees_within_noise(tmp_path):
    """A sphere on a plane under a constant sky and a sun: our Monte Carlo (direct, with
    shadows) against Mitsuba 3's `direct` integrator on the same meshes and camera."""
    import mitsuba as mi  # the `test` extra's independent renderer
    import trimesh
    from scipy import ndimage

    mi.set_variant("scalar_rgb")
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    sphere.apply_translation((0.0, 0.0, 0.5))
    camera = Camera((1.0, -3.0, 2.0), (0.0, 0.0, 0.4), fov_deg=35.0)
    scene = _assemble(
        [(sphere, 0.6)],
        ground_half=3.0,
        ground_albedo=0.6,
        smooth_objects=True,
        camera=camera,
        name="sphere",
    )
    w, h = 48, 48
    view = make_view(scene, size=(w, h))
    sky = np.array([0.5, 0.6, 0.8])
    s = np.array([0.5, 0.3, 0.8]) / np.linalg.norm([0.5, 0.3, 0.8])
    e_sun = np.array([3.0, 2.8, 2.5])
    lighting = Lighting(EnvMap.constant(sky, 8), AnalyticSun(jnp.asarray(s), jnp.asarray(e_sun)))
    ours = render_ground_truth(view, lighting, spp=256, key=jax.random.key(0), sun_disk=False)

    path = tmp_path / "scene.ply"
    scene.mesh.export(path)
    rgb = lambda v: {"type": "rgb", "value": [float(x) for x in v]}
    mitsuba_scene = mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "direct"},
            "sensor": {
                "type": "perspective",
                "fov": camera.fov_deg,
                "fov_axis": "y",
                "to_world": mi.ScalarTransform4f().look_at(
                    origin=list(camera.position), target=list(camera.look_at), up=[0, 0, 1]
                ),
                "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"}},
                "sampler": {"type": "independent", "sample_count": 256},
            },
            "mesh": {
                "type": "ply",
                "filename": str(path),
                "face_normals": True,
                "bsdf": {"type": "diffuse", "reflectance": rgb([0.6, 0.6, 0.6])},
            },
            "sky": {"type": "constant", "radiance": rgb(sky)},
            "sun": {
                "type": "directional",
                "direction": [float(x) for x in -s],
                "irradiance": rgb(e_sun),
            },
        }
    )
    theirs = np.asarray(mi.render(mitsuba_scene), dtype=np.float64)[..., :3]
    # Mitsuba jitters samples inside pixels and its mesh normals are flat: compare the means of
    # the four image quadrants over surface pixels away from silhouettes and shadow edges.
    inner = ndimage.binary_erosion(view.surface, iterations=2)
    for rows in (slice(0, h // 2), slice(h // 2, h)):
        for cols in (slice(0, w // 2), slice(w // 2, w)):
            m = inner[rows, cols]
            a = ours[rows, cols][m].mean(axis=0)
            b = theirs[rows, cols][m].mean(axis=0)
            np.testing.assert_allclose(a, b, rtol=0.05)


def _ring_darkness(values, unshadowed, azimuths):
    """Circular-mean azimuth (degrees) and integral (radians) of the darkness
    1 − L/L_unshadowed along a ring of points."""
    dark = np.clip(1.0 - values / unshadowed, 0.0, None)
    z = np.sum(dark * np.exp(1j * azimuths))
    return np.degrees(np.angle(z)) % 360.0, float(np.sum(dark) * (azimuths[1] - azimuths[0]))


def test_shadow_direction_agrees_between_monte_carlo_and_prt(getkey):
    """One pole under a single directional sun (az 120°, el 35°, black sky): on rings of ground
    points around the pole the shadow's centre lies at the sun's azimuth + 180° (clockwise from
    North, ENU) in the Monte Carlo ground truth and in PRT with the finest preset (110d), and
    the PRT shadow carries the same integrated darkness: it is the truth's shadow blurred over
    the sun's cell (radius ~11°), not moved or stretched."""
    import trimesh

    from probeopt.prt import precompute_transport
    from probeopt.render import monte_carlo_radiance

    pole = trimesh.creation.cylinder(radius=0.05, height=1.0, sections=48)
    pole.apply_translation((0.0, 0.0, 0.5))
    camera = Camera((0.0, -4.0, 3.0), (0.0, 0.0, 0.0))
    scene = _assemble([(pole, 0.7)], ground_half=4.0, ground_albedo=0.5, smooth_objects=False,
                      camera=camera, name="pole")  # fmt: skip
    view = make_view(scene, size=(8, 8))
    az_sun, el = np.deg2rad(120.0), np.deg2rad(35.0)
    s = np.array([np.sin(az_sun) * np.cos(el), np.cos(az_sun) * np.cos(el), np.sin(el)])
    lighting = Lighting(
        EnvMap.constant([0.0, 0.0, 0.0], 16), AnalyticSun(jnp.asarray(s), jnp.full(3, 1000.0))
    )
    azimuths = np.deg2rad(np.arange(720) * 0.5)
    design = preset("110d")
    basis = CellBasis(design)
    c = measured_probe_coefficients(design, lighting)
    for radius in (0.5, 0.75):  # inside the shadow of every direction of the sun's cell
        # Ground points on the ring, azimuth clockwise from North: (sin az, cos az).
        p = np.stack([radius * np.sin(azimuths), radius * np.cos(azimuths), np.zeros(720)], -1)
        n = np.tile([0.0, 0.0, 1.0], (720, 1))
        mc = monte_carlo_radiance(view.tracer, lighting, scene.face_albedo, p, n,
                                  np.full(720, 0.5), spp=8, key=getkey())[:, 0]  # fmt: skip
        transport = precompute_transport(scene.mesh, basis, points=p, normals=n,
                                         n_directions=1024, key=getkey())  # fmt: skip
        prt = 0.5 * np.asarray(transport.radiance(c))[:, 0]
        unshadowed = 0.5 * float(np.asarray(basis.unshadowed(jnp.asarray(n[:1])))[0] @ c[:, 0])
        az_mc, mass_mc = _ring_darkness(mc, 0.5 / np.pi * 1000.0 * s[2], azimuths)
        az_prt, mass_prt = _ring_darkness(prt, unshadowed, azimuths)
        expect = (np.degrees(az_sun) + 180.0) % 360.0
        assert abs(az_mc - expect) < TOL_RENDER["shadow_azimuth_mc"], (radius, az_mc)
        assert abs(az_prt - expect) < TOL_RENDER["shadow_azimuth_prt"], (radius, az_prt)
        # The shadow's angular width on the ring, 2·asin(0.05/r), carried by both.
        width = 2.0 * np.arcsin(0.05 / radius)
        assert abs(mass_mc - width) < TOL_RENDER["shadow_mass"] * width, (radius, mass_mc)
        assert abs(mass_prt - mass_mc) < TOL_RENDER["shadow_mass"] * width, (radius, mass_prt)


# --- PRT with a reconstruction: the sun term -------------------------------------------------

TOL_SUN = {
    # The sun-aware render of a black sky is ρ/π Ê (n·s)⁺ V with Ê recovered from the
    # coefficients c = E v exactly (ideal probe: exact cosine integrals; printed: the
    # calibrated signature of the same response): float64 rounding only.
    "closed_form": 1e-9,
    # Monte Carlo samples the 0.53° disk: (n·ω) differs from (n·s) by up to ~0.5 % at 25°
    # elevation, so a lit pixel's 4-sample mean is within a few 1e-3 of the centre ray's.
    "mc_median": 5e-3,
    # Pixels whose disk straddles a pole's shadow edge (penumbra 0.53° × ~1 m ≈ 1 cm against
    # ~8 cm pixels): measured 0.9 % of the surface deviates by more than 1 % of the peak.
    "mc_penumbra_fraction": 0.03,
    # Ideal Response's sun column: the grid node nearest the sun, ≤ 1° off on 20 000 nodes.
    "signature_node": 0.05,
}


def _sun_only(elevation_deg: float, azimuth_deg: float, irradiance=(900.0, 800.0, 700.0)):
    el, az = np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg)
    s = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
    sun = AnalyticSun(jnp.asarray(s), jnp.asarray(irradiance))
    return Lighting(EnvMap.constant([0.0, 0.0, 0.0], 16), sun), s


@pytest.fixture(scope="module")
def sun_only_poles():
    """The poles (48 × 48) under a black sky and a sun at elevation 25°, azimuth 250°: 14d
    piecewise and sun-aware."""
    from probeopt.model import PiecewiseConstant, SunAware

    lighting, _ = _sun_only(25.0, 250.0)
    result = render_comparison(
        [preset("14d")],
        "poles",
        lighting,
        spp=4,
        size=(48, 48),
        key=jax.random.key(0),
        n_directions=16,
        include_sh=False,
        reconstructions=[PiecewiseConstant(), SunAware()],
    )
    return lighting, result


def test_sun_aware_render_matches_monte_carlo_under_a_sun_only_sky(sun_only_poles):
    lighting, result = sun_only_poles
    assert result.methods == ("ground truth", "14d", "14d (sun)")
    found = result.info["reconstructions"]["14d (sun)"]
    assert found["sun_detected"] and found["reconstruction"]["name"] == "sun"
    np.testing.assert_allclose(found["sun_irradiance"], np.asarray(lighting.sun.irradiance),
                               rtol=TOL_SUN["closed_form"])  # fmt: skip
    truth, sun = result.images["ground truth"], result.images["14d (sun)"]
    m = result.surface
    peak = truth[m].max()
    deviation = np.abs(sun - truth)[m].max(axis=1)
    lit = truth[m].max(axis=1) > 0.05 * peak
    assert np.median(deviation[lit] / truth[m][lit].max(axis=1)) < TOL_SUN["mc_median"]
    assert np.mean(deviation > 0.01 * peak) < TOL_SUN["mc_penumbra_fraction"]
    # Where the centre ray to the sun is blocked the sun-aware render is black (the sky is),
    # and the piecewise-constant render mostly is not: it spreads the sun over its cell.
    assert result.shadow.sum() > 10
    assert np.all(sun[result.shadow] == 0.0)
    assert np.mean(result.images["14d"][result.shadow].max(axis=1) > 0) > 0.5
    s = result.metrics
    assert s["14d (sun)"]["relative_rmse"] < 0.2 * s["14d"]["relative_rmse"], s
    assert s["14d (sun)"]["edge_sharpness"] > s["14d"]["edge_sharpness"], s
    # The preview paints the detected sun as a small disk at its direction.
    preview = result.reconstructions["14d (sun)"]
    d = np.asarray(equirect_directions(preview.shape[0]))
    brightest = d.reshape(-1, 3)[np.argmax(preview.reshape(-1, 3)[:, 0])]
    s_dir = np.asarray(lighting.sun.direction)
    assert np.degrees(np.arccos(np.clip(brightest @ s_dir, -1, 1))) < 5.0


def test_default_render_is_the_piecewise_one(sun_only_poles):
    lighting, with_reconstructions = sun_only_poles
    plain = render_comparison([preset("14d")], "poles", lighting, spp=4, size=(48, 48),
                              key=jax.random.key(0), n_directions=16, include_sh=False)  # fmt: skip
    assert plain.methods == ("ground truth", "14d")
    assert "reconstructions" not in plain.info and "sun_ray_seconds" not in plain.info
    for m in plain.methods:
        np.testing.assert_array_equal(plain.images[m], with_reconstructions.images[m])
        np.testing.assert_array_equal(
            plain.reconstructions[m], with_reconstructions.reconstructions[m]
        )
    for name in ("relative_rmse", "shadow_rmse", "edge_sharpness"):
        assert plain.metrics["14d"][name] == with_reconstructions.metrics["14d"][name]


def _leaky_response(design, margin: float):
    """A printed probe's `Response` on 20 000 Fibonacci nodes: patch i also sees the directions
    just outside its cell (d_i·ω within `margin` of the nearest generator's), which no k × k
    calibration (`calibration_matrix`) undoes exactly."""
    from probeopt.fabricate import Response
    from probeopt.fabricate._response import calibration_matrix

    grid = fibonacci_grid(20_000)
    w, weights = np.asarray(grid.directions), np.asarray(grid.weights)
    d, n = np.asarray(design.directions), np.asarray(design.normals)
    dots = w @ d.T  # (nodes, k)
    owner = np.argmax(dots, axis=1)
    cosine = weights[None] * np.maximum(n @ w.T, 0)
    ideal = cosine * (owner[None] == np.arange(design.k)[:, None])
    matrix = cosine * (dots.T >= dots.max(axis=1)[None] - margin)
    zeros = np.zeros(design.k)
    c = np.asarray(cell_cosine_integrals(design.directions, design.normals,
                                         voronoi_topology(d)))  # fmt: skip
    q = calibration_matrix(matrix, ideal, weights)
    return Response(matrix=matrix, ideal=ideal, directions=w, weights=weights, leakage=zeros,
                    loss=zeros, margin_deg=zeros, calibration=q, cosine_integrals=c, rays=0,
                    seconds=0.0)  # fmt: skip


def test_sun_aware_render_on_a_plane_is_the_closed_form(ground_only):
    """An open plane under a black sky and a sun: ρ/π E (n·s)⁺ exactly, for an ideal probe and
    for a leaky printed one through its calibrated sun signature v = Q m_s / C."""
    from probeopt.model import SunAware, ideal_sun_signature

    design = preset("14d")
    lighting, s = _sun_only(40.0, 130.0)
    printed = _leaky_response(design, 0.05)
    result = render_comparison(
        {"ideal": design, "printed": design},
        ground_only.scene,
        lighting,
        spp=2,
        size=(24, 24),
        key=jax.random.key(1),
        n_directions=8,
        include_sh=False,
        responses={"printed": printed},
        reconstructions={"ideal": [SunAware()], "printed": SunAware()},
    )
    assert result.methods == ("ground truth", "ideal (sun)", "printed (sun)")
    found = result.info["reconstructions"]
    # The calibration rings below zero on some dark cells; they enter as they are.
    assert found["ideal (sun)"]["unknown_cells"] == 0 == found["printed (sun)"]["unknown_cells"]
    e = np.asarray(lighting.sun.irradiance)
    closed = 0.6 / np.pi * e * s[2]  # the ground's albedo 0.6, normal +z
    for m in result.methods[1:]:
        values = result.images[m].reshape(-1, 3)
        np.testing.assert_allclose(values, np.broadcast_to(closed, values.shape),
                                   rtol=TOL_SUN["closed_form"])  # fmt: skip
    # The printed probe's signature leaks into the neighbours of the sun's patch; an ideal
    # response's is the ideal signature up to the grid node nearest the sun.
    v = printed.sun_signature(s)
    assert np.count_nonzero(np.abs(v) > 1e-3 * np.abs(v).max()) >= 3
    ideal = _leaky_response(design, 0.0)
    np.testing.assert_allclose(ideal.sun_signature(s), ideal_sun_signature(design, s),
                               rtol=TOL_SUN["signature_node"], atol=1e-12)  # fmt: skip


def test_sun_aware_shadows_are_sharper_under_a_clear_sky():
    """The poles under Zürich's clear sky, 21 June 15:00 UTC (48 × 48): the sun term's hard
    shadows keep the truth's edge gradient, the piecewise 14D's are blurred over the sun's
    cell."""
    from probeopt.lighting.outdoor import sky_environment
    from probeopt.model import PiecewiseConstant, SunAware

    env = sky_environment(47.3769, 8.5417, "2026-06-21T15:00:00Z")
    lighting = Lighting(env.to_envmap(32, include_sun_disk=False), env.sun)
    result = render_comparison([preset("14d")], "poles", lighting, spp=16, size=(48, 48),
                               key=jax.random.key(2), n_directions=16, include_sh=False,
                               reconstructions=[PiecewiseConstant(), SunAware()])  # fmt: skip
    s = {m: v["edge_sharpness"] for m, v in result.metrics.items()}
    assert s["14d (sun)"] >= 0.8 and s["14d (sun)"] > 1.5 * s["14d"], s
    rmse = {m: v["relative_rmse"] for m, v in result.metrics.items()}
    assert rmse["14d (sun)"] < rmse["14d"], rmse


def test_reconstructions_reject_bad_input(no_runtime_typecheck):
    from probeopt.model import PiecewiseConstant, PriorLinear, SunAware

    lighting, _ = _sun_only(30.0, 180.0)
    kwargs = {"spp": 1, "size": (8, 8), "key": jax.random.key(0), "include_sh": False}
    with pytest.raises(ValueError, match="not given"):
        render_comparison([preset("6d")], "poles", lighting, reconstructions={"14d": SunAware()},
                          **kwargs)  # fmt: skip
    with pytest.raises(ValueError, match="prior"):
        render_comparison([preset("6d")], "poles", lighting, reconstructions=[PriorLinear()],
                          **kwargs)  # fmt: skip
    with pytest.raises(ValueError, match="reconstructions"):
        render_comparison([preset("6d")], "poles", lighting, reconstructions=["sun"], **kwargs)
    turned = SunAware(heading_error_deg=5.0)  # named "sun" too
    with pytest.raises(ValueError, match="distinct"):
        render_comparison([preset("6d")], "poles", lighting,
                          reconstructions=[SunAware(), turned], **kwargs)  # fmt: skip
    with pytest.raises(ValueError, match="estimators"):
        render_comparison([preset("6d")], "poles", lighting, reconstructions=[PiecewiseConstant()],
                          estimators={"6d": None}, **kwargs)  # fmt: skip
