"""Converters between probeopt's equirect layout and the lat-long layouts of other engines.

probeopt (docs/conventions.md): ENU frame (x East, y North, z Up); pixel (r, c) of an H × 2H
image looks at elevation π/2 − π(r + ½)/H and azimuth (clockwise from North) 2π(c + ½)/W − π,
so the centre column is North and East lies to its right.

Each engine below is described by the direction its pixel (r, c) looks along in the engine's
own world frame (row 0 is the first row stored in the file, the top of the picture), taken
from its source, and by an assumption of which engine axis points North:

- **"openexr"** — `ImfEnvmap.cpp` (`LatLongMap::direction`, OpenEXR 3): +Y up, latitude
  +π/2 … −π/2 from the first to the last row, longitude +π … −π from the first to the last
  column, *measured on pixel centres* (column 0 and column W − 1 both sit on the ±π seam):
  lat = π(½ − r/(H − 1)), lon = 2π(½ − c/(W − 1)), d = (sin lon cos lat, sin lat, cos lon cos lat).
- **"mitsuba"** — Mitsuba 3 `src/emitters/envmap.cpp` (`eval`, `eval_spectrum`): +Y up,
  u = atan2(x, −z)/2π wrapped to [0, 1) with pixel centres at u = (c + ½)/W, and the polar
  angle θ = acos(y) with rows on θ = π r/(H − 1) (first and last rows on the poles).
- **"threejs"** — three.js `equirectUv` (ShaderChunk `common.glsl.js`, used by
  `EquirectangularReflectionMapping` and PMREM): u = atan2(z, x)/2π + ½,
  v = asin(y)/π + ½, with textures uploaded `flipY` so v = 1 is the first row; texel centres
  at (c + ½)/W, (r + ½)/H. +Y up, the default camera looks along −Z.
- **"blender"** — Cycles `direction_to_equirectangular` (`kernel/camera/projection.h`):
  u = (π − atan2(y, x))/2π, v = 1 − acos(z)/π with v = 1 the top row, pixel centres at
  (c + ½)/W, (r + ½)/H. +Z up; the image centre looks along +X.

North assumptions (the matrix `engine_to_enu(convention)` maps engine directions to ENU):
Blender's world is taken to be ENU itself (+X East, +Y North, +Z Up, as in Blender's top
view and GIS add-ons). The +Y-up engines use the glTF/OpenGL reading: −Z forward = North,
+X East, +Y Up (Blender's glTF exporter maps Blender +Y to −Z, so a scene keeps its North
across Blender → glTF → three.js). With these choices three.js and Blender images differ from
probeopt's by a quarter-turn roll (North sits at u = ¼), exactly a pixel permutation when H is
even; OpenEXR and Mitsuba put North at u = 0 and sample the seams/poles on pixel centres, so
their conversion interpolates bilinearly (at most half a pixel of shift, a slight blur).
"""

from collections.abc import Callable
from typing import Literal, get_args

import numpy as np
from jaxtyping import Float, Shaped

Convention = Literal["probeopt", "openexr", "mitsuba", "threejs", "blender"]
#: Every layout `to_probeopt` / `from_probeopt` convert, probeopt's own first (the command
#: line's `--convention` choices).
CONVENTIONS: tuple[str, ...] = get_args(Convention)

# Columns are the engine's x, y, z axes written in ENU.
_IDENTITY = np.eye(3)
_Y_UP_MINUS_Z_NORTH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_AXES = {
    "probeopt": _IDENTITY,
    "openexr": _Y_UP_MINUS_Z_NORTH,
    "mitsuba": _Y_UP_MINUS_Z_NORTH,
    "threejs": _Y_UP_MINUS_Z_NORTH,
    "blender": _IDENTITY,
}

_Array = np.ndarray
_PixelToDir = Callable[[_Array, _Array, int, int], _Array]
_DirToPixel = Callable[[_Array, int, int], tuple[_Array, _Array]]


def _stack(x, y, z):
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


# Each pair maps pixel indices (r, c) (integers at pixel centres) to engine directions and
# engine directions back to continuous pixel indices.
def _probeopt_dir(r, c, h, w):
    el = 0.5 * np.pi - np.pi * (r + 0.5) / h
    az = 2.0 * np.pi * (c + 0.5) / w - np.pi
    return _stack(np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el))


def _probeopt_pix(d, h, w):
    az = np.arctan2(d[..., 0], d[..., 1])
    el = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
    return h * (0.5 - el / np.pi) - 0.5, w * (0.5 + az / (2.0 * np.pi)) - 0.5


def _openexr_dir(r, c, h, w):
    lat = np.pi * (0.5 - r / (h - 1))
    lon = 2.0 * np.pi * (0.5 - c / (w - 1))
    return _stack(np.sin(lon) * np.cos(lat), np.sin(lat), np.cos(lon) * np.cos(lat))


def _openexr_pix(d, h, w):
    lat = np.arctan2(d[..., 1], np.hypot(d[..., 0], d[..., 2]))
    lon = np.arctan2(d[..., 0], d[..., 2])
    return (0.5 - lat / np.pi) * (h - 1), (0.5 - lon / (2.0 * np.pi)) * (w - 1)


def _mitsuba_dir(r, c, h, w):
    theta = np.pi * r / (h - 1)
    phi = 2.0 * np.pi * (c + 0.5) / w
    return _stack(np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi))


def _mitsuba_pix(d, h, w):
    u = np.mod(np.arctan2(d[..., 0], -d[..., 2]) / (2.0 * np.pi), 1.0)
    theta = np.arctan2(np.hypot(d[..., 0], d[..., 2]), d[..., 1])
    return theta / np.pi * (h - 1), u * w - 0.5


def _threejs_dir(r, c, h, w):
    a = 2.0 * np.pi * ((c + 0.5) / w - 0.5)
    el = np.pi * (0.5 - (r + 0.5) / h)
    return _stack(np.cos(el) * np.cos(a), np.sin(el), np.cos(el) * np.sin(a))


def _threejs_pix(d, h, w):
    a = np.arctan2(d[..., 2], d[..., 0])
    el = np.arctan2(d[..., 1], np.hypot(d[..., 0], d[..., 2]))
    return h * (0.5 - el / np.pi) - 0.5, w * (a / (2.0 * np.pi) + 0.5) - 0.5


def _blender_dir(r, c, h, w):
    phi = np.pi - 2.0 * np.pi * (c + 0.5) / w
    theta = np.pi * (r + 0.5) / h
    return _stack(np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta))


def _blender_pix(d, h, w):
    phi = np.arctan2(d[..., 1], d[..., 0])
    theta = np.arctan2(np.hypot(d[..., 0], d[..., 1]), d[..., 2])
    return h * theta / np.pi - 0.5, w * (np.pi - phi) / (2.0 * np.pi) - 0.5


# (pixel -> direction, direction -> pixel, first and last columns both on the ±π seam,
#  first and last rows on the poles)
_MAPS: dict[str, tuple[_PixelToDir, _DirToPixel, bool, bool]] = {
    "probeopt": (_probeopt_dir, _probeopt_pix, False, False),
    "openexr": (_openexr_dir, _openexr_pix, True, True),
    "mitsuba": (_mitsuba_dir, _mitsuba_pix, False, True),
    "threejs": (_threejs_dir, _threejs_pix, False, False),
    "blender": (_blender_dir, _blender_pix, False, False),
}


def check_convention(convention: str) -> str:
    """``convention`` if it is one of the layouts of `Convention`, else a ValueError naming it."""
    if convention not in CONVENTIONS:
        raise ValueError(f"`convention` must be one of {CONVENTIONS}, got {convention!r}")
    return convention


def engine_to_enu(convention: Convention) -> Float[np.ndarray, "3 3"]:
    """The rotation M with ω_ENU = M d_engine for an engine's world frame.

    Its columns are the engine's x, y and z axes written in ENU (x East, y North, z Up). For the
    +Y-up engines ("openexr", "mitsuba", "threejs") −Z is taken as North and +X as East, so
    M = [[1, 0, 0], [0, 0, −1], [0, 1, 0]]; "blender" and "probeopt" are ENU (M = I). See the
    module docstring for the sources. det M = +1 (all frames are right-handed).

    **Arguments:**

    - `convention`: "probeopt", "openexr", "mitsuba", "threejs" or "blender".

    **Returns:** a float64 NumPy array of shape `(3, 3)`.
    """
    return _AXES[check_convention(convention)].copy()


def _check_image(image: np.ndarray, convention: str, name: str) -> None:
    if image.ndim < 2 or image.shape[1] != 2 * image.shape[0]:
        raise ValueError(
            f"`{name}` must have shape (H, 2H, ...) (equirect, width = 2 · height), "
            f"got {tuple(image.shape)}"
        )
    if _MAPS[convention][3] and image.shape[0] < 2:
        raise ValueError(f"convention {convention!r} needs at least 2 rows, got {image.shape[0]}")


def _remap(image: np.ndarray, src: str, dst: str) -> np.ndarray:
    """Resample `image` from layout `src` to layout `dst` (same size): exact gather when every
    target pixel centre falls on a source pixel centre, bilinear lookup otherwise."""
    h, w = image.shape[:2]
    rows, cols = np.meshgrid(np.arange(h, dtype=np.float64), np.arange(w, dtype=np.float64))
    rows, cols = rows.T, cols.T
    to_dir_dst = _MAPS[dst][0]
    to_pix_src, seam = _MAPS[src][1], _MAPS[src][2]
    # A duplicated seam column makes the longitude period W - 1 columns.
    omega = to_dir_dst(rows, cols, h, w) @ _AXES[dst].T
    r, c = to_pix_src(omega @ _AXES[src], h, w)
    period = w - 1 if seam else w
    r = np.clip(r, 0.0, h - 1.0)
    r_near, c_near = np.rint(r), np.rint(c)
    # Float64 trigonometry lands within ~1e-12 px of a centre when the layouts are aligned.
    if np.all(np.abs(r - r_near) < 1e-6) and np.all(np.abs(c - c_near) < 1e-6):
        return image[r_near.astype(np.intp), np.mod(c_near.astype(np.intp), period)]
    r0 = np.floor(r)
    c0 = np.floor(c)
    fr = (r - r0).reshape(r.shape + (1,) * (image.ndim - 2))
    fc = (c - c0).reshape(c.shape + (1,) * (image.ndim - 2))
    r0 = r0.astype(np.intp)
    r1 = np.minimum(r0 + 1, h - 1)
    c0 = np.mod(c0.astype(np.intp), period)
    c1 = np.mod(c0 + 1, period)
    top = (1.0 - fc) * image[r0, c0] + fc * image[r0, c1]
    bottom = (1.0 - fc) * image[r1, c0] + fc * image[r1, c1]
    return ((1.0 - fr) * top + fr * bottom).astype(image.dtype)


def to_probeopt(
    image: Shaped[np.ndarray, "h w *c"], convention: Convention
) -> Shaped[np.ndarray, "h w *c"]:
    """Remap an equirect image from an engine's layout to probeopt's.

    Output pixel (r, c) takes the input at the engine pixel that looks along the same world
    direction: ω = probeopt direction of (r, c), d = Mᵀ ω with M = `engine_to_enu(convention)`,
    then the engine's own direction → pixel mapping (module docstring). When every target
    centre lands on a source centre (probeopt itself; "threejs" and "blender" with even H — a
    roll by W/4) the pixels are copied exactly; otherwise they are bilinearly interpolated,
    wrapping in longitude and clamping at the poles.

    **Arguments:**

    - `image`: NumPy array of shape `(H, 2H, *c)` in the engine's layout, row 0 first in file.
    - `convention`: "probeopt", "openexr", "mitsuba", "threejs" or "blender".

    **Returns:** a NumPy array of the same shape and dtype in probeopt's layout.
    """
    convention = check_convention(convention)
    image = np.asarray(image)
    _check_image(image, convention, "image")
    return _remap(image, convention, "probeopt")


def from_probeopt(
    image: Shaped[np.ndarray, "h w *c"], convention: Convention
) -> Shaped[np.ndarray, "h w *c"]:
    """Remap an equirect image from probeopt's layout to an engine's; inverse of `to_probeopt`
    (exactly so where both are pixel permutations).

    **Arguments:**

    - `image`: NumPy array of shape `(H, 2H, *c)` in probeopt's layout.
    - `convention`: "probeopt", "openexr", "mitsuba", "threejs" or "blender".

    **Returns:** a NumPy array of the same shape and dtype in the engine's layout.
    """
    convention = check_convention(convention)
    image = np.asarray(image)
    _check_image(image, convention, "image")
    return _remap(image, "probeopt", convention)
