"""The equirectangular (lat-long) image layout: pixel directions, solid angles, lookup.

Layout (docs/conventions.md): width W = 2H, row 0 at the zenith; pixel centre (r, c) has
elevation 90° − 180°(r + 0.5)/H and azimuth 360°(c + 0.5)/W − 180°, so the centre column looks
North and East lies to its right.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._angles import azel_to_direction, direction_to_azel
from ._checks import check_directions, check_positive_int
from ._dtypes import wider_float
from ._grid import SphereGrid


def _pixel_angles(height: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre azimuths (W,) and elevations (H,), radians, in float64 numpy."""
    width = 2 * height
    elevation = 0.5 * np.pi - np.pi * (np.arange(height) + 0.5) / height
    azimuth = 2.0 * np.pi * (np.arange(width) + 0.5) / width - np.pi
    return azimuth, elevation


def equirect_directions(height: int) -> Float[Array, "h w 3"]:
    """Unit ENU directions of the pixel centres of an equirect image of `height` rows.

    Pixel (r, c) looks along azel_to_direction(2π(c + 0.5)/W − π, π/2 − π(r + 0.5)/H), W = 2H.

    **Arguments:**

    - `height`: number of rows H, an integer >= 1.

    **Returns:** directions of shape `(H, 2H, 3)`, ENU frame.
    """
    height = check_positive_int("height", height)
    azimuth, elevation = _pixel_angles(height)
    cos_el = np.cos(elevation)[:, None]
    directions = np.stack(
        np.broadcast_arrays(
            np.sin(azimuth)[None, :] * cos_el,
            np.cos(azimuth)[None, :] * cos_el,
            np.sin(elevation)[:, None],
        ),
        axis=-1,
    )
    return jnp.asarray(directions)


def equirect_solid_angles(height: int) -> Float[Array, "h w"]:
    """Exact solid angle of each pixel of an equirect image of `height` rows.

    ΔΩ_rc = (2π / W)(sin el_top(r) − sin el_bottom(r)) with el_top(r) = π/2 − πr/H and
    el_bottom(r) = π/2 − π(r + 1)/H. Σ ΔΩ = 4π up to rounding.

    **Arguments:**

    - `height`: number of rows H, an integer >= 1.

    **Returns:** solid angles in steradians, shape `(H, 2H)`.
    """
    height = check_positive_int("height", height)
    width = 2 * height
    edges = 0.5 * np.pi - np.pi * np.arange(height + 1) / height
    # sin el_top − sin el_bottom = 2 cos(el_mid) sin(Δel/2): no cancellation near the poles.
    mid = 0.5 * (edges[:-1] + edges[1:])
    band = 2.0 * np.cos(mid) * np.sin(0.5 * np.pi / height)
    omega = np.broadcast_to((2.0 * np.pi / width) * band[:, None], (height, width))
    return jnp.asarray(omega)


def equirect_grid(height: int) -> SphereGrid:
    """The pixel centres of an equirect image as a quadrature grid.

    Nodes are `equirect_directions(height)` flattened row-major (node j = r · W + c), weights
    are the exact pixel solid angles `equirect_solid_angles(height)`. The rule integrates
    functions band-limited in azimuth to |m| < W exactly in φ and is second order in elevation.

    **Arguments:**

    - `height`: number of rows H, an integer >= 1.

    **Returns:** a `SphereGrid` with 2H² nodes.
    """
    directions = equirect_directions(height)
    weights = equirect_solid_angles(height)
    return SphereGrid(directions.reshape(-1, 3), weights.reshape(-1))


@eqx.filter_jit
def direction_to_equirect(
    d: Float[Array, "*b 3"], height: int
) -> tuple[Float[Array, "*b"], Float[Array, "*b"]]:
    """Continuous pixel coordinates (row, col) of ENU directions in an equirect image.

    row = H (π/2 − el)/π ∈ [0, H], col = W (az + π)/(2π) ∈ (0, W], W = 2H, so the centre of
    pixel (r, c) is at (r + 0.5, c + 0.5).

    **Arguments:**

    - `d`: directions, shape `(*b, 3)`, ENU frame (length ignored).
    - `height`: number of image rows H, an integer >= 1.

    **Returns:** `(row, col)`, each of shape `(*b)`, in pixels.
    """
    check_directions("d", d)
    height = check_positive_int("height", height)
    azimuth, elevation = direction_to_azel(d)
    row = height * (0.5 - elevation / jnp.pi)
    col = (2 * height) * (0.5 + azimuth / (2.0 * jnp.pi))
    return row, col


@eqx.filter_jit
def equirect_to_direction(
    row: Float[Array, "*b"], col: Float[Array, "*b"], height: int
) -> Float[Array, "*b 3"]:
    """Unit ENU direction at continuous pixel coordinates (row, col); inverse of
    `direction_to_equirect`.

    el = π/2 − π row/H, az = 2π col/W − π, W = 2H.

    **Arguments:**

    - `row`, `col`: pixel coordinates, shape `(*b)` (pixel centres at half-integers).
    - `height`: number of image rows H, an integer >= 1.

    **Returns:** directions, shape `(*b, 3)`.
    """
    height = check_positive_int("height", height)
    elevation = 0.5 * jnp.pi - jnp.pi * row / height
    azimuth = jnp.pi * col / height - jnp.pi
    return azel_to_direction(azimuth, elevation)


@eqx.filter_jit
def equirect_lookup(image: Float[Array, "h w *c"], d: Float[Array, "*b 3"]) -> Float[Array, "*bc"]:
    """Bilinear lookup of an equirect image along ENU directions.

    With (u, v) = (col − 0.5, row − 0.5) from `direction_to_equirect`, returns
    Σ (1 − |u − c|)(1 − |v − r|) image[r, c mod W] over the four surrounding pixel centres.
    Columns wrap across the ±180° seam (South); rows are clamped to the first and last row
    centres, so the caps above the first and below the last row centre take the row's values.
    Differentiable in `d` (and linear in `image`).

    **Arguments:**

    - `image`: shape `(H, 2H, *c)`, any channels `*c`.
    - `d`: directions, shape `(*b, 3)`, ENU frame.

    **Returns:** interpolated values, shape `(*b, *c)`.
    """
    if image.ndim < 2 or image.shape[1] != 2 * image.shape[0]:
        raise ValueError(
            f"`image` must have shape (H, 2H, ...) (equirect, width = 2 · height), "
            f"got {tuple(image.shape)}"
        )
    check_directions("d", d)
    height, width = image.shape[0], image.shape[1]
    row, col = direction_to_equirect(d, height)
    u = col - 0.5
    v = jnp.clip(row - 0.5, 0.0, height - 1.0)
    c0f = jnp.floor(u)
    r0f = jnp.floor(v)
    fu = u - c0f
    fv = v - r0f
    c0 = jnp.mod(c0f.astype(jnp.int32), width)
    c1 = jnp.mod(c0 + 1, width)
    r0 = jnp.clip(r0f.astype(jnp.int32), 0, height - 1)
    r1 = jnp.minimum(r0 + 1, height - 1)
    # Broadcast the (*b) weights over the image's channel axes.
    extra = (1,) * (image.ndim - 2)
    fu = fu.reshape(fu.shape + extra)
    fv = fv.reshape(fv.shape + extra)
    # The weights and the image meet in the wider of their dtypes (a float32 image looked up
    # along float64 directions is interpolated in float64), cast explicitly.
    wide = wider_float(image.dtype, fu.dtype)
    image = image.astype(wide)
    gu, fu = (1.0 - fu).astype(wide), fu.astype(wide)
    gv, fv = (1.0 - fv).astype(wide), fv.astype(wide)
    top = gu * image[r0, c0] + fu * image[r0, c1]
    bottom = gu * image[r1, c0] + fu * image[r1, c1]
    return gv * top + fv * bottom
