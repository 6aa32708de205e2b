"""EnvMap operations, tone mapping, and the orientation converters to other engines' layouts."""

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import TOL as SHARED_TOL
from helpers import check_grad_fd

from probeopt.lighting import EnvMap
from probeopt.lighting.images import (
    aces_fitted,
    engine_to_enu,
    from_probeopt,
    reinhard,
    srgb_oetf,
    to_probeopt,
)
from probeopt.sphere import azel_to_direction, direction_to_equirect, fibonacci_grid

TOL = {
    # Pure float64 sums of a few thousand float32-exact terms: rounding only.
    "rounding": 1e-12,
    # The issue asks 1e-6 relative for the integral preserved by `resample`; the method makes
    # it exact up to float64 rounding, so this has a wide margin.
    "resample_integral": 1e-6,
    # Constant map, generic normal: only horizon-cut pixels err, by O(H^-3) sr each, O(H^-2)
    # in all; measured 2.1e-4 relative at H = 64, bounded here by 1/H^2 = 2.4e-4 with margin.
    "irradiance_h64": 4e-4,
    # Bilinear resampling twice of a smooth (degree-2) map at H = 64: O(h^2) with h = π/64.
    "rotate_round_trip": 5e-3,
}


def _spot_map(height, azimuth_deg, elevation_deg, value=1000.0):
    """A dim map (0.01) with one bright pixel at the pixel containing (azimuth, elevation)."""
    d = azel_to_direction(jnp.deg2rad(azimuth_deg), jnp.deg2rad(elevation_deg))
    row, col = direction_to_equirect(d, height)
    image = np.full((height, 2 * height, 3), 0.01, np.float32)
    r, c = int(np.floor(row)), int(np.floor(col))
    image[r, c] = value
    return EnvMap(image), (r, c)


def _argmax_pixel(image):
    y = np.asarray(image).sum(axis=-1)
    return tuple(int(i) for i in np.unravel_index(np.argmax(y), y.shape))


def _smooth(d):
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    base = 1.0 + 0.5 * x + 0.25 * y * z + 0.3 * z * z
    return jnp.stack([base, 0.5 * base + 0.2 * y, 2.0 - x], axis=-1)


# -- construction and validation --------------------------------------------------------------


def test_constructor_stores_float32_and_validates():
    env = EnvMap(np.ones((4, 8, 3), np.float64))
    assert env.radiance.dtype == jnp.float32
    assert (env.height, env.width) == (4, 8)
    with pytest.raises(ValueError, match=r"width = 2 · height.*height 4 and width 4"):
        EnvMap(np.ones((4, 4, 3)))
    # Caught by the annotation under the test suite's runtime type checks, by
    # __check_init__ ("must have shape (H, 2H, 3)") without them.
    with pytest.raises((ValueError, TypeError)):
        EnvMap(np.ones((4, 8, 4)))
    bad = np.ones((4, 8, 3))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match=r"1 non-finite.*row 1, col 2"):
        EnvMap(bad)
    bad[1, 2, 0] = -1.0
    with pytest.raises(ValueError, match=r">= 0.*row 1, col 2"):
        EnvMap(bad)


def test_from_function_and_constant():
    env = EnvMap.from_function(_smooth, 6)
    np.testing.assert_allclose(
        env.radiance, _smooth(env.directions).astype(jnp.float32), rtol=0, atol=0
    )
    const = EnvMap.constant(jnp.array([1.0, 2.0, 3.0]), 5)
    assert const.radiance.shape == (5, 10, 3)
    np.testing.assert_array_equal(const.radiance[3, 7], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(const.integral(), 4 * np.pi * np.array([1.0, 2.0, 3.0]))
    assert float(jnp.sum(const.solid_angles)) == pytest.approx(4 * np.pi, rel=TOL["rounding"])


def test_luminance_weights():
    env = EnvMap.constant(jnp.array([1.0, 2.0, 4.0]), 2)
    np.testing.assert_allclose(env.luminance(), 0.2126 + 2 * 0.7152 + 4 * 0.0722, rtol=1e-6)


# -- lookup -----------------------------------------------------------------------------------


def test_lookup_at_pixel_centres_and_jit(getkey):
    env = EnvMap(jax.random.uniform(getkey(), (8, 16, 3)))
    np.testing.assert_allclose(env.lookup(env.directions), env.radiance, rtol=0, atol=1e-6)
    d = jax.random.normal(getkey(), (5, 3))
    eager = env.lookup(d)
    jitted = eqx.filter_jit(lambda e, x: e.lookup(x))(env, d)
    np.testing.assert_allclose(jitted, eager, rtol=SHARED_TOL["jit_vs_eager"])
    assert eager.shape == (5, 3)


def test_lookup_is_differentiable(getkey):
    env = EnvMap.from_function(_smooth, 16)
    d = jnp.array([0.3, -0.4, 0.5])
    grad = jax.grad(lambda x: jnp.sum(env.lookup(x)))(d)
    assert np.all(np.isfinite(grad)) and np.any(grad != 0)
    # Bilinear interpolation is piecewise smooth: FD agrees away from cell edges.
    check_grad_fd(lambda x: env.lookup(x), d, getkey(), rtol=1e-5, atol=1e-7)


# -- resample ---------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [50, 700, 5000])
def test_resample_constant_is_constant(n):
    env = EnvMap.constant(jnp.array([0.5, 2.0, 7.0]), 24)
    values = env.resample(fibonacci_grid(n))
    np.testing.assert_allclose(values, np.broadcast_to([0.5, 2.0, 7.0], (n, 3)), rtol=1e-12)


@pytest.mark.parametrize("n", [37, 400, 3000])
def test_resample_preserves_total_integral(getkey, n):
    # Values over four decades; n = 3000 is finer than the 2·16² = 512 pixels (fallback path).
    radiance = jnp.exp(jax.random.uniform(getkey(), (16, 32, 3), minval=-5.0, maxval=5.0))
    env = EnvMap(radiance)
    grid = fibonacci_grid(n)
    values = env.resample(grid)
    np.testing.assert_allclose(
        grid.integrate(values), env.integral(), rtol=TOL["resample_integral"]
    )
    assert np.all(values >= 0)


def test_resample_smooth_map_converges():
    env = EnvMap.from_function(_smooth, 128)
    errors = []
    for n in (64, 256, 1024):
        grid = fibonacci_grid(n)
        errors.append(float(jnp.max(jnp.abs(env.resample(grid) - _smooth(grid.directions)))))
    # Box averages over cells of size h ~ n^(-1/2): first order at worst, so each 4x in n at
    # least 1.5x smaller error; measured ratios are larger.
    assert errors[0] > 1e-3
    assert errors[1] < errors[0] / 1.5 and errors[2] < errors[1] / 1.5


def test_resample_puts_a_sun_on_its_nearest_node():
    env, _ = _spot_map(64, 130.0, 35.0, value=1e5)
    grid = fibonacci_grid(300)
    values = env.resample(grid)
    sun = azel_to_direction(jnp.deg2rad(130.0), jnp.deg2rad(35.0))
    nearest = int(jnp.argmax(grid.directions @ sun))
    share = grid.weights[nearest] * values[nearest, 0] / grid.integrate(values)[0]
    flux = env.solid_angles * env.radiance[..., 0].astype(jnp.float64)
    pixel_share = float(jnp.max(flux) / env.integral()[0])
    assert int(jnp.argmax(values[:, 0])) == nearest
    # The node's cell area differs from its weight by a few percent only.
    assert share == pytest.approx(pixel_share, rel=0.15)
    # Point sampling (bilinear at the nodes) would lose nearly all of the sun.
    sampled = grid.integrate(env.lookup(grid.directions))[0]
    assert sampled < 0.5 * float(env.integral()[0])


# -- rotation ---------------------------------------------------------------------------------


def test_rotate_yaw_moves_azimuth_clockwise():
    # H = 36: W = 72 columns of 5°, so 90° is an exact 18-column roll.
    env, (r, c) = _spot_map(36, 30.0, 20.0)
    turned = env.rotate_yaw(90.0)
    assert _argmax_pixel(turned.radiance) == (r, c + 18)
    # North -> East: a spot due North lands in the East column range (3W/4).
    north, (rn, cn) = _spot_map(36, 2.5, 0.0)
    east = north.rotate_yaw(90)
    assert _argmax_pixel(east.radiance) == (rn, cn + 18)
    assert cn + 18 == 3 * 72 // 4  # column of azimuth 90° + 2.5°
    # The exact roll and the general rotation agree (the matrix has the same sense).
    via_matrix = env.rotate_yaw(jnp.asarray(90.0))
    np.testing.assert_allclose(via_matrix.radiance, turned.radiance, rtol=1e-5, atol=1e-5)


def test_rotate_yaw_fractional_and_negative():
    env, (r, c) = _spot_map(36, 30.0, 20.0)
    turned = env.rotate_yaw(-37.5)  # 7.5 columns back: split between two columns
    (r2, c2) = _argmax_pixel(turned.radiance)
    assert r2 == r and c2 in (c - 8, c - 7)
    left, right = turned.radiance[r, c - 8, 0], turned.radiance[r, c - 7, 0]
    np.testing.assert_allclose(left, right, rtol=1e-4)


def test_rotate_round_trip_and_sense(getkey):
    env = EnvMap.from_function(_smooth, 64)
    q, _ = jnp.linalg.qr(jax.random.normal(getkey(), (3, 3)))
    rotation = q * jnp.sign(jnp.linalg.det(q))
    back = env.rotate(rotation).rotate(rotation.T)
    error = jnp.max(jnp.abs(back.radiance - env.radiance)) / jnp.max(env.radiance)
    assert float(error) < TOL["rotate_round_trip"]
    # L'(ω) = L(Rᵀω): the rotated map at R d equals the original at d.
    d = jnp.array([[0.2, 0.9, 0.1], [-0.6, 0.1, -0.3]])
    d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    turned = env.rotate(rotation)
    np.testing.assert_allclose(turned.lookup(d @ rotation.T), _smooth(d), rtol=1e-2)


def test_rotate_refuses_non_rotations():
    env = EnvMap.constant(jnp.ones(3), 4)
    with pytest.raises(Exception, match="proper rotation"):
        env.rotate(jnp.diag(jnp.array([1.0, 1.0, -1.0])))
    with pytest.raises((ValueError, TypeError)):  # the annotation or the shape check
        env.rotate(jnp.eye(2))


# -- irradiance -------------------------------------------------------------------------------


def test_irradiance_constant_is_pi_l(getkey):
    rgb = jnp.array([1.0, 2.0, 3.0])
    aligned = jnp.array([[0.0, 0.0, 1.0], [0.0, 0.0, -2.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    normals = jax.random.normal(getkey(), (6, 3))
    errors = {}
    for height in (16, 32, 64):
        env = EnvMap.constant(rgb, height)
        np.testing.assert_allclose(
            env.irradiance(aligned), np.broadcast_to(np.pi * rgb, (4, 3)), rtol=1e-12
        )
        errors[height] = float(jnp.max(jnp.abs(env.irradiance(normals) / (np.pi * rgb[None]) - 1)))
    assert errors[64] < TOL["irradiance_h64"]
    # Second order in the pixel size: each halving of h divides the error by about 4.
    assert errors[32] < errors[16] / 2.5 and errors[64] < errors[32] / 2.5


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0, 60.0, 90.0, 135.0, 180.0])
def test_irradiance_sky_hemisphere_closed_form(tilt_deg):
    # Uniform sky of radiance L above the horizon, black ground: E = π L (1 + cos β)/2.
    sky = lambda d: jnp.broadcast_to(jnp.where(d[..., 2:3] > 0, 1.0, 0.0), d.shape)
    env = EnvMap.from_function(sky, 64)
    beta = np.deg2rad(tilt_deg)
    normal = jnp.array([np.sin(beta) * np.sin(0.7), np.sin(beta) * np.cos(0.7), np.cos(beta)])
    expected = np.pi * (1 + np.cos(beta)) / 2
    np.testing.assert_allclose(env.irradiance(normal), expected, rtol=1e-3, atol=1e-12)


def test_irradiance_batch_jit_and_vmap(getkey):
    env = EnvMap.from_function(_smooth, 12)
    normals = jax.random.normal(getkey(), (2, 3, 3))
    batch = env.irradiance(normals)
    assert batch.shape == (2, 3, 3)
    mapped = jax.vmap(jax.vmap(env.irradiance))(normals)
    np.testing.assert_allclose(mapped, batch, rtol=1e-12)
    np.testing.assert_allclose(env.irradiance(normals[1, 2]), batch[1, 2], rtol=1e-12)


# -- tone mapping and previews ----------------------------------------------------------------


def test_tone_curves():
    np.testing.assert_allclose(
        srgb_oetf(jnp.array([0.0, 0.5, 1.0, 2.0])), [0, 0.735357, 1, 1], 1e-5
    )
    # The two pieces of the sRGB curve meet at 0.0031308 (value 0.04045).
    assert float(srgb_oetf(jnp.array(0.0031308))) == pytest.approx(0.04045, rel=1e-4)
    assert float(reinhard(jnp.array(1.0))) == 0.5
    x = jnp.linspace(0.0, 100.0, 1001)
    aces = aces_fitted(x)
    assert float(aces[0]) == 0.0 and float(aces[-1]) == 1.0
    assert bool(jnp.all(jnp.diff(aces) >= 0))


def test_preview_and_png(tmp_path):
    image = np.full((8, 16, 3), 0.18, np.float32)
    image[2, 11] = (50.0, 1.0, 0.0)
    env = EnvMap(image)
    preview = env.preview_srgb(exposure=0.0, operator="clip")
    assert preview.dtype == np.uint8 and preview.shape == (8, 16, 3)
    # 0.18 linear is sRGB 0.4614 -> 118 with the "clip" curve.
    assert tuple(preview[0, 0]) == (118, 118, 118)
    assert tuple(preview[2, 11]) == (255, 255, 0)
    reinhard_preview = env.preview_srgb(exposure=1.0, operator="reinhard")
    assert (
        tuple(reinhard_preview[0, 0])
        == (round(255 * float(srgb_oetf(jnp.asarray(0.36 / 1.36)))),) * 3
    )
    path = tmp_path / "preview.png"
    env.save_preview(path, exposure=0.0)
    read = cv2.imread(str(path), cv2.IMREAD_COLOR)[..., ::-1]
    np.testing.assert_array_equal(read, env.preview_srgb(exposure=0.0))
    assert read[2, 11, 0] > read[2, 11, 2]  # orientation and channel order kept


def test_auto_exposure_maps_log_average_to_middle_grey():
    env = EnvMap.constant(jnp.array([40.0, 40.0, 40.0]), 4)
    preview = env.preview_srgb(operator="clip")
    assert tuple(preview[0, 0]) == (118, 118, 118)


# -- orientation converters -------------------------------------------------------------------
# Each engine's direction -> pixel mapping, transcribed here from its source (independently
# of probeopt/lighting/images/_orientation.py). Pixel indices are continuous, integers at pixel
# centres, row 0 the first row of the file.


def _openexr_pixel(d, h, w):
    # ImfEnvmap.cpp: latLong(dir) then pixelPosition(dataWindow, latLong).
    lat = np.arcsin(d[1] / np.linalg.norm(d))
    lon = np.arctan2(d[0], d[2])
    return (lat / -np.pi + 0.5) * (h - 1), (lon / (-2 * np.pi) + 0.5) * (w - 1)


def _mitsuba_pixel(d, h, w):
    # envmap.cpp eval(): uv = (atan2(x, -z)/2π, acos(y)/π); eval_spectrum(): the bitmap has
    # an extra wrap column (res.x = w + 1): u -= 0.5/w, wrap, then scale by (w, h - 1).
    u = np.arctan2(d[0], -d[2]) / (2 * np.pi) - 0.5 / w
    u -= np.floor(u)
    v = np.arccos(d[1] / np.linalg.norm(d)) / np.pi
    return v * (h - 1), u * w


def _threejs_pixel(d, h, w):
    # common.glsl.js equirectUv(); textures are flipY (v = 1 is the first row); texel centres.
    u = np.arctan2(d[2], d[0]) / (2 * np.pi) + 0.5
    v = np.arcsin(d[1] / np.linalg.norm(d)) / np.pi + 0.5
    return (1 - v) * h - 0.5, u * w - 0.5


def _blender_pixel(d, h, w):
    # Cycles direction_to_equirectangular(): range (-2π, π, -π, π); Blender images are stored
    # bottom-up (v = 1 is the top row of the file).
    u = (np.arctan2(d[1], d[0]) - np.pi) / (-2 * np.pi)
    v = (np.arccos(d[2] / np.linalg.norm(d)) - np.pi) / -np.pi
    return (1 - v) * h - 0.5, u * w - 0.5


_Y_UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)
ENGINES = {
    # convention: (pixel of an engine direction, engine axes in ENU as documented)
    "openexr": (_openexr_pixel, _Y_UP),
    "mitsuba": (_mitsuba_pixel, _Y_UP),
    "threejs": (_threejs_pixel, _Y_UP),
    "blender": (_blender_pixel, np.eye(3)),
}


@pytest.mark.parametrize("convention", list(ENGINES))
def test_engine_axes(convention):
    matrix = engine_to_enu(convention)
    np.testing.assert_allclose(matrix, ENGINES[convention][1])
    np.testing.assert_allclose(matrix.T @ matrix, np.eye(3))
    assert np.linalg.det(matrix) == pytest.approx(1.0)
    np.testing.assert_array_equal(engine_to_enu("probeopt"), np.eye(3))


@pytest.mark.parametrize("convention", list(ENGINES))
@pytest.mark.parametrize(
    "enu",
    [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (1.0, 1.0, 0.5), (-1.0, 0.3, -0.6)],
    ids=["east", "north", "south", "NE-up", "W-down"],
)
def test_bright_pixel_lands_at_expected_direction(convention, enu):
    pixel_of, axes = ENGINES[convention]
    height, width = 32, 64
    enu = np.asarray(enu) / np.linalg.norm(enu)
    engine_dir = axes.T @ enu
    row, col = pixel_of(engine_dir, height, width)
    image = np.zeros((height, width, 3), np.float32)
    image[int(np.rint(row)), int(np.rint(col)) % width] = 1.0
    converted = to_probeopt(image, convention)
    r, c = _argmax_pixel(converted)
    azimuth = jnp.asarray(np.pi * (c + 0.5) / height - np.pi)
    elevation = jnp.asarray(np.pi / 2 - np.pi * (r + 0.5) / height)
    found = np.asarray(azel_to_direction(azimuth, elevation))
    # Rounding to the engine pixel (≤ ½ px each way) plus the conversion (≤ ½ px): within
    # 1.5 pixel pitches (π/H) of the expected direction. A flip or a quarter-turn is far off.
    angle = np.arccos(np.clip(found @ enu, -1, 1))
    assert angle < 1.5 * np.pi / height * np.sqrt(2)


@pytest.mark.parametrize("convention", ["threejs", "blender"])
def test_quarter_turn_layouts_are_exact_rolls(getkey, convention):
    # North sits at u = 1/4 in both (three.js: −Z; Blender: +Y), East at the centre.
    image = np.asarray(jax.random.uniform(getkey(), (6, 12, 2)), np.float32)
    converted = to_probeopt(image, convention)
    np.testing.assert_array_equal(converted, np.roll(image, 3, axis=1))
    np.testing.assert_array_equal(from_probeopt(converted, convention), image)


@pytest.mark.parametrize(
    "azimuth_deg, elevation_deg", [(30.0, 40.0), (-120.0, 10.0), (95.0, -55.0), (179.0, 80.0)]
)
def test_blender_layout_matches_blenders_shader_formula(azimuth_deg, elevation_deg):
    # Blender's own statement of its equirect world texture, the GPU node
    # node_tex_environment_equirectangular (gpu_shader_material_tex_environment.glsl), a second
    # source beside Cycles' kernel above: for a world direction (x, y, z),
    #   u = −atan2(y, x)/2π + ½,  v = atan2(z, hypot(x, y))/π + ½,
    # v = 1 the top row of the file (Blender stores images bottom-up). The image centre looks
    # along +X. (Written as atan2(y, −x)/2π + ½ the u is a half-turn off: centre at −X.)
    height, width = 16, 32
    env, (r, c) = _spot_map(height, azimuth_deg, elevation_deg)
    # The closed-form direction of probeopt's pixel centre (r, c), in ENU = Blender's world.
    az = np.radians(360.0 * (c + 0.5) / width - 180.0)
    el = np.radians(90.0 - 180.0 * (r + 0.5) / height)
    x, y, z = np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)
    u = np.mod(-np.arctan2(y, x) / (2 * np.pi) + 0.5, 1.0)
    v = np.arctan2(z, np.hypot(x, y)) / np.pi + 0.5
    blender = from_probeopt(np.asarray(env.radiance), "blender")
    rb, cb = _argmax_pixel(blender)
    # An exact roll (even H): the spot lands on the pixel whose centre is (u, v), to rounding.
    assert (cb + 0.5) / width == pytest.approx(u, abs=TOL["rounding"])
    assert 1.0 - (rb + 0.5) / height == pytest.approx(v, abs=TOL["rounding"])
    np.testing.assert_array_equal(to_probeopt(blender, "blender"), np.asarray(env.radiance))


def test_identity_and_odd_heights(getkey):
    image = np.asarray(jax.random.uniform(getkey(), (5, 10, 3)), np.float32)
    np.testing.assert_array_equal(to_probeopt(image, "probeopt"), image)
    # H odd: a quarter turn is a half-pixel shift, done by interpolation; the mean is kept.
    shifted = to_probeopt(image, "threejs")
    np.testing.assert_allclose(shifted.mean(axis=1), image.mean(axis=1), rtol=1e-5)


@pytest.mark.parametrize("convention", ["openexr", "mitsuba"])
def test_interpolating_layouts_round_trip_smooth_maps(convention):
    env = EnvMap.from_function(_smooth, 64)
    image = np.asarray(env.radiance)
    back = to_probeopt(from_probeopt(image, convention), convention)
    # Two bilinear resamplings of a smooth map, away from the clamped pole rows.
    np.testing.assert_allclose(back[2:-2], image[2:-2], rtol=2e-3)
    assert not np.array_equal(from_probeopt(image, convention), image)


def test_converter_errors():
    with pytest.raises((ValueError, TypeError), match="unity"):  # annotation or own check
        to_probeopt(np.zeros((4, 8, 3)), "unity")
    with pytest.raises(ValueError, match=r"\(H, 2H"):
        from_probeopt(np.zeros((4, 6, 3)), "blender")
