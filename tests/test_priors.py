"""The concrete lighting priors (indoor rooms, sun path, HDRI folders), their JSON round trip,
the sample pictures and the gallery.

Compilation dominates: every prior here is built once per module at small sizes, and tests
share those builds (and their compiled samplers)."""

import json

import jax
import jax.numpy as jnp
import jaxtyping
import numpy as np
import pytest
from helpers import count_traces, host_callbacks
from matplotlib.figure import Figure

from probeopt.lighting import EnvMap, HDRIPrior, IndoorPrior, SunPathPrior
from probeopt.lighting.images import (
    NEGATIVE_TOLERANCE,
    ClampedNegativesWarning,
    HDRFileError,
    save_envmap,
    write_hdr_image,
)
from probeopt.lighting.outdoor import AnalyticSun, sky_envmap, sun_disk_radiance
from probeopt.lighting.priors import (
    Augmentation,
    HDRIFold,
    extract_sun,
    file_folds,
    prior_from_json,
    regrid_equirect,
    sample_envmap,
    split_files,
    tilt_matrix,
)
from probeopt.lighting.priors._common import SAMPLE_CHUNK
from probeopt.plot import prior_gallery, save_figure
from probeopt.solar import sun_position
from probeopt.sphere import (
    equirect_directions,
    equirect_grid,
    equirect_solid_angles,
    fibonacci_grid,
)

TOL_PRIORS = {
    # The box-filter regrid is exact in exact arithmetic: only float64 rounding of cumulative
    # sums over a few hundred pixels.
    "regrid_integral": 1e-12,
    # Maps are stored as float32 (EnvMap): ~6e-8 relative per pixel, summed.
    "float32_map": 1e-5,
    # The sun's centroid from a disk painted symmetrically about its centre: well under a pixel
    # (π/128 = 1.4° at H = 128); the painted profile's sampling leaves a small bias.
    "sun_direction_deg": 0.3,
    # Sun path and sampled direction come from the same SPA values: only rounding.
    "same_spa": 1e-12,
    # Mean of 4000 log-normal exposure scales with σ = 0.3: standard error
    # sqrt(e^{σ²} − 1) / sqrt(4000) ≈ 0.0049; 4 standard errors.
    "exposure_mean": 0.02,
    # A tilt bound in degrees after float64 trigonometry.
    "tilt_deg": 1e-9,
}

KEY = jax.random.key(7)


def _angle_deg(a, b):
    # atan2(|a × b|, a·b): arccos of the dot product cannot resolve angles below ~1e-6°.
    a, b = np.broadcast_arrays(np.asarray(a), np.asarray(b))
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


@pytest.fixture(scope="module")
def grid():
    return fibonacci_grid(256)


# -- indoor ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def indoor():
    # window_probability = 1 compiles one room generator only; random_room still draws 0…2
    # windows, so the batch has window-less rooms too.
    return IndoorPrior(n_per_side=4, window_probability=1.0, batch_size=8)


@pytest.fixture(scope="module")
def indoor_batch(indoor, grid):
    # 32 rooms solved as 4 batches of 8: the compiled solver of the n = 8 draws below.
    return indoor.sample(KEY, 32, grid)


def test_indoor_deterministic(indoor, indoor_batch, grid):
    # Sample i depends on (key, i) only: the first 8 of 32 are the draw of 8, bit for bit.
    again = indoor.sample(KEY, 8, grid)
    assert np.array_equal(np.asarray(again.radiance), np.asarray(indoor_batch.radiance[:8]))
    assert np.array_equal(
        np.asarray(again.sun_irradiance), np.asarray(indoor_batch.sun_irradiance[:8])
    )
    other = indoor.sample(jax.random.key(8), 8, grid)
    test = indoor.sample(KEY, 8, grid, split="test")
    for b in (other, test):
        assert not np.allclose(np.asarray(b.radiance), np.asarray(again.radiance))
    # Distinct rooms within a batch too.
    r = np.asarray(indoor_batch.radiance)
    assert not np.allclose(r[0], r[1])


@pytest.fixture(scope="module")
def indoor_rooms(indoor):
    return indoor.sample_rooms(KEY, 32)


def test_indoor_upper_hemisphere_brighter(indoor_batch, indoor_rooms, grid):
    r = np.asarray(indoor_batch.radiance).mean(axis=-1)
    assert np.all(np.isfinite(r)) and np.all(r >= 0)
    up = np.asarray(grid.directions)[:, 2] > 0
    upper, lower = r[:, up].mean(axis=1), r[:, ~up].mean(axis=1)
    # Ceiling panels light the room from above; sunlit floors and the ground seen through
    # windows pull the lower half up in some rooms, so the margin is for the average.
    assert upper.mean() > 1.1 * lower.mean(), (upper.mean(), lower.mean())
    closed = ~np.asarray(indoor_rooms.window).any(axis=-1)
    assert upper[closed].mean() > 1.5 * lower[closed].mean()


def test_indoor_energy_and_sun(indoor_rooms, indoor_batch):
    rooms = indoor_rooms
    window = np.asarray(rooms.window).any(axis=-1)
    assert 0 < window.sum() < 32  # both kinds present for this key
    radiance = np.asarray(indoor_batch.radiance)
    sun = np.asarray(indoor_batch.sun_irradiance)
    assert (sun.max(axis=-1) > 0).any()  # some probe sees the sun through a window
    for i in range(32):
        emit = max(
            float(np.max(np.asarray(rooms.emission[i]))) / np.pi,
            float(np.max(np.asarray(rooms.lamp_radiance[i]))),
        )
        rho = float(np.max(np.asarray(rooms.albedo[i])))
        if not window[i]:
            # A closed diffuse box: L <= L_e,max + ρ_max L_max, so L_max <= L_e,max / (1 − ρ_max).
            bound = emit / (1.0 - rho)
            assert radiance[i].max() <= bound * (1 + 1e-9)
            assert float(np.max(np.asarray(rooms.radiosity[i]))) / np.pi <= bound * (1 + 1e-9)
            assert np.all(sun[i] == 0)  # no window: no sun
        else:
            outdoor_sun = np.asarray(rooms.outdoor.sun.irradiance[i])
            assert np.all(sun[i] == 0) or np.allclose(sun[i], outdoor_sun)
    # The sun's direction is the outdoor sun's, seen or not.
    assert np.allclose(
        np.asarray(indoor_batch.sun_direction), np.asarray(rooms.outdoor.sun.direction)
    )


def test_indoor_window_probability_and_validation():
    flags = IndoorPrior(window_probability=0.3).window_flags(KEY, 4000)
    # Bernoulli(0.3) over 4000 draws: σ = 0.0072; 5σ.
    assert abs(flags.mean() - 0.3) < 0.036
    assert not IndoorPrior(max_windows=0, window_probability=0.0).window_flags(KEY, 50).any()
    with pytest.raises(ValueError, match="window_probability"):
        IndoorPrior(window_probability=1.5)
    with pytest.raises(ValueError, match="needs `max_windows`"):
        IndoorPrior(max_windows=0)
    with pytest.raises(ValueError, match="a room needs a light"):
        IndoorPrior(max_panels=0, max_lamps=0)
    with pytest.raises(ValueError, match=r"size_range\[2\]"):
        IndoorPrior(size_range=((3.0, 4.0), (3.0, 4.0), (1.0, 2.0)))
    with pytest.raises(ValueError, match="`n` must be a positive integer"):
        IndoorPrior().sample(KEY, 0, fibonacci_grid(8))


# -- sun path -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zurich():
    return SunPathPrior(
        47.37, 8.54, date_range=("2024-06-20", "2024-06-22"), hours=(10, 14), tz="Europe/Zurich"
    )


@pytest.fixture(scope="module")
def zurich_batch(zurich, grid):
    return zurich.sample(KEY, 16, grid)


def test_sunpath_suns_on_path(zurich, zurich_batch):
    path = zurich.sun_path()
    s = np.asarray(zurich_batch.sun_direction)
    assert np.all(s[:, 2] > 0)
    assert np.all(np.asarray(zurich_batch.sun_irradiance) > 0)
    # Each sampled sun is one of the path's SPA directions ...
    nearest = np.min(_angle_deg(s[:, None], np.asarray(path.directions)[None]), axis=1)
    assert nearest.max() < 1e-6
    # ... the sun at the sampled instant.
    times = zurich.sample_times(KEY, 16)
    spa = np.asarray(sun_position(times, 47.37, 8.54).direction)
    assert np.abs(spa - s).max() < TOL_PRIORS["same_spa"]
    # Europe/Zurich 10–14 h is 08–12 UTC in summer (CEST, UTC+2).
    hours = (times - times.astype("datetime64[D]")) / np.timedelta64(1, "h")
    assert hours.min() >= 8 and hours.max() < 12
    days = set(times.astype("datetime64[D]").astype(str))
    assert days <= {"2024-06-20", "2024-06-21", "2024-06-22"} and len(days) >= 2
    assert abs(float(path.daylight_hours) - 12.0) < 1e-9


def test_sunpath_winter_timezone():
    # The same clock hours in winter (CET, UTC+1) are 09–13 UTC.
    times = SunPathPrior(47.37, 8.54, dates=["2024-01-15"], hours=(10, 14), tz="Europe/Zurich")
    t = times.sun_path().times
    hours = (t - t.astype("datetime64[D]")) / np.timedelta64(1, "h")
    assert hours.min() > 9 and hours.max() < 13 and hours.min() < 9.1 and hours.max() > 12.9


def test_sunpath_time_weights(zurich):
    # Every step of 10–14 h is in daylight: the instants are uniform in time, so half of a
    # large sample falls in each half of the window (σ = 0.005 for 10000 draws; 5σ).
    times = zurich.sample_times(KEY, 10000)
    hours = (times - times.astype("datetime64[D]")) / np.timedelta64(1, "h")
    assert abs(np.mean(hours < 10.0) - 0.5) < 0.025
    # Index i depends on (key, i) only: a smaller draw is a prefix of a larger one.
    assert np.array_equal(zurich.sample_indices(KEY, 5), zurich.sample_indices(KEY, 10000)[:5])


def test_sunpath_deterministic(zurich, zurich_batch, grid):
    again = zurich.sample(KEY, 16, grid)
    assert np.array_equal(np.asarray(again.radiance), np.asarray(zurich_batch.radiance))
    other = zurich.sample(jax.random.key(8), 16, grid)
    test = zurich.sample(KEY, 16, grid, split="test")
    for b in (other, test):
        assert not np.allclose(np.asarray(b.radiance), np.asarray(zurich_batch.radiance))
    # The ground reflects a of what sky and sun deliver: E_down / E_up = a ∈ [0.1, 0.3]
    # (E_up by the 256-node grid's quadrature, a few per cent off).
    z = np.asarray(grid.directions)[:, 2]
    w = np.asarray(grid.weights)
    r = np.asarray(zurich_batch.radiance) @ np.array([0.2126, 0.7152, 0.0722])
    sun = np.asarray(zurich_batch.sun_irradiance) @ np.array([0.2126, 0.7152, 0.0722])
    e_up = r @ (w * np.maximum(z, 0)) + sun * np.asarray(zurich_batch.sun_direction)[:, 2]
    e_down = r @ (w * np.maximum(-z, 0))
    assert np.all((e_down / e_up > 0.1 * 0.95) & (e_down / e_up < 0.3 * 1.05))
    assert np.ptp(e_down / e_up) > 0.05  # the albedo varies


def test_sunpath_polar_day_and_night():
    summer = SunPathPrior(78.0, 15.0, dates=["2024-06-21"])
    path = summer.sun_path()
    assert abs(float(path.daylight_hours) - 24.0) < 1e-9
    assert np.all(np.asarray(path.elevation_deg) > 0)
    idx = np.asarray(summer.sample_indices(KEY, 64))
    assert np.all(np.asarray(path.elevation_deg)[idx] > 0)
    with pytest.raises(ValueError, match=r"no daylight at latitude 78.0°.*2024-12-21"):
        SunPathPrior(78.0, 15.0, dates=["2024-12-21"])


def test_sunpath_validation():
    with pytest.raises(ValueError, match="exactly one of `dates`"):
        SunPathPrior(47.0, 8.0)
    with pytest.raises(ValueError, match="exactly one of `dates`"):
        SunPathPrior(47.0, 8.0, dates=["2024-06-21"], date_range=("2024-06-01", "2024-06-02"))
    with pytest.raises(ValueError, match="'YYYY-MM-DD'"):
        SunPathPrior(47.0, 8.0, dates=["21/06/2024"])
    with pytest.raises(ValueError, match="not a known IANA time zone"):
        SunPathPrior(47.0, 8.0, dates=["2024-06-21"], tz="Mars/Olympus")
    with pytest.raises(ValueError, match="`hours`"):
        SunPathPrior(47.0, 8.0, dates=["2024-06-21"], hours=(14, 10))
    with pytest.raises(ValueError, match="`latitude`"):
        SunPathPrior(95.0, 8.0, dates=["2024-06-21"])
    with pytest.raises(ValueError, match="turbidity_range"):
        SunPathPrior(47.0, 8.0, dates=["2024-06-21"], turbidity_range=(1.0, 3.0))


# -- HDRI -----------------------------------------------------------------------------------

SUN_AZ, SUN_EL = 30.0, 40.0
SUN_E = np.array([1000.0, 900.0, 800.0])


def _azel(az, el):
    a, e = np.radians(az), np.radians(el)
    return np.array([np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)])


def _sunny_map(height: int = 128) -> np.ndarray:
    """Constant sky 1, a broad dim 'tree' below the sun's azimuth, and a painted sun disk."""
    d = np.asarray(equirect_directions(height))
    tree = 5.0 * np.exp(-((_angle_deg(d, _azel(SUN_AZ, 5.0)) / 8.0) ** 2))
    sun = AnalyticSun(jnp.asarray(_azel(SUN_AZ, SUN_EL)), jnp.asarray(SUN_E))
    disk = sun_disk_radiance(
        jnp.asarray(d),
        sun,
        solid_angles=equirect_solid_angles(height),
        min_radius_rad=float(np.pi / height),
    )
    return (1.0 + tree[..., None] + np.asarray(disk)).astype(np.float32)


def _gradient_map(height: int, scale: float) -> np.ndarray:
    d = np.asarray(equirect_directions(height))
    return (scale * (1.2 + d[..., :1] + 0.5 * d[..., 2:]) * np.array([1.0, 0.8, 0.6])).astype(
        np.float32
    )


@pytest.fixture(scope="module")
def hdri_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hdri")
    write_hdr_image(folder / "a_grad.hdr", _gradient_map(32, 1.0))
    write_hdr_image(folder / "b_grad.EXR", _gradient_map(32, 3.0))
    write_hdr_image(folder / "c_grad.HDR", _gradient_map(32, 7.0))
    write_hdr_image(folder / "d_sun.exr", _sunny_map())
    (folder / "notes.txt").write_text("not an image")
    return folder


@pytest.fixture(scope="module")
def hdri(hdri_folder):
    return HDRIPrior(hdri_folder, augmentation=None, resolution=32)


def test_hdri_reads_folder_and_splits_by_file(hdri, hdri_folder, grid):
    names = [p.rsplit("/", 1)[-1] for p in hdri.paths]
    assert names == ["a_grad.hdr", "b_grad.EXR", "c_grad.HDR", "d_sun.exr"]
    train, test = hdri.files("train"), hdri.files("test")
    assert (
        len(test) == 1 and set(train) | set(test) == set(hdri.paths) and not set(train) & set(test)
    )
    # Each sample's integral (grid radiance + sun) is that of one of its split's files.
    omega = np.asarray(equirect_solid_angles(32))[..., None]
    totals = {
        p: float(np.sum(np.asarray(hdri.maps[i]) * omega) + np.sum(hdri.sun_irradiances[i]))
        for i, p in enumerate(hdri.paths)
    }
    for split, files in (("train", train), ("test", test)):
        b = hdri.sample(KEY, 6, grid, split=split)
        got = np.asarray(grid.integrate(jnp.moveaxis(b.radiance, 0, 1))).sum(-1)
        got = got + np.asarray(b.sun_irradiance).sum(-1)
        for g in got:
            match = [p for p, t in totals.items() if abs(g - t) < TOL_PRIORS["float32_map"] * t]
            assert match and match[0] in files
    # A second construction gives the same split and the same samples.
    again = HDRIPrior(hdri_folder, augmentation=None, resolution=32)
    assert again.files("test") == test
    assert np.array_equal(
        np.asarray(again.sample(KEY, 6, grid).radiance),
        np.asarray(hdri.sample(KEY, 6, grid).radiance),
    )
    assert not np.allclose(
        np.asarray(hdri.sample(KEY, 6, grid).radiance),
        np.asarray(hdri.sample(jax.random.key(8), 6, grid).radiance),
    )


def test_hdri_random_yaw(hdri_folder, grid):
    path = hdri_folder / "d_sun.exr"
    fixed = HDRIPrior(path, random_yaw=False, augmentation=None, resolution=32)
    turned = HDRIPrior(path, augmentation=None, resolution=32)
    a, b = fixed.sample(KEY, 6, grid), turned.sample(KEY, 6, grid)
    # Without yaw every sample is the map itself, resampled.
    reference = EnvMap(fixed.maps[0]).resample(grid)
    assert np.allclose(np.asarray(a.radiance), np.asarray(reference)[None], rtol=1e-12, atol=0)
    assert (
        _angle_deg(a.sun_direction, _azel(SUN_AZ, SUN_EL)).max() < TOL_PRIORS["sun_direction_deg"]
    )
    assert not np.allclose(np.asarray(b.radiance), np.asarray(a.radiance))
    # The yaw turns the sun and the map together: the brightest remaining feature (the tree,
    # at the sun's azimuth) stays under the sun; yaw leaves elevations alone.
    s = np.asarray(b.sun_direction)
    assert np.allclose(s[:, 2], np.asarray(a.sun_direction)[:, 2], rtol=0, atol=1e-12)
    assert np.ptp(np.degrees(np.arctan2(s[:, 0], s[:, 1]))) > 30
    brightest = np.asarray(grid.directions)[np.argmax(np.asarray(b.radiance).sum(-1), axis=1)]
    az = lambda v: np.degrees(np.arctan2(v[..., 0], v[..., 1]))
    assert np.all(np.abs((az(brightest) - az(s) + 180) % 360 - 180) < 20)  # grid spacing ~13°
    # A single file serves both splits, and says so.
    assert fixed.files("train") == fixed.files("test")
    assert "share" in fixed.describe()["note"]
    # Drawn in chunks from one compiled sampler: a larger draw (two chunks) compiles no new
    # sampler, and its first samples are the smaller draw, bit for bit.
    with count_traces() as traces:
        more = turned.sample(KEY, SAMPLE_CHUNK + 6, grid)
    assert "_sample" not in traces
    assert np.array_equal(np.asarray(more.radiance[:6]), np.asarray(b.radiance))
    assert np.array_equal(np.asarray(more.sun_direction[:6]), np.asarray(b.sun_direction))


def test_extract_sun_synthetic():
    image = _sunny_map()
    found = extract_sun(image)
    assert found is not None
    rest, direction, irradiance = found
    assert _angle_deg(direction, _azel(SUN_AZ, SUN_EL)) < TOL_PRIORS["sun_direction_deg"]
    # The background near the sun is the constant sky plus the tree's faint tail.
    assert np.allclose(irradiance, SUN_E, rtol=2e-3)
    omega = np.asarray(equirect_solid_angles(128))[..., None]
    total = np.sum(omega * image, axis=(0, 1))
    assert np.allclose(np.sum(omega * rest, axis=(0, 1)) + irradiance, total, rtol=1e-12)
    assert rest.max() < 6.5  # the tree (5 + 1) is now the brightest
    # No compact bright source: nothing is extracted.
    assert extract_sun(_gradient_map(64, 1.0)) is None
    blob = np.ones((64, 128, 3))
    blob[:20] = 500.0  # bright, but far from compact
    assert extract_sun(blob) is None


def test_hdri_sun_through_the_prior(hdri_folder, grid):
    prior = HDRIPrior(hdri_folder / "d_sun.exr", random_yaw=False, augmentation=None, resolution=32)
    b = prior.sample(KEY, 6, grid)
    assert np.allclose(np.asarray(b.sun_irradiance), SUN_E, rtol=2e-3)
    off = HDRIPrior(
        hdri_folder / "d_sun.exr",
        random_yaw=False,
        augmentation=None,
        extract_sun=False,
        resolution=32,
    )
    c = off.sample(KEY, 6, grid)
    assert np.all(np.asarray(c.sun_irradiance) == 0)
    # Energy moves from the grid to the analytic sun, none is lost.
    e_with = np.asarray(grid.integrate(b.radiance[0])) + np.asarray(b.sun_irradiance[0])
    e_without = np.asarray(grid.integrate(c.radiance[0]))
    assert np.allclose(e_with, e_without, rtol=TOL_PRIORS["float32_map"])


def test_hdri_errors(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=r"holds no \.hdr or \.exr files") as info:
        HDRIPrior(empty)
    assert str(empty) in str(info.value)
    bad = tmp_path / "broken"
    bad.mkdir()
    (bad / "x.hdr").write_bytes(b"#?RADIANCE\nnot really\n")
    with pytest.raises(HDRFileError, match=r"x\.hdr"):
        HDRIPrior(bad)
    with pytest.raises(ValueError, match="neither a file nor a folder"):
        HDRIPrior(tmp_path / "missing")
    wrong = tmp_path / "square.exr"
    write_hdr_image(wrong, np.ones((8, 8, 3), np.float32))
    with pytest.raises(HDRFileError, match=r"square\.exr"):
        HDRIPrior(wrong)
    with pytest.raises(ValueError, match="test_fraction"):
        HDRIPrior(wrong, test_fraction=1.0)


def test_hdri_blender_layout_gives_the_same_sun(tmp_path):
    # A map written in Blender's layout and read with convention="blender" has its sun where
    # the probeopt-layout map has it, at the painted (closed-form) direction; read as probeopt
    # it is a quarter-turn off (Blender's image centre looks East, probeopt's North).
    env = EnvMap(_sunny_map())
    save_envmap(tmp_path / "probeopt.exr", env)
    save_envmap(tmp_path / "blender.exr", env, convention="blender")
    suns = {
        name: np.asarray(HDRIPrior(path, random_yaw=False, resolution=32, **kw).sun_directions[0])
        for name, path, kw in (
            ("probeopt", tmp_path / "probeopt.exr", {}),
            ("blender", tmp_path / "blender.exr", {"convention": "blender"}),
            ("misread", tmp_path / "blender.exr", {}),
        )
    }
    # Blender's layout is an exact roll of probeopt's (even H): the same pixels, the same sun.
    np.testing.assert_array_equal(suns["blender"], suns["probeopt"])
    assert _angle_deg(suns["blender"], _azel(SUN_AZ, SUN_EL)) < TOL_PRIORS["sun_direction_deg"]
    assert (
        _angle_deg(suns["misread"], _azel(SUN_AZ - 90.0, SUN_EL)) < TOL_PRIORS["sun_direction_deg"]
    )


def test_hdri_units_and_clamped_negatives_in_the_description(tmp_path):
    image = _gradient_map(32, 1.0)
    image[3, 5, 1] = -0.1 * NEGATIVE_TOLERANCE * float(image.max())
    path = tmp_path / "lossy.npy"
    np.save(path, image)
    with pytest.warns(ClampedNegativesWarning, match="lossy.npy"):
        prior = HDRIPrior(path, resolution=8)
    info = prior.describe()
    assert info["units"] == "relative"
    assert info["clamped"] == [
        {"file": str(path), "count": 1, "min": float(image[3, 5, 1]), "max": float(image.max())}
    ]
    # The description rebuilds the prior (reading the file again warns again).
    with pytest.warns(ClampedNegativesWarning):
        again = prior_from_json(json.loads(json.dumps(info)))
    assert again.describe() == info
    write_hdr_image(tmp_path / "clean.exr", _gradient_map(32, 1.0))
    calibrated = HDRIPrior(tmp_path / "clean.exr", resolution=8, units="absolute")
    assert calibrated.describe()["units"] == "absolute" and calibrated.describe()["clamped"] == []
    assert prior_from_json(calibrated.describe()).units == "absolute"
    # The Literal annotation rejects it first when runtime type checks are on (as here).
    with pytest.raises((ValueError, jaxtyping.TypeCheckError), match="units"):
        HDRIPrior(tmp_path / "clean.exr", resolution=8, units="W/m2")


@pytest.mark.parametrize("height", [16, 24, 64])
def test_regrid_equirect_keeps_integrals(height):
    rng = np.random.default_rng(0)
    image = rng.random((32, 64, 3))
    out = regrid_equirect(image, height)
    total = lambda im: np.sum(
        np.asarray(equirect_solid_angles(im.shape[0]))[..., None] * im, (0, 1)
    )
    assert out.shape == (height, 2 * height, 3)
    assert np.allclose(total(out), total(image), rtol=TOL_PRIORS["regrid_integral"], atol=0)
    assert np.allclose(regrid_equirect(np.full((32, 64, 3), 2.5), height), 2.5, rtol=1e-12)
    # Block means when the factor is an integer (16 = 32 / 2: 2 × 2 blocks).
    if height == 16:
        omega = np.asarray(equirect_solid_angles(32))[..., None]
        block = (omega * image).reshape(16, 2, 32, 2, 3).sum((1, 3))
        block /= omega.reshape(16, 2, 32, 2, 1).sum((1, 3))
        assert np.allclose(out, block, rtol=1e-12)


# -- JSON, pictures, gallery ----------------------------------------------------------------


def test_json_round_trip(indoor, indoor_batch, zurich, zurich_batch, hdri, grid):
    for prior, batch, n in (
        (indoor, indoor_batch, 32),
        (zurich, zurich_batch, 16),
        (hdri, None, 6),
    ):
        obj = json.loads(json.dumps(prior.describe()))
        assert obj["kind"] in ("indoor", "sunpath", "hdri")
        back = prior_from_json(obj)
        assert type(back) is type(prior) and back.describe() == prior.describe()
        batch = prior.sample(KEY, n, grid) if batch is None else batch
        again = back.sample(KEY, n, grid)
        assert np.array_equal(np.asarray(again.radiance), np.asarray(batch.radiance))
    with pytest.raises(ValueError, match="`kind` must be one of"):
        prior_from_json({"kind": "moon"})
    with pytest.raises(ValueError, match="unknown keys"):
        prior_from_json({**indoor.describe(), "windows": 3})


def test_sample_envmap_paints_the_sun(hdri_folder, grid):
    prior = HDRIPrior(hdri_folder / "d_sun.exr", random_yaw=False, augmentation=None, resolution=32)
    height = 16
    batch = prior.sample(KEY, 6, equirect_grid(height))
    env = sample_envmap(batch, 0, height=height)
    bare = sample_envmap(batch, 0, height=height, include_sun_disk=False)
    painted = np.asarray(env.integral() - bare.integral())
    assert np.allclose(painted, np.asarray(batch.sun_irradiance[0]), rtol=1e-4)
    row, col = np.unravel_index(int(np.argmax(np.asarray(env.luminance()))), (height, 2 * height))
    assert _angle_deg(np.asarray(env.directions[row, col]), _azel(SUN_AZ, SUN_EL)) < 4.0
    # Rasterising from a non-equirect grid goes through nearest nodes.
    on_grid = prior.sample(KEY, 6, grid)
    other = sample_envmap(on_grid, 0, height=16, grid=grid)
    assert other.radiance.shape == (16, 32, 3)
    bare = sample_envmap(on_grid, 0, height=16, grid=grid, include_sun_disk=False)
    assert np.allclose(np.asarray(other.integral() - bare.integral()), SUN_E, rtol=2e-3)
    with pytest.raises(ValueError, match="pass the `grid`"):
        sample_envmap(on_grid, 0, height=16)


def test_sky_envmap():
    time = "2024-06-21T10:00:00Z"
    env = sky_envmap(47.37, 8.54, time, height=32)
    bare = sky_envmap(47.37, 8.54, time, height=32, include_sun_disk=False)
    s = np.asarray(sun_position(time, 47.37, 8.54).direction)
    row, col = np.unravel_index(int(np.argmax(np.asarray(env.luminance()))), (32, 64))
    assert _angle_deg(np.asarray(env.directions[row, col]), s) < 6.0  # a 5.6° pixel
    sun_e = np.asarray(env.integral() - bare.integral())
    assert 500 < sun_e @ np.array([0.2126, 0.7152, 0.0722]) < 1100  # clear-sky beam, W/m²


def test_gallery(hdri_folder, tmp_path):
    prior = HDRIPrior(hdri_folder / "d_sun.exr", random_yaw=False, augmentation=None, resolution=32)
    fig = prior_gallery(prior, KEY, n=6, height=16)
    assert isinstance(fig, Figure)
    assert len([ax for ax in fig.axes if ax.images]) == 6
    assert "HDRI prior" in fig._suptitle.get_text()
    # The maps' units are relative: the suns' irradiance has no unit.
    title = fig.axes[0].get_title()
    assert "sun 40°" in title and "(relative)" in title and "W/m²" not in title
    assert "relative units" in fig._suptitle.get_text()
    absolute = HDRIPrior(
        hdri_folder / "d_sun.exr", random_yaw=False, resolution=32, units="absolute"
    )
    title = prior_gallery(absolute, KEY, n=1, height=16).axes[0].get_title()
    assert "sun 40°" in title and "W/m²" in title and "relative" not in title
    path = tmp_path / "gallery.png"
    save_figure(fig, path, dpi=50)
    assert path.stat().st_size > 1000


# -- the split by file, folds and augmentation (issue 16) ----------------------------------------

FILES = tuple(f"/maps/{n}.exr" for n in ("apartment", "bridge", "city", "dawn", "forest", "hall"))


def test_split_files_choices():
    train, test = split_files(FILES, 0.25)
    assert len(test) == 2 and sorted(train + test) == list(range(6))
    # 0 trains on everything; a count ranks as the fraction does; names pick those files.
    assert split_files(FILES, 0.0) == (tuple(range(6)), ())
    assert split_files(FILES, test_files=2) == (train, test)
    assert split_files(FILES, test_files=0) == (tuple(range(6)), ())
    assert split_files(FILES, test_files=["city.exr", "/maps/hall.exr"]) == ((0, 1, 3, 4), (2, 5))
    assert split_files(FILES[:1], 0.25) == ((0,), (0,))  # one file serves both splits
    for bad, match in (
        (dict(test_fraction=1.0), "test_fraction"),
        (dict(test_fraction=-0.1), "test_fraction"),
        (dict(test_files=6), r"test_files.*\[0, 5\]"),
        (dict(test_files=["moon.exr"]), "no file named 'moon.exr'"),
        (dict(test_files=[n.rsplit("/", 1)[1] for n in FILES]), "at least one must remain"),
        (dict(test_files="city.exr"), "count or a list"),
    ):
        with pytest.raises(ValueError, match=match):
            split_files(FILES, **bad)


def test_file_folds_partition_the_training_files():
    train = (0, 1, 2, 3, 5)
    folds = file_folds(FILES, train, 2)
    assert sorted(i for f in folds for i in f) == list(train)
    assert {len(f) for f in folds} == {2, 3}
    with pytest.raises(ValueError, match="folds"):
        file_folds(FILES, train, 6)
    with pytest.raises(ValueError, match="folds"):
        file_folds(FILES, train, 1)


def _file_of(prior, batch, grid):
    """The file each sample of `batch` came from, by its energy (radiance on the grid + sun);
    exposure and white balance are off, so the energy identifies the file."""
    omega = np.asarray(equirect_solid_angles(prior.resolution))[..., None]
    totals = [
        float(np.sum(np.asarray(m) * omega) + np.sum(e))
        for m, e in zip(prior.maps, prior.sun_irradiances, strict=True)
    ]
    got = np.asarray(grid.integrate(jnp.moveaxis(batch.radiance, 0, 1))).sum(-1)
    got = got + np.asarray(batch.sun_irradiance).sum(-1)
    out = set()
    for g in got:
        (i,) = [i for i, t in enumerate(totals) if abs(g - t) < TOL_PRIORS["float32_map"] * t]
        out.add(i)
    return out


def test_hdri_split_folds_and_no_test(hdri_folder, grid):
    prior = HDRIPrior(hdri_folder, test_files=["d_sun.exr"], augmentation=None, resolution=32)
    assert [p.rsplit("/", 1)[1] for p in prior.files("test")] == ["d_sun.exr"]
    # Each fold trains on the other folds' files and validates on its own, never on test.
    folds = prior.folds(3)
    assert all(isinstance(f, HDRIFold) for f in folds)
    assert sorted(i for f in folds for i in f.validation_files) == list(prior.train_files)
    for f in folds:
        val = _file_of(prior, f.sample(KEY, 12, grid, split="test"), grid)
        train = _file_of(prior, f.sample(KEY, 12, grid, split="train"), grid)
        assert val <= set(f.validation_files) and train <= set(f.train_files)
        assert not (val | train) & set(prior.test_files)
    assert folds[0].describe()["fold_validation_files"] == [
        prior.paths[i] for i in folds[0].validation_files
    ]
    # test_fraction=0: every file trains, and there is no test split to draw.
    everything = HDRIPrior(hdri_folder, test_fraction=0, resolution=32)
    assert not everything.has_test_files and everything.files("test") == ()
    assert "no file is held out" in everything.describe()["note"]
    with pytest.raises(ValueError, match="no 'test' split"):
        everything.sample(KEY, 2, grid, split="test")
    # The recorded split comes back from JSON, named files included.
    for p in (prior, everything):
        back = prior_from_json(json.loads(json.dumps(p.describe())))
        assert back.train_files == p.train_files and back.test_files == p.test_files
        assert back.augmentation == p.augmentation


def test_tilt_matrix_is_rodrigues():
    from scipy.spatial.transform import Rotation

    azimuth, angle = 0.7, np.radians(4.0)
    axis = np.array([np.sin(azimuth), np.cos(azimuth), 0.0])
    got = np.asarray(tilt_matrix(jnp.asarray(azimuth), jnp.asarray(angle)))
    assert np.allclose(got, Rotation.from_rotvec(angle * axis).as_matrix(), rtol=0, atol=1e-14)


def test_augmentation_statistics():
    aug = Augmentation(tilt_deg=3.0, exposure_sigma=0.3, white_balance_sigma=0.05)
    keys = jax.random.split(KEY, 4000)
    rotation, gain = jax.vmap(aug.draw)(keys)
    rotation, gain = np.asarray(rotation), np.asarray(gain)
    up = rotation[:, :, 2]  # R · Up
    tilt = np.degrees(np.arccos(np.clip(up[:, 2], -1, 1)))
    assert tilt.max() <= 3.0 + TOL_PRIORS["tilt_deg"] and tilt.max() > 2.9  # uniform in [0, 3°]
    assert np.allclose(np.einsum("nij,nkj->nik", rotation, rotation), np.eye(3), atol=1e-12)
    luma = np.array([0.2126, 0.7152, 0.0722])
    exposure = gain @ luma  # white balance keeps luminance: Σ Y_c g_c = 1
    assert abs(exposure.mean() - 1.0) < TOL_PRIORS["exposure_mean"]
    assert np.std(np.log(exposure)) == pytest.approx(0.3, rel=0.05)  # 4000 draws: ~1 % error
    white = gain / exposure[:, None]
    assert np.std(np.log(white[:, 0] / white[:, 2])) == pytest.approx(0.05 * np.sqrt(2), rel=0.1)
    none = Augmentation.none()
    r, g = none.draw(KEY)
    assert np.array_equal(np.asarray(r), np.eye(3)) and np.array_equal(np.asarray(g), np.ones(3))
    with pytest.raises(ValueError, match="tilt_deg"):
        Augmentation(tilt_deg=90.0)


def test_hdri_augments_training_samples_only(hdri_folder, grid):
    path = hdri_folder / "d_sun.exr"
    plain = HDRIPrior(path, random_yaw=False, augmentation=None, resolution=32)
    tilted = HDRIPrior(path, random_yaw=False, resolution=32)
    a, b = plain.sample(KEY, 64, grid), tilted.sample(KEY, 64, grid)
    # The sun moves by at most the tilt bound, and its irradiance follows the gains.
    moved = _angle_deg(np.asarray(b.sun_direction), np.asarray(a.sun_direction))
    assert moved.max() <= 3.0 + TOL_PRIORS["tilt_deg"] and moved.max() > 0.5
    ratio = np.asarray(b.sun_irradiance) / np.asarray(a.sun_irradiance)
    assert 0.5 < ratio.min() and ratio.max() < 2.5 and np.ptp(ratio) > 0.1
    # The test split (here the same file) is the map as it is.
    for prior in (plain, tilted):
        c = prior.sample(KEY, 4, grid, split="test")
        reference = EnvMap(prior.maps[0]).resample(grid)
        assert np.allclose(np.asarray(c.radiance), np.asarray(reference)[None], rtol=1e-12)


@pytest.mark.slow
def test_sampling_programs_carry_no_host_callback(indoor, zurich, hdri_folder, grid):
    """Every prior's compiled sampler is free of host callbacks (its run-time range checks are
    off where the draws are in range by construction), so JAX's persistent compilation cache
    keeps it and a second process, CLI run or test worker does not compile it again."""
    from probeopt.lighting.outdoor import outdoor_environment
    from probeopt.lighting.priors._indoor import _solve_rooms, _view

    keys = jax.random.split(KEY, 2)
    assert host_callbacks(lambda k: _solve_rooms(indoor, k, indoor.max_windows), keys) == []
    rooms = _solve_rooms(indoor, keys, indoor.max_windows)
    for windows in (False, True):
        assert host_callbacks(lambda r, w=windows: _view(r, grid, w), rooms) == []
    assert host_callbacks(lambda k: zurich.sample(k, 4, grid), KEY) == []
    tilted = HDRIPrior(hdri_folder, augmentation=Augmentation(tilt_deg=5.0), resolution=32)
    assert host_callbacks(lambda k: tilted.sample(k, 4, grid), KEY) == []
    # The walk finds the callbacks of a checked build with traced arguments.
    sun = jnp.array([0.0, 0.6, 0.8])
    checked = host_callbacks(lambda t: outdoor_environment(sun, turbidity=t), jnp.asarray(3.0))
    assert checked


def test_outdoor_sampler_checks_its_ranges_on_the_host():
    from probeopt.lighting.outdoor import random_outdoor_environment

    for kwargs, name in (
        ({"turbidity_range": (1.0, 3.0)}, "turbidity_range"),
        ({"ground_albedo_range": (0.2, 1.5)}, "ground_albedo_range"),
        ({"max_cloud_cover": 1.5}, "max_cloud_cover"),
        ({"min_sun_elevation_deg": -5.0}, "min_sun_elevation_deg"),
    ):
        with pytest.raises(ValueError, match=name):
            random_outdoor_environment(KEY, **kwargs)
