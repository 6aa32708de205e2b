"""Reading and writing HDR images and environment maps: Radiance `.hdr`, OpenEXR `.exr`, `.npy`.

Libraries (see docs/lighting.md, "HDR I/O"): Radiance RGBE through OpenCV (`cv2`), OpenEXR
through the ASWF `OpenEXR` bindings (the reference implementation, half and float), `.npy`
through NumPy. Both are imported lazily, so `import probeopt.lighting` stays light.

Every problem with a file (missing, corrupt, truncated, wrong shape, bad pixels, unsupported
suffix) raises `HDRFileError`, a `ValueError` that names the file; errors raised inside the
libraries never escape as anything else. Small negative values, the ringing that lossy codecs
(OpenEXR's DWAA/DWAB, B44) leave around bright pixels, are read as 0 with a
`ClampedNegativesWarning` (`NEGATIVE_TOLERANCE`). Writes are atomic: the bytes go to a
temporary file in the target's folder, which then replaces the target with `os.replace`.
"""

import contextlib
import importlib.util
import io
import os
import warnings
from pathlib import Path
from typing import Literal

import numpy as np

from ..._atomic import write_bytes
from ._envmap import EnvMap
from ._orientation import Convention, from_probeopt, to_probeopt

_SUFFIXES = {".hdr": "Radiance RGBE", ".exr": "OpenEXR", ".npy": "NumPy"}
_HALF_MAX = 65504.0
_EXR_MAGIC = b"\x76\x2f\x31\x01"

#: ε of the tolerance for negative values on reading: values in [−ε · max, 0), max the image's
#: largest value, are set to 0 with a `ClampedNegativesWarning`; values below −ε · max are
#: refused (`HDRFileError`), as are NaN and ±inf. Lossy codecs ring around bright pixels: on the
#: 18 DWAB-compressed Poly Haven maps of @pmndrs/assets 1.7.0 (256 × 512, half) the ringing
#: next to the sun reaches −0.159 · max (park.exr: −1876 against 11800), so ε = 0.25 reads them
#: all, while signed data (a difference of maps, a sign error; min ≈ −max) is still refused.
#: Writing tolerates no negative value.
NEGATIVE_TOLERANCE = 0.25


class HDRFileError(ValueError):
    """A file could not be read or written as an HDR image; the message names the file.

    **Attributes:** `path`, the offending path as a string.
    """

    def __init__(self, path: str | os.PathLike, message: str):
        self.path = os.fspath(path)
        super().__init__(f"{self.path!r}: {message}")


#: The library behind each format, and how to install it when it is missing.
_BACKENDS = {
    ".exr": ("OpenEXR", "pip install 'probeopt[hdr]'"),
    ".hdr": ("cv2", "pip install opencv-python-headless"),
}


def check_format_available(path: str | os.PathLike) -> None:
    """Raise `HDRFileError` naming ``path`` and the install command when the library that
    reads and writes its format is not installed (OpenEXR for ``.exr``, OpenCV for ``.hdr``):
    a cheap check to make before minutes of work that end in writing such a file."""
    backend = _BACKENDS.get(Path(path).suffix.lower())
    if backend is not None and importlib.util.find_spec(backend[0]) is None:
        raise HDRFileError(path, f"needs the {backend[0]} package, not installed: {backend[1]}")


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        known = ", ".join(f"{s} ({name})" for s, name in _SUFFIXES.items())
        raise HDRFileError(
            path, f"unsupported file suffix {path.suffix!r}; expected one of {known}"
        )
    return suffix


def _first_index(mask: np.ndarray) -> str:
    row, col, channel = np.unravel_index(int(np.argmax(mask.reshape(-1))), mask.shape)
    return f"pixel (row {row}, col {col}), channel {'RGB'[channel]}"


class ClampedNegativesWarning(UserWarning):
    """Negative values within `NEGATIVE_TOLERANCE` of a file were read as 0.

    **Attributes:** `path` (the file, a string), `count` (how many values were clamped),
    `minimum` (the most negative of them) and `maximum` (the image's largest value), as read.
    """

    def __init__(self, path: str | os.PathLike, count: int, minimum: float, maximum: float):
        self.path = os.fspath(path)
        self.count = count
        self.minimum = minimum
        self.maximum = maximum
        super().__init__(
            f"{self.path!r}: clamped {count} small negative values (min {minimum:.4g}, max "
            f"{maximum:.4g}) to 0: lossy-compression ringing, within {NEGATIVE_TOLERANCE:g} · max"
        )


def _check_pixels(path: Path, image: np.ndarray, *, what: str, tolerance: float = 0.0) -> None:
    """Shape (h, w, 3) and finite values >= −tolerance · max; HDRFileError otherwise."""
    if image.ndim != 3 or image.shape[-1] != 3:
        if image.ndim == 3:
            found = f"{image.shape[-1]} channels"
        elif image.ndim == 2:
            found = "a single channel"
        else:
            found = f"shape {tuple(image.shape)}"
        raise HDRFileError(path, f"{what} must be an RGB image of shape (h, w, 3), found {found}")
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise HDRFileError(path, f"{what} is empty, shape {tuple(image.shape)}")
    bad = ~np.isfinite(image)
    if bad.any():
        raise HDRFileError(
            path,
            f"{what} has {int(bad.sum())} non-finite values (NaN or ±inf) in float32; "
            f"the first is at {_first_index(bad)}",
        )
    peak = max(float(image.max()), 0.0)
    negative = image < -tolerance * peak
    if negative.any():
        allowed = (
            f"; only lossy-compression ringing down to {tolerance:g} · max "
            f"= {-tolerance * peak:.6g} is read as 0"
            if tolerance
            else ""
        )
        raise HDRFileError(
            path,
            f"{what} has {int(negative.sum())} negative values (min {float(image.min()):.6g}, "
            f"max {float(image.max()):.6g}); radiance must be >= 0{allowed}; the first is at "
            f"{_first_index(negative)}",
        )


def _as_float32(path: Path, image: np.ndarray, *, what: str) -> np.ndarray:
    if not (np.issubdtype(image.dtype, np.floating) or np.issubdtype(image.dtype, np.integer)):
        raise HDRFileError(path, f"{what} has dtype {image.dtype}; expected a float array")
    with np.errstate(over="ignore", invalid="ignore"):
        # Overflow beyond float32 becomes inf and is reported by `_check_pixels`.
        return np.ascontiguousarray(image, dtype=np.float32)


@contextlib.contextmanager
def _quiet_cv2(cv2):
    """Silence OpenCV's own log lines while decoding: failures become HDRFileError instead."""
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        logging.setLogLevel(level)


def _read_radiance(path: Path) -> np.ndarray:
    with open(path, "rb") as file:
        magic = file.read(2)
    if magic != b"#?":
        raise HDRFileError(path, "is not a Radiance RGBE file (no '#?' signature at its start)")
    try:
        import cv2

        with _quiet_cv2(cv2):
            bgr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH)
    except Exception as error:
        raise HDRFileError(path, f"OpenCV failed to read it: {error}") from error
    if bgr is None:
        raise HDRFileError(path, "could not be decoded as Radiance RGBE (corrupt or truncated)")
    if bgr.dtype != np.float32 or bgr.ndim != 3 or bgr.shape[-1] != 3:
        raise HDRFileError(
            path, f"decoded to {bgr.dtype} of shape {bgr.shape}, not float32 RGB (corrupt?)"
        )
    # OpenCV stores channels as BGR.
    return np.ascontiguousarray(bgr[..., ::-1])


def _exr_rgb_names(path: Path, names: list[str]) -> tuple[str, str, str]:
    if {"R", "G", "B"} <= set(names):
        return "R", "G", "B"
    # A single layer "<layer>.R/G/B" (as Blender writes) is unambiguous too.
    layers = {n[:-2] for n in names if n.endswith((".R", ".G", ".B"))}
    layers = [p for p in layers if {f"{p}.R", f"{p}.G", f"{p}.B"} <= set(names)]
    if len(layers) == 1:
        (layer,) = layers
        return f"{layer}.R", f"{layer}.G", f"{layer}.B"
    raise HDRFileError(
        path,
        f"has channels {sorted(names)} ({len(names)} channels); "
        "expected an RGB image with channels R, G, B (A is ignored)",
    )


def _read_openexr(path: Path) -> np.ndarray:
    with open(path, "rb") as file:
        magic = file.read(4)
    if magic != _EXR_MAGIC:
        raise HDRFileError(path, "is not an OpenEXR file (wrong magic number)")
    log = io.StringIO()
    try:
        import OpenEXR

        # The bindings print a warning and return no parts when pixel data is unreadable.
        with contextlib.redirect_stdout(log):
            exr = OpenEXR.File(str(path), separate_channels=True)
        parts = exr.parts
        if not parts:
            raise HDRFileError(
                path, f"pixel data could not be read (corrupt or truncated): {log.getvalue()}"
            )
        part = parts[0]
        if part.header.get("envmap") == OpenEXR.ENVMAP_CUBE:
            raise HDRFileError(path, "is a cube map; only lat-long environment maps are supported")
        channels = part.channels
        names = _exr_rgb_names(path, list(channels))
        planes = []
        for name in names:
            channel = channels[name]
            if channel.xSampling != 1 or channel.ySampling != 1:
                raise HDRFileError(path, f"channel {name} is subsampled; expected full resolution")
            planes.append(np.asarray(channel.pixels))
    except HDRFileError:
        raise
    except Exception as error:
        raise HDRFileError(
            path, f"OpenEXR failed to read it (corrupt or truncated?): {error} {log.getvalue()}"
        ) from error
    if len({p.shape for p in planes}) != 1 or planes[0].ndim != 2:
        raise HDRFileError(path, f"has R, G, B planes of shapes {[p.shape for p in planes]}")
    return np.stack(planes, axis=-1)


def _read_numpy(path: Path) -> np.ndarray:
    try:
        image = np.load(path, allow_pickle=False)
    except Exception as error:
        raise HDRFileError(path, f"is not a readable .npy array (corrupt?): {error}") from error
    if not isinstance(image, np.ndarray):
        raise HDRFileError(path, "holds an archive of arrays, not one array")
    return image


def read_hdr_image(path: str | os.PathLike) -> np.ndarray:
    """Read a linear HDR RGB image from a `.hdr`, `.exr` or `.npy` file.

    Rows are returned top to bottom as stored, channels as R, G, B (OpenCV's BGR is undone).
    `.exr` files take the first part's R, G, B channels (or a single layer's `layer.R/G/B`);
    alpha and other channels are ignored. Any orientation convention is left to the caller
    (`load_envmap`, `to_probeopt`).

    **Arguments:**

    - `path`: the file; its suffix chooses the format (case-insensitive).

    **Returns:** a float32 NumPy array of shape `(h, w, 3)`, finite and non-negative: values
    in [−ε · max, 0) (ε = `NEGATIVE_TOLERANCE`, max the largest value) are set to 0 with one
    `ClampedNegativesWarning` that gives their count and minimum.

    **Raises:** `HDRFileError` naming the file when it is missing, unsupported, corrupt or
    truncated, not 3-channel, or has non-finite values or values below −ε · max.
    """
    path = Path(path)
    suffix = _suffix(path)
    if not path.exists():
        raise HDRFileError(path, "file not found")
    if not path.is_file():
        raise HDRFileError(path, "is not a regular file")
    try:
        if suffix == ".hdr":
            image = _read_radiance(path)
        elif suffix == ".exr":
            image = _read_openexr(path)
        else:
            image = _read_numpy(path)
    except OSError as error:
        raise HDRFileError(path, f"could not be read: {error}") from error
    image = _as_float32(path, image, what="the image")
    _check_pixels(path, image, what="the image", tolerance=NEGATIVE_TOLERANCE)
    clamped = image < 0
    if clamped.any():
        warnings.warn(
            ClampedNegativesWarning(
                path, int(clamped.sum()), float(image.min()), float(image.max())
            ),
            stacklevel=2,
        )
        image = np.maximum(image, np.float32(0.0))
    return image


def _atomic_write(path: Path, data: bytes) -> None:
    """Write `data` to `path` atomically (see `probeopt._atomic`), errors naming the file."""
    try:
        write_bytes(path, data)
    except OSError as error:
        raise HDRFileError(path, f"could not be written: {error}") from error


def _encode_radiance(path: Path, image: np.ndarray) -> bytes:
    try:
        import cv2

        ok, buffer = cv2.imencode(".hdr", np.ascontiguousarray(image[..., ::-1]))
    except Exception as error:
        raise HDRFileError(path, f"OpenCV failed to encode it: {error}") from error
    if not ok:
        raise HDRFileError(path, "OpenCV failed to encode it as Radiance RGBE")
    return buffer.tobytes()


def _encode_openexr(path: Path, image: np.ndarray) -> bytes:
    try:
        import OpenEXR

        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        stream = io.BytesIO()
        OpenEXR.File(header, {"RGB": np.ascontiguousarray(image)}).write(stream)
    except Exception as error:
        raise HDRFileError(path, f"OpenEXR failed to encode it: {error}") from error
    return stream.getvalue()


def _encode_png(path: Path, image: np.ndarray) -> bytes:
    try:
        import cv2

        ok, buffer = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    except Exception as error:
        raise HDRFileError(path, f"OpenCV failed to encode the PNG: {error}") from error
    if not ok:
        raise HDRFileError(path, "OpenCV failed to encode the PNG")
    return buffer.tobytes()


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an 8-bit sRGB image `(h, w, 3)` (uint8, R, G, B) as a PNG file, atomically."""
    path = Path(path)
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[-1] != 3:
        raise HDRFileError(
            path, f"a PNG preview must be uint8 of shape (h, w, 3), got {image.dtype} {image.shape}"
        )
    _atomic_write(path, _encode_png(path, image))


def write_hdr_image(
    path: str | os.PathLike,
    image: np.ndarray,
    *,
    dtype: Literal["float32", "half"] = "float32",
) -> None:
    """Write a linear HDR RGB image to a `.hdr`, `.exr` or `.npy` file, atomically.

    `.hdr` stores Radiance RGBE (8-bit mantissas with a shared exponent: each channel is kept
    to within 2⁻⁷ of the pixel's largest channel; `dtype` must stay "float32"). `.exr` stores
    lossless ZIP-compressed scanlines of `dtype` ("half" is 16-bit float, relative
    error ≤ 2⁻¹¹, maximum 65504). `.npy` stores the array in `dtype`.

    **Arguments:**

    - `path`: target file; its suffix chooses the format.
    - `image`: array-like of shape `(h, w, 3)`, linear R, G, B, finite and >= 0.
    - `dtype`: sample type on disk for `.exr` and `.npy`.

    **Raises:** `HDRFileError` naming the file for an unsupported suffix, a bad shape, non-finite
    or negative pixels, or values beyond the half range with `dtype="half"`.
    """
    path = Path(path)
    suffix = _suffix(path)
    if dtype not in ("float32", "half"):
        raise ValueError(f'`dtype` must be "float32" or "half", got {dtype!r}')
    image = _as_float32(path, np.asarray(image), what="the image to write")
    _check_pixels(path, image, what="the image to write")
    if dtype == "half":
        if suffix == ".hdr":
            raise HDRFileError(path, 'Radiance RGBE has its own encoding; use dtype="float32"')
        peak = float(image.max())
        if peak > _HALF_MAX:
            raise HDRFileError(
                path,
                f"the image peaks at {peak:.6g}, beyond the half-float maximum {_HALF_MAX:g}; "
                'use dtype="float32" or scale the image',
            )
        image = image.astype(np.float16)
    if suffix == ".hdr":
        data = _encode_radiance(path, image)
    elif suffix == ".exr":
        data = _encode_openexr(path, image)
    else:
        stream = io.BytesIO()
        np.save(stream, image, allow_pickle=False)
        data = stream.getvalue()
    _atomic_write(path, data)


def load_envmap(path: str | os.PathLike, *, convention: Convention = "probeopt") -> EnvMap:
    """Load an equirect environment map file as an `EnvMap` in probeopt's layout.

    The image is read with `read_hdr_image`, its aspect ratio checked (width = 2 · height) and
    its pixels remapped from `convention` to probeopt's (`to_probeopt`; centre column North,
    row 0 at the zenith, ENU).

    **Arguments:**

    - `path`: a `.hdr`, `.exr` or `.npy` file.
    - `convention`: the layout the file follows: "probeopt", "openexr", "mitsuba", "threejs"
      or "blender" (see `probeopt.lighting.images.to_probeopt`).

    **Returns:** an `EnvMap` with float32 radiance of shape `(h, 2h, 3)`.

    **Raises:** `HDRFileError` naming the file (see `read_hdr_image`, and for a width that is
    not twice the height).
    """
    image = read_hdr_image(path)
    height, width = image.shape[:2]
    if width != 2 * height:
        raise HDRFileError(
            path,
            f"an equirect environment map must be twice as wide as it is tall; found "
            f"{width} x {height} (width x height), expected width {2 * height} for height "
            f"{height}",
        )
    return EnvMap(to_probeopt(image, convention))


def save_envmap(
    path: str | os.PathLike,
    env: EnvMap,
    *,
    dtype: Literal["float32", "half"] = "float32",
    convention: Convention = "probeopt",
) -> None:
    """Save an `EnvMap` to a `.hdr`, `.exr` or `.npy` file, atomically.

    **Arguments:**

    - `path`: target file; its suffix chooses the format.
    - `env`: the environment map.
    - `dtype`: sample type for `.exr` / `.npy` (see `write_hdr_image`).
    - `convention`: the layout to write (`from_probeopt`); "probeopt" by default.
    """
    image = np.asarray(env.radiance, dtype=np.float32)
    write_hdr_image(path, from_probeopt(image, convention), dtype=dtype)
