"""Tests of probeopt.solar: the NREL SPA against the paper's worked example and pvlib, gradients,
sun paths, sunrise/transit/sunset, and input handling."""

import datetime as dt
import warnings
from fractions import Fraction

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pvlib
import pytest
from helpers import TOL as _SHARED_TOL
from helpers import check_grad_fd, count_traces

from probeopt import solar
from probeopt.solar._position import prepare_inputs
from probeopt.solar._spa import spa_intermediates

TOL = {
    # The bound for the worked example and for pvlib agreement (both float64 SPA).
    "spa_vs_reference_deg": 1e-6,
    # Azimuth near the zenith: a position difference d moves the azimuth by d / sin z. pvlib's
    # single-float Julian day rounds to 20 µs (up to 1e-7° of rotation), so the azimuth bound is
    # max(1e-6°, 2e-7° / sin z), checked for z > 1e-4°.
    "azimuth_position_deg": 2e-7,
    # Default ΔT: pvlib evaluates Espenak-Meeus at mid-month, we at the instant's decimal year;
    # |dΔT/dy| < 2.2 s/yr over 1800-2200 gives |ΔΔT| < 0.1 s, i.e. < 1.2e-6° of solar motion.
    "default_delta_t_deg": 5e-6,
    # Same polynomial, same arguments: only rounding differs.
    "delta_t_s": 1e-9,
    # SPA A.2 in both codes; the times differ by float rounding (pvlib's JD, ~40 µs).
    "sun_times_s": 0.01,
    # Daylight weights: crossings bisected to 2^-48 of a step, so only rounding is left.
    "daylight_hours_convergence": 1e-9,
    # USNO tables are rounded to the minute and use their own horizon model; pvlib's test of the
    # same values allows 150 s (assert_almost_equal(t / 1e3, ..., 1)).
    "usno_s": 150.0,
    "jit_vs_eager": _SHARED_TOL["jit_vs_eager"],
}

# Reda & Andreas (2004), Table A5.1 and the paper's worked example: value and the printed
# precision (half a unit of the last printed digit, plus our difference from rounding where the
# paper's own digits are inconsistent: its H = 11.105900 is 11.10590 to 5 places from its own
# ν - σ - α = 11.105902, and pvlib's test of the paper's H' uses 11.10627).
PAPER = {
    "JD": (2452930.312847, 5e-7),
    "JC": (0.0379277986858, 1.4e-11),  # printed from the JD rounded to 1e-6 day
    "JDE": (2452930.313623, 5e-7),
    "JCE": (0.037927819916852, 1.4e-11),  # likewise from the rounded JDE
    "JME": (0.003792781991685, 1.4e-12),
    "L": (24.0182616917, 5e-11),
    "B": (-0.0001011219, 5e-11),
    "R": (0.9965422974, 5e-11),
    "Theta": (204.0182616917, 5e-11),
    "beta": (0.0001011219, 5e-11),
    "X0": (17185.861179, 5e-7),
    "X1": (1722.893218, 5e-7),
    "X2": (18234.075703, 5e-7),
    "X3": (18420.071012, 5e-7),
    "X4": (51.686951, 5e-7),
    "delta_psi": (-0.00399840, 5e-9),
    "delta_epsilon": (0.00166657, 5e-9),
    "epsilon0": (84379.672625, 5e-7),
    "epsilon": (23.440465, 5e-7),
    "delta_tau": (-0.005711, 5e-7),
    "lambda_": (204.0085519281, 5e-11),
    "nu0": (318.515579, 1e-6),  # 7e-7 = 2e-9 day of JD rounding in the print
    "nu": (318.511910, 5e-7),
    "alpha": (202.22741, 5e-6),
    "delta": (-9.31434, 5e-6),
    "H": (11.10590, 5e-6),
    "xi": (0.002451, 5e-7),
    "delta_alpha": (-0.000369, 5e-7),
    "alpha_prime": (202.22704, 5e-6),
    "delta_prime": (-9.316179, 5e-7),
    "H_prime": (11.10627, 5e-6),
    "e0": (39.872046, 5e-7),
    "delta_e": (0.016332, 5e-7),
    "e": (39.888378, 5e-7),
    "theta": (50.111622, 5e-7),
    "Gamma": (14.340241, 5e-7),
    "Phi": (194.340241, 5e-7),
    "E": (14.64, 5e-3),
}
EXAMPLE = dict(latitude=39.742476, longitude=-105.1786)
EXAMPLE_KW = dict(elevation=1830.14, pressure=820.0, temperature=11.0, delta_t=67.0)


_SPA_JIT = jax.jit(spa_intermediates)


def _intermediates(time, latitude, longitude, **kw):
    kw = dict(dict(elevation=0.0, pressure=1013.25, temperature=12.0, delta_t=None, delta_ut1=0.0,
                   atmos_refract=0.5667), **kw)  # fmt: skip
    args = prepare_inputs(time, latitude, longitude, kw["elevation"], kw["pressure"],
                          kw["temperature"], kw["delta_t"], kw["delta_ut1"],
                          kw["atmos_refract"])  # fmt: skip
    return _SPA_JIT(*args)


# ---------------------------------------------------------------- the paper's worked example


@pytest.mark.parametrize(
    "time",
    [
        "2003-10-17T12:30:30-07:00",
        "2003-10-17T19:30:30Z",
        "2003-10-17 19:30:30.000+00:00",
        dt.datetime(2003, 10, 17, 12, 30, 30, tzinfo=dt.timezone(dt.timedelta(hours=-7))),
        np.datetime64("2003-10-17T19:30:30"),
        np.datetime64("2003-10-17T19:30:30.000000000", "ns"),
        solar.julian_day_from_unix(1066419030.0),
    ],
)
def test_worked_example(time):
    pos = solar.sun_position(time, **EXAMPLE, **EXAMPLE_KW)
    tol = TOL["spa_vs_reference_deg"]
    assert abs(float(pos.apparent_zenith) - 50.111622) < tol
    assert abs(float(pos.azimuth) - 194.340241) < tol
    assert abs(float(pos.zenith) - (90.0 - 39.872046)) < tol
    assert abs(float(pos.equation_of_time) - 14.64) < 5e-3
    az, el = np.radians(float(pos.azimuth)), np.radians(float(pos.apparent_elevation))
    expected = [np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)]
    np.testing.assert_allclose(np.asarray(pos.direction), expected, atol=1e-15)


def test_worked_example_intermediates():
    o = _intermediates("2003-10-17T19:30:30Z", **EXAMPLE, **EXAMPLE_KW)
    for name, (value, tol) in PAPER.items():
        got = float(o[name])
        assert abs(got - value) <= tol, f"{name}: {got!r} vs paper {value} (tol {tol})"


# ---------------------------------------------------------------- against pvlib


def _random_cases(n, seed):
    rng = np.random.default_rng(seed)
    lo = np.datetime64("1800-01-01", "s").astype(np.int64)
    hi = np.datetime64("2200-01-01", "s").astype(np.int64)
    ns = (rng.uniform(lo, hi, n) * 1e9).astype(np.int64)
    return dict(
        time=ns.astype("datetime64[ns]"),
        lat=rng.uniform(-90, 90, n),
        lon=rng.uniform(-180, 180, n),
        elev=rng.uniform(0, 5000, n),
        pres=rng.uniform(500, 1100, n),
        temp=rng.uniform(-40, 45, n),
        delta_t=rng.uniform(0, 200, n),
    )


def _pvlib(c, delta_t):
    return pvlib.solarposition.spa_python(
        pd.DatetimeIndex(c["time"], tz="UTC"), c["lat"], c["lon"], altitude=c["elev"],
        pressure=c["pres"] * 100.0, temperature=c["temp"], delta_t=delta_t, how="numpy",
    )  # fmt: skip


def _check_angles(pos, ref, tol_deg, pos_tol_deg):
    z_ref = ref["zenith"].to_numpy()
    for ours, theirs in [(pos.apparent_zenith, "apparent_zenith"), (pos.zenith, "zenith"),
                         (pos.apparent_elevation, "apparent_elevation")]:  # fmt: skip
        np.testing.assert_allclose(np.asarray(ours), ref[theirs].to_numpy(), rtol=0, atol=tol_deg)
    daz = np.abs((np.asarray(pos.azimuth) - ref["azimuth"].to_numpy() + 180.0) % 360.0 - 180.0)
    sin_z = np.sin(np.radians(z_ref))
    ok = (z_ref < 1e-4) | (daz <= np.maximum(tol_deg, pos_tol_deg / sin_z))
    assert ok.all(), f"azimuth off by {daz[~ok].max()} at zenith {z_ref[~ok][0]}"
    np.testing.assert_allclose(
        np.asarray(pos.equation_of_time),
        ref["equation_of_time"].to_numpy(),
        rtol=0,
        atol=4 * tol_deg,
    )
    assert np.all((np.asarray(pos.azimuth) >= 0.0) & (np.asarray(pos.azimuth) < 360.0))


def test_vs_pvlib_random_cases():
    c = _random_cases(10_000, seed=1)
    ref = _pvlib(c, c["delta_t"])
    pos = solar.sun_position(c["time"], c["lat"], c["lon"], elevation=c["elev"], pressure=c["pres"],
                             temperature=c["temp"], delta_t=c["delta_t"])  # fmt: skip
    _check_angles(pos, ref, TOL["spa_vs_reference_deg"], TOL["azimuth_position_deg"])


def test_default_delta_t_vs_pvlib():
    years = np.repeat(np.arange(-1999, 3001, 7), 12)
    months = np.tile(np.arange(1, 13), len(years) // 12)
    theirs = pvlib.spa.calculate_deltat(years, months)
    ours = solar.delta_t_espenak_meeus(years + (months - 0.5) / 12.0)
    np.testing.assert_allclose(np.asarray(ours), theirs, rtol=1e-12, atol=TOL["delta_t_s"])
    c = _random_cases(2000, seed=2)
    ref = _pvlib(c, None)
    pos = solar.sun_position(c["time"], c["lat"], c["lon"], elevation=c["elev"], pressure=c["pres"],
                             temperature=c["temp"])  # fmt: skip
    _check_angles(pos, ref, TOL["default_delta_t_deg"], TOL["default_delta_t_deg"])


# ---------------------------------------------------------------- gradients


@eqx.filter_jit
def _field_at(x, day, frac, field):
    """A `SolarPosition` field as a function of x = (seconds after (day, frac), lat, lon)."""
    t = solar.JulianDay(day, frac + x[0] / 86400.0)
    return getattr(solar.sun_position(t, x[1], x[2], delta_t=67.0), field)


def _zenith_fn(base, lat, lon, field="zenith"):
    """``field`` as a function of (seconds after ``base``, latitude, longitude); one compiled
    function serves every base instant and site."""
    return (lambda x: _field_at(x, base.day, base.frac, field)), jnp.array([0.0, lat, lon])


@pytest.mark.parametrize("field", ["zenith", "apparent_zenith", "azimuth"])
def test_gradient_vs_finite_differences(getkey, field):
    base = solar.to_julian_day("2021-03-04T15:16:17Z")
    for lat, lon in [(39.7, -105.2), (-33.9, 18.4), (64.1, -21.9)]:
        fn, x = _zenith_fn(base, lat, lon, field)
        check_grad_fd(fn, x, getkey(), h=1e-5, rtol=1e-6, atol=1e-9)


@pytest.mark.slow
def test_gradient_finite_at_refraction_switch():
    # Bisect the time at which the geometric elevation crosses -(0.26667 + 0.5667), the switch.
    base = solar.to_julian_day("2021-06-01T00:00:00Z")
    lat, lon = 45.0, 0.0
    e0 = lambda s: float(
        _intermediates(solar.JulianDay(base.day, base.frac + s / 86400.0), lat, lon, delta_t=67.0)[
            "e0"
        ]
    )
    lo, hi = 17 * 3600.0, 23 * 3600.0  # after sunset at Greenwich longitude
    target = -(0.26667 + 0.5667)
    assert e0(lo) > target > e0(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if e0(mid) > target else (lo, mid)
    for s in (lo, hi):
        fn, x = _zenith_fn(base, lat, lon, "apparent_zenith")
        g = jax.grad(fn)(x.at[0].set(s))
        assert np.all(np.isfinite(np.asarray(g))), g
    # The switch really is a discontinuity of the apparent elevation (refraction ~0.5° -> 0).
    fn, x = _zenith_fn(base, lat, lon, "apparent_zenith")
    assert float(fn(x.at[0].set(hi)) - fn(x.at[0].set(lo))) > 0.4


@jax.jit
@jax.jacfwd
def _jac_all_fields(x, day, frac):
    t = solar.JulianDay(day, frac + x[0] / 86400.0)
    pos = solar.sun_position(t, x[1], x[2], delta_t=67.0)
    return jnp.concatenate([jnp.stack([pos.zenith, pos.apparent_zenith, pos.azimuth,
                                       pos.elevation, pos.hour_angle]), pos.direction])  # fmt: skip


@pytest.mark.slow
def test_gradient_finite_with_sun_overhead():
    # Put the observer under the sun: lat = δ', lon such that H' = 0, iterated for parallax.
    t = solar.to_julian_day("2022-04-20T10:00:00Z")
    lat, lon = 0.0, 0.0
    for _ in range(6):
        o = _intermediates(t, lat, lon, delta_t=67.0)
        lat = float(o["delta_prime"])
        lon = lon - float(o["H_prime"])
    pos = solar.sun_position(t, lat, lon, delta_t=67.0)
    assert float(pos.zenith) < 1e-8
    jac = _jac_all_fields(jnp.array([0.0, lat, lon]), t.day, t.frac)
    assert np.all(np.isfinite(np.asarray(jac))), jac
    # Exactly at the degenerate points of the helpers, gradients are finite (double-where).
    g = jax.grad(lambda v: solar._angles.atan2d(v[0], v[1]) + solar._angles.safe_hypot(v[0], v[1]))(
        jnp.zeros(2)
    )
    assert np.all(np.isfinite(np.asarray(g)))
    # And at the pole, where u = atan(0.99664719 tan φ) would be singular.
    assert np.all(
        np.isfinite(np.asarray(_jac_all_fields(jnp.array([0.0, 90.0, 0.0]), t.day, t.frac)))
    )


# ---------------------------------------------------------------- sun paths


def test_sun_path_polar_day_and_night():
    day = solar.sun_path_day(78.0, 15.0, "2023-06-21", step_minutes=15.0)
    assert day.has_daylight
    assert abs(float(day.daylight_hours) - 24.0) < 1e-12
    assert abs(float(jnp.sum(day.weights)) - 24.0) < 1e-12
    assert day.directions.shape == (96, 3) and np.all(np.asarray(day.elevation_deg) > 0)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(day.directions), axis=1), 1.0, atol=1e-14)
    assert day.times.dtype == np.dtype("datetime64[ns]")
    night = solar.sun_path_day(78.0, 15.0, "2023-12-21")
    assert not night.has_daylight
    assert "no daylight" in night.message
    assert (
        night.directions.shape == (0, 3)
        and night.weights.shape == (0,)
        and night.times.shape == (0,)
    )
    assert float(night.daylight_hours) == 0.0
    for leaf in jax.tree.leaves(night):
        if isinstance(leaf, jax.Array):
            assert not np.any(np.isnan(np.asarray(leaf)))


def test_sun_path_weights_and_helpers():
    fine = solar.sun_path_day(40.0, -105.0, "2023-03-01", step_minutes=25.0)
    coarse = solar.sun_path_day(40.0, -105.0, "2023-03-01", step_minutes=20.0)
    assert (
        abs(float(fine.daylight_hours) - float(coarse.daylight_hours))
        < TOL["daylight_hours_convergence"]
    )
    assert 11.0 < float(fine.daylight_hours) < 11.9
    # Daylight (centre above the refracted horizon) is shorter than sunrise-to-sunset (-0.8333°).
    st = solar.sun_times("2023-03-01", 40.0, -105.0)
    span_h = float((st.sunset - st.sunrise) / np.timedelta64(1, "s")) / 3600.0
    assert 0.0 < span_h - float(fine.daylight_hours) < 0.1
    same = solar.sun_path_dates(40.0, -105.0, "2023-03-01", "2023-03-01", step_minutes=20.0)
    np.testing.assert_array_equal(np.asarray(same.weights), np.asarray(coarse.weights))
    np.testing.assert_array_equal(same.times, coarse.times)
    win = solar.sun_path_window(
        40.0, -105.0, ["2023-03-01", "2023-03-02"], 15.0, 20.0, step_minutes=30.0
    )
    assert abs(float(win.daylight_hours) - 10.0) < 1e-12  # the sun is up 15-20 UTC in Colorado
    inst = solar.sun_path(40.0, -105.0, "2023-03-01T08:00:00-07:00", "2023-03-01T10:00:00-07:00")
    assert abs(float(inst.daylight_hours) - 2.0) < 1e-12 and inst.times[0] == np.datetime64(
        "2023-03-01T15:05"
    )
    year = solar.sun_path_year(40.0, -105.0, 2023, step_minutes=180.0)
    assert 4400.0 < float(year.daylight_hours) < 4500.0  # half the year plus refraction
    with pytest.raises((ValueError, TypeError), match="latitude"):
        solar.sun_path_day(np.array([1.0, 2.0]), 0.0, "2023-01-01")
    with pytest.raises(ValueError, match="step_minutes"):
        solar.sun_path_day(1.0, 0.0, "2023-01-01", step_minutes=0.0)


# ---------------------------------------------------------------- sunrise, transit, sunset


def test_sun_times_vs_pvlib():
    rng = np.random.default_rng(3)
    dates = (np.datetime64("1950-01-01") + rng.integers(0, 365 * 120, 12)).astype("datetime64[D]")
    for lat, lon in [
        (39.742476, -105.1786),
        (-35.0, 0.0),
        (51.5, -0.1),
        (35.7, 139.7),
        (-60.0, -70.0),
    ]:
        ours = solar.sun_times(dates, lat, lon, delta_t=67.0)
        ref = pvlib.solarposition.sun_rise_set_transit_spa(
            pd.DatetimeIndex(dates.astype("datetime64[ns]"), tz="UTC"), lat, lon, delta_t=67.0
        )
        for name in ["sunrise", "transit", "sunset"]:
            theirs = pd.DatetimeIndex(ref[name]).tz_convert("UTC").tz_localize(None).to_numpy()
            diff = (getattr(ours, name).astype("datetime64[ns]") - theirs) / np.timedelta64(1, "s")
            assert np.max(np.abs(diff)) < TOL["sun_times_s"], (name, lat, diff)


def test_sun_times_polar_and_usno():
    st = solar.sun_times(["2023-06-21", "2023-12-21"], 78.0, 15.0)
    np.testing.assert_array_equal(st.polar_day, [True, False])
    np.testing.assert_array_equal(st.polar_night, [False, True])
    assert np.all(np.isnat(st.sunrise)) and np.all(np.isnat(st.sunset))
    assert not np.any(np.isnat(st.transit))
    # USNO for Golden, CO, 2015-08-02 (pvlib's test): sunrise 05:01, sunset 19:10 MST.
    g = solar.sun_times("2015-08-02", 39.0, -105.0, delta_t=64.0)
    rise = g.sunrise - np.timedelta64(7, "h")
    assert abs((rise - np.datetime64("2015-08-02T05:01")) / np.timedelta64(1, "s")) < TOL["usno_s"]
    assert (
        abs(
            (g.sunset - np.timedelta64(7, "h") - np.datetime64("2015-08-02T19:10"))
            / np.timedelta64(1, "s")
        )
        < TOL["usno_s"]
    )
    # Elevation lowers the horizon by the dip: earlier sunrise, later sunset.
    hi = solar.sun_times("2015-08-02", 39.0, -105.0, elevation=1000.0, delta_t=64.0)
    assert hi.sunrise < g.sunrise and hi.sunset > g.sunset


# ---------------------------------------------------------------- inputs and errors


def test_time_parsing():
    ref = np.datetime64("2003-10-17T19:30:30", "us")
    for s in ["2003-10-17T19:30:30Z", "2003-10-17T21:00:30+01:30", "2003-10-17T12:30:30-0700",
              "2003-10-18T00:30:30+05", "2003-10-17T19:30:30.000000z"]:  # fmt: skip
        assert solar.parse_time(s) == ref, s
    assert solar.parse_time("2003-10-17T19:30:30.25Z") == ref + np.timedelta64(250_000, "us")
    assert solar.parse_time("-1500-03-01T00:00Z") == np.datetime64("-1500-03-01", "us")
    for bad in ["2003-10-17T19:30:30", "2003-10-17 19:30"]:
        with pytest.raises(ValueError, match="naive"):
            solar.parse_time(bad)
    for bad in ["yesterday", "2003-13-01T00:00Z", "2003-10-17T25:00Z", "2003-10-17T10:00+25:00"]:
        with pytest.raises(ValueError, match="time"):
            solar.parse_time(bad)
    with pytest.raises(ValueError, match="naive"):
        solar.sun_position(dt.datetime(2003, 10, 17, 19, 30), 0.0, 0.0)
    with pytest.raises(ValueError, match="naive"):
        solar.sun_position("2003-10-17T19:30:30", 0.0, 0.0)
    with pytest.raises(ValueError, match="julian_day_from_unix"):
        solar.sun_position(np.array([1.0e9]), 0.0, 0.0)
    # Different representations of one instant give one JulianDay.
    a = solar.to_julian_day(
        ["2003-10-17T19:30:30Z", dt.datetime(2003, 10, 17, 19, 30, 30, tzinfo=dt.UTC)]
    )
    b = solar.julian_day_from_unix(np.array([1066419030.0, 1066419030.0]))
    c = solar.julian_day_from_jd(np.array([2452930.3128472222, 2452930.3128472222]))
    np.testing.assert_allclose(np.asarray(a.jd), np.asarray(b.jd), rtol=0, atol=0)
    np.testing.assert_allclose(np.asarray(a.frac), np.asarray(c.frac), rtol=0, atol=1e-10)
    times = solar.day_times("2024-02-29", 10.0)
    assert (
        len(times) == 144
        and times[0] == np.datetime64("2024-02-29T00:00")
        and times[-1] == np.datetime64("2024-02-29T23:50")
    )
    with pytest.raises(ValueError, match="step_minutes"):
        solar.day_times("2024-02-29", -1.0)
    with pytest.raises(ValueError, match="date"):
        solar.day_times("2024-02-30", 10.0)


def test_value_errors():
    t = "2003-10-17T19:30:30Z"
    with pytest.raises(ValueError, match=r"`latitude`.*91"):
        solar.sun_position(t, 91.0, 0.0)
    with pytest.raises(ValueError, match=r"`pressure`.*0"):
        solar.sun_position(t, 0.0, 0.0, pressure=0.0)
    with pytest.raises(ValueError, match=r"`time`.*6001"):
        solar.sun_position("6001-01-01T00:00Z", 0.0, 0.0)
    with pytest.raises(ValueError, match=r"`time`.*-2001"):
        solar.sun_position(np.datetime64("-2001-12-31T23:00"), 0.0, 0.0)
    solar.sun_position(["-2000-01-01T00:00Z", "6000-12-31T23:59Z"], 0.0, 0.0)  # the range ends
    with pytest.raises(ValueError, match="broadcast"):
        solar.sun_position([t, t], np.zeros(3), 0.0)
    # Under jit the checks run with eqx.error_if.
    f = jax.jit(lambda lat: solar.sun_position(solar.julian_day_from_unix(1.0e9), lat, 0.0).zenith)
    assert np.isfinite(float(f(10.0)))
    with pytest.raises(Exception, match="latitude"):
        jax.block_until_ready(f(91.0))


def test_refuses_float32():
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(RuntimeError, match="jax_enable_x64"):
            solar.sun_position("2003-10-17T19:30:30Z", 0.0, 0.0)
    finally:
        jax.config.update("jax_enable_x64", True)


# ---------------------------------------------------------------- jit, vmap, broadcasting, numerics


@pytest.mark.slow
def test_jit_vmap_broadcast():
    base = solar.to_julian_day("2010-05-05T05:05:05Z")
    secs = jnp.linspace(0.0, 86400.0, 7)
    lats = jnp.array([-60.0, 0.0, 45.0])

    def f(s, lat):
        return solar.sun_position(
            solar.JulianDay(base.day, base.frac + s / 86400.0), lat, 10.0, delta_t=69.0
        )

    eager = f(secs[:, None], lats[None, :])
    assert eager.apparent_zenith.shape == (7, 3) and eager.direction.shape == (7, 3, 3)
    jitted = jax.jit(f)(secs[:, None], lats[None, :])
    assert bool(eqx.tree_equal(eager, jitted, rtol=0.0, atol=TOL["jit_vs_eager"] * 360))
    vm = jax.vmap(jax.vmap(f, in_axes=(None, 0)), in_axes=(0, None))(secs, lats)
    assert bool(eqx.tree_equal(eager, vm, rtol=0.0, atol=TOL["jit_vs_eager"] * 360))
    one = f(secs[3], lats[2])
    np.testing.assert_allclose(np.asarray(one.azimuth), np.asarray(eager.azimuth[3, 2]), atol=1e-12)


def test_angle_helpers():
    s, c = solar.sincosd(jnp.array([0.0, 90.0, 180.0, 270.0, -90.0, 720.0 + 30.0, 1000000125.0]))
    np.testing.assert_array_equal(np.asarray(s)[:5], [0.0, 1.0, 0.0, -1.0, -1.0])
    np.testing.assert_array_equal(np.asarray(c)[:5], [1.0, 0.0, -1.0, 0.0, 0.0])
    assert abs(float(s[5]) - 0.5) <= 1.2e-16 and abs(float(s[6]) - np.sqrt(0.5)) <= 2.3e-16
    x = np.array([540.0, -180.0, 180.0, 359.75, -1e12 - 0.25, 1e15 + 1.0, 123456789.123])
    got = np.asarray(solar.angnormalize(x))
    for xi, gi in zip(x, got, strict=True):
        r = Fraction(float(xi)) % 360  # exact
        expected = r - 360 if r > 180 else r
        assert Fraction(float(gi)) == expected, (xi, gi)
    assert float(solar.angdiff(359.0, 1.0)) == 2.0 and float(solar.angdiff(1e9, 1e9 + 90.0)) == 90.0


def test_bounded_angle_helpers():
    # The SPA's fmod-free reductions agree with the exact public ones wherever |x| < 2^52.
    from probeopt.solar import _angles

    sincosd_bounded, angnormalize_bounded, mod360_bounded = (
        jax.jit(f) for f in (_angles.sincosd_bounded, _angles.angnormalize_bounded,
                             _angles.mod360_bounded)
    )  # fmt: skip

    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-1e3, 1e3, 2000), rng.uniform(-1e15, 1e15, 2000),
                        90.0 * np.arange(-8, 9), [45.0, -45.0, 135.0, 1e15 + 45.0]])  # fmt: skip
    for ours, exact in zip(sincosd_bounded(x), solar.sincosd(x), strict=True):
        np.testing.assert_allclose(np.asarray(ours), np.asarray(exact), rtol=0, atol=2.3e-16)
    s, c = sincosd_bounded(90.0 * np.arange(-8, 9))
    np.testing.assert_array_equal(np.asarray(s), np.tile([0.0, 1.0, 0.0, -1.0], 5)[:17] * 1.0)
    np.testing.assert_array_equal(np.asarray(c), np.tile([1.0, 0.0, -1.0, 0.0], 5)[:17] * 1.0)
    cases = np.array([540.0, -180.0, 180.0, 359.75, -1e12 - 0.25, 1e15 + 1.0, 123456789.123,
                      -0.0, 4e15 + 0.5, -359.999999999])  # fmt: skip
    for xi, gi in zip(cases, np.asarray(angnormalize_bounded(cases)), strict=True):
        r = Fraction(float(xi)) % 360  # exact
        assert Fraction(float(gi)) == (r - 360 if r > 180 else r), (xi, gi)
    for xi, gi in zip(cases, np.asarray(mod360_bounded(cases)), strict=True):
        assert Fraction(float(gi)) == Fraction(float(xi)) % 360, (xi, gi)
    assert float(mod360_bounded(-1e-20)) == 0.0  # 360 - 1e-20 rounds to 360, folded into [0, 360)


def test_fast_trig_and_atan2():
    from probeopt.solar import _angles, _series

    atan2_rad, fast_sin, fast_cos = (
        jax.jit(f) for f in (_angles.atan2_rad, _series.fast_sin, _series.fast_cos)
    )

    rng = np.random.default_rng(6)
    x = np.concatenate([rng.uniform(-7e5, 7e5, 20000), rng.uniform(-10, 10, 20000)])
    np.testing.assert_allclose(
        np.asarray(fast_sin(jnp.asarray(x))), np.sin(x), rtol=0, atol=2.3e-16
    )
    np.testing.assert_allclose(
        np.asarray(fast_cos(jnp.asarray(x))), np.cos(x), rtol=0, atol=2.3e-16
    )
    n = 40000
    y = rng.standard_normal(n) * 10.0 ** rng.uniform(-12, 12, n)
    xx = rng.standard_normal(n) * 10.0 ** rng.uniform(-12, 12, n)
    y[:500], xx[500:1000] = xx[:500] * rng.choice([-1.0, 1.0], 500), 0.0  # octant edges, axes
    y[1000:1100] = 0.0
    ours, ref = np.asarray(atan2_rad(jnp.asarray(y), jnp.asarray(xx))), np.arctan2(y, xx)
    assert np.all(np.abs(ours - ref) <= 3 * np.spacing(np.abs(ref))), np.abs(ours - ref).max()
    # Signed zeros count as positive, so the range is (-pi, pi]; the axes are exact.
    got = atan2_rad(
        jnp.array([0.0, -0.0, 0.0, -0.0, 1.0, -1.0]), jnp.array([1.0, 1.0, -1.0, -1.0, 0.0, 0.0])
    )
    np.testing.assert_array_equal(np.asarray(got), [0.0, 0.0, np.pi, np.pi, np.pi / 2, -np.pi / 2])
    g = jax.grad(lambda v: atan2_rad(v[0], v[1]))(jnp.array([0.3, -0.7]))
    np.testing.assert_allclose(np.asarray(g), [-0.7 / 0.58, -0.3 / 0.58], rtol=1e-15)


def test_series_vs_extended_precision():
    # L, B, R and the nutation against the same tables summed in x87 extended precision (64-bit
    # significand), over years -2000..6000: the float64 evaluation loses only rounding.
    from probeopt.solar import _tables
    from probeopt.solar._series import earth_and_nutation

    ld = np.longdouble
    if np.finfo(ld).eps > 1e-18:
        pytest.skip("numpy.longdouble is not an extended type on this platform")
    rng = np.random.default_rng(7)
    jme = np.concatenate([rng.uniform(-0.4, 0.4, 1500), [0.003792781991685]])
    ours = [np.asarray(o) for o in earth_and_nutation(jnp.asarray(jme))]
    t = jme.astype(ld)
    groups = [("L0", "L1", "L2", "L3", "L4", "L5"), ("B0", "B1"), ("R0", "R1", "R2", "R3", "R4")]
    # Rounding of the sums: L reaches 2500 rad (ulp 4.5e-13), R is ~1 AU (ulp 2.2e-16).
    for o, (names, tol) in enumerate(zip(groups, (2e-12, 1e-16, 1e-14), strict=True)):
        total = np.zeros_like(t)
        for k, name in enumerate(names):
            tab = np.array(getattr(_tables, name), dtype=ld)
            total += (tab[:, :1] * np.cos(tab[:, 1:2] + tab[:, 2:3] * t)).sum(0) * t**k
        assert np.abs(ours[o] - total / ld(1e8)).max() < tol, names[0]
    jce = (10.0 * jme).astype(ld)
    coef = [(297.85036, 445267.111480, -0.0019142, 1 / ld(189474)),
            (357.52772, 35999.050340, -0.0001603, -1 / ld(300000)),
            (134.96298, 477198.867398, 0.0086972, 1 / ld(56250)),
            (93.27191, 483202.017538, -0.0036825, 1 / ld(327270)),
            (125.04452, -1934.136261, 0.0020708, 1 / ld(450000))]  # fmt: skip
    xs = np.stack([ld(a) + jce * (ld(b) + jce * (ld(c) + jce * d)) for a, b, c, d in coef])
    arg = (np.array(_tables.NUTATION_Y, dtype=ld) @ xs) * (ld(np.pi) / 180)  # pi's 1e-17 error
    abcd = np.array(_tables.NUTATION_ABCD, dtype=ld)  # shifts |arg| < 3e5 by < 3e-12 rad: fine
    dpsi = ((abcd[:, :1] + abcd[:, 1:2] * jce) * np.sin(arg)).sum(0) / 36000000
    deps = ((abcd[:, 2:3] + abcd[:, 3:4] * jce) * np.cos(arg)).sum(0) / 36000000
    assert np.abs(ours[3] - dpsi).max() < 1e-13 and np.abs(ours[4] - deps).max() < 1e-13


def test_extreme_years_and_default_delta_t():
    t = ["-2000-01-01T12:00Z", "0001-06-01T00:00Z", "6000-12-31T12:00Z"]
    pos = solar.sun_position(t, 30.0, 30.0)
    for leaf in jax.tree.leaves(pos):
        assert np.all(np.isfinite(np.asarray(leaf)))
    jd = solar.to_julian_day(t)
    explicit = solar.delta_t_espenak_meeus(solar.decimal_year(jd.day + jd.frac))
    pos2 = solar.sun_position(t, 30.0, 30.0, delta_t=explicit)
    assert bool(eqx.tree_equal(pos, pos2, rtol=0.0, atol=1e-12))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert float(solar.delta_t_espenak_meeus(2000.0)) == pytest.approx(63.86, abs=1e-12)


def test_time_grids_of_different_lengths_share_one_compiled_spa():
    """Concrete instants at one site are evaluated in batches of a power of two (edge padding):
    the values are those of each instant alone, and a second grid of another length in the
    same batch traces nothing."""
    times = np.datetime64("2024-06-21T00:00:00") + np.arange(100) * np.timedelta64(15, "m")
    kw = dict(elevation=408.0, delta_t=69.0)
    grid = solar.sun_position(times[:70].reshape(7, 10), 47.37, 8.54, **kw)
    assert grid.azimuth.shape == (7, 10) and grid.direction.shape == (7, 10, 3)
    for i in (0, 33, 69):
        alone = jax.jit(lambda t: solar.sun_position(t, 47.37, 8.54, **kw))(
            solar.to_julian_day(times[i : i + 1])
        )
        np.testing.assert_allclose(grid.apparent_zenith.reshape(-1)[i], alone.apparent_zenith[0])
        np.testing.assert_allclose(grid.direction.reshape(-1, 3)[i], alone.direction[0])
    with count_traces() as traced:
        longer = solar.sun_position(times, 47.37, 8.54, **kw)
    assert not [name for name in traced if "_sun_position_jit" in name], traced
    assert longer.azimuth.shape == (100,)
    np.testing.assert_array_equal(longer.azimuth[:70], grid.azimuth.reshape(-1))
