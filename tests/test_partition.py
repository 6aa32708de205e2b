"""Tests for probeopt.partition: exact spherical-Voronoi cell geometry.

References: scipy.spatial.SphericalVoronoi (areas, vertices, regions), closed forms derived
below, 1D quadrature (scipy.integrate.quad) and a brute-force Fibonacci-lattice quadrature in
plain numpy (independent of the code under test).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import QUICK
from helpers import TOL, check_grad_fd, count_traces
from scipy.integrate import quad
from scipy.spatial import ConvexHull, SphericalVoronoi

import probeopt.partition as pp
from probeopt.partition._cells import edges_of, solid_angles_impl, vector_irradiance_impl

# Points of the brute-force Fibonacci quadrature (the slow tests' size).
N_QUADRATURE = 500_000 if QUICK else 2_000_000

# Tolerances of this file, each with its reason (shared ones come from helpers.TOL).
PTOL = {
    # Closed-form vertices vs scipy's: both normalised cross products in float64.
    "vertices_vs_scipy": 1e-12,
    # Lattice quadrature of a cell indicator: the error is a boundary effect, measured at
    # ~8 N^(-3/4) sr for the worst of 24 cells, 1.4e-4 sr at N = 2e6; about 3x margin (scaled
    # by N^(-3/4) for the quick size).
    # Closed forms vs scipy.integrate.quad of a smooth 1D integrand: quad's own error ~1e-14.
    "quad_1d": 1e-11,
    # Max angle vs a dense boundary sampling (2000 points per edge): the sampled maximum is low
    # by O(spacing²) ~ (1e-3)² where the maximum is interior to an edge.
    "max_angle_sampled": 2e-6,
    "quadrature": 4e-4 * (2e6 / N_QUADRATURE) ** 0.75,
    # FD across a point where C is only C¹ (a vertex on the horizon): the second derivative
    # jumps, so central differences carry an O(h) = 1e-6 error.
    "fd_c1_point": 1e-5,
}


def _unit(x):
    x = np.asarray(x, dtype=np.float64)
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def random_directions(k, seed):
    """k random unit vectors, redrawn until they are not all in one hemisphere (so that the
    origin is inside their hull by at least 1e-3; scipy's ConvexHull decides)."""
    rng = np.random.default_rng(seed)
    while True:
        d = _unit(rng.normal(size=(k, 3)))
        if k < 4 or np.all(ConvexHull(d).equations[:, 3] < -1e-3):
            return d


def random_points(n, seed):  # grid points: no hull condition
    return _unit(np.random.default_rng(seed).normal(size=(n, 3)))


def octahedron():  # 6 directions: the Voronoi cells are the cube's faces
    return np.concatenate([np.eye(3), -np.eye(3)])


def cube_corners():  # 8 directions: square hull facets, triangulated into duplicate vertices
    return _unit([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])


def icosahedron():
    g = (1 + 5**0.5) / 2
    p = [(0, s1, s2 * g) for s1 in (-1, 1) for s2 in (-1, 1)]
    p = [q[i:] + q[:i] for q in p for i in range(3)]
    return _unit(p)


def dodecahedron():  # 20 directions: pentagonal hull facets, each split into 3 triangles
    g = (1 + 5**0.5) / 2
    p = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    q = [(0, s1 / g, s2 * g) for s1 in (-1, 1) for s2 in (-1, 1)]
    p += [r[i:] + r[:i] for r in q for i in range(3)]
    return _unit(p)


POLYHEDRA = {
    "octahedron": octahedron,
    "cube_corners": cube_corners,
    "icosahedron": icosahedron,
    "dodecahedron": dodecahedron,
}


def fibonacci_quadrature(d, normals_list, n_points):
    """Brute force: areas, ∫ω dω and ∫(n_i·ω)⁺ dω per cell on an n-point Fibonacci lattice with
    equal weights 4π/n and nearest-generator assignment (plain numpy, in chunks)."""
    k = d.shape[0]
    area, phi = np.zeros(k), np.zeros((k, 3))
    cos = [np.zeros(k) for _ in normals_list]
    for start in range(0, n_points, 250_000):
        i = np.arange(start, min(n_points, start + 250_000)) + 0.5
        z = 1 - 2 * i / n_points
        r = np.sqrt(1 - z * z)
        az = i * np.pi * (3 - np.sqrt(5))
        w = np.stack([r * np.cos(az), r * np.sin(az), z], axis=1)
        cell = np.argmax(w @ d.T, axis=1)
        area += np.bincount(cell, minlength=k)
        for c in range(3):
            phi[:, c] += np.bincount(cell, weights=w[:, c], minlength=k)
        for acc, n in zip(cos, normals_list, strict=True):
            acc += np.bincount(cell, weights=np.maximum(np.sum(w * n[cell], 1), 0), minlength=k)
    scale = 4 * np.pi / n_points
    return area * scale, phi * scale, [c * scale for c in cos]


def sorted_regions(d):
    sv = SphericalVoronoi(d)
    sv.sort_vertices_of_regions()
    return sv


# --- topology --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(POLYHEDRA))
def test_topology_orientation_and_fans(name):
    d = POLYHEDRA[name]()
    topo = pp.voronoi_topology(d)
    tri = topo.triangles
    assert tri.shape == (2 * len(d) - 4, 3) and topo.k == len(d)
    # Counter-clockwise seen from outside: positive triple product.
    assert np.all(np.einsum("fi,fi->f", d[tri[:, 0]], np.cross(d[tri[:, 1]], d[tri[:, 2]])) > 0)
    # Each cell lists exactly the triangles that contain its direction, padded by repetition.
    for i in range(topo.k):
        valid = topo.cell_vertices[i][topo.cell_mask[i]]
        assert sorted(valid) == sorted(np.flatnonzero((tri == i).any(axis=1)))
        assert np.all(topo.cell_vertices[i][~topo.cell_mask[i]] == valid[-1])
    assert topo.degree.sum() == 3 * len(tri)


def test_cells_counter_clockwise():
    d = random_directions(40, 3)
    topo = pp.voronoi_topology(d)
    v = np.asarray(pp.voronoi_vertices(d, topo))
    poly = v[topo.cell_vertices]
    nxt = np.roll(poly, -1, axis=1)
    turn = np.einsum("kmi,kmi->km", np.cross(poly, nxt), d[:, None, :])
    # Every real edge turns counter-clockwise about the generator; padded edges have length 0.
    assert np.all(turn[topo.cell_mask & np.roll(topo.cell_mask, -1, axis=1)] > 0)


def test_topology_is_a_hashable_static_argument():
    d = random_directions(12, 0)
    t1, t2 = pp.voronoi_topology(d), pp.voronoi_topology(d.copy())
    assert t1 == t2 and hash(t1) == hash(t2)
    assert t1 != pp.voronoi_topology(random_directions(12, 1))
    f = jax.jit(lambda x, t: pp.cell_solid_angles(x, t), static_argnums=1)
    np.testing.assert_allclose(f(jnp.asarray(d), t1), f(jnp.asarray(d), t2), rtol=0, atol=0)
    assert eqx.filter_jit(lambda t: t.k)(t1) == 12


def test_one_compilation_serves_every_topology_of_k_directions():
    # The compiled functions take a topology's index arrays as data (padded to a width step),
    # so designs with different topologies and cell degrees share one program; the padding
    # (zero-length edges) changes no value.
    topologies = [pp.voronoi_topology(random_directions(14, s)) for s in range(6)]
    assert len({t for t in topologies}) == 6
    assert len({t.max_degree for t in topologies}) > 1
    with count_traces() as traces:
        _check_one_program(topologies, traces)


def _check_one_program(topologies, traces):
    for s, topo in enumerate(topologies):
        d = random_directions(14, s)
        before = len(traces)
        geo = pp.partition_geometry(d, topology=topo)
        omega = pp.cell_solid_angles(d, topo)
        if s > 0:
            assert len(traces) == before, f"topology {s} was traced again"
        np.testing.assert_allclose(
            omega, SphericalVoronoi(d).calculate_areas(), atol=TOL["solid_angle_vs_scipy"]
        )
        np.testing.assert_allclose(geo.solid_angles, omega, rtol=0, atol=1e-15)
        index = topo.index()
        assert index.cell_vertices.shape == (14, pp.INDEX_WIDTH_STEP)
        # Unpadded (the static topology straight into the closed forms) gives the same values.
        a, b = edges_of(jnp.asarray(d), topo)
        np.testing.assert_allclose(omega, solid_angles_impl(jnp.asarray(d), a, b), atol=1e-15)
        np.testing.assert_allclose(geo.vector_irradiance, vector_irradiance_impl(a, b), atol=1e-15)


def test_topology_margin_detects_stale_topology():
    d = random_directions(30, 5)
    topo = pp.voronoi_topology(d)
    assert float(pp.topology_margin(jnp.asarray(d), topo)) > 0
    # Cocircular quadruples (square facets): margin ~0, still exact.
    assert (
        abs(
            float(
                pp.topology_margin(jnp.asarray(cube_corners()), pp.voronoi_topology(cube_corners()))
            )
        )
        < 1e-14
    )
    moved = random_directions(30, 6)
    assert float(pp.topology_margin(jnp.asarray(moved), topo)) < 0


def test_antipodal_pairs_are_fine():
    d = random_directions(15, 2)
    d = np.concatenate([d, -d[:1]])
    topo = pp.voronoi_topology(d)
    np.testing.assert_allclose(
        pp.cell_solid_angles(jnp.asarray(d), topo),
        SphericalVoronoi(d).calculate_areas(),
        rtol=0,
        atol=TOL["solid_angle_vs_scipy"],
    )


# --- solid angles and vertices vs scipy --------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("k", [4, 6, 14, 50, 200])
def test_solid_angles_vs_scipy(k, seed):
    d = random_directions(k, seed)
    omega = np.asarray(pp.cell_solid_angles(jnp.asarray(d), pp.voronoi_topology(d)))
    ref = SphericalVoronoi(d).calculate_areas()
    np.testing.assert_allclose(omega, ref, rtol=0, atol=TOL["solid_angle_vs_scipy"])
    assert abs(omega.sum() - 4 * np.pi) < TOL["solid_angle_vs_scipy"]


@pytest.mark.parametrize("name", sorted(POLYHEDRA))
def test_solid_angles_polyhedra(name):
    d = POLYHEDRA[name]()
    omega = np.asarray(pp.cell_solid_angles(jnp.asarray(d), pp.voronoi_topology(d)))
    ref = SphericalVoronoi(d).calculate_areas()
    np.testing.assert_allclose(omega, ref, rtol=0, atol=TOL["solid_angle_vs_scipy"])
    # Regular polyhedra: all cells are congruent.
    np.testing.assert_allclose(omega, 4 * np.pi / len(d), rtol=0, atol=TOL["solid_angle_vs_scipy"])


@pytest.mark.parametrize("d", [random_directions(50, 7), *[f() for f in POLYHEDRA.values()]])
def test_vertices_vs_scipy(d):
    topo = pp.voronoi_topology(d)
    v = np.asarray(pp.voronoi_vertices(jnp.asarray(d), topo))
    ref = SphericalVoronoi(d).vertices
    gap = np.linalg.norm(v[:, None, :] - ref[None, :, :], axis=-1)
    assert gap.min(axis=1).max() < PTOL["vertices_vs_scipy"]
    assert gap.min(axis=0).max() < PTOL["vertices_vs_scipy"]
    # The circumcentre, not its antipode: equidistant from the triangle and nearer than the rest.
    own = np.einsum("fi,fci->fc", v, d[topo.triangles])
    assert np.ptp(own, axis=1).max() < 1e-14
    assert np.all((v @ d.T).max(axis=1) <= own[:, 0] + 1e-14)


# --- closed forms ------------------------------------------------------------------------------


def test_cube_cells_closed_form():
    # Cell of +z for the 6 directions ±x, ±y, ±z: {z >= |x|, z >= |y|}. Its 4 edges join
    # (±1, ±1, 1)/√3 neighbours, angle arccos(1/3), in planes such as y = z whose unit normal
    # has z-component 1/√2, so Lambert gives C = ½ · 4 · arccos(1/3) / √2 = √2 arccos(1/3).
    d = octahedron()
    topo = pp.voronoi_topology(d)
    geo = pp.partition_geometry(jnp.asarray(d), jnp.asarray(d), topology=topo)
    closed = np.sqrt(2) * np.arccos(1 / 3)
    # Independently, C = area of the cell's projection on the xy-plane (Nusselt):
    # {2x² + y² <= 1, x² + 2y² <= 1}, 8 octants of 0 <= y <= x <= √((1 − y²)/2).
    projected = 8 * quad(lambda y: np.sqrt((1 - y * y) / 2) - y, 0, 1 / np.sqrt(3), epsabs=1e-14)[0]
    assert abs(closed - projected) < PTOL["quad_1d"]
    np.testing.assert_allclose(geo.cosine_integrals, closed, rtol=0, atol=PTOL["quad_1d"])
    np.testing.assert_allclose(geo.normals, d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(geo.max_angle_to_normal, np.arccos(1 / np.sqrt(3)), rtol=1e-14)
    # Normal along +x for the +z cell: half the cell is above, by symmetry C = ∫ x⁺ over it;
    # the cell is {z >= |x|, z >= |y|}, so C equals the +x cell's C_x with normal z (rotate).
    n = np.tile([1.0, 0.0, 0.0], (6, 1))
    c = np.asarray(pp.cell_cosine_integrals(jnp.asarray(d), jnp.asarray(n), topo))
    assert c[0] == pytest.approx(closed, abs=PTOL["quad_1d"])  # cell +x: n = its own direction
    assert c[3] == 0.0  # cell −x is entirely below: exactly 0
    # The four side cells see x⁺ over half of themselves: by the 4-fold symmetry about x, their
    # sum plus C_x is the whole ∫ x⁺ over the sphere, which is π.
    assert c[[1, 2, 4, 5]].sum() + c[0] == pytest.approx(np.pi, abs=1e-13)


@pytest.mark.parametrize("rho_deg", [60.0, 80.0, 88.0])
def test_regular_polygon_cell_closed_form(rho_deg):
    # Directions z, a ring of 8 at polar angle 2ρ and −z: the cell of z is a regular octagon
    # whose edges lie at angular distance ρ from z. Its edge over azimuths |φ| <= π/8 has
    # tan θ_b(φ) = tan ρ / cos φ, so Ω = 8 ∫ (1 − cos θ_b) dφ and C(n = z) = 8 ∫ ½ sin²θ_b dφ.
    m, rho = 8, np.radians(rho_deg)
    az = 2 * np.pi * np.arange(m) / m
    ring = np.stack(
        [np.sin(2 * rho) * np.cos(az), np.sin(2 * rho) * np.sin(az), np.cos(2 * rho) + 0 * az], 1
    )
    d = np.concatenate([[[0.0, 0.0, 1.0]], ring, [[0.0, 0.0, -1.0]]])
    topo = pp.voronoi_topology(d)
    normals = np.tile([0.0, 0.0, 1.0], (len(d), 1))
    geo = pp.partition_geometry(jnp.asarray(d), jnp.asarray(normals), topology=topo)

    def theta_b(phi):
        return np.arctan2(np.tan(rho), np.cos(phi))

    omega = m * quad(lambda p: 1 - np.cos(theta_b(p)), -np.pi / m, np.pi / m, epsabs=1e-14)[0]
    cos = m * quad(lambda p: 0.5 * np.sin(theta_b(p)) ** 2, -np.pi / m, np.pi / m, epsabs=1e-14)[0]
    assert float(geo.solid_angles[0]) == pytest.approx(omega, abs=PTOL["quad_1d"])
    assert float(geo.cosine_integrals[0]) == pytest.approx(cos, abs=PTOL["quad_1d"])
    np.testing.assert_allclose(geo.vector_irradiance[0], [0, 0, cos], rtol=0, atol=PTOL["quad_1d"])
    # Vertices at polar angle R with tan R = tan ρ / cos(π/m).
    big_r = np.arctan2(np.tan(rho), np.cos(np.pi / m))
    assert float(geo.max_angle_to_normal[0]) == pytest.approx(big_r, abs=1e-13)
    # Spherical excess of the regular octagon with interior angle α: Ω = m α − (m − 2) π, with
    # cos(α/2) = cos ρ sin(π/m) from the right triangle (centre, edge midpoint, vertex).
    alpha = 2 * np.arccos(np.cos(rho) * np.sin(np.pi / m))
    assert float(geo.solid_angles[0]) == pytest.approx(m * alpha - (m - 2) * np.pi, abs=1e-12)


def test_upper_hemisphere_vector_irradiance_sign():
    # A near-hemisphere cell (ρ = 89.9°) about z: Φ → π ẑ, the hemisphere's ∫ ω dω.
    rho, m = np.radians(89.9), 64
    az = 2 * np.pi * np.arange(m) / m
    ring = np.stack(
        [np.sin(2 * rho) * np.cos(az), np.sin(2 * rho) * np.sin(az), np.cos(2 * rho) + 0 * az], 1
    )
    d = np.concatenate([[[0.0, 0.0, 1.0]], ring, [[0.0, 0.0, -1.0]]])
    phi = np.asarray(pp.cell_vector_irradiance(jnp.asarray(d), pp.voronoi_topology(d)))[0]
    np.testing.assert_allclose(phi, [0, 0, np.pi], rtol=0, atol=2e-3)  # polygon vs cap: O(1/m²)
    assert phi[2] < np.pi


# --- brute-force quadrature ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def quadrature_case():
    d = random_directions(24, 11)
    topo = pp.voronoi_topology(d)
    mean = np.asarray(pp.mean_directions(jnp.asarray(d), topo))
    rng = np.random.default_rng(12)
    # Random normals near the cells (most cells straddle their horizon), fully random normals,
    # and reversed mean directions (every cell entirely below: C = 0).
    near = _unit(mean + 0.9 * rng.normal(size=mean.shape))
    far = _unit(rng.normal(size=mean.shape))
    normals = {"mean": mean, "near": near, "far": far, "reversed": -mean}
    sizes = (N_QUADRATURE // 8, N_QUADRATURE)
    quads = {n: fibonacci_quadrature(d, list(normals.values()), n) for n in sizes}
    return d, topo, normals, quads


@pytest.mark.slow
def test_quadrature_reference_is_accurate(quadrature_case):
    d, _, _, quads = quadrature_case
    area = quads[N_QUADRATURE][0]
    np.testing.assert_allclose(
        area, SphericalVoronoi(d).calculate_areas(), rtol=0, atol=PTOL["quadrature"]
    )


@pytest.mark.slow
def test_vector_irradiance_vs_quadrature(quadrature_case):
    d, topo, _, quads = quadrature_case
    phi = np.asarray(pp.cell_vector_irradiance(jnp.asarray(d), topo))
    np.testing.assert_allclose(phi, quads[N_QUADRATURE][1], rtol=0, atol=PTOL["quadrature"])


@pytest.mark.slow
@pytest.mark.parametrize("which", ["mean", "near", "far", "reversed"])
def test_cosine_integrals_vs_quadrature(quadrature_case, which):
    d, topo, normals, quads = quadrature_case
    pos = list(normals).index(which)
    c = np.asarray(pp.cell_cosine_integrals(jnp.asarray(d), jnp.asarray(normals[which]), topo))
    errors = {n: np.abs(c - q[2][pos]).max() for n, q in quads.items()}
    assert errors[N_QUADRATURE] < PTOL["quadrature"]
    if which == "reversed":
        assert np.all(c == 0.0)
    else:
        # The lattice error falls like N^(-3/4): 8x the points, ~4.8x smaller error.
        assert errors[N_QUADRATURE] < errors[N_QUADRATURE // 8] / 2
    if which == "near":  # the case must really exercise the clipping
        straddle = (
            np.ptp(
                np.sign(
                    np.einsum(
                        "kmi,ki->km",
                        np.asarray(pp.voronoi_vertices(jnp.asarray(d), topo))[topo.cell_vertices],
                        normals[which],
                    )
                ),
                axis=1,
            )
            > 0
        )
        assert straddle.sum() >= 5


@pytest.mark.parametrize("which", ["mean", "near", "far"])
def test_max_angle_vs_dense_boundary(quadrature_case, which):
    d, topo, normals, _ = quadrature_case
    n = normals[which]
    got = np.asarray(pp.max_angle_to_normal(jnp.asarray(d), jnp.asarray(n), topo))
    sv = sorted_regions(d)
    t = np.linspace(0, 1, 2000)[:, None]
    for i, region in enumerate(sv.regions):
        v = sv.vertices[region]
        w = np.roll(v, -1, axis=0)
        pts = _unit(np.concatenate([(1 - t) * a + t * b for a, b in zip(v, w, strict=True)]))
        ref = np.arccos(np.clip(pts @ n[i], -1, 1)).max()
        if np.argmax(-n[i] @ d.T) == i:  # −n inside the cell
            ref = np.pi
        assert abs(got[i] - ref) <= PTOL["max_angle_sampled"]


# --- gradients ---------------------------------------------------------------------------------


@functools.cache  # shared by the tests of one topology: compilation is their main cost
def _packed(topo, fields, *, default_normals=False):
    """The chosen `PartitionGeometry` fields as one vector, as a function of x = stack(directions,
    normals), shape (2, k, 3). The directions are renormalised inside, so any perturbation is a
    valid one. One jitted function per test keeps compilation (the test's main cost) to a
    minimum (cached per topology and fields)."""

    @jax.jit
    def fn(x):
        d = x[0] / jnp.linalg.norm(x[0], axis=1, keepdims=True)
        geo = pp.partition_geometry(d, None if default_normals else x[1], topology=topo)
        return jnp.concatenate([getattr(geo, f).ravel() for f in fields])

    return fn


@functools.cache
def _value_and_jacobian(topo, fields, *, default_normals=False):
    """x ↦ (fn(x), ∂fn/∂x) for `_packed`, compiled once: reverse mode (what the optimizers use),
    and its values serve the finite differences without a second compilation."""
    fn = _packed(topo, fields, default_normals=default_normals)
    return jax.jit(lambda x: (fn(x), jax.jacrev(fn)(x)))


def check_jacobian_fd(value_and_jacobian, x, key, *, rows=None, h=1e-6, rtol=None, atol=None):
    """The reverse-mode Jacobian is finite everywhere, and J·v matches central differences
    along random v (on the output entries `rows`, default all)."""
    rtol = TOL["grad_vs_fd_rtol"] if rtol is None else rtol
    atol = TOL["grad_vs_fd_atol"] if atol is None else atol
    _, jac = value_and_jacobian(x)
    jac = np.asarray(jac).reshape(jac.shape[0], -1)
    assert np.all(np.isfinite(jac))
    rows = slice(None) if rows is None else rows
    for k in jax.random.split(key, 3):
        v = jax.random.normal(k, x.shape, dtype=jnp.float64)
        fd = (value_and_jacobian(x + h * v)[0] - value_and_jacobian(x - h * v)[0]) / (2 * h)
        ad = jac @ np.asarray(v).ravel()
        np.testing.assert_allclose(ad[rows], np.asarray(fd)[rows], rtol=rtol, atol=atol)


SMOOTH_FIELDS = ("vertices", "solid_angles", "vector_irradiance", "cosine_integrals", "normals")


def _tilted_normals(d):
    # Normals that tilt most cells across their horizon, so the clipping is differentiated.
    return _unit(d + 0.8 * np.random.default_rng(0).normal(size=d.shape))


def test_gradients_vs_fd_random_design(getkey):
    d = random_directions(20, 4)
    topo = pp.voronoi_topology(d)
    x = jnp.asarray(np.stack([d, _tilted_normals(d)]))
    # Forward mode through the project helper, every output along 3 random directions.
    fields = (*SMOOTH_FIELDS, "max_angle_to_normal")
    check_grad_fd(_packed(topo, fields), x, getkey(), n_dirs=3)
    # Reverse mode, with the default (mean-direction) normals differentiated too.
    check_jacobian_fd(_value_and_jacobian(topo, SMOOTH_FIELDS, default_normals=True), x, getkey())


@pytest.mark.parametrize(
    "design", ["cube_corners", pytest.param("dodecahedron", marks=pytest.mark.slow)]
)
def test_gradients_with_zero_length_edges(design, getkey):
    # Square (pentagonal) hull facets split into 2 (3) triangles with the same circumcentre:
    # the cells have zero-length edges. The fixed-topology formulas stay smooth through them.
    d = POLYHEDRA[design]()
    topo = pp.voronoi_topology(d)
    assert topo.degree.max() > (3 if design == "cube_corners" else 5)
    x = jnp.asarray(np.stack([d, _tilted_normals(d)]))
    # The max angle is a max over vertices, with kinks where duplicated vertices tie: only its
    # finiteness is checked (it comes last, after the k·(3·(2k−4)/k + 1 + 3 + 1 + 3) others).
    fields = (*SMOOTH_FIELDS, "max_angle_to_normal")
    smooth_rows = slice(0, -len(d))
    check_jacobian_fd(_value_and_jacobian(topo, fields), x, getkey(), rows=smooth_rows)


def antiprism():
    """Two triangles of directions at polar angles 60° and 120°, staggered by 60° in azimuth.
    The top triangle's three points share z exactly, so its Voronoi vertex is exactly +z: a
    horizontal normal then puts that vertex exactly on the horizon (n·v = 0 in floating point)."""
    az = np.radians([0, 120, 240, 60, 180, 300])
    pol = np.radians([60, 60, 60, 120, 120, 120])
    return np.stack([np.sin(pol) * np.cos(az), np.sin(pol) * np.sin(az), np.cos(pol)], 1)


@pytest.mark.parametrize(
    "normal",
    [
        # Cell 0 (azimuth 0) is above the horizon of +x except its vertex +z, on it.
        [1.0, 0.0, 0.0],
        # ... and below the horizon of −x except the vertex +z: C_0 = 0, touching.
        [-1.0, 0.0, 0.0],
        # ... and straddles the horizon of +y, which passes through its vertex +z.
        [0.0, 1.0, 0.0],
        # The normal is exactly the Voronoi vertex +z of cells 0, 1, 2 (zero angle).
        [0.0, 0.0, 1.0],
    ],
)
def test_gradients_at_horizon_degeneracies(normal, getkey):
    d = antiprism()
    topo = pp.voronoi_topology(d)
    n = np.tile(normal, (6, 1))
    v = np.asarray(pp.voronoi_vertices(jnp.asarray(d), topo))
    # The exact degeneracy is the premise of the test.
    assert np.any(np.all(v == [0.0, 0.0, 1.0], axis=1))
    x = jnp.asarray(np.stack([d, n]))
    if normal[0] == -1.0:
        c = pp.cell_cosine_integrals(jnp.asarray(d), jnp.asarray(n), topo)
        assert float(c[0]) == 0.0
    # C is C¹ through these configurations, so the gradient there is the true derivative (up to
    # the O(h) error of differences across a jump of the second derivative). The max angle ties
    # between symmetric vertices here: finiteness only.
    vj = _value_and_jacobian(topo, ("cosine_integrals", "max_angle_to_normal"))
    tol = PTOL["fd_c1_point"]
    check_jacobian_fd(vj, x, getkey(), rows=slice(0, 6), rtol=tol, atol=tol)


# --- errors ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("directions", "match"),
    [
        (np.eye(3), r"shape \(k, 3\) with k >= 4, got \(3, 3\)"),
        (np.ones((5, 2)), r"shape \(k, 3\) with k >= 4, got \(5, 2\)"),
        (np.concatenate([octahedron(), [[np.nan, 0, 0]]]), "must be finite, row 6"),
        (
            np.concatenate([octahedron()[:5], [[0, 0, -1.01]]]),
            "unit vectors .* row 5 has norm 1.01",
        ),
        (
            np.concatenate([octahedron(), _unit([[1, 1e-8, 0]])]),
            r"`directions` 0 and 6 are 1e-08 rad apart",
        ),
        (_unit(np.abs(random_directions(20, 0)) + np.array([0, 0, 0.1])), "one closed hemisphere"),
        # The upper hemisphere with points on the equator: a hull facet through the origin.
        (
            np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1.0]]),
            "one closed hemisphere",
        ),
        # All on one great circle: Qhull sees a flat set.
        (_unit([[np.cos(a), np.sin(a), 0] for a in np.linspace(0, 6, 7)]), "one great circle"),
    ],
)
def test_invalid_directions_raise(directions, match):
    with pytest.raises(ValueError, match=match):
        pp.voronoi_topology(directions)


def test_shape_and_trace_errors():
    d = jnp.asarray(random_directions(10, 0))
    other = pp.voronoi_topology(random_directions(9, 0))
    with pytest.raises(ValueError, match=r"`directions` must have shape \(k, 3\) = \(9, 3\)"):
        pp.cell_cosine_integrals(d, d, other)
    with pytest.raises(ValueError, match="`topology` must be given"):
        jax.jit(lambda x: pp.partition_geometry(x).solid_angles)(d)
    with pytest.raises(ValueError, match=r"`temperature` must be > 0, got 0\.0"):
        pp.soft_assignment(d, d, 0.0)
    with pytest.raises(eqx.EquinoxRuntimeError, match="`temperature` must be > 0"):
        pp.soft_assignment(d, d, jnp.asarray(-1.0))


# --- assignment ----------------------------------------------------------------------------------


def test_hard_assignment_matches_scipy_regions():
    d = random_directions(30, 8)
    sv = sorted_regions(d)
    w = random_points(20_000, 9)
    cell = np.asarray(pp.hard_assignment(jnp.asarray(d), jnp.asarray(w)))
    for i, region in enumerate(sv.regions):
        v = sv.vertices[region]
        edges = np.cross(v, np.roll(v, -1, axis=0))
        edges *= np.sign(np.sum(edges @ d[i]))  # orient scipy's polygon towards its generator
        inside = w[cell == i] @ edges.T
        assert np.all(inside >= -1e-12)  # every point lies in scipy's polygon of its cell
    assert len(np.unique(cell)) == 30


def test_nearest_cell_matches_kdtree():
    """On unit vectors |ω − d|² = 2 − 2 ω·d, so the nearest generator in Euclidean distance
    (scipy's k-d tree) is the Voronoi cell argmax ω·d; NumPy and JAX inputs agree, batch shapes
    carry through, and `hard_assignment` is the same map."""
    from scipy.spatial import cKDTree

    d = random_directions(40, 11)
    w = random_points(5000, 12)
    _, want = cKDTree(d).query(w)
    got_np = pp.nearest_cell(w, d)
    assert isinstance(got_np, np.ndarray)
    # Only points within rounding of a boundary may differ between the two metrics.
    dots = w @ d.T
    top2 = np.sort(dots, axis=1)[:, -2:]
    clear = top2[:, 1] - top2[:, 0] > 1e-12
    np.testing.assert_array_equal(got_np[clear], want[clear])
    assert clear.mean() > 0.99
    got_jax = pp.nearest_cell(jnp.asarray(w), jnp.asarray(d))
    assert isinstance(got_jax, jax.Array)
    np.testing.assert_array_equal(np.asarray(got_jax), got_np)
    np.testing.assert_array_equal(np.asarray(pp.hard_assignment(d, w)), got_np)
    batched = pp.nearest_cell(w.reshape(50, 100, 3), d)
    np.testing.assert_array_equal(batched.reshape(-1), got_np)
    jitted = jax.jit(pp.nearest_cell)(jnp.asarray(w), jnp.asarray(d))
    np.testing.assert_array_equal(np.asarray(jitted), got_np)


def test_nearest_cell_ties_go_to_the_lowest_index():
    """Exact ties (a point on a cell boundary or at a Voronoi vertex) go to the lowest index,
    for NumPy and JAX alike; a generator is its own cell."""
    octahedron = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    s = 1.0 / np.sqrt(2.0)
    points = np.array(
        [[s, s, 0.0], [0, -s, s], [-s, 0, -s], [1.0, 1, 1], [-1.0, -1, -1], [0, 0, 1.0]]
    )
    want = np.array([0, 3, 1, 0, 1, 4])
    np.testing.assert_array_equal(pp.nearest_cell(points, octahedron), want)
    np.testing.assert_array_equal(
        np.asarray(pp.nearest_cell(jnp.asarray(points), jnp.asarray(octahedron))), want
    )
    np.testing.assert_array_equal(pp.nearest_cell(octahedron[::-1], octahedron), [5, 4, 3, 2, 1, 0])


def test_soft_assignment_tends_to_hard():
    d = jnp.asarray(random_directions(14, 3))
    w = jnp.asarray(random_points(5000, 4))
    hard = np.asarray(pp.hard_assignment(d, w))
    previous = 0.0
    for tau in (1e-1, 1e-2, 1e-3, 1e-5):
        soft = np.asarray(pp.soft_assignment(d, w, tau))
        np.testing.assert_allclose(soft.sum(axis=1), 1.0, rtol=0, atol=1e-12)
        agreement = soft[np.arange(len(hard)), hard].mean()
        assert agreement > previous
        previous = agreement
    assert previous > 0.999
    assert np.mean(np.argmax(soft, axis=1) == hard) == 1.0


# --- jit, eager, vmap ----------------------------------------------------------------------------


@pytest.mark.slow
def test_jit_vs_eager():
    d = jnp.asarray(random_directions(33, 2))
    topo = pp.voronoi_topology(np.asarray(d))
    n = jnp.asarray(random_points(33, 5))
    jitted = pp.partition_geometry(d, n, topology=topo)
    with jax.disable_jit():
        eager = pp.partition_geometry(d, n, topology=topo)
    for a, b in zip(
        jax.tree_util.tree_leaves(jitted), jax.tree_util.tree_leaves(eager), strict=True
    ):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL["jit_vs_eager"])


def test_vmap_over_designs_sharing_a_topology():
    base = random_directions(14, 1)
    topo = pp.voronoi_topology(base)
    rng = np.random.default_rng(3)
    batch = jnp.asarray(_unit(base[None] + 1e-3 * rng.normal(size=(16, 14, 3))))
    margins = jax.vmap(lambda x: pp.topology_margin(x, topo))(batch)
    assert np.all(np.asarray(margins) > 0)
    geo = jax.vmap(lambda x: pp.partition_geometry(x, topology=topo))(batch)
    assert geo.solid_angles.shape == (16, 14) and geo.vertices.shape == (16, 24, 3)
    for b in (0, 15):
        one = pp.partition_geometry(batch[b], topology=topo)
        for a, c in zip(
            jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(geo), strict=True
        ):
            np.testing.assert_allclose(a, c[b], rtol=0, atol=1e-13)
        np.testing.assert_allclose(
            geo.solid_angles[b],
            SphericalVoronoi(np.asarray(batch[b])).calculate_areas(),
            atol=TOL["solid_angle_vs_scipy"],
        )


def _nearest_reference(generators, points, c):
    """The c nearest by a stable NumPy sort of −ω·d (ties to the lowest index), float64."""
    return np.argsort(-(points @ generators.T), axis=1, kind="stable")[:, :c]


def _spread(k, seed, jitter):
    """A Fibonacci set of k directions, each moved by `jitter` mean spacings at random."""
    from probeopt.sphere import fibonacci_grid

    rng = np.random.default_rng(seed)
    d = np.asarray(fibonacci_grid(k).directions)
    d = d + jitter * np.sqrt(4 * np.pi / k) * rng.standard_normal(d.shape)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize(
    "k, layout",
    [
        (5, "random"),
        (64, "random"),
        (65, "spread"),
        (200, "random"),
        (300, "spread"),
        (300, "cap"),
        (700, "spread"),
    ],
)
def test_nearest_generators_match_a_sort(k, layout):
    """The binned search (k > DENSE_MAX) finds exactly the c nearest, nearest first, whether
    every point certifies (spread, random) or the dense fallback runs (all in a 10° cap)."""
    from probeopt.sphere import fibonacci_grid

    rng = np.random.default_rng(k)
    if layout == "spread":
        d = _spread(k, k, 0.3)
    else:
        d = rng.standard_normal((k, 3))
        if layout == "cap":
            d[:, 2] = np.abs(d[:, 2]) * 60
        d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = np.asarray(fibonacci_grid(8192).directions)
    got = np.asarray(jax.jit(pp.nearest_generators, static_argnums=2)(d, points, 3))
    np.testing.assert_array_equal(got, _nearest_reference(d, points, 3))


def test_nearest_generators_break_ties_to_the_lowest_index():
    """Points on the bisector of ±x (exact ties) go to the lower index, as `nearest_cell`."""
    d = np.concatenate([_spread(200, 1, 0.3), [[1.0, 0, 0], [-1.0, 0, 0]]])
    d = np.concatenate([[[-1.0, 0, 0]], d[:-1]])  # −x first, +x later: both at x = 0
    t = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    points = np.stack([np.zeros_like(t), np.cos(t), np.sin(t)], axis=1)
    got = np.asarray(pp.nearest_generators(jnp.asarray(d), jnp.asarray(points), 3))
    np.testing.assert_array_equal(got, _nearest_reference(d, points, 3))
    np.testing.assert_array_equal(got[:, 0], pp.nearest_cell(points, d))
