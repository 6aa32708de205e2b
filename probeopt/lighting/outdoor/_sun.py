"""The analytic sun: a small disk of known normal irradiance, with clear-sky extinction, and its
rasteriser onto direction grids.

The sun is kept analytic (a direction and an irradiance per channel) because a 0.53° disk is far
smaller than any practical sphere grid or equirect pixel: a point-sampled disk aliases. Models and
renderers integrate it exactly; `sun_disk_radiance` paints it only for images.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ...sphere import angle_between, check_directions
from ..images import LUMA
from ._sky import check_turbidity, sun_unit_vector

#: Total solar irradiance at 1 AU, W/m² (Kopp & Lean 2011). The ±3.4 % annual variation with the
#: Earth–Sun distance is not modelled.
SOLAR_CONSTANT = 1361.0

#: Effective wavelengths (µm) of the linear Rec.709 R, G, B channels for the spectral tint.
_CHANNEL_WAVELENGTHS_UM = np.array([0.612, 0.549, 0.464])


class AnalyticSun(eqx.Module):
    """The sun as a uniform disk: a direction and the normal irradiance it delivers.

    **Fields:**

    - `direction`: unit direction to the sun's centre, shape `(3,)`, ENU frame.
    - `irradiance`: E_sun, normal irradiance per channel (the integral of the disk's radiance over
      its solid angle), shape `(3,)`, W/m², linear Rec.709. Zero when the sun is down.
    - `angular_diameter_deg`: apparent diameter of the disk, degrees (static; 0.53° on average).
    """

    direction: Float[Array, "3"]
    irradiance: Float[Array, "3"]
    angular_diameter_deg: float = eqx.field(static=True, default=0.53)

    def __check_init__(self):
        if self.direction.shape != (3,):
            raise ValueError(f"`direction` must have shape (3,), got {self.direction.shape}")
        if self.irradiance.shape != (3,):
            raise ValueError(f"`irradiance` must have shape (3,), got {self.irradiance.shape}")
        if not 0.0 < self.angular_diameter_deg < 10.0:
            raise ValueError(
                f"`angular_diameter_deg` must lie in (0, 10), got {self.angular_diameter_deg}"
            )

    @property
    def solid_angle(self) -> float:
        """Solid angle of the disk, Ω = 2π (1 − cos r), r = half the diameter; steradians."""
        r = np.deg2rad(0.5 * self.angular_diameter_deg)
        return float(2.0 * np.pi * (1.0 - np.cos(r)))

    def horizontal_irradiance(self) -> Float[Array, "3"]:
        """E_sun · max(sin el, 0): the sun's irradiance on a horizontal plane, W/m² per channel."""
        return self.irradiance * jnp.maximum(self.direction[2], 0.0)

    def irradiance_on(self, normals: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
        """E_sun · max(n · s, 0) on surfaces of unit normal n, shape `(*b, 3)`; W/m² per channel."""
        cos = jnp.maximum(normals @ self.direction, 0.0)
        return cos[..., None] * self.irradiance.reshape((1,) * cos.ndim + (3,))


def kasten_young_air_mass(elevation_rad: Float[ArrayLike, "*b"]) -> Float[Array, "*b"]:
    """Relative optical air mass of Kasten & Young (1989), Appl. Opt. 28(22) 4735.

    m = 1 / (sin e + 0.50572 (e° + 6.07995)^−1.6364), e the (apparent) solar elevation; elevations
    below 0 are clamped to 0 (m(0) ≈ 38), since the air mass of a set sun is meaningless.

    **Arguments:**

    - `elevation_rad`: solar elevation, radians, shape `(*b)`.

    **Returns:** m, shape `(*b)`, dimensionless (1 at the zenith).
    """
    e = jnp.maximum(jnp.asarray(elevation_rad, dtype=float), 0.0)
    return 1.0 / (jnp.sin(e) + 0.50572 * (jnp.rad2deg(e) + 6.07995) ** -1.6364)


def _rayleigh_optical_thickness(m: Array) -> Array:
    """Integral Rayleigh optical thickness δR(m) of Kasten (1996) as used by ESRA."""
    poly = 6.6296 + m * (1.7513 + m * (-0.1202 + m * (0.0065 - 0.00013 * m)))
    return jnp.where(m <= 20.0, 1.0 / poly, 1.0 / (10.4 + 0.718 * m))


def beam_normal_irradiance(
    elevation_rad: Float[ArrayLike, "*b"], turbidity: Float[ArrayLike, ""]
) -> Float[Array, "*b"]:
    """Broadband clear-sky beam normal irradiance of the ESRA model, W/m².

    B_n = I₀ exp(−0.8662 T_L m δR(m)) · f_vis (Rigollier, Bauer & Wald 2000, Solar Energy 68(1)
    33–48), with m from `kasten_young_air_mass`, δR Kasten's Rayleigh optical thickness and the
    Linke turbidity T_L taken equal to Preetham's turbidity T (both are the optical thickness of
    the hazy atmosphere in units of the clean one). f_vis is the fraction of the solar disk
    (radius 0.265°) above the horizon, which takes B_n smoothly to 0 as the sun sets.

    **Arguments:**

    - `elevation_rad`: apparent solar elevation, radians, shape `(*b)`.
    - `turbidity`: T (= T_L), a scalar.

    **Returns:** B_n, shape `(*b)`, W/m² (sea level, site altitude not modelled).
    """
    e = jnp.asarray(elevation_rad, dtype=float)
    m = kasten_young_air_mass(e)
    beam = SOLAR_CONSTANT * jnp.exp(-0.8662 * turbidity * m * _rayleigh_optical_thickness(m))
    return beam * _disk_fraction_above_horizon(e, np.deg2rad(0.265))


def _disk_fraction_above_horizon(elevation: Array, radius: float) -> Array:
    """Area fraction of a disk of angular radius r whose centre is at elevation e above the
    horizon line: 1 − (arccos h − h √(1 − h²)) / π with h = clip(e / r, −1, 1)."""
    h = jnp.clip(elevation / radius, -1.0, 1.0)
    inside = jnp.abs(h) < 1.0
    hs = jnp.where(inside, h, 0.0)
    segment = (jnp.arccos(hs) - hs * jnp.sqrt(1.0 - hs * hs)) / jnp.pi
    return jnp.where(inside, 1.0 - segment, jnp.where(h >= 1.0, 1.0, 0.0))


def sun_spectral_tint(
    elevation_rad: Float[ArrayLike, ""], turbidity: Float[ArrayLike, ""]
) -> Float[Array, "3"]:
    """Relative colour of the transmitted sun, normalised to Rec.709 luminance 1.

    τ_c = exp(−m (τ_R(λ_c) + τ_a(λ_c))) at effective channel wavelengths λ = (0.612, 0.549,
    0.464) µm, with Rayleigh optical depth τ_R = 0.008735 λ^−4.08 (Leckner 1978) and Ångström
    aerosol depth τ_a = β λ^−1.3, β = 0.04608 T − 0.04586 (Preetham et al. 1999, Appendix A.3).
    The top of the atmosphere is taken as white (1, 1, 1) in linear Rec.709. Ozone and water
    vapour are folded into the broadband beam and not tinted.

    **Returns:** (τ_R, τ_G, τ_B) / luminance, shape `(3,)`.
    """
    m = kasten_young_air_mass(elevation_rad)
    lam = jnp.asarray(_CHANNEL_WAVELENGTHS_UM)
    beta = jnp.maximum(0.04608 * turbidity - 0.04586, 0.0)
    depth = 0.008735 * lam**-4.08 + beta * lam**-1.3
    tau = jnp.exp(-m * depth)
    return tau / (tau @ jnp.asarray(LUMA))


def analytic_sun(
    sun_direction: Float[Array, "3"],
    turbidity: Float[ArrayLike, ""],
    *,
    transmittance: Float[ArrayLike, ""] = 1.0,
    checked: bool = True,
) -> AnalyticSun:
    """The clear-sky sun in direction s: E_sun = B_n(e, T) · tint(e, T) · t, W/m² per channel.

    B_n is `beam_normal_irradiance`, tint is `sun_spectral_tint` (Rec.709 luminance 1, so the
    luminance of E_sun equals the broadband B_n), e = asin(s_z) is the solar elevation, and t an
    extra transmittance (clouds). A sun below the horizon has zero irradiance.

    **Arguments:**

    - `sun_direction`: direction to the sun, shape `(3,)`, ENU (normalised here).
    - `turbidity`: Preetham / Linke turbidity T in [1.7, 10].
    - `transmittance`: extra direct-beam transmittance in [0, 1] (keyword-only).
    - `checked`: check a traced T at run time (`check_turbidity`); False for a T checked
      already.

    **Returns:** an `AnalyticSun` with angular diameter 0.53°.
    """
    if sun_direction.shape != (3,):
        raise ValueError(f"`sun_direction` must have shape (3,), got {tuple(sun_direction.shape)}")
    t = check_turbidity(turbidity, checked=checked)
    s = sun_unit_vector(sun_direction)
    e = jnp.arcsin(jnp.clip(s[2], -1.0, 1.0))
    irradiance = beam_normal_irradiance(e, t) * sun_spectral_tint(e, t) * transmittance
    return AnalyticSun(direction=s, irradiance=irradiance)


# Gauss–Legendre nodes on [−1, 1] for the disk-profile taper integral (smooth integrand).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


def _disk_profile(psi: Array, radius: float, half_width: float) -> Array:
    """1 inside ψ <= r − h, raised-cosine taper to 0 at ψ = r + h."""
    s = jnp.clip((psi - (radius - half_width)) / (2.0 * half_width), 0.0, 1.0)
    return 0.5 * (1.0 + jnp.cos(jnp.pi * s))


def sun_disk_radiance(
    directions: Float[Array, "*b 3"],
    sun: AnalyticSun,
    *,
    solid_angles: Float[Array, "*b"] | None = None,
    min_radius_rad: float = 0.0,
) -> Float[Array, "*b 3"]:
    """Radiance of the sun's disk seen along `directions`: L(ω) = E_sun p(ψ) / N.

    ψ is the angle from the sun's centre; p is 1 out to r − h and falls with a raised cosine to 0
    at r + h, where r = max(angular radius, `min_radius_rad`) and h = max(0.1 r₀, `min_radius_rad`)
    (r₀ the true radius; with a blur radius >= r₀ the profile is a raised cosine of radius 2r with
    its single maximum at the sun). N normalises the integral:

    - without `solid_angles`, N = ∫ p dω = 2π [(1 − cos(r − h)) + ∫ p sin ψ dψ] (exact; use it for
      point evaluation on fine grids);
    - with `solid_angles` (the quadrature weights ΔΩ of `directions`, e.g. equirect pixel solid
      angles), N = Σ p ΔΩ so that Σ L ΔΩ = E_sun exactly on that grid (rasterisation without
      losing or gaining energy). Set `min_radius_rad` to about one pixel so the disk is resolved.

    **Arguments:**

    - `directions`: unit directions, shape `(*b, 3)`, ENU frame.
    - `sun`: the `AnalyticSun`.
    - `solid_angles`: optional weights, shape `(*b)`, steradians (keyword-only).
    - `min_radius_rad`: blur radius, radians (keyword-only, static).

    **Returns:** radiance, shape `(*b, 3)`, W·sr⁻¹·m⁻² per channel.
    """
    check_directions("directions", directions)
    if min_radius_rad < 0:
        raise ValueError(f"`min_radius_rad` must be >= 0, got {min_radius_rad}")
    r0 = float(np.deg2rad(0.5 * sun.angular_diameter_deg))
    radius = max(r0, float(min_radius_rad))
    half_width = min(max(0.1 * r0, float(min_radius_rad)), radius)
    psi = angle_between(directions, jnp.broadcast_to(sun.direction, directions.shape))
    p = _disk_profile(psi, radius, half_width)
    if solid_angles is None:
        lo, hi = radius - half_width, radius + half_width
        nodes = 0.5 * (hi - lo) * _GL_X + 0.5 * (hi + lo)
        taper = np.sum(_GL_W * 0.5 * (hi - lo) * np.sin(nodes) * _np_profile(nodes, lo, hi))
        norm = 2.0 * np.pi * ((1.0 - np.cos(lo)) + taper)
    else:
        if solid_angles.shape != directions.shape[:-1]:
            raise ValueError(
                f"`solid_angles` must have shape {tuple(directions.shape[:-1])} to match "
                f"`directions`, got {tuple(solid_angles.shape)}"
            )
        total = jnp.sum(p * solid_angles)
        # Only a grid that misses the whole disk has total = 0; paint nothing then.
        norm = jnp.where(total > 0, total, 1.0)
    return (p / norm)[..., None] * sun.irradiance.reshape((1,) * p.ndim + (3,))


def _np_profile(psi: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """`_disk_profile` in numpy for the static normalisation integral."""
    s = np.clip((psi - lo) / (hi - lo), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * s))
