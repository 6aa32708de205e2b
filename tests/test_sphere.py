"""probeopt.sphere: ENU frame, azimuth/elevation, equirect layout, grids, real SH, and the
NaN-safe vector primitives (dot, safe_norm, safe_normalize, angle_between)."""

import ast
import math
import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.special
from helpers import TOL, check_grad_fd

import probeopt.sphere
from probeopt.sphere import (
    SphereGrid,
    angle_between,
    azel_to_direction,
    check_directions,
    direction_to_azel,
    direction_to_equirect,
    dot,
    equirect_directions,
    equirect_grid,
    equirect_lookup,
    equirect_solid_angles,
    equirect_to_direction,
    fibonacci_grid,
    gauss_legendre_grid,
    safe_norm,
    safe_normalize,
    sh_basis,
    sh_count,
    sh_evaluate,
    sh_index,
    sh_project,
    wider_float,
)

# Tolerances of this file, each with its reason.
TOL_SPHERE = {
    # Closed-form trigonometry in float64: a few ulps of values of size ~1.
    "closed_form": 1e-13,
    # scipy's complex SH (its own Legendre recurrence) vs ours up to l = 8: values are <= ~2,
    # both recurrences lose a few ulps per degree.
    "vs_scipy": 1e-12,
    # Gauss–Legendre × uniform-longitude with n = lmax + 1 integrates Y·Y' (degree <= 2 lmax)
    # exactly; only the rounding of ~2n² float64 terms remains.
    "gram_exact": 1e-13,
    # The equirect rule is a midpoint rule in elevation with exact band weights: second order,
    # error ≈ C l² / H². Measured 6.9e-3 at H = 32 for lmax = 8, hence ~1.1e-4 at H = 256;
    # 3e-4 leaves a margin but fails for a wrong normalisation or a first-order rule.
    "gram_equirect_h256": 3e-4,
    # Solid angles vs adaptive quad of cos(el): quad is accurate to ~1e-14 relative.
    "solid_angle_vs_quad": 1e-12,
    # Round trips through atan2/sin/cos: a few ulps, amplified ~H for pixel coordinates.
    "round_trip": 1e-12,
    # numpy's arccos(a · b) for |a · b| <= 0.99: its condition number 1/sin θ <= 7.1 turns the
    # ~1e-16 rounding of a · b into <= ~1e-15 radians; atan2 is accurate everywhere.
    "vs_arccos": 1e-13,
}


def _random_directions(key, n):
    d = jax.random.normal(key, (n, 3), dtype=jnp.float64)
    return d / jnp.linalg.norm(d, axis=-1, keepdims=True)


# --- Frame and angles -------------------------------------------------------------------------


def test_enu_frame_is_right_handed():
    east = azel_to_direction(jnp.array(0.5 * np.pi), jnp.array(0.0))
    north = azel_to_direction(jnp.array(0.0), jnp.array(0.0))
    up = azel_to_direction(jnp.array(0.0), jnp.array(0.5 * np.pi))
    atol = TOL_SPHERE["closed_form"]
    np.testing.assert_allclose(east, [1.0, 0.0, 0.0], atol=atol)
    np.testing.assert_allclose(north, [0.0, 1.0, 0.0], atol=atol)
    np.testing.assert_allclose(up, [0.0, 0.0, 1.0], atol=atol)
    # East × North = Up: x × y = z.
    np.testing.assert_allclose(jnp.cross(east, north), up, atol=atol)
    assert float(jnp.linalg.det(jnp.stack([east, north, up]))) == pytest.approx(1.0, abs=atol)


def test_azimuth_convention():
    deg = np.pi / 180.0
    az = jnp.array([0.0, 90.0, 180.0, 270.0, 0.0, 0.0]) * deg
    el = jnp.array([0.0, 0.0, 0.0, 0.0, 90.0, -90.0]) * deg
    expected = [[0, 1, 0], [1, 0, 0], [0, -1, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]]
    np.testing.assert_allclose(azel_to_direction(az, el), expected, atol=TOL_SPHERE["closed_form"])
    # Back again: North-East at 30° elevation is az = 45°, el = 30°; West is −90°; South is +180°.
    d = jnp.array([[1.0, 1.0, math.sqrt(2.0 / 3.0) * 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    a, e = direction_to_azel(d)
    np.testing.assert_allclose(a, [45 * deg, -90 * deg, 180 * deg], atol=1e-13)
    np.testing.assert_allclose(e, [30 * deg, 0.0, 0.0], atol=1e-13)
    # The seam: az lies in (−π, π], so x = −0.0 exactly South still reports +π.
    a, _ = direction_to_azel(jnp.array([-0.0, -1.0, 0.0]))
    assert float(a) == np.pi
    # Poles report az = 0.
    a, e = direction_to_azel(jnp.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    np.testing.assert_array_equal(a, [0.0, 0.0])
    np.testing.assert_allclose(e, [0.5 * np.pi, -0.5 * np.pi], atol=1e-15)


def test_equirect_layout():
    height = 8
    width = 2 * height
    dirs = equirect_directions(height)
    assert dirs.shape == (height, width, 3)
    # Pixel centre formula, computed independently in numpy.
    r, c = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
    el = np.deg2rad(90.0 - 180.0 * (r + 0.5) / height)
    az = np.deg2rad(360.0 * (c + 0.5) / width - 180.0)
    expected = np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=-1)
    np.testing.assert_allclose(dirs, expected, atol=1e-15)
    # The boundary between the two centre columns, on the horizon row boundary, looks North;
    # East at 3W/4, West at W/4, South at the left/right edges (col 0 ≡ W).
    atol = TOL_SPHERE["closed_form"]
    h = jnp.array(height / 2)
    cases = {
        "north": (width / 2, [0.0, 1.0, 0.0]),
        "east": (3 * width / 4, [1.0, 0.0, 0.0]),
        "west": (width / 4, [-1.0, 0.0, 0.0]),
        "south_left": (0.0, [0.0, -1.0, 0.0]),
        "south_right": (float(width), [0.0, -1.0, 0.0]),
    }
    for name, (col, direction) in cases.items():
        got = equirect_to_direction(h, jnp.array(col), height)
        np.testing.assert_allclose(got, direction, atol=atol, err_msg=name)
    row, col = direction_to_equirect(jnp.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]), height)
    np.testing.assert_allclose(row, [height / 2, height / 2], atol=atol)
    np.testing.assert_allclose(col, [width / 2, 3 * width / 4], atol=atol)
    # East is to the right of the centre column; the centre columns mirror each other in x.
    assert float(dirs[height // 2, width // 2, 0]) > 0.0
    np.testing.assert_allclose(dirs[:, width // 2 - 1, 0], -dirs[:, width // 2, 0], atol=1e-15)
    # Row 0 is at the zenith (el = 90° − 90°/H), the last row at the nadir.
    np.testing.assert_allclose(dirs[0, :, 2], np.cos(0.5 * np.pi / height), atol=1e-15)
    np.testing.assert_allclose(dirs[-1, :, 2], -np.cos(0.5 * np.pi / height), atol=1e-15)


# --- Grids and weights ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, size",
    [
        (fibonacci_grid, 1),
        (fibonacci_grid, 7),
        (fibonacci_grid, 1000),
        (equirect_grid, 1),
        (equirect_grid, 3),
        (equirect_grid, 64),
        (gauss_legendre_grid, 1),
        (gauss_legendre_grid, 9),
    ],
)
def test_weights_sum_to_4pi(make, size):
    grid = make(size)
    assert isinstance(grid, SphereGrid)
    assert float(jnp.sum(grid.weights)) == pytest.approx(4 * np.pi, rel=1e-13)
    assert bool(jnp.all(grid.weights > 0))
    np.testing.assert_allclose(jnp.linalg.norm(grid.directions, axis=-1), 1.0, atol=1e-15)
    # integrate of the constant 1 is the total solid angle, with channels carried along.
    total = grid.integrate(jnp.ones((grid.size, 2)))
    # Summing n rounded terms: ~n^(1/2) ulps relative.
    np.testing.assert_allclose(total, [4 * np.pi, 4 * np.pi], rtol=1e-13)


def test_equirect_solid_angles_vs_quadrature():
    height = 12
    width = 2 * height
    omega = equirect_solid_angles(height)
    assert omega.shape == (height, width)
    assert float(jnp.sum(omega)) == pytest.approx(4 * np.pi, rel=1e-15)
    for r in range(height):
        top = 0.5 * np.pi - np.pi * r / height
        bottom = 0.5 * np.pi - np.pi * (r + 1) / height
        band, _ = scipy.integrate.quad(np.cos, bottom, top, epsabs=0.0, epsrel=1e-13)
        np.testing.assert_allclose(
            omega[r], 2 * np.pi / width * band, rtol=TOL_SPHERE["solid_angle_vs_quad"]
        )
    # equirect_grid is the row-major flattening.
    grid = equirect_grid(height)
    np.testing.assert_array_equal(grid.weights, omega.reshape(-1))
    np.testing.assert_array_equal(grid.directions, equirect_directions(height).reshape(-1, 3))


def test_fibonacci_grid_is_deterministic_and_equal_weight():
    a, b = fibonacci_grid(500), fibonacci_grid(500)
    np.testing.assert_array_equal(a.directions, b.directions)
    np.testing.assert_allclose(a.weights, 4 * np.pi / 500, rtol=1e-15)
    # Near equal-area: the z coordinates are the midpoints of 500 equal bands.
    np.testing.assert_allclose(jnp.sort(a.directions[:, 2]), (np.arange(500) + 0.5) / 250 - 1)


def _exp_integrand(grid, a):
    # numpy: a fresh XLA compile per grid size would dominate this test's time.
    return jnp.asarray(np.exp(np.asarray(grid.directions) @ np.asarray(a)))


def test_fibonacci_quadrature_convergence():
    # ∫ exp(ω·a) dω = 4π sinh|a| / |a|. Spherical Fibonacci is QMC-like: the worst case over
    # smooth functions is ~N^-1 (up to logs); for this analytic integrand we measure ~N^-1.5.
    a = jnp.array([0.6, -0.9, 1.3])
    norm = float(jnp.linalg.norm(a))
    exact = 4 * np.pi * np.sinh(norm) / norm
    sizes = 2 ** np.arange(8, 17)
    errors = [
        abs(float(g.integrate(_exp_integrand(g, a))) - exact) / exact
        for g in map(fibonacci_grid, sizes.tolist())
    ]
    slope = np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    assert slope < -1.0, (slope, errors)
    assert errors[-1] < 1e-6


def test_equirect_quadrature_convergence():
    # Spectral in azimuth, midpoint (second order) in elevation: error ∝ H^-2 = N^-1.
    a = jnp.array([0.6, -0.9, 1.3])
    norm = float(jnp.linalg.norm(a))
    exact = 4 * np.pi * np.sinh(norm) / norm
    heights = 2 ** np.arange(3, 10)
    errors = [
        abs(float(g.integrate(_exp_integrand(g, a))) - exact) / exact
        for g in map(equirect_grid, heights.tolist())
    ]
    slope = np.polyfit(np.log(heights), np.log(errors), 1)[0]
    assert -2.2 < slope < -1.9, (slope, errors)


def test_gauss_legendre_grid_exact_for_polynomials():
    # n = 4 integrates total degree <= 7 exactly: ∫ z^6 dω = 4π/7, ∫ x²y²z² dω = 4π/105.
    grid = gauss_legendre_grid(4)
    x, y, z = grid.directions.T
    assert float(grid.integrate(z**6)) == pytest.approx(4 * np.pi / 7, rel=1e-14)
    assert float(grid.integrate(x**2 * y**2 * z**2)) == pytest.approx(4 * np.pi / 105, rel=1e-13)
    # ...and not degree 8 (so the test above could fail for a wrong rule).
    assert abs(float(grid.integrate(z**8)) - 4 * np.pi / 9) > 1e-6


# --- Spherical harmonics ----------------------------------------------------------------------


def test_sh_count_and_index():
    assert sh_count(0) == 1
    assert sh_count(2) == 9
    assert sh_count(4) == 25
    order = [sh_index(l, m) for l in range(9) for m in range(-l, l + 1)]  # noqa: E741
    assert order == list(range(sh_count(8)))
    assert sh_index(1, -1) == 1
    assert sh_index(1, 1) == 3


def test_sh_phase_convention(getkey):
    d = _random_directions(getkey(), 64)
    x, y, z = np.asarray(d).T
    y_sh = np.asarray(sh_basis(d, 2))
    assert y_sh.shape == (64, 9)
    c1 = math.sqrt(3 / (4 * np.pi))
    c2 = 0.5 * math.sqrt(15 / np.pi)
    expected = {
        (0, 0): np.full_like(x, 0.5 / math.sqrt(np.pi)),
        (1, -1): c1 * y,
        (1, 0): c1 * z,
        (1, 1): c1 * x,
        (2, -2): c2 * x * y,
        (2, -1): c2 * y * z,
        (2, 0): 0.25 * math.sqrt(5 / np.pi) * (3 * z**2 - 1),
        (2, 1): c2 * x * z,
        (2, 2): 0.5 * c2 * (x**2 - y**2),
    }
    for (l, m), value in expected.items():  # noqa: E741
        np.testing.assert_allclose(
            y_sh[:, sh_index(l, m)], value, atol=TOL_SPHERE["closed_form"], err_msg=f"{l},{m}"
        )


def _real_sh_scipy(d, lmax):
    d = np.asarray(d)
    theta = np.arccos(np.clip(d[:, 2], -1.0, 1.0))
    phi = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    columns = []
    for l in range(lmax + 1):  # noqa: E741
        for m in range(-l, l + 1):
            ylm = scipy.special.sph_harm_y(l, abs(m), theta, phi)
            if m > 0:
                columns.append(math.sqrt(2) * (-1) ** m * ylm.real)
            elif m == 0:
                columns.append(ylm.real)
            else:
                columns.append(math.sqrt(2) * (-1) ** m * ylm.imag)
    return np.stack(columns, axis=-1)


def test_sh_vs_scipy(getkey):
    d = _random_directions(getkey(), 200)
    # Include the poles and the ±180° seam, where angle-based code usually goes wrong.
    d = jnp.concatenate([d, jnp.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])])
    np.testing.assert_allclose(
        sh_basis(d, 8), _real_sh_scipy(d, 8), atol=TOL_SPHERE["vs_scipy"], rtol=0
    )


def test_sh_orthonormal_gauss_legendre():
    lmax = 8
    grid = gauss_legendre_grid(lmax + 1)
    basis = sh_basis(grid.directions, lmax)
    gram = (basis * grid.weights[:, None]).T @ basis
    np.testing.assert_allclose(gram, np.eye(sh_count(lmax)), atol=TOL_SPHERE["gram_exact"])


def test_sh_orthonormal_equirect():
    lmax = 8
    grid = equirect_grid(256)
    basis = sh_basis(grid.directions, lmax)
    gram = np.asarray((basis * grid.weights[:, None]).T @ basis)
    np.testing.assert_allclose(gram, np.eye(sh_count(lmax)), atol=TOL_SPHERE["gram_equirect_h256"])
    # Azimuth is integrated exactly (uniform longitudes, |m ± m'| < W): entries with m ≠ m'
    # vanish to rounding, unlike the O(H^-2) error between equal m.
    ms = np.array([m for l in range(lmax + 1) for m in range(-l, l + 1)])  # noqa: E741
    different_m = ms[:, None] != ms[None, :]
    assert np.max(np.abs(gram[different_m])) < 1e-13


def test_sh_project_evaluate_round_trip(getkey):
    lmax = 4
    coefficients = jax.random.normal(getkey(), (sh_count(lmax), 3), dtype=jnp.float64)
    grid = gauss_legendre_grid(lmax + 1)
    values = sh_evaluate(coefficients, grid.directions)
    assert values.shape == (grid.size, 3)
    np.testing.assert_allclose(sh_project(values, grid, lmax), coefficients, atol=1e-12)
    # Projecting to a higher lmax leaves the extra coefficients at zero.
    fine = gauss_legendre_grid(7)
    extra = sh_project(sh_evaluate(coefficients, fine.directions), fine, 6)
    np.testing.assert_allclose(extra[: sh_count(lmax)], coefficients, atol=1e-12)
    np.testing.assert_allclose(extra[sh_count(lmax) :], 0.0, atol=1e-12)
    # Batched directions (*b, 3) and scalar-valued coefficients (n_sh,).
    d = _random_directions(getkey(), 10).reshape(2, 5, 3)
    scalar = sh_evaluate(coefficients[:, 0], d)
    assert scalar.shape == (2, 5)
    np.testing.assert_allclose(scalar, sh_basis(d, lmax) @ coefficients[:, 0], atol=1e-13)


# --- Round trips and lookup -------------------------------------------------------------------


def test_round_trips(getkey):
    d = _random_directions(getkey(), 300)
    tol = TOL_SPHERE["round_trip"]
    az, el = direction_to_azel(d)
    assert bool(jnp.all((az > -np.pi) & (az <= np.pi)))
    np.testing.assert_allclose(azel_to_direction(az, el), d, atol=tol)
    height = 16
    row, col = direction_to_equirect(d, height)
    assert bool(jnp.all((row >= 0) & (row <= height) & (col > 0) & (col <= 2 * height)))
    np.testing.assert_allclose(equirect_to_direction(row, col, height), d, atol=tol)
    # Pixel centres map to half-integer coordinates.
    row, col = direction_to_equirect(equirect_directions(height), height)
    np.testing.assert_allclose(
        row, (np.arange(height) + 0.5)[:, None] * np.ones(2 * height), atol=tol
    )
    np.testing.assert_allclose(
        col, np.ones(height)[:, None] * (np.arange(2 * height) + 0.5), atol=tol
    )
    # azel -> direction -> azel away from the poles.
    az0 = jax.random.uniform(getkey(), (100,), minval=-np.pi, maxval=np.pi)
    el0 = jax.random.uniform(getkey(), (100,), minval=-1.5, maxval=1.5)
    az1, el1 = direction_to_azel(azel_to_direction(az0, el0))
    np.testing.assert_allclose(az1, az0, atol=tol)
    np.testing.assert_allclose(el1, el0, atol=tol)


def _bilinear_reference(image, row, col):
    """Independent numpy bilinear lookup at continuous pixel coordinates."""
    height, width = image.shape[:2]
    u, v = np.asarray(col) - 0.5, np.clip(np.asarray(row) - 0.5, 0, height - 1)
    out = []
    for ui, vi in zip(u, v, strict=True):
        c0, r0 = math.floor(ui), min(math.floor(vi), height - 1)
        fu, fv = ui - c0, vi - r0
        r1 = min(r0 + 1, height - 1)
        c0w, c1w = c0 % width, (c0 + 1) % width
        top = (1 - fu) * image[r0, c0w] + fu * image[r0, c1w]
        bottom = (1 - fu) * image[r1, c0w] + fu * image[r1, c1w]
        out.append((1 - fv) * top + fv * bottom)
    return np.stack(out)


def test_equirect_lookup_pixel_centres(getkey):
    height = 6
    image = jax.random.normal(getkey(), (height, 2 * height, 3), dtype=jnp.float64)
    got = equirect_lookup(image, equirect_directions(height))
    np.testing.assert_allclose(got, image, atol=1e-12)
    # No channel axis.
    got = equirect_lookup(image[..., 0], equirect_directions(height))
    np.testing.assert_allclose(got, image[..., 0], atol=1e-12)


def test_equirect_lookup_is_bilinear(getkey):
    height = 6
    image = np.asarray(jax.random.normal(getkey(), (height, 12, 2), dtype=jnp.float64))
    row = jax.random.uniform(getkey(), (200,), minval=0.0, maxval=height)
    col = jax.random.uniform(getkey(), (200,), minval=0.0, maxval=2.0 * height)
    got = equirect_lookup(jnp.asarray(image), equirect_to_direction(row, col, height))
    np.testing.assert_allclose(got, _bilinear_reference(image, row, col), atol=1e-11)
    # Along a row it is exactly linear between neighbouring centres.
    cols = jnp.linspace(3.5, 4.5, 5)
    line = equirect_lookup(
        jnp.asarray(image), equirect_to_direction(jnp.full(5, 2.5), cols, height)
    )
    np.testing.assert_allclose(line, np.linspace(image[2, 3], image[2, 4], 5), atol=1e-12)


def test_equirect_lookup_wraps_and_clamps(getkey):
    height = 4
    width = 2 * height
    image = jax.random.normal(getkey(), (height, width), dtype=jnp.float64)
    # South on a row centre sits on the seam: the mean of the first and last columns.
    r = 1
    el = 0.5 * np.pi - np.pi * (r + 0.5) / height
    south = azel_to_direction(jnp.array(np.pi), jnp.array(el))
    expected = 0.5 * (image[r, 0] + image[r, width - 1])
    assert float(equirect_lookup(image, south)) == pytest.approx(float(expected), abs=1e-12)
    # Continuous across the seam.
    eps = 1e-9
    both = azel_to_direction(jnp.array([np.pi - eps, -np.pi + eps]), jnp.array([el, el]))
    values = equirect_lookup(image, both)
    assert abs(float(values[0] - values[1])) < 1e-7
    # col W + 0.25 ≡ 0.25 (az just past +180° wraps to −180° + …): u = −0.25 lies between the
    # last column's centre (u = −1) and the first's (u = 0): 1/4 last + 3/4 first.
    d = equirect_to_direction(jnp.array(r + 0.5), jnp.array(width + 0.25), height)
    expected = 0.25 * image[r, width - 1] + 0.75 * image[r, 0]
    assert float(equirect_lookup(image, d)) == pytest.approx(float(expected), abs=1e-12)
    # Clamped in elevation: the zenith looking North takes row 0's value at the centre boundary.
    zenith = equirect_lookup(image, jnp.array([0.0, 0.0, 1.0]))
    expected = 0.5 * (image[0, width // 2 - 1] + image[0, width // 2])
    assert float(zenith) == pytest.approx(float(expected), abs=1e-12)


# --- Vector primitives ------------------------------------------------------------------------


def test_dot_and_norm_closed_forms():
    a, b = jnp.array([1.0, -2.0, 3.0]), jnp.array([[0.5, 4.0, -1.0], [0.0, 0.0, 2.0]])
    np.testing.assert_array_equal(dot(a[None], b), [0.5 - 8.0 - 3.0, 6.0])
    assert float(safe_norm(jnp.array([3.0, 4.0, 12.0]))) == 13.0
    # Away from 0: ∇|x| = x / |x| and ∂(x / |x|)/∂x = (I − u uᵀ) / |x| with u = x / |x|.
    x = jnp.array([0.3, -1.2, 0.4])
    r, u = 1.3, np.array([0.3, -1.2, 0.4]) / 1.3
    tol = TOL_SPHERE["closed_form"]
    np.testing.assert_allclose(safe_normalize(x), u, rtol=tol)
    np.testing.assert_allclose(jax.grad(safe_norm)(x), u, rtol=tol)
    np.testing.assert_allclose(
        jax.jacfwd(safe_normalize)(x), (np.eye(3) - np.outer(u, u)) / r, atol=tol
    )
    np.testing.assert_allclose(
        jax.jacrev(safe_normalize)(x), (np.eye(3) - np.outer(u, u)) / r, atol=tol
    )


def test_norm_and_normalize_at_zero():
    """At x = 0 the value is 0 and the gradient exactly 0 (no NaN), one behaviour for all."""
    zero = jnp.zeros(3)
    assert float(safe_norm(zero)) == 0.0
    np.testing.assert_array_equal(safe_normalize(zero), np.zeros(3))
    np.testing.assert_array_equal(jax.grad(safe_norm)(zero), np.zeros(3))
    np.testing.assert_array_equal(jax.jacfwd(safe_normalize)(zero), np.zeros((3, 3)))
    np.testing.assert_array_equal(jax.jacrev(safe_normalize)(zero), np.zeros((3, 3)))
    w = jnp.array([0.2, -0.7, 1.1])
    np.testing.assert_array_equal(jax.grad(lambda x: w @ safe_normalize(x))(zero), np.zeros(3))
    # In a batch, a zero row does not disturb its neighbours (or their gradients).
    batch = jnp.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    np.testing.assert_array_equal(safe_normalize(batch), [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    grad = jax.grad(lambda x: jnp.sum(safe_norm(x)))(batch)
    np.testing.assert_array_equal(grad, [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    # And under jit the same (the double where is not simplified away).
    np.testing.assert_array_equal(jax.jit(jax.grad(safe_norm))(zero), np.zeros(3))


def test_angle_between_vs_arccos(getkey):
    a = _random_directions(getkey(), 2000)
    b = _random_directions(getkey(), 2000)
    c = np.sum(np.asarray(a) * np.asarray(b), axis=-1)
    keep = np.abs(c) <= 0.99
    assert keep.sum() > 1900
    np.testing.assert_allclose(
        np.asarray(angle_between(a, b))[keep], np.arccos(c[keep]), atol=TOL_SPHERE["vs_arccos"]
    )
    # Broadcasting one vector against many, as the sun against a grid.
    np.testing.assert_array_equal(
        angle_between(a, b[:1]), angle_between(a, jnp.broadcast_to(b[0], a.shape))
    )
    # Near 0 and π, where arccos fails, the atan2 form keeps every digit: θ = 1e-9 exactly.
    theta = 1e-9
    near = jnp.array([np.cos(theta), np.sin(theta), 0.0])
    np.testing.assert_allclose(angle_between(jnp.array([1.0, 0.0, 0.0]), near), theta, rtol=1e-12)
    np.testing.assert_allclose(
        angle_between(jnp.array([-1.0, 0.0, 0.0]), near), np.pi - theta, rtol=1e-15
    )


def test_angle_between_gradient_closed_form():
    # For unit a, b at angle θ ∈ (0, π): ∇_a θ = −(b − cos θ a) / sin θ.
    a = jnp.array([0.6, 0.8, 0.0])
    b = jnp.array([0.0, 0.6, 0.8])
    cos, sin = 0.48, np.sqrt(1.0 - 0.48**2)
    expected = -(np.asarray(b) - cos * np.asarray(a)) / sin
    np.testing.assert_allclose(jax.grad(angle_between)(a, b), expected, rtol=1e-13)
    np.testing.assert_allclose(float(angle_between(a, b)), np.arccos(cos), rtol=1e-14)


@pytest.mark.parametrize(
    ("sign", "expected"), [(1.0, 0.0), (-1.0, np.pi)], ids=["parallel", "antiparallel"]
)
def test_angle_between_at_parallel_vectors(sign, expected):
    """θ has a cone point at a ∥ b: value 0 or π, and the subgradient 0 instead of NaN.

    Exactly parallel needs a × b = 0 in floating point, which (with fused multiply-adds) only
    axis vectors guarantee; e.g. the sun at the zenith seen along the zenith."""
    for a in jnp.eye(3):
        b = sign * a
        assert float(angle_between(a, b)) == expected
        for argnum in (0, 1):
            grad = jax.grad(angle_between, argnums=argnum)(a, b)
            np.testing.assert_array_equal(grad, np.zeros(3))
            jitted = jax.jit(jax.grad(angle_between, argnums=argnum))(a, b)
            np.testing.assert_array_equal(jitted, np.zeros(3))


def test_angle_between_at_zero_vector():
    a = jnp.array([0.0, 0.0, 1.0])
    zero = jnp.zeros(3)
    assert float(angle_between(zero, a)) == 0.0
    assert float(angle_between(zero, zero)) == 0.0
    np.testing.assert_array_equal(jax.grad(angle_between)(zero, a), np.zeros(3))
    np.testing.assert_array_equal(jax.grad(angle_between, argnums=1)(zero, a), np.zeros(3))


@pytest.mark.usefixtures("no_runtime_typecheck")
def test_check_directions():
    check_directions("d", jnp.ones(3))
    check_directions("d", jnp.ones((2, 5, 3)))
    for bad in (jnp.ones(()), jnp.ones(2), jnp.ones((4, 2))):
        with pytest.raises(ValueError, match=r"`d` must have shape \(\.\.\., 3\)"):
            check_directions("d", bad)


def test_sphere_imports_no_other_probeopt_package():
    """sphere is the bottom layer: every other package may import it, it imports none."""
    for path in pathlib.Path(probeopt.sphere.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                assert node.level <= 1, (path.name, node.module)
                assert not (node.module or "").startswith("probeopt"), (path.name, node.module)
            elif isinstance(node, ast.Import):
                assert not any(a.name.startswith("probeopt") for a in node.names), path.name


# --- Gradients --------------------------------------------------------------------------------


def test_gradients_vs_finite_differences(getkey):
    d = _random_directions(getkey(), 20)
    check_grad_fd(lambda x: jnp.stack(direction_to_azel(x)), d, getkey())
    check_grad_fd(lambda x: sh_basis(x, 8), d, getkey())
    image = jax.random.normal(getkey(), (8, 16, 3), dtype=jnp.float64)
    # Bilinear is piecewise linear in (u, v); h = 1e-6 rad is ~1e-6 px, so random points sit
    # inside one cell for both central-difference samples.
    check_grad_fd(lambda x: equirect_lookup(image, x), d, getkey())
    check_grad_fd(lambda x: jnp.stack(direction_to_equirect(x, 8)), d, getkey())


@pytest.mark.parametrize("pole", [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
def test_grad_finite_at_poles(pole):
    d = jnp.array(pole)
    image = jnp.arange(4 * 8 * 2, dtype=jnp.float64).reshape(4, 8, 2)
    fns = {
        "azimuth": lambda x: direction_to_azel(x)[0],
        "elevation": lambda x: direction_to_azel(x)[1],
        "equirect": lambda x: jnp.sum(jnp.stack(direction_to_equirect(x, 4))),
        "sh": lambda x: jnp.sum(sh_basis(x, 8) ** 2 + sh_basis(x, 8)),
        "lookup": lambda x: jnp.sum(equirect_lookup(image, x)),
    }
    for name, fn in fns.items():
        value = fn(d)
        grad = jax.grad(fn)(d)
        assert bool(jnp.isfinite(value)), name
        assert bool(jnp.all(jnp.isfinite(grad))), (name, grad)
    # The SH gradient at the pole is the true one: ∂Y_11/∂x = √(3/4π).
    grad = jax.grad(lambda x: sh_basis(x, 1)[sh_index(1, 1)])(d)
    np.testing.assert_allclose(grad, [math.sqrt(3 / (4 * np.pi)), 0.0, 0.0], atol=1e-15)
    # The zero vector too (no direction at all) must not poison gradients.
    assert bool(jnp.all(jnp.isfinite(jax.grad(fns["elevation"])(jnp.zeros(3)))))


# --- jit, vmap, errors ------------------------------------------------------------------------


@pytest.mark.slow
def test_jit_vs_eager_and_vmap(getkey):
    d = _random_directions(getkey(), 30)
    image = jax.random.normal(getkey(), (8, 16, 3), dtype=jnp.float64)
    coefficients = jax.random.normal(getkey(), (sh_count(3), 2), dtype=jnp.float64)
    fns = {
        "azel": lambda x: jnp.stack(direction_to_azel(x), axis=-1),
        "sh": lambda x: sh_basis(x, 4),
        "lookup": lambda x: equirect_lookup(image, x),
        "evaluate": lambda x: sh_evaluate(coefficients, x),
    }
    for name, fn in fns.items():
        jitted = jax.jit(fn)(d)
        if name != "evaluate":  # op-by-op dispatch is slow; evaluate is sh + tensordot
            with jax.disable_jit():
                eager = fn(d)
            np.testing.assert_allclose(jitted, eager, atol=TOL["jit_vs_eager"], err_msg=name)
        mapped = jax.vmap(fn)(d)
        np.testing.assert_allclose(mapped, fn(d), atol=TOL["jit_vs_eager"], err_msg=name)
    # vmap over images, and over grids (a SphereGrid is a pytree).
    images = jnp.stack([image, 2.0 * image])
    mapped = jax.vmap(equirect_lookup, in_axes=(0, None))(images, d)
    np.testing.assert_allclose(mapped[1], 2.0 * mapped[0], atol=1e-12)
    grids = jax.tree.map(lambda *x: jnp.stack(x), fibonacci_grid(64), fibonacci_grid(64))
    totals = eqx.filter_vmap(lambda g: g.integrate(jnp.ones(64)))(grids)
    np.testing.assert_allclose(totals, 4 * np.pi, rtol=1e-14)


@pytest.mark.usefixtures("no_runtime_typecheck")
def test_bad_inputs_raise_value_error():
    cases = [
        ("`height`", lambda: equirect_directions(0)),
        ("`height`", lambda: equirect_solid_angles(-1)),
        ("`height`", lambda: equirect_grid(0)),
        ("`height`", lambda: direction_to_equirect(jnp.ones(3), 0)),
        ("`n`", lambda: fibonacci_grid(0)),
        ("`n`", lambda: gauss_legendre_grid(0)),
        ("`lmax`", lambda: sh_basis(jnp.ones(3), -1)),
        ("`lmax`", lambda: sh_count(-1)),
        ("`lmax`", lambda: sh_project(jnp.ones(2), fibonacci_grid(2), -1)),
        ("`d`", lambda: sh_basis(jnp.ones((4, 2)), 2)),
        ("`d`", lambda: direction_to_azel(jnp.ones((3, 4)))),
        ("`d`", lambda: equirect_lookup(jnp.ones((2, 4)), jnp.ones((5, 2)))),
        ("`d`", lambda: sh_evaluate(jnp.ones(4), jnp.ones(2))),
        ("`image`", lambda: equirect_lookup(jnp.ones((4, 4)), jnp.ones(3))),
        ("`coefficients`", lambda: sh_evaluate(jnp.ones(5), jnp.ones(3))),
        ("`values`", lambda: sh_project(jnp.ones(3), fibonacci_grid(2), 1)),
        ("`values`", lambda: fibonacci_grid(4).integrate(jnp.ones(5))),
        ("`directions`", lambda: SphereGrid(jnp.ones((4, 2)), jnp.ones(4))),
        ("`weights`", lambda: SphereGrid(jnp.ones((4, 3)), jnp.ones(3))),
        ("`l`", lambda: sh_index(1, 2)),
    ]
    for name, fn in cases:
        with pytest.raises(ValueError, match=name):
            fn()


# -- explicit promotion -----------------------------------------------------------------------


def test_wider_float_is_standard_promotion():
    assert wider_float(jnp.float32, jnp.float64) == jnp.float64
    assert wider_float("float64", np.float32, jnp.float16) == jnp.float64
    assert wider_float(jnp.float32) == jnp.float32
    assert wider_float(jnp.bfloat16, jnp.float32) == jnp.float32
    with jax.numpy_dtype_promotion("standard"):
        for a in (jnp.float16, jnp.float32, jnp.float64):
            for b in (jnp.float32, jnp.float64):
                assert wider_float(a, b) == jnp.result_type(a, b)
    with pytest.raises(ValueError, match="float dtypes"):
        wider_float(jnp.float32, jnp.int32)
    with pytest.raises(ValueError, match="at least one"):
        wider_float()


def test_equirect_lookup_of_a_float32_image_interpolates_in_float64():
    # The image meets the float64 weights in float64, as standard promotion did: the same bits
    # as looking up the image widened beforehand.
    image = jax.random.uniform(jax.random.key(3), (4, 8, 3), dtype=jnp.float32)
    d = safe_normalize(equirect_directions(4) + jnp.array([[[0.1, 0.2, 0.05]]]))
    got = equirect_lookup(image, d)
    assert got.dtype == jnp.float64
    want = equirect_lookup(image.astype(jnp.float64), d)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
