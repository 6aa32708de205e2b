"""`EnvMap`: a distant-lighting environment as an equirect image of linear RGB radiance."""

import os
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Real

from ...partition import nearest_cell
from ...sphere import (
    SphereGrid,
    check_directions,
    equirect_directions,
    equirect_lookup,
    equirect_solid_angles,
    safe_normalize,
    wider_float,
)
from ._luminance import LUMA
from ._tonemap import Tonemap, tonemap_srgb


def _first_pixel(mask: np.ndarray) -> str:
    row, col, channel = np.unravel_index(int(np.argmax(mask.reshape(-1))), mask.shape)
    return f"pixel (row {row}, col {col}), channel {'RGB'[channel]}"


def _pixel_moments(height: int) -> Float[Array, "h w 3"]:
    """Exact first moments m_p = ∫_p ω dω of the pixels of an equirect image (ENU, sr).

    With dω = cos el d(el) d(az) over the pixel [az0, az1] × [el0, el1]:
    m = ((cos az0 − cos az1) C, (sin az1 − sin az0) C, (az1 − az0) S), where
    C = ∫ cos² el d(el) and S = ∫ sin el cos el d(el).
    """
    width = 2 * height
    el = 0.5 * np.pi - np.pi * np.arange(height + 1) / height
    az = 2.0 * np.pi * np.arange(width + 1) / width - np.pi
    el_top, el_bottom = el[:-1, None], el[1:, None]
    cos2 = 0.5 * (el_top - el_bottom) + 0.25 * (np.sin(2 * el_top) - np.sin(2 * el_bottom))
    sincos = 0.5 * (np.sin(el_top) ** 2 - np.sin(el_bottom) ** 2)
    a0, a1 = az[None, :-1], az[None, 1:]
    moments = np.stack(
        np.broadcast_arrays(
            (np.cos(a0) - np.cos(a1)) * cos2, (np.sin(a1) - np.sin(a0)) * cos2, (a1 - a0) * sincos
        ),
        axis=-1,
    )
    return jnp.asarray(moments)


class EnvMap(eqx.Module):
    """Distant lighting L(ω) stored as an equirect image in probeopt's layout.

    Layout (docs/conventions.md): shape `(H, 2H, 3)`, row 0 at the zenith, centre column
    North, East to its right, ENU frame; values are linear Rec.709 RGB radiance (float32, in
    W·sr⁻¹·m⁻² per channel where physical units apply). Pixels are constant-radiance cells
    with exact solid angles, so integrals ∫ f(ω) L(ω) dω are Σ_p ΔΩ_p f(ω_p) L_p.

    **Fields:**

    - `radiance`: float32 array of shape `(H, 2H, 3)`, finite and >= 0.
    """

    radiance: Float[Array, "h w 3"]

    def __init__(self, radiance: Float[ArrayLike, "h w 3"]):
        """**Arguments:** `radiance`, array-like `(H, 2H, 3)`; stored as float32."""
        self.radiance = jnp.asarray(radiance, dtype=jnp.float32)

    def __check_init__(self):
        shape = tuple(self.radiance.shape)
        if len(shape) != 3 or shape[-1] != 3:
            raise ValueError(f"`radiance` must have shape (H, 2H, 3), got {shape}")
        if shape[0] < 1 or shape[1] != 2 * shape[0]:
            raise ValueError(
                f"`radiance` must be an equirect image with width = 2 · height, got "
                f"height {shape[0]} and width {shape[1]} (shape {shape})"
            )
        if isinstance(self.radiance, jax.core.Tracer):
            return  # values are only known eagerly
        values = np.asarray(self.radiance)
        bad = ~np.isfinite(values)
        if bad.any():
            raise ValueError(
                f"`radiance` has {int(bad.sum())} non-finite values; the first is at "
                f"{_first_pixel(bad)}"
            )
        negative = values < 0
        if negative.any():
            raise ValueError(
                f"`radiance` must be >= 0; it has {int(negative.sum())} negative values "
                f"(min {float(values.min()):.6g}), the first at {_first_pixel(negative)}"
            )

    # -- construction -----------------------------------------------------------------------

    @classmethod
    def from_function(
        cls, fn: Callable[[Float[Array, "h w 3"]], Float[ArrayLike, "h w 3"]], height: int
    ) -> "EnvMap":
        """Sample L(ω) = fn(ω) at the pixel centres of an `(height, 2·height)` map.

        **Arguments:**

        - `fn`: maps ENU unit directions of shape `(..., 3)` to RGB radiance `(..., 3)`.
        - `height`: number of rows H.
        """
        return cls(fn(equirect_directions(height)))

    @classmethod
    def constant(cls, rgb: Real[ArrayLike, "3"] | Sequence[float], height: int) -> "EnvMap":
        """A uniform environment L(ω) = `rgb` (shape `(3,)`) of `height` rows."""
        rgb = jnp.asarray(rgb)
        if rgb.shape != (3,):
            raise ValueError(f"`rgb` must have shape (3,), got {tuple(rgb.shape)}")
        return cls(jnp.broadcast_to(rgb, (height, 2 * height, 3)))

    # -- geometry ---------------------------------------------------------------------------

    @property
    def height(self) -> int:
        """Number of rows H."""
        return self.radiance.shape[0]

    @property
    def width(self) -> int:
        """Number of columns W = 2H."""
        return self.radiance.shape[1]

    @property
    def solid_angles(self) -> Float[Array, "h w"]:
        """Exact pixel solid angles ΔΩ in sr, shape `(H, W)`; they sum to 4π."""
        return equirect_solid_angles(self.height)

    @property
    def directions(self) -> Float[Array, "h w 3"]:
        """Unit ENU directions of the pixel centres, shape `(H, W, 3)`."""
        return equirect_directions(self.height)

    # -- evaluation -------------------------------------------------------------------------

    def lookup(self, d: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
        """Bilinear radiance L(d) along ENU directions `d` (shape `(*b, 3)`), wrapping in
        azimuth and clamping at the poles (`probeopt.sphere.equirect_lookup`); differentiable
        in `d`. Returns shape `(*b, 3)`."""
        return equirect_lookup(self.radiance, d)

    def luminance(self) -> Float[Array, "h w"]:
        """Rec.709 relative luminance Y = 0.2126 R + 0.7152 G + 0.0722 B per pixel, `(H, W)`."""
        return jnp.tensordot(self.radiance, jnp.asarray(LUMA, self.radiance.dtype), axes=1)

    @eqx.filter_jit
    def integral(self) -> Float[Array, "3"]:
        """∫ L(ω) dω = Σ_p ΔΩ_p L_p per channel (W·m⁻² per channel in physical units)."""
        omega = self.solid_angles
        return jnp.tensordot(
            omega, self.radiance.astype(wider_float(omega.dtype, self.radiance.dtype)), axes=2
        )

    @eqx.filter_jit
    def irradiance(self, normal: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
        """Irradiance E(n) = ∫ L(ω) (n · ω)⁺ dω on a plane with normal n.

        With pixels as constant-radiance cells, E(n) = Σ_p L_p ∫_p (n · ω)⁺ dω. The cosine
        integral is taken as max(0, n · m_p) with m_p = ∫_p ω dω the pixel's exact first
        moment: exact for every pixel wholly above or below the horizon of n, and off by
        ∫_p (n · ω)⁻ dω = O(H⁻³) sr on the O(H) pixels the horizon cuts (O(H⁻²) in all; zero
        when the horizon runs along pixel edges, e.g. n = Up, East or North).

        **Arguments:**

        - `normal`: shape `(*b, 3)`, ENU; normalised here (length is ignored).

        **Returns:** irradiance per channel, shape `(*b, 3)` (W·m⁻² in physical units). A
        constant map L gives π L.
        """
        check_directions("normal", normal)
        n = safe_normalize(normal)
        moments = _pixel_moments(self.height)
        wide = wider_float(moments.dtype, n.dtype)
        cosine = jnp.maximum(
            jnp.einsum("hwk,...k->...hw", moments.astype(wide), n.astype(wide)), 0.0
        )
        wide = wider_float(cosine.dtype, self.radiance.dtype)
        return jnp.einsum("...hw,hwc->...c", cosine.astype(wide), self.radiance.astype(wide))

    @eqx.filter_jit
    def resample(self, grid: SphereGrid) -> Float[Array, "n 3"]:
        """Radiance values at the nodes of `grid`, preserving the integral over the sphere.

        Method (box filter onto the nodes' cells, then one global correction):

        1. every pixel p is assigned to its nearest node j(p) (largest ω_p · ω_j), which
           partitions the pixels into approximate spherical-Voronoi cells C_j;
        2. v_j = Σ_{p∈C_j} ΔΩ_p L_p / Σ_{p∈C_j} ΔΩ_p (area-weighted average over the cell);
           a node that received no pixel (grid finer than the map) takes the bilinear
           `lookup(ω_j)` instead;
        3. v_j ← v_j · (Σ_p ΔΩ_p L_p) / (Σ_j w_j v_j) per channel, so the grid's quadrature of
           the result equals the map's integral exactly (to rounding).

        A constant map gives the constant (the correction is Σ ΔΩ / Σ w = 1 up to rounding);
        the energy of a small bright source (a sun pixel) goes to its nearest node instead of
        being missed by point sampling; for smooth maps v_j converges to L(ω_j) as the cells
        shrink. Local integrals w_j v_j match the cell integrals to the extent that w_j equals
        the cell's area. Cost O(H² n), evaluated one image row at a time.

        **Arguments:**

        - `grid`: a `probeopt.sphere.SphereGrid` with n nodes (ENU) and weights in sr.

        **Returns:** radiance at the nodes, shape `(n, 3)`.
        """
        nodes = grid.directions
        omega = self.solid_angles
        dtype = wider_float(omega.dtype, self.radiance.dtype)
        radiance = self.radiance.astype(dtype)
        nearest = jax.lax.map(lambda row: nearest_cell(row, nodes), self.directions)
        index = nearest.reshape(-1)
        n = grid.size
        area = jax.ops.segment_sum(omega.reshape(-1), index, num_segments=n)
        flux = jax.ops.segment_sum(
            (omega[..., None] * radiance).reshape(-1, 3), index, num_segments=n
        )
        covered = area > 0
        box = flux / jnp.where(covered, area, 1.0)[:, None]
        values = jnp.where(covered[:, None], box, self.lookup(nodes).astype(dtype))
        total = jnp.tensordot(omega, radiance, axes=2)
        estimate = grid.weights @ values
        positive = estimate > 0
        scale = jnp.where(positive, total / jnp.where(positive, estimate, 1.0), 1.0)
        return values * scale[None, :]

    # -- rotation ---------------------------------------------------------------------------

    @eqx.filter_jit
    def rotate(self, matrix: Float[Array, "3 3"], *, checked: bool = True) -> "EnvMap":
        """The environment turned by the rotation R: L'(ω) = L(Rᵀ ω).

        A feature seen along d moves to R d. Pixels are resampled by bilinear `lookup` at
        Rᵀ ω_p (so integrals are kept to interpolation accuracy, not exactly).

        **Arguments:**

        - `matrix`: a proper rotation R (orthonormal, det +1), shape `(3, 3)`, ENU.
        - `checked`: check R at run time (`eqx.error_if`). A caller that builds R from angles
          passes False: a run-time check is a host callback, and JAX keeps no program with
          one in its persistent compilation cache.
        """
        if matrix.shape != (3, 3):
            raise ValueError(f"`matrix` must have shape (3, 3), got {tuple(matrix.shape)}")
        if checked:
            off = jnp.max(jnp.abs(matrix.T @ matrix - jnp.eye(3, dtype=matrix.dtype)))
            matrix = eqx.error_if(
                matrix,
                (off > 1e-5) | (jnp.linalg.det(matrix) < 0),
                "`matrix` must be a proper rotation (orthonormal with determinant +1)",
            )
        # Row vectors: (Rᵀ ω)ᵀ = ωᵀ R.
        return type(self)(self.lookup(self.directions @ matrix))

    def rotate_yaw(self, degrees: Real[ArrayLike, ""]) -> "EnvMap":
        """The environment turned about Up by `degrees`, clockwise seen from above.

        Azimuth (clockwise from North) increases by `degrees`: a feature at azimuth a moves to
        a + degrees (90° takes North to East). R = [[cos δ, sin δ, 0], [−sin δ, cos δ, 0],
        [0, 0, 1]] in ENU. When `degrees` is a Python number that is a multiple of 360°/W the
        pixels are rolled exactly by that many columns; otherwise they go through `rotate`.

        **Arguments:**

        - `degrees`: yaw angle in degrees (scalar).
        """
        if isinstance(degrees, int | float):
            shift = degrees * self.width / 360.0
            if abs(shift - round(shift)) < 1e-9:
                return type(self)(jnp.roll(self.radiance, round(shift), axis=1))
        delta = jnp.deg2rad(jnp.asarray(degrees))
        c, s = jnp.cos(delta), jnp.sin(delta)
        zero, one = jnp.zeros_like(c), jnp.ones_like(c)
        matrix = jnp.stack(
            [jnp.stack([c, s, zero]), jnp.stack([-s, c, zero]), jnp.stack([zero, zero, one])]
        )
        return self.rotate(matrix, checked=False)  # a rotation by construction

    # -- display ----------------------------------------------------------------------------

    def preview_srgb(
        self, *, exposure: float | int | None = None, operator: Tonemap = "aces"
    ) -> np.ndarray:
        """A tone-mapped 8-bit sRGB picture of the map for display (same layout).

        Each channel is scaled by k, mapped by the tone curve (`operator`: "aces" — Narkowicz's
        ACES filmic fit, "reinhard" — x/(1 + x), or "clip") and encoded with the sRGB OETF. With
        `exposure=None`, k = 0.18 / exp(Σ ΔΩ log(10⁻⁶ + Y) / 4π), which maps the solid-angle
        weighted log-average luminance to middle grey (Reinhard's key value); otherwise
        k = 2^exposure (stops).

        **Returns:** NumPy uint8 array of shape `(H, W, 3)`.
        """
        if exposure is None:
            omega = self.solid_angles
            log_y = jnp.log(1e-6 + self.luminance())
            wide = wider_float(omega.dtype, log_y.dtype)
            log_mean = jnp.sum(omega.astype(wide) * log_y.astype(wide)) / jnp.sum(omega)
            scale = 0.18 / jnp.exp(log_mean)
            # The float64 key value scales the map in float64 (as standard promotion did).
            radiance = self.radiance.astype(wider_float(scale.dtype, self.radiance.dtype))
        else:
            scale = 2.0 ** float(exposure)
            radiance = self.radiance
        return tonemap_srgb(radiance, scale=scale, operator=operator)

    def save_preview(
        self,
        path: str | os.PathLike,
        *,
        exposure: float | int | None = None,
        operator: Tonemap = "aces",
    ) -> None:
        """Write `preview_srgb(exposure=..., operator=...)` as a PNG file (atomically)."""
        from ._io import write_png

        write_png(path, self.preview_srgb(exposure=exposure, operator=operator))
