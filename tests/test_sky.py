"""Tests of the outdoor lighting models: Preetham sky, analytic sun, ground, clouds."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pvlib
import pytest
from helpers import check_grad_fd

from probeopt.lighting.outdoor import (
    SKY_LUMINOUS_EFFICACY,
    AnalyticSun,
    OutdoorEnvironment,
    analytic_sun,
    beam_normal_irradiance,
    horizontal_irradiance,
    kasten_young_air_mass,
    outdoor_environment,
    preetham_sky,
    random_clouds,
    random_outdoor_environment,
    sun_disk_radiance,
    upper_hemisphere_grid,
)
from probeopt.lighting.outdoor._sky import perez, perez_coefficients, zenith_xyY
from probeopt.sphere import azel_to_direction, equirect_grid

LUMA = np.array([0.2126, 0.7152, 0.0722])

TOL_SKY = {
    # Closed forms evaluated twice in float64 (library vs. the test's numpy): rounding only.
    "closed_form": 1e-12,
    # The equirect rasteriser normalises the disk by the same pixel sum it is integrated with;
    # the float32 image storage leaves ~1e-7 relative; the issue asks 1e-3.
    "sun_disk_integral": 1e-3,
    # The analytic disk normalisation against a piecewise 96 × 256 local polar Gauss rule.
    "sun_disk_analytic": 1e-6,
    # ESRA vs. Ineichen–Perez DNI (different empirical fits of the same clear sky): they agree to
    # within 10 % for T in [2, 6] and elevations >= 30° (Ineichen 2006, Solar Energy 80 468).
    "dni_vs_ineichen": 0.10,
    # Global horizontal vs. Ineichen–Perez GHI at 30–80° elevation: sky scale calibrated at T = 3,
    # 60°; 12 % covers T = 2 (ESRA's beam is 8 % above Ineichen's there).
    "ghi_vs_ineichen": 0.12,
    # Ground from a 256-row equirect integration vs. the 32 × 64 Gauss grid of the builder.
    "ground_consistency": 2e-3,
    # Overcast GHI vs. Kasten–Czeplak's 0.25 G_clear: the overcast dome is integrated on the
    # builder's grid; the CIE distribution is a polynomial in cos θ, so only rounding remains.
    "overcast_ghi": 1e-6,
}


def sun_at(az_deg, el_deg):
    return azel_to_direction(jnp.deg2rad(az_deg), jnp.deg2rad(el_deg))


def hemisphere(n=64):
    return upper_hemisphere_grid(n, 2 * n)


# -- Preetham --------------------------------------------------------------------------------


def test_zenith_luminance_and_chromaticity_formulas():
    # Preetham et al. 1999 Appendix A.2, written out independently here.
    for t, ts in [(2.0, 0.3), (3.0, np.pi / 6), (6.0, 1.2), (10.0, 1.5)]:
        chi = (4 / 9 - t / 120) * (np.pi - 2 * ts)
        lum = (4.0453 * t - 4.9710) * np.tan(chi) - 0.2155 * t + 2.4192
        tv, sv = np.array([t * t, t, 1.0]), np.array([ts**3, ts**2, ts, 1.0])
        mx = np.array(
            [[0.00166, -0.00375, 0.00209, 0], [-0.02903, 0.06377, -0.03202, 0.00394],
             [0.11693, -0.21196, 0.06052, 0.25886]]
        )  # fmt: skip
        my = np.array(
            [[0.00275, -0.00610, 0.00317, 0], [-0.04214, 0.08970, -0.04153, 0.00516],
             [0.15346, -0.26756, 0.06670, 0.26688]]
        )  # fmt: skip
        expected = [tv @ mx @ sv, tv @ my @ sv, lum]
        np.testing.assert_allclose(zenith_xyY(ts, t), expected, rtol=TOL_SKY["closed_form"])
    # A value worked by hand: T = 3, θs = 30° gives Y_z = 10.413 kcd/m².
    assert abs(float(zenith_xyY(np.pi / 6, 3.0)[2]) - 10.413) < 1e-3
    # Sun overhead, T = 2: x_z = 0.25886 + 2 · 0.00394, y_z = 0.26688 + 2 · 0.00516.
    np.testing.assert_allclose(zenith_xyY(0.0, 2.0)[:2], [0.26674, 0.27720], atol=1e-12)


def test_perez_coefficients_and_normalisation():
    c = perez_coefficients(2.0)
    # Row Y at T = 2: A = 0.1787·2 − 1.4630 etc. (Appendix A.2).
    np.testing.assert_allclose(
        c[0], [-1.1056, -0.2833, 5.2797, -2.3359, 0.2363], atol=TOL_SKY["closed_form"]
    )
    # F(θ=0, γ=θs) is the normaliser: the zenith pixel's luminance is exactly Y_z.
    for el in [10.0, 45.0, 80.0]:
        sun = sun_at(30.0, el)
        zenith = preetham_sky(jnp.array([0.0, 0.0, 1.0]), sun, 3.0)
        expected = zenith_xyY(np.deg2rad(90 - el), 3.0)[2] * 1000 / SKY_LUMINOUS_EFFICACY
        np.testing.assert_allclose(zenith @ LUMA, expected, rtol=1e-9)
    # F at the horizon has no gradation term: F(π/2, γ) = 1 + C e^{Dγ} + E cos² γ.
    _, _, cc, d, e = np.asarray(c[0])
    expected = 1 + cc * np.exp(d * 0.4) + e * np.cos(0.4) ** 2
    np.testing.assert_allclose(perez(jnp.zeros(()), jnp.asarray(0.4), c[0]), expected, rtol=1e-12)


def test_symmetric_about_sun_vertical_plane():
    sun = sun_at(40.0, 35.0)
    grid = hemisphere(24)
    d = grid.directions
    # Mirror across the vertical plane through the sun: reflect the horizontal part.
    h = jnp.array([sun[0], sun[1], 0.0]) / jnp.linalg.norm(sun[:2])
    horiz = d.at[:, 2].set(0.0)
    mirrored = 2 * (horiz @ h)[:, None] * h[None] - horiz + d[:, 2:3] * jnp.array([[0.0, 0.0, 1.0]])
    np.testing.assert_allclose(preetham_sky(d, sun, 3.0), preetham_sky(mirrored, sun, 3.0),
                               rtol=1e-9, atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("el", [20.0, 45.0, 70.0])
def test_brightest_sky_direction_is_near_the_sun(el):
    sun = sun_at(-120.0, el)
    grid = hemisphere(96)
    lum = preetham_sky(grid.directions, sun, 2.5) @ LUMA
    best = grid.directions[jnp.argmax(lum)]
    angle = np.rad2deg(np.arccos(np.clip(float(best @ sun), -1, 1)))
    # The peak of e^{Dγ} sits at γ = 0; the horizon brightening can pull it a few degrees down.
    assert angle < 6.0, angle
    # And the darkest sky (~90° from the sun) is much darker than the circumsolar sky.
    darkest = grid.directions[jnp.argmin(lum)]
    assert float(lum.min()) < 0.3 * float(lum.max())
    assert 50.0 < np.rad2deg(np.arccos(float(darkest @ sun))) < 130.0


def test_clear_sky_is_blue_and_below_horizon_is_zero():
    sun = sun_at(180.0, 50.0)
    zen = preetham_sky(jnp.array([0.0, 0.0, 1.0]), sun, 2.5)
    assert zen[2] > 1.3 * zen[0]
    below = preetham_sky(jnp.array([[0.6, 0.0, -0.8], [1.0, 0.0, 0.0]]), sun, 2.5)
    assert jnp.all(below == 0)
    # Sun 7° below the horizon: night (the twilight fade ends at −6°).
    assert jnp.all(preetham_sky(jnp.array([0.0, 0.0, 1.0]), sun_at(0.0, -7.0), 2.5) == 0)


def test_preetham_gradients_are_finite_and_match_fd(getkey):
    sun = sun_at(10.0, 40.0)
    # Degenerate points: looking exactly at the sun (γ = 0), the zenith, the horizon.
    d = jnp.stack([sun, jnp.array([0.0, 0.0, 1.0]), jnp.array([1.0, 0.0, 0.0])])
    g = jax.jit(jax.grad(lambda s: jnp.sum(preetham_sky(d, s, 3.0))))(sun)
    assert jnp.all(jnp.isfinite(g))
    gd = jax.jit(jax.grad(lambda x: jnp.sum(preetham_sky(x, sun, 3.0))))(d)
    assert jnp.all(jnp.isfinite(gd))
    probe = sun_at(100.0, 25.0)
    check_grad_fd(jax.jit(lambda s: preetham_sky(probe, s, 3.0)), sun, getkey())
    check_grad_fd(jax.jit(lambda t: preetham_sky(probe, sun, t)), jnp.asarray(3.0), getkey())


@pytest.mark.slow
def test_jit_matches_eager_and_vmap():
    sun = sun_at(10.0, 40.0)
    d = hemisphere(8).directions
    eager = preetham_sky(d, sun, 3.0)
    np.testing.assert_allclose(eqx.filter_jit(preetham_sky)(d, sun, 3.0), eager, rtol=1e-12)
    suns = jnp.stack([sun, sun_at(200.0, 10.0)])
    batched = jax.vmap(lambda s: preetham_sky(d, s, 3.0))(suns)
    np.testing.assert_allclose(batched[0], eager, rtol=1e-12)


@pytest.mark.slow
def test_zero_sun_direction_is_the_zenith():
    """A sun direction of zero length is the sun overhead, in the sky, the sun and the outdoor
    model alike (explicitly: `probeopt.sphere.safe_normalize` gives 0 there), with a zero
    gradient rather than NaN."""
    up, zero = jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3)
    d = jnp.asarray(equirect_grid(8).directions)
    np.testing.assert_array_equal(preetham_sky(d, zero, 3.0), preetham_sky(d, up, 3.0))
    np.testing.assert_array_equal(analytic_sun(zero, 3.0).direction, up)
    np.testing.assert_array_equal(
        analytic_sun(zero, 3.0).irradiance, analytic_sun(up, 3.0).irradiance
    )
    np.testing.assert_array_equal(outdoor_environment(zero).sun_direction, up)
    grad = jax.grad(lambda s: jnp.sum(preetham_sky(d, s, 3.0)))(zero)
    np.testing.assert_array_equal(grad, np.zeros(3))
    grad = jax.grad(lambda s: jnp.sum(analytic_sun(s, 3.0).irradiance))(zero)
    np.testing.assert_array_equal(grad, np.zeros(3))


def test_shape_errors():
    # Under the test suite's jaxtyping hook the annotation check (a TypeError) fires first;
    # without it the library's own ValueError does.
    with pytest.raises((ValueError, TypeError), match="directions"):
        preetham_sky(jnp.zeros((4, 2)), sun_at(0.0, 30.0), 3.0)
    with pytest.raises((ValueError, TypeError), match="sun_direction"):
        preetham_sky(jnp.zeros((4, 3)), jnp.zeros(2), 3.0)
    with pytest.raises(ValueError, match="needs a `key`"):
        outdoor_environment(sun_at(0.0, 30.0), cloud_cover=0.5)


# -- Sun -------------------------------------------------------------------------------------


def test_air_mass_matches_pvlib():
    el = np.array([0.0, 1.0, 5.0, 20.0, 45.0, 89.0, 90.0])
    ours = kasten_young_air_mass(jnp.deg2rad(el))
    ref = pvlib.atmosphere.get_relative_airmass(90.0 - el, model="kastenyoung1989")
    np.testing.assert_allclose(ours, ref, rtol=TOL_SKY["closed_form"])


def test_beam_matches_ineichen_and_closed_form():
    # Sun overhead: m = 1 and B_n = I0 exp(−0.8662 T δR(1)) with δR(1) = 1 / 8.26687.
    m1 = float(kasten_young_air_mass(np.pi / 2))
    poly = 6.6296 + 1.7513 * m1 - 0.1202 * m1**2 + 0.0065 * m1**3 - 0.00013 * m1**4
    np.testing.assert_allclose(
        beam_normal_irradiance(np.pi / 2, 3.0), 1361 * np.exp(-0.8662 * 3 * m1 / poly), rtol=1e-12
    )
    for t in [2.0, 3.0, 4.0, 6.0]:
        for el in [30.0, 60.0, 80.0]:
            am = pvlib.atmosphere.get_relative_airmass(90 - el, model="kastenyoung1989")
            ref = pvlib.clearsky.ineichen(90 - el, am, t, altitude=0, dni_extra=1361.0)
            ours = float(beam_normal_irradiance(np.deg2rad(el), t))
            assert abs(ours / ref["dni"] - 1) < TOL_SKY["dni_vs_ineichen"], (t, el, ours, ref)


def test_sun_below_horizon_is_dark_and_colour_reddens():
    assert jnp.all(analytic_sun(sun_at(0.0, -1.0), 3.0).irradiance == 0)
    high = analytic_sun(sun_at(0.0, 70.0), 3.0).irradiance
    low = analytic_sun(sun_at(0.0, 5.0), 3.0).irradiance
    # Luminance of E_sun is the broadband beam (the tint has luminance 1).
    np.testing.assert_allclose(high @ LUMA, beam_normal_irradiance(np.deg2rad(70.0), 3.0))
    assert low[2] / low[0] < high[2] / high[0] < 1.0


@pytest.mark.parametrize("t", [2.5, 3.0])
def test_global_horizontal_irradiance_at_60_degrees(t):
    """Clear-sky GHI (sun + sky on the horizontal) at 60° elevation: Ineichen–Perez (pvlib) gives
    895 W/m² at T_L = 3 and 915 W/m² at 2.5, and 783–936 W/m² over T_L ∈ [2, 6] (sea level); the
    brief's plausible range 700–1000 W/m² encloses that (docs/lighting.md)."""
    # Turbidity as an array: one compilation of the builder for all calls.
    env = outdoor_environment(sun_at(135.0, 60.0), turbidity=jnp.asarray(t))
    ghi = float(env.e_horizontal @ LUMA)
    assert 700.0 < ghi < 1000.0, ghi
    for el in [30.0, 60.0, 80.0]:
        env = outdoor_environment(sun_at(135.0, el), turbidity=jnp.asarray(t))
        am = pvlib.atmosphere.get_relative_airmass(90 - el, model="kastenyoung1989")
        ref = pvlib.clearsky.ineichen(90 - el, am, t, altitude=0, dni_extra=1361.0)["ghi"]
        assert abs(float(env.e_horizontal @ LUMA) / ref - 1) < TOL_SKY["ghi_vs_ineichen"]


def test_sun_disk_analytic_normalisation(getkey):
    sun = analytic_sun(sun_at(70.0, 40.0), 3.0)
    # A local polar Gauss rule around the sun, split where the profile's taper starts and ends
    # (ψ = 0.9 r, 1.1 r) so each piece is smooth; φ uniform.
    x, w = np.polynomial.legendre.leggauss(32)
    r = np.deg2rad(0.265)
    psi, w_psi = [], []
    for lo, hi in [(0.0, 0.9 * r), (0.9 * r, 1.1 * r), (1.1 * r, 2 * r)]:
        nodes = lo + 0.5 * (hi - lo) * (x + 1)
        psi.append(nodes)
        w_psi.append(0.5 * (hi - lo) * w * np.sin(nodes))
    psi, w_psi = np.concatenate(psi), np.concatenate(w_psi)
    phi = 2 * np.pi * (np.arange(256) + 0.5) / 256
    s = np.asarray(sun.direction)
    e1 = np.cross(s, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(s, e1)
    pp, ff = np.meshgrid(psi, phi, indexing="ij")
    d = (np.cos(pp)[..., None] * s + np.sin(pp)[..., None] *
         (np.cos(ff)[..., None] * e1 + np.sin(ff)[..., None] * e2))  # fmt: skip
    weights = w_psi[:, None] * (2 * np.pi / 256)
    total = np.einsum("ij,ijc->c", weights, sun_disk_radiance(jnp.asarray(d), sun))
    np.testing.assert_allclose(total, sun.irradiance, rtol=TOL_SKY["sun_disk_analytic"])
    # Mean disk radiance ~ E / Ω: the sun is ~ 1e7 W sr⁻¹ m⁻² per channel.
    centre = sun_disk_radiance(sun.direction, sun)
    assert 0.9 < float(centre[1] * sun.solid_angle / sun.irradiance[1]) < 1.2


@pytest.mark.parametrize("az, el", [(0.0, 60.0), (97.0, 23.0), (-143.0, 5.0), (10.0, 85.0)])
def test_envmap_sun_integral_and_brightest_pixel(az, el):
    height = 64
    env = outdoor_environment(sun_at(az, el), turbidity=jnp.asarray(3.0))
    with_sun = env.to_envmap(height).radiance.astype(jnp.float64)
    without = env.to_envmap(height, include_sun_disk=False).radiance.astype(jnp.float64)
    grid = equirect_grid(height)
    omega = grid.weights.reshape(height, 2 * height)
    disk = jnp.einsum("hw,hwc->c", omega, with_sun - without)
    np.testing.assert_allclose(disk, env.sun.irradiance, rtol=TOL_SKY["sun_disk_integral"])
    # Brightest pixel: within one pixel of the sun's (row, col) in the project's layout
    # (row 0 at the zenith, centre column North, East to the right).
    r, c = np.unravel_index(int(jnp.argmax(with_sun @ LUMA)), (height, 2 * height))
    row = height * (0.5 - el / 180.0)
    col = 2 * height * (0.5 + az / 360.0)
    assert abs(r + 0.5 - row) <= 1.0
    dc = (c + 0.5 - col + height) % (2 * height) - height
    # Columns compress towards the pole: one pixel of arc is 1 / cos(el) columns.
    assert abs(dc) <= max(1.0, 1.0 / np.cos(np.deg2rad(el))) + 1e-9


def test_analytic_sun_module_checks():
    with pytest.raises((ValueError, TypeError), match="irradiance"):
        AnalyticSun(jnp.array([0.0, 0.0, 1.0]), jnp.ones(2))
    sun = AnalyticSun(jnp.array([0.0, 0.6, 0.8]), jnp.ones(3))
    np.testing.assert_allclose(sun.horizontal_irradiance(), 0.8)
    np.testing.assert_allclose(sun.solid_angle, 2 * np.pi * (1 - np.cos(np.deg2rad(0.265))))


# -- Ground and environment ------------------------------------------------------------------


def test_ground_is_consistently_lit():
    env = outdoor_environment(
        sun_at(200.0, 35.0), turbidity=jnp.asarray(4.0), ground_albedo=jnp.array([0.1, 0.2, 0.3])
    )
    grid = equirect_grid(256)
    sky = eqx.filter_jit(env.sky_radiance)(grid.directions)
    e_sky = grid.integrate(sky * jnp.maximum(grid.directions[:, 2:3], 0.0))
    e_h = e_sky + env.sun.irradiance * env.sun.direction[2]
    np.testing.assert_allclose(env.e_horizontal, e_h, rtol=TOL_SKY["ground_consistency"])
    down = jnp.array([[0.0, 0.0, -1.0], [0.7, 0.1, -0.1]])
    expected = jnp.array([0.1, 0.2, 0.3]) * env.e_horizontal / jnp.pi
    np.testing.assert_allclose(env.radiance(down), jnp.stack([expected, expected]), rtol=1e-12)


def test_quadrature_converges():
    env = outdoor_environment(
        sun_at(200.0, 35.0), cloud_cover=jnp.asarray(0.4), key=jax.random.key(1)
    )

    @eqx.filter_jit
    def e_sky(n):
        grid = upper_hemisphere_grid(n, 2 * n)
        return horizontal_irradiance(env.sky_radiance(grid.directions), grid)

    fine = e_sky(128)
    err = [float(jnp.max(jnp.abs(e_sky(n) / fine - 1))) for n in (8, 32)]
    # The builder's default (32 × 64) resolves the cloud field to < 1 %.
    assert err[1] < 0.25 * err[0]
    assert err[1] < 0.01, err
    np.testing.assert_allclose(
        env.e_horizontal - env.sun.horizontal_irradiance(), e_sky(32), rtol=1e-12
    )


# -- Clouds ----------------------------------------------------------------------------------


def test_clouds_deterministic_per_key_and_cover_fraction():
    d = hemisphere(32).directions
    a = random_clouds(jax.random.key(3), 0.5).density(d)
    b = random_clouds(jax.random.key(3), 0.5).density(d)
    c = random_clouds(jax.random.key(4), 0.5).density(d)
    np.testing.assert_array_equal(a, b)
    assert float(jnp.mean(jnp.abs(a - c))) > 0.1
    for cover in [0.2, 0.5, 0.8]:
        means = [
            float(jnp.mean(random_clouds(jax.random.key(k), cover).density(d))) for k in range(8)
        ]
        # Fraction of the dome (not the cloud plane), averaged over 8 fields.
        assert abs(np.mean(means) - cover) < 0.12, (cover, means)
    assert jnp.all(random_clouds(jax.random.key(3), 0.0).density(d) == 0)
    assert jnp.all(random_clouds(jax.random.key(3), 1.0).density(d) == 1)


def test_cloudy_environment_energy():
    sun = sun_at(150.0, 50.0)
    clear = outdoor_environment(sun)
    zero = outdoor_environment(sun, cloud_cover=jnp.asarray(0.0), key=jax.random.key(5))
    np.testing.assert_allclose(zero.e_horizontal, clear.e_horizontal, rtol=1e-12)
    overcast = outdoor_environment(sun, cloud_cover=jnp.asarray(1.0), key=jax.random.key(5))
    assert jnp.all(overcast.sun.irradiance == 0)
    np.testing.assert_allclose(
        overcast.e_horizontal @ LUMA, 0.25 * (clear.e_horizontal @ LUMA),
        rtol=TOL_SKY["overcast_ghi"],
    )  # fmt: skip
    # Overcast: grey and following the CIE (1 + 2 cos θ) / 3 law.
    z = overcast.radiance(jnp.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1e-9]]))
    np.testing.assert_allclose(z[1] / z[0], 1 / 3, rtol=1e-6)
    np.testing.assert_allclose(z[0], z[0, 0], rtol=1e-12)
    # Partial cover: sun either passes or is blocked, depending on the cloud along its line.
    outs = [
        outdoor_environment(sun, cloud_cover=jnp.asarray(0.5), key=jax.random.key(k))
        for k in range(6)
    ]
    dens = [float(o.clouds.density(sun)) for o in outs]
    for o, c in zip(outs, dens, strict=True):
        np.testing.assert_allclose(o.sun.irradiance, (1 - c) * clear.sun.irradiance, rtol=1e-12)
        assert 0.2 < float(o.e_horizontal @ LUMA) / float(clear.e_horizontal @ LUMA) < 1.4


def test_random_outdoor_environment_vmaps_and_is_deterministic():
    keys = jax.random.split(jax.random.key(0), 3)
    batch = jax.vmap(random_outdoor_environment)(keys)
    assert isinstance(batch, OutdoorEnvironment)
    assert batch.e_horizontal.shape == (3, 3)
    one = random_outdoor_environment(keys[1])
    np.testing.assert_allclose(batch.e_horizontal[1], one.e_horizontal, rtol=1e-10)
    assert not np.allclose(batch.sun_direction[0], batch.sun_direction[2])
    assert jnp.all(batch.sun_direction[:, 2] > np.sin(np.deg2rad(5.0)) - 1e-12)
