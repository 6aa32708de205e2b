"""The Preetham–Shirley–Smits (1999) clear-sky model: Perez luminance and chromaticity
distributions, zenith values, and the xyY → XYZ → linear Rec.709 conversion.

A. J. Preetham, P. Shirley, B. Smits, "A practical analytic model for daylight", SIGGRAPH 1999,
Appendix A.2. All angles are radians inside; directions are unit vectors in the ENU frame.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ...sphere import angle_between, check_directions, safe_norm, safe_normalize
from ..images import LUMA

#: Divisor (lm/W) that turns Preetham's luminance (cd/m²) into the broadband radiance stored by
#: probeopt (W·sr⁻¹·m⁻²). Measured clear-sky diffuse efficacies are 115–135 lm/W (Littlefair 1985,
#: Lighting Res. Technol. 17(4) 162–182), but Preetham's absolute luminance is high against
#: measurements (Zotti, Wilkie & Purgathofer 2007, "A critical review of the Preetham skylight
#: model"): with 125 lm/W its diffuse horizontal irradiance is 2.4× the Ineichen–Perez clear-sky
#: value. 300 is calibrated so that the sky's diffuse horizontal irradiance matches Ineichen–Perez
#: (T_L = T, sea level) at T = 3 and 60° solar elevation; it stays within ~20 % of it for
#: T ∈ [2, 6] and elevations 30–80°. The sun-to-sky ratio is then that of the clear-sky models.
SKY_LUMINOUS_EFFICACY = 300.0

#: Valid turbidity range of the fit (Preetham et al. fit T ∈ [2, 10]; slightly below 2 still
#: gives positive luminance, far below does not).
TURBIDITY_RANGE = (1.7, 10.0)

# Perez coefficients (A, B, C, D, E) = slope · T + intercept, Preetham et al. Appendix A.2.
_PEREZ_Y = np.array(
    [[0.1787, -1.4630], [-0.3554, 0.4275], [-0.0227, 5.3251], [0.1206, -2.5771], [-0.0670, 0.3703]]
)
_PEREZ_X = np.array(
    [
        [-0.0193, -0.2592],
        [-0.0665, 0.0008],
        [-0.0004, 0.2125],
        [-0.0641, -0.8989],
        [-0.0033, 0.0452],
    ]
)
_PEREZ_YC = np.array(
    [
        [-0.0167, -0.2608],
        [-0.0950, 0.0092],
        [-0.0079, 0.2102],
        [-0.0441, -1.6537],
        [-0.0109, 0.0529],
    ]
)
# Zenith chromaticity: x_z = [T², T, 1] · M · [θs³, θs², θs, 1]ᵀ (Appendix A.2).
_ZENITH_X = np.array(
    [
        [0.00166, -0.00375, 0.00209, 0.0],
        [-0.02903, 0.06377, -0.03202, 0.00394],
        [0.11693, -0.21196, 0.06052, 0.25886],
    ]
)
_ZENITH_Y = np.array(
    [
        [0.00275, -0.00610, 0.00317, 0.0],
        [-0.04214, 0.08970, -0.04153, 0.00516],
        [0.15346, -0.26756, 0.06670, 0.26688],
    ]
)
# Linear Rec.709 (D65) → CIE XYZ (IEC 61966-2-1) with its middle row set to the project's
# luminance weights (docs/conventions.md; they differ from the sRGB row by < 1e-4), so that the
# inverse maps Y exactly onto 0.2126 R + 0.7152 G + 0.0722 B.
_REC709_TO_XYZ = np.array(
    [
        [0.4124564, 0.3575761, 0.1804375],
        LUMA,
        [0.0193339, 0.1191920, 0.9503041],
    ]
)
_XYZ_TO_REC709 = np.linalg.inv(_REC709_TO_XYZ)


def perez_coefficients(turbidity: Float[ArrayLike, ""]) -> Float[Array, "3 5"]:
    """Perez coefficients for luminance Y and chromaticities x, y at turbidity T.

    Row c of the first result is (A, B, C, D, E) for c ∈ (Y, x, y), each linear in T
    (Preetham et al. 1999, Appendix A.2).

    **Arguments:**

    - `turbidity`: atmospheric turbidity T (dimensionless), a scalar.

    **Returns:** the coefficients, shape `(3, 5)`, rows (Y, x, y).
    """
    t = jnp.asarray(turbidity, dtype=float)
    table = jnp.stack([jnp.asarray(_PEREZ_Y), jnp.asarray(_PEREZ_X), jnp.asarray(_PEREZ_YC)])
    return table[..., 0] * t + table[..., 1]


def perez(
    cos_theta: Float[Array, "*b"],
    gamma: Float[Array, "*b"],
    coefficients: Float[Array, "5"],
) -> Float[Array, "*b"]:
    """The Perez sky distribution F(θ, γ) = (1 + A e^{B / cos θ}) (1 + C e^{D γ} + E cos² γ).

    For cos θ → 0⁺ the term e^{B / cos θ} → 0 (B < 0 in the valid turbidity range), and it is
    defined as 0 for cos θ <= 0 with finite gradients (double-where).

    **Arguments:**

    - `cos_theta`: cosine of the view zenith angle θ, shape `(*b)`.
    - `gamma`: angle γ between view and sun, radians, shape `(*b)`.
    - `coefficients`: (A, B, C, D, E), shape `(5,)`.

    **Returns:** F, shape `(*b)` (dimensionless).
    """
    a, b, c, d, e = (coefficients[i] for i in range(5))
    up = cos_theta > 1e-6
    safe = jnp.where(up, cos_theta, 1.0)
    horizon_term = jnp.where(up, jnp.exp(b / safe), 0.0)
    cos_gamma = jnp.cos(gamma)
    return (1.0 + a * horizon_term) * (1.0 + c * jnp.exp(d * gamma) + e * cos_gamma**2)


def zenith_xyY(
    sun_zenith: Float[ArrayLike, ""], turbidity: Float[ArrayLike, ""]
) -> Float[Array, "3"]:
    """Zenith chromaticity and luminance (x_z, y_z, Y_z) of the clear sky.

    Y_z = (4.0453 T − 4.9710) tan χ − 0.2155 T + 2.4192 in kcd/m², χ = (4/9 − T/120)(π − 2θs);
    x_z, y_z = [T², T, 1] M [θs³, θs², θs, 1]ᵀ (Preetham et al. 1999, Appendix A.2).

    **Arguments:**

    - `sun_zenith`: solar zenith angle θs, radians, in [0, π/2].
    - `turbidity`: turbidity T, a scalar.

    **Returns:** `(x_z, y_z, Y_z)`, shape `(3,)`; Y_z in kcd/m².
    """
    ts = jnp.asarray(sun_zenith, dtype=float)
    t = jnp.asarray(turbidity, dtype=float)
    chi = (4.0 / 9.0 - t / 120.0) * (jnp.pi - 2.0 * ts)
    lum = (4.0453 * t - 4.9710) * jnp.tan(chi) - 0.2155 * t + 2.4192
    tvec = jnp.stack([t * t, t, jnp.ones_like(t)])
    svec = jnp.stack([ts**3, ts**2, ts, jnp.ones_like(ts)])
    xz = tvec @ jnp.asarray(_ZENITH_X) @ svec
    yz = tvec @ jnp.asarray(_ZENITH_Y) @ svec
    return jnp.stack([xz, yz, lum])


def xyY_to_rec709(xyY: Float[Array, "*b 3"]) -> Float[Array, "*b 3"]:
    """CIE xyY → XYZ → linear Rec.709 RGB: X = x Y / y, Z = (1 − x − y) Y / y, RGB = M XYZ.

    M is the inverse of the IEC 61966-2-1 Rec.709 → XYZ matrix (middle row set to the project's
    luminance weights), so the result's 0.2126 R + 0.7152 G + 0.0722 B equals Y.

    **Arguments:**

    - `xyY`: chromaticity (x, y) and luminance Y, shape `(*b, 3)`.

    **Returns:** linear RGB in the units of Y, shape `(*b, 3)`.
    """
    x, y, lum = xyY[..., 0], xyY[..., 1], xyY[..., 2]
    xyz = jnp.stack([x * lum / y, lum, (1.0 - x - y) * lum / y], axis=-1)
    return xyz @ jnp.asarray(_XYZ_TO_REC709).T


def sun_unit_vector(sun_direction: Float[Array, "3"]) -> Float[Array, "3"]:
    """s / |s|, and the zenith (0, 0, 1) for s = 0, with a zero gradient there.

    A sun direction of zero length has no direction; the sky, sun and outdoor models read it as
    the sun overhead (`probeopt.sphere.safe_normalize` alone would give the zero vector).

    **Arguments:**

    - `sun_direction`: direction to the sun, shape `(3,)`, ENU, any length.

    **Returns:** the unit direction, shape `(3,)`, ENU.
    """
    zenith = jnp.zeros_like(sun_direction).at[..., 2].set(1.0)
    return jnp.where(safe_norm(sun_direction)[..., None] > 0, safe_normalize(sun_direction), zenith)


def check_turbidity(turbidity: ArrayLike, *, checked: bool = True) -> Array:
    """Turbidity as a float array, with an eqx.error_if outside `TURBIDITY_RANGE` (unless not
    `checked`: see `outdoor_environment`)."""
    t = jnp.asarray(turbidity, dtype=float)
    if t.ndim != 0:
        raise ValueError(f"`turbidity` must be a scalar, got shape {tuple(t.shape)}")
    if not checked:
        return t
    lo, hi = TURBIDITY_RANGE
    return eqx.error_if(t, (t < lo) | (t > hi), f"`turbidity` must lie in [{lo}, {hi}]")


def preetham_sky(
    directions: Float[Array, "*b 3"],
    sun_direction: Float[Array, "3"],
    turbidity: Float[ArrayLike, ""],
    *,
    checked: bool = True,
) -> Float[Array, "*b 3"]:
    """Clear-sky radiance of the Preetham model in linear Rec.709, W·sr⁻¹·m⁻² per channel.

    For a view direction ω at zenith angle θ and angle γ from the sun (zenith angle θs),
    each of Y, x, y is v(ω) = v_z F_v(θ, γ) / F_v(0, θs) with the Perez function F_v, then
    (x, y, Y) → linear Rec.709, and the luminance (kcd/m² · 1000) is divided by
    `SKY_LUMINOUS_EFFICACY` K = 300 lm/W (a calibrated scale, see its comment) so that the stored
    values are broadband radiance whose Rec.709 luminance 0.2126 R + 0.7152 G + 0.0722 B is
    L_v / K.

    Directions at or below the horizon (z <= 0) get 0 (the ground model covers them). The fit is
    for θs <= 90°: a sun below the horizon is evaluated at θs = 90° and the sky fades linearly to
    zero between sun elevations 0° and −6° (civil twilight; a visual fade, not a twilight model).

    **Arguments:**

    - `directions`: unit view directions, shape `(*b, 3)`, ENU frame.
    - `sun_direction`: direction to the sun, shape `(3,)`, ENU (normalised here).
    - `turbidity`: T in [1.7, 10] (2 = very clear, 3 = clear, 6+ = hazy).
    - `checked`: check a traced T at run time (`check_turbidity`); False for a T checked
      already (`OutdoorEnvironment`).

    **Returns:** radiance, shape `(*b, 3)`, W·sr⁻¹·m⁻² per channel.
    """
    check_directions("directions", directions)
    if sun_direction.shape != (3,):
        raise ValueError(f"`sun_direction` must have shape (3,), got {tuple(sun_direction.shape)}")
    t = check_turbidity(turbidity, checked=checked)
    sun = sun_unit_vector(sun_direction)
    sun_el = jnp.arcsin(jnp.clip(sun[2], -1.0, 1.0))
    theta_s = jnp.clip(0.5 * jnp.pi - sun_el, 0.0, 0.5 * jnp.pi)
    coeffs = perez_coefficients(t)
    zenith = zenith_xyY(theta_s, t)
    cos_theta = directions[..., 2]
    gamma = angle_between(directions, jnp.broadcast_to(sun, directions.shape))
    # (x, y, Y) use Perez rows (x, y, Y) = (1, 2, 0); F(0, θs) is the zenith normalisation.
    values = [
        zenith[i] * perez(cos_theta, gamma, coeffs[c]) / perez(jnp.ones(()), theta_s, coeffs[c])
        for i, c in ((0, 1), (1, 2), (2, 0))
    ]
    xyY = jnp.stack(values, axis=-1)
    # Out-of-gamut (saturated twilight) colours would give small negative channels: clamp.
    rgb = jnp.maximum(xyY_to_rec709(xyY), 0.0) * (1000.0 / SKY_LUMINOUS_EFFICACY)
    twilight = jnp.clip(1.0 + sun_el / jnp.deg2rad(6.0), 0.0, 1.0)
    above = (cos_theta > 0)[..., None]
    return jnp.where(above, rgb * twilight, 0.0)
