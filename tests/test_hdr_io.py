"""HDR image I/O: round trips, files written by other libraries, and every bad-file error."""

import os

import cv2
import numpy as np
import OpenEXR
import pytest

from probeopt.lighting import EnvMap, load_envmap, save_envmap
from probeopt.lighting.images import (
    NEGATIVE_TOLERANCE,
    ClampedNegativesWarning,
    HDRFileError,
    read_hdr_image,
    write_hdr_image,
)

TOL = {
    # Radiance RGBE keeps an 8-bit mantissa per channel with a shared exponent e chosen from the
    # pixel's largest channel m ∈ [2^(e-1), 2^e); OpenCV truncates (floor(v·256/2^e)), so every
    # channel loses less than 2^(e-8) ≤ m/128 (one mantissa step, relative to the largest one).
    "rgbe_rel_to_max": 2.0**-7,
    # IEEE half has an 11-bit significand: round-to-nearest relative error ≤ 2^-11 ≈ 4.9e-4
    # for normal numbers; test values stay well inside the normal range.
    "half_rel": 1e-3,
}


def _image(h=8, w=16, seed=0):
    rng = np.random.default_rng(seed)
    # Spread over decades, as HDR images are.
    return (np.exp(rng.uniform(-4.0, 6.0, size=(h, w, 3)))).astype(np.float32)


def _marked(h=8, w=16):
    """Asymmetric test image: dim background, one bright pixel with distinct R, G, B."""
    image = np.full((h, w, 3), 0.25, dtype=np.float32)
    image[1, 3] = (100.0, 20.0, 4.0)
    return image


# -- round trips ------------------------------------------------------------------------------


def test_round_trip_hdr(tmp_path):
    image = _image()
    path = tmp_path / "a.hdr"
    write_hdr_image(path, image)
    back = read_hdr_image(path)
    assert back.dtype == np.float32 and back.shape == image.shape
    peak = image.max(axis=-1, keepdims=True)
    error = np.abs(back - image) / peak
    assert error.max() <= TOL["rgbe_rel_to_max"]
    # The mantissa is really 8-bit: the error is not zero (the test can fail both ways).
    assert error.max() > 1e-4


def test_round_trip_exr_half(tmp_path):
    image = _image()
    path = tmp_path / "a.exr"
    write_hdr_image(path, image, dtype="half")
    stored = OpenEXR.File(str(path), separate_channels=True).parts[0].channels
    assert {c.pixels.dtype for c in stored.values()} == {np.dtype(np.float16)}
    back = read_hdr_image(path)
    assert back.dtype == np.float32
    np.testing.assert_allclose(back, image, rtol=TOL["half_rel"], atol=0)
    assert not np.array_equal(back, image)


def test_round_trip_exr_float_is_exact(tmp_path):
    image = _image()
    path = tmp_path / "a.exr"
    write_hdr_image(path, image)
    np.testing.assert_array_equal(read_hdr_image(path), image)


@pytest.mark.parametrize("dtype", ["float32", "half"])
def test_round_trip_npy(tmp_path, dtype):
    image = _image()
    path = tmp_path / "a.npy"
    write_hdr_image(path, image, dtype=dtype)
    expected = image.astype(np.float16).astype(np.float32) if dtype == "half" else image
    np.testing.assert_array_equal(read_hdr_image(path), expected)


def test_upper_case_suffix_and_atomic_overwrite(tmp_path):
    path = tmp_path / "A.EXR"
    write_hdr_image(path, _image(seed=1))
    write_hdr_image(path, _image(seed=2))
    np.testing.assert_array_equal(read_hdr_image(path), _image(seed=2))
    # No temporary file is left behind.
    assert sorted(os.listdir(tmp_path)) == ["A.EXR"]


def test_envmap_round_trip_and_conventions(tmp_path):
    env = EnvMap(_image(8, 16))
    for suffix in (".exr", ".npy"):
        path = tmp_path / f"env{suffix}"
        save_envmap(path, env)
        np.testing.assert_array_equal(np.asarray(load_envmap(path).radiance), env.radiance)
    # three.js layout is a pure roll for even H: saving and loading in it is exact as well.
    path = tmp_path / "three.exr"
    save_envmap(path, env, convention="threejs")
    on_disk = read_hdr_image(path)
    assert not np.array_equal(on_disk, np.asarray(env.radiance))
    np.testing.assert_array_equal(
        np.asarray(load_envmap(path, convention="threejs").radiance), env.radiance
    )
    half = tmp_path / "half.exr"
    save_envmap(half, env, dtype="half")
    np.testing.assert_allclose(load_envmap(half).radiance, env.radiance, rtol=TOL["half_rel"])


# -- files written by the libraries themselves ------------------------------------------------


def test_reads_cv2_written_hdr_with_orientation(tmp_path):
    image = _marked()
    path = tmp_path / "cv2.hdr"
    # OpenCV takes BGR: write the channels reversed so the file holds R=100, G=20, B=4.
    assert cv2.imwrite(str(path), np.ascontiguousarray(image[..., ::-1]))
    back = read_hdr_image(path)
    assert np.unravel_index(np.argmax(back[..., 0]), back.shape[:2]) == (1, 3)
    np.testing.assert_allclose(back[1, 3], (100.0, 20.0, 4.0), rtol=0, atol=100.0 / 128)
    np.testing.assert_allclose(back[0, 0], 0.25, rtol=TOL["rgbe_rel_to_max"])


@pytest.mark.parametrize("pixel_type", [np.float16, np.float32])
def test_reads_openexr_written_file_with_orientation(tmp_path, pixel_type):
    image = _marked()
    path = tmp_path / "bindings.exr"
    channels = {name: image[..., i].astype(pixel_type) for i, name in enumerate("RGB")}
    channels["A"] = np.ones(image.shape[:2], dtype=pixel_type)
    OpenEXR.File({"compression": OpenEXR.PIZ_COMPRESSION}, channels).write(str(path))
    back = read_hdr_image(path)
    np.testing.assert_array_equal(back, image)
    assert np.unravel_index(np.argmax(back[..., 0]), back.shape[:2]) == (1, 3)


def test_reads_tiled_exr(tmp_path):
    image = _marked()
    tiles = OpenEXR.TileDescription()
    tiles.xSize = tiles.ySize = 4
    path = tmp_path / "tiled.exr"
    OpenEXR.File({"type": OpenEXR.tiledimage, "tiles": tiles}, {"RGB": image}).write(str(path))
    np.testing.assert_array_equal(read_hdr_image(path), image)


def test_reads_single_layer_exr(tmp_path):
    image = _marked()
    path = tmp_path / "layer.exr"
    channels = {f"Combined.{n}": image[..., i].copy() for i, n in enumerate("RGB")}
    OpenEXR.File({}, channels).write(str(path))
    np.testing.assert_array_equal(read_hdr_image(path), image)


# -- bad files --------------------------------------------------------------------------------


def _assert_error(path, *fragments):
    with pytest.raises(HDRFileError) as info:
        read_hdr_image(path)
    message = str(info.value)
    assert str(path) in message and info.value.path == str(path)
    for fragment in fragments:
        assert fragment in message, message
    assert isinstance(info.value, ValueError)
    return message


def test_missing_file(tmp_path):
    _assert_error(tmp_path / "none.exr", "not found")


def test_directory_is_refused(tmp_path):
    folder = tmp_path / "folder.hdr"
    folder.mkdir()
    _assert_error(folder, "not a regular file")


@pytest.mark.parametrize("suffix", [".hdr", ".exr", ".npy"])
@pytest.mark.parametrize("keep", [0.97, 0.5, 0.1])
def test_truncated_file(tmp_path, suffix, keep):
    good = tmp_path / f"good{suffix}"
    write_hdr_image(good, _image(32, 64))
    data = good.read_bytes()
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(data[: int(len(data) * keep)])
    _assert_error(bad)


@pytest.mark.parametrize("suffix", [".hdr", ".exr", ".npy"])
def test_garbage_bytes(tmp_path, suffix):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    _assert_error(path)


def test_corrupt_exr_pixel_data(tmp_path):
    good = tmp_path / "good.exr"
    write_hdr_image(good, _image(32, 64))
    data = bytearray(good.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 256] = b"\xff" * 256
    bad = tmp_path / "bad.exr"
    bad.write_bytes(bytes(data))
    _assert_error(bad, "corrupt")


def test_png_suffix_is_unsupported(tmp_path):
    path = tmp_path / "picture.png"
    _, buffer = cv2.imencode(".png", np.zeros((4, 8, 3), np.uint8))
    path.write_bytes(buffer.tobytes())
    _assert_error(path, "unsupported", ".png", ".hdr", ".exr", ".npy")
    with pytest.raises(HDRFileError, match="unsupported"):
        write_hdr_image(path, _image())


def test_png_bytes_behind_hdr_suffix(tmp_path):
    path = tmp_path / "fake.hdr"
    _, buffer = cv2.imencode(".png", np.zeros((4, 8, 3), np.uint8))
    path.write_bytes(buffer.tobytes())
    _assert_error(path, "not a Radiance")


def test_wrong_aspect_ratio(tmp_path):
    path = tmp_path / "square.exr"
    write_hdr_image(path, _image(100, 100))
    assert read_hdr_image(path).shape == (100, 100, 3)  # a valid image ...
    with pytest.raises(HDRFileError) as info:
        load_envmap(path)  # ... but not an equirect map
    message = str(info.value)
    assert str(path) in message
    assert "100 x 100" in message and "expected width 200" in message


@pytest.mark.parametrize("suffix", [".exr", ".npy"])
def test_nan_pixel(tmp_path, suffix):
    image = _image()
    image[2, 5, 1] = np.nan
    image[6, 1, 0] = np.inf
    path = tmp_path / f"nan{suffix}"
    if suffix == ".exr":
        OpenEXR.File({}, {"RGB": image}).write(str(path))
    else:
        np.save(path, image)
    _assert_error(path, "2 non-finite", "row 2, col 5", "channel G")


def _write_raw(path, image):
    """Write `image` as it is (negatives included), past `write_hdr_image`'s checks."""
    if path.suffix == ".exr":
        OpenEXR.File({}, {"RGB": image}).write(str(path))
    else:
        np.save(path, image)


@pytest.mark.parametrize("suffix", [".exr", ".npy"])
def test_negative_pixel(tmp_path, suffix):
    image = _image()
    peak = float(image.max())
    # Twice the tolerance below zero: a real negative, refused.
    image[3, 7, 2] = -2.0 * NEGATIVE_TOLERANCE * peak
    path = tmp_path / f"negative{suffix}"
    _write_raw(path, image)
    message = _assert_error(path, "1 negative", "row 3, col 7", "channel B")
    assert f"{float(image[3, 7, 2]):.6g}" in message and f"{NEGATIVE_TOLERANCE:g} · max" in message


@pytest.mark.parametrize("suffix", [".exr", ".npy"])
def test_small_negatives_are_clamped_with_one_warning(tmp_path, suffix):
    # The ringing lossy codecs leave near bright pixels: three values in [−ε · max, 0), the
    # most negative exactly on the bound (which is allowed).
    image = _image()
    peak = float(image.max())
    small = {(0, 1, 0): -1e-6 * peak, (2, 3, 1): -0.1 * peak, (5, 9, 2): -NEGATIVE_TOLERANCE * peak}
    for index, value in small.items():
        image[index] = value
    path = tmp_path / f"ringing{suffix}"
    _write_raw(path, image)
    with pytest.warns(ClampedNegativesWarning) as record:
        read = read_hdr_image(path)
    assert len(record) == 1
    warning = record[0].message
    assert warning.path == str(path) and warning.count == 3
    assert warning.minimum == float(image[5, 9, 2]) and warning.maximum == peak
    assert str(path) in str(warning) and "clamped 3 small negative values" in str(warning)
    # Clamped values become 0; every other value is kept exactly.
    expected = image.copy()
    for index in small:
        expected[index] = 0.0
    np.testing.assert_array_equal(read, expected)
    assert read.min() == 0.0


def test_tolerance_is_relative_to_the_images_maximum(tmp_path):
    # The same negative value is ringing next to a bright sun and a real negative in a dim map.
    dim = np.ones((8, 16, 3), np.float32)
    dim[4, 4, 0] = -1.0
    bright = dim.copy()
    bright[1, 1] = 1.0 / NEGATIVE_TOLERANCE
    _write_raw(tmp_path / "dim.npy", dim)
    _write_raw(tmp_path / "bright.npy", bright)
    _assert_error(tmp_path / "dim.npy", "1 negative")
    with pytest.warns(ClampedNegativesWarning):
        assert read_hdr_image(tmp_path / "bright.npy")[4, 4, 0] == 0.0


def test_all_negative_image_is_refused(tmp_path):
    # No positive value: max <= 0 leaves no tolerance at all.
    _write_raw(tmp_path / "signed.npy", -np.ones((8, 16, 3), np.float32))
    _assert_error(tmp_path / "signed.npy", "384 negative")


def test_writing_tolerates_no_negative(tmp_path):
    image = _image()
    image[0, 0, 0] = -1e-6 * float(image.max())
    with pytest.raises(HDRFileError, match="1 negative"):
        write_hdr_image(tmp_path / "w.exr", image)
    assert not (tmp_path / "w.exr").exists()


def test_wrong_channel_count(tmp_path):
    gray = tmp_path / "gray.exr"
    OpenEXR.File({}, {"Y": _image()[..., 0].copy()}).write(str(gray))
    _assert_error(gray, "channels", "'Y'")
    rgba = tmp_path / "rgba.npy"
    np.save(rgba, np.ones((4, 8, 4), np.float32))
    _assert_error(rgba, "4 channels")
    flat = tmp_path / "flat.npy"
    np.save(flat, np.ones((4, 8), np.float32))
    _assert_error(flat, "single channel")


def test_cube_map_exr_is_refused(tmp_path):
    path = tmp_path / "cube.exr"
    OpenEXR.File({"envmap": OpenEXR.ENVMAP_CUBE}, {"RGB": _image(48, 8)}).write(str(path))
    _assert_error(path, "cube map")


def test_write_refuses_bad_pixels_and_half_overflow(tmp_path):
    image = _image()
    image[0, 0, 0] = np.nan
    with pytest.raises(HDRFileError, match="non-finite"):
        write_hdr_image(tmp_path / "x.exr", image)
    with pytest.raises(HDRFileError, match="RGB image"):
        write_hdr_image(tmp_path / "x.exr", np.ones((4, 8, 2), np.float32))
    bright = np.full((4, 8, 3), 1e6, np.float32)
    with pytest.raises(HDRFileError, match="half-float maximum"):
        write_hdr_image(tmp_path / "x.exr", bright, dtype="half")
    with pytest.raises(HDRFileError, match="RGBE"):
        write_hdr_image(tmp_path / "x.hdr", _image(), dtype="half")
    assert os.listdir(tmp_path) == []


def test_write_into_missing_folder(tmp_path):
    with pytest.raises(HDRFileError, match=r"could not be written.*does not exist"):
        write_hdr_image(tmp_path / "no" / "such" / "x.exr", _image())
