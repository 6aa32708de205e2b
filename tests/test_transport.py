"""probeopt.prt transport: bases, visibility, interreflections, storage, meshes."""

import json

import jax
import numpy as np
import pytest
import trimesh
from helpers import read_glb

from probeopt import model, prt
from probeopt.design import preset
from probeopt.sphere import (
    fibonacci_grid,
    gauss_legendre_grid,
    sh_basis,
    sh_project,
    tangent_frames,
)

TOL_TRANSPORT = {
    # Closed-form C_i(n) vs the meridian quadrature below: exact in θ (crossings bisected to
    # 1e-13), midpoint rule in φ with 6000 nodes, O(h²) at the kinks where a Voronoi vertex
    # crosses the meridian: ~1e-7 relative; the issue asks 1e-5.
    "probe_unshadowed_rel": 1e-5,
    # The Funk–Hecke closed form vs a Gauss–Legendre grid of 2·400² nodes: the clamped cosine's
    # kink at the horizon limits the grid to ~1e-6 absolute.
    "sh_unshadowed_vs_grid": 2e-5,
    # 4096 stratified cosine samples per point, no occluder: the lattice error for smooth SH
    # integrands is ~1e-4 (far below iid MC's 1.6e-2 / √...).
    "sh_sampled_vs_closed": 2e-3,
    # A faceted unit sphere (icosphere(4), sagitta 7e-4) seen from the ground vs the analytic
    # cap, 8192 stratified samples: per-cell visible fractions carry ~3e-3 of lattice error.
    "ground_sphere_abs": 6e-3,
    # Open-sphere interreflection vs the sphere form-factor series f(1 − f)^j with the measured
    # f (the faceted opening moves f itself by ~0.5 %): observed ~1e-3 per bounce.
    "sphere_bounce_rel": 0.01,
    # A fully occluded cell under per-cell sampling: t_i = (C_i(n) − Ĉ_i)/π with Ĉ_i the
    # stratified estimate of ∫(n·ω)⁺ over the cell (~40 samples for 14d at s = 512): ~0.5 %
    # of C_i/π ≈ 0.07, observed ≤ 3.5e-3 per cell.
    "cells_occluded_abs": 1e-2,
    # A 500 000-node Fibonacci quadrature of the wall's visibility per cell: the wall's and the
    # cells' edges make the integrand discontinuous, O(N^-3/4) ≈ 1e-4 per cell.
    "wall_quadrature": 2e-4,
}


@pytest.fixture(scope="module")
def design():
    return preset("14d")


@pytest.fixture(scope="module")
def probe(design):
    return model.CellBasis(design)


def _far_mesh():
    """A tiny triangle far below everything: a mesh that occludes nothing upward."""
    return trimesh.Trimesh([[0, 0, -1e3], [1, 0, -1e3], [0, 1, -1e3]], [[0, 1, 2]])


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def meridian_cosine_integrals(generators, normal, n_phi=6000, n_theta=400):
    """C_i(n) = ∫_{P_i}(n·ω)⁺dω, independently: along each meridian θ ↦ cos θ n + sin θ u(φ)
    the cells are intervals whose ends are found by bisection, and ∫ cos θ sin θ dθ on an
    interval is exact; the meridians are summed with the midpoint rule in φ."""
    t1, t2 = tangent_frames(normal[None])
    t1, t2 = t1[0], t2[0]
    phi = 2 * np.pi * (np.arange(n_phi) + 0.5) / n_phi
    u = np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2  # (P, 3)

    def cell(theta, rows):
        w = np.cos(theta)[..., None] * normal + np.sin(theta)[..., None] * u[rows]
        return np.argmax(w @ generators.T, axis=-1)

    theta = np.linspace(0, np.pi / 2, n_theta)
    rows = np.arange(n_phi)[:, None]
    idx = cell(np.broadcast_to(theta, (n_phi, n_theta)), np.broadcast_to(rows, (n_phi, n_theta)))
    out = np.zeros(len(generators))
    change_r, change_c = np.nonzero(idx[:, 1:] != idx[:, :-1])
    lo, hi = theta[change_c].copy(), theta[change_c + 1].copy()
    left = idx[change_r, change_c]
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        same = cell(mid, change_r) == left
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    cross = 0.5 * (lo + hi)
    for r in range(n_phi):
        sel = change_r == r
        ends = np.concatenate([[0.0], cross[sel], [np.pi / 2]])
        cells = np.concatenate([[idx[r, 0]], idx[r, change_c[sel] + 1]])
        np.add.at(out, cells, 0.5 * (np.sin(ends[1:]) ** 2 - np.sin(ends[:-1]) ** 2))
    return out * (2 * np.pi / n_phi)


def test_probe_unshadowed_matches_independent_quadrature(design, probe, getkey):
    rng = np.random.default_rng(1)
    normals = _unit(np.concatenate([np.eye(3), rng.standard_normal((2, 3))]))
    coefficients = rng.uniform(0.1, 2.0, size=(design.k,))
    tr = prt.precompute_transport(
        _far_mesh(), probe, points=np.zeros((5, 3)), normals=normals, shadowed=False, key=getkey()
    )
    shading = np.asarray(tr.radiance(coefficients))
    d = np.asarray(design.directions)
    for n, s in zip(normals, shading, strict=True):
        ref = coefficients @ meridian_cosine_integrals(d, n) / np.pi
        assert abs(s - ref) <= TOL_TRANSPORT["probe_unshadowed_rel"] * ref


def test_cosine_lobe_constants():
    a = model.cosine_lobe_sh(6)
    np.testing.assert_allclose(
        a, [np.pi, 2 * np.pi / 3, np.pi / 4, 0, -np.pi / 24, 0, np.pi / 64], atol=1e-15
    )


def test_sh_transport_matches_ramamoorthi_hanrahan(getkey):
    import jax.numpy as jnp

    grid = gauss_legendre_grid(64)
    d = np.asarray(grid.directions)
    lobes = _unit([[1, 1, 1], [-1, 0.2, 0.3], [0, -1, -0.5]])
    env = 0.3 + sum(w * np.exp(8 * (d @ a - 1)) for w, a in zip([2, 1, 0.5], lobes, strict=True))
    c = np.asarray(sh_project(jnp.asarray(env), grid, 2))
    normals = _unit(np.random.default_rng(2).standard_normal((6, 3)))
    y = np.asarray(sh_basis(jnp.asarray(normals), 2))
    a_hat = np.array([np.pi] + [2 * np.pi / 3] * 3 + [np.pi / 4] * 5)
    e_rh = y @ (a_hat * c)
    basis = model.SHBasis(2)
    far = _far_mesh()
    points = np.zeros((6, 3))
    closed = prt.precompute_transport(
        far, basis, points=points, normals=normals, shadowed=False, key=getkey()
    )
    np.testing.assert_allclose(np.pi * np.asarray(closed.radiance(c)), e_rh, rtol=1e-12)
    up = np.abs(normals[:, 2]) < 2.0  # every normal: the far triangle is out of reach below
    sampled = prt.precompute_transport(
        far, basis, points=points, normals=normals, n_directions=4096, key=getkey()
    )
    np.testing.assert_allclose(
        np.asarray(sampled.bounces[0])[up],
        np.asarray(closed.bounces[0])[up],
        atol=TOL_TRANSPORT["sh_sampled_vs_closed"],
    )


def test_sh_closed_form_vs_grid_l4():
    import jax.numpy as jnp

    grid = gauss_legendre_grid(400)
    d, w = np.asarray(grid.directions), np.asarray(grid.weights)
    n = _unit(np.array([[0.3, -0.5, 0.8]]))
    y = np.asarray(sh_basis(jnp.asarray(d), 4))
    ref = (w * np.maximum(d @ n[0], 0.0)) @ y / np.pi
    got = np.asarray(model.SHBasis(4).unshadowed(jnp.asarray(n)))[0]
    np.testing.assert_allclose(got, ref, atol=TOL_TRANSPORT["sh_unshadowed_vs_grid"])


@pytest.mark.parametrize(
    ("sampling", "cell_exact"), [("cosine", True), ("cosine", False), ("cells", True)]
)
def test_occluding_plane_gives_zero(design, sampling, cell_exact, getkey):
    plane = trimesh.Trimesh(
        [[-100, -100, 1], [100, -100, 1], [100, 100, 1], [-100, 100, 1]], [[0, 2, 1], [0, 3, 2]]
    )
    points = np.array([[0.0, 0, 0], [3, -2, 0.5]])
    normals = np.array([[0.0, 0, 1], [0, 0, 1]])
    probe = model.CellBasis(design, sampling=sampling, cell_exact=cell_exact)
    for basis in (probe, model.SHBasis(2)):
        tr = prt.precompute_transport(
            plane, basis, points=points, normals=normals, n_directions=512, key=getkey()
        )
        t = np.asarray(tr.bounces)
        if sampling == "cells" and basis is probe:
            # The control variate leaves C_i(n) minus its stratified estimate, unbiased.
            assert np.abs(t).max() < TOL_TRANSPORT["cells_occluded_abs"]
            assert abs(t.sum()) < TOL_TRANSPORT["cells_occluded_abs"]
        else:
            assert np.all(t == 0.0)


def _quadrature_transport(generators, normal, visible, n=2_000_000):
    g = np.asarray(fibonacci_grid(n).directions)
    w = 4 * np.pi / n * np.maximum(g @ normal, 0.0) * visible(g)
    idx = np.argmax(g @ generators.T, axis=1)
    return np.bincount(idx, weights=w, minlength=len(generators)) / np.pi


@pytest.mark.slow
def test_ground_next_to_sphere_vs_brute_force(design, probe, getkey, quick):
    sphere = trimesh.creation.icosphere(4, radius=1.0)
    sphere.apply_translation([0, 0, 1.0])
    points = np.array([[1.6, 0.0, 0.0], [-1.0, 2.2, 0.0]])
    normals = np.array([[0.0, 0, 1], [0, 0, 1]])
    tr = prt.precompute_transport(
        sphere, probe, points=points, normals=normals, ground=0.0,
        n_directions=2048 if quick else 8192, key=getkey(),
    )  # fmt: skip
    d = np.asarray(design.directions)
    for p, n, t in zip(points, normals, np.asarray(tr.bounces[0]), strict=True):
        axis = np.array([0, 0, 1.0]) - p
        dist = np.linalg.norm(axis)
        cos_cap = np.sqrt(1 - (1 / dist) ** 2)
        ref = _quadrature_transport(d, n, lambda g, a=axis / dist, c=cos_cap: (g @ a) < c)
        tol = TOL_TRANSPORT["ground_sphere_abs"] * (2 if quick else 1)
        np.testing.assert_allclose(t, ref, atol=tol)
        assert abs(t.sum() - ref.sum()) < tol / 2


def test_ground_plane_height(design, probe, getkey):
    points = np.array([[0.0, 0, 1.0]])
    normals = np.array([[1.0, 0, 0]])
    tr = prt.precompute_transport(
        _far_mesh(), probe, points=points, normals=normals, ground=0.0, n_directions=4096,
        key=getkey(),
    )  # fmt: skip
    ref = _quadrature_transport(np.asarray(design.directions), normals[0], lambda g: g[:, 2] >= 0)
    np.testing.assert_allclose(np.asarray(tr.bounces[0, 0]), ref, atol=3e-3)
    # Exactly half the cosine lobe is above the horizon.
    assert abs(float(np.sum(tr.bounces[0, 0])) - 0.5) < 2e-3


def _open_sphere(cos_alpha=0.8):
    sphere = trimesh.creation.icosphere(4)
    sphere.invert()  # normals inward: the inside is the lit side
    keep = sphere.triangles_center[:, 2] < cos_alpha
    sphere.update_faces(keep)
    sphere.remove_unreferenced_vertices()
    return sphere


@pytest.mark.slow
def test_interreflection_sphere_series(probe, getkey, quick):
    """Inside a sphere every point sees any region with form factor area / (4πR²), so with a
    cap opening of fraction f and unit constant light outside, t_j = f (1 − f)^j exactly."""
    mesh = _open_sphere()
    tr = prt.precompute_transport(
        mesh, probe, bounces=3, n_directions=512 if quick else 1024, key=getkey()
    )
    f_exact = (1 - 0.8) / 2
    inner = np.asarray(mesh.vertices)[:, 2] < 0.5
    per = np.asarray(tr.radiance(np.ones(probe.size)))  # direct only (scene albedo 0)
    f = per[inner].mean()
    assert abs(f - f_exact) < 0.01 * 2  # the faceted opening
    sums = np.asarray(tr.bounces).sum(axis=2)[:, inner].mean(axis=1)
    for j in range(4):
        ref = f * (1 - f) ** j
        assert abs(sums[j] - ref) < TOL_TRANSPORT["sphere_bounce_rel"] * ref
    rho_s = 0.6
    total = np.asarray(tr.radiance(np.ones(probe.size), albedo=0.5, scene_albedo=rho_s))
    ref_total = 0.5 * sum(rho_s**j * sums[j] for j in range(4))
    np.testing.assert_allclose(total[inner].mean(), ref_total, rtol=1e-12)


def test_non_manifold_is_refused(probe, getkey):
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]]
    mesh = trimesh.Trimesh(v, [[0, 1, 2], [1, 0, 3], [0, 1, 4]], process=False)
    with pytest.raises(ValueError, match="not manifold"):
        prt.precompute_transport(mesh, probe, bounces=1, n_directions=8, key=getkey())
    box = trimesh.creation.box()
    with pytest.raises(ValueError, match="`points` to be the mesh vertices"):
        prt.precompute_transport(box, probe, points=np.zeros((2, 3)), normals=np.eye(3)[:2],
                                 bounces=1, key=getkey())  # fmt: skip
    with pytest.raises(ValueError, match="shadowed"):
        prt.precompute_transport(box, probe, shadowed=False, bounces=1, key=getkey())


def test_radiance_formula_and_shapes(getkey):
    rng = np.random.default_rng(3)
    b = rng.uniform(size=(3, 4, 5))
    jnp = jax.numpy
    tr = prt.Transport(jnp.zeros((4, 3)), jnp.tile(jnp.array([0, 0, 1.0]), (4, 1)), jnp.asarray(b))
    c = rng.uniform(size=(5, 3))
    rho, rho_s = np.array([0.2, 0.5, 0.9]), np.array([0.3, 0.4, 0.5])
    got = np.asarray(tr.radiance(c, albedo=rho, scene_albedo=rho_s))
    ref = rho * sum(rho_s**j * (b[j] @ c) for j in range(3))
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    mono = np.asarray(tr.radiance(c[:, 0], albedo=0.5, scene_albedo=0.25))
    np.testing.assert_allclose(mono, 0.5 * sum(0.25**j * b[j] @ c[:, 0] for j in range(3)))
    assert tr.radiance(c[:, 0], albedo=rho).shape == (4, 3)
    with pytest.raises(ValueError, match="coefficients"):
        tr.radiance(np.ones(4))


def test_deterministic_from_key(probe):
    sphere = trimesh.creation.icosphere(2)
    a = prt.precompute_transport(sphere, probe, ground=-1.0, n_directions=64, key=jax.random.key(1))
    b = prt.precompute_transport(sphere, probe, ground=-1.0, n_directions=64, key=jax.random.key(1))
    c = prt.precompute_transport(sphere, probe, ground=-1.0, n_directions=64, key=jax.random.key(2))
    assert np.array_equal(np.asarray(a.bounces), np.asarray(b.bounces))
    assert not np.array_equal(np.asarray(a.bounces), np.asarray(c.bounces))


def test_gltf_and_npz_round_trip(tmp_path, probe, getkey):
    sphere = trimesh.creation.icosphere(2)
    tr = prt.precompute_transport(sphere, probe, ground=-1.0, n_directions=32, bounces=1,
                                  key=getkey())  # fmt: skip
    path = prt.save_transport_gltf(sphere, tr, tmp_path / "t.glb", scene_albedo=0.5, basis=probe)
    doc, accessor = read_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    q = (probe.size + 3) // 4
    assert sorted(k for k in prim["attributes"] if k.startswith("_PROBE_T")) == sorted(
        f"_PROBE_T{i}" for i in range(q)
    )
    packed = np.concatenate([accessor(prim["attributes"][f"_PROBE_T{i}"]) for i in range(q)], 1)
    expect = np.asarray(tr.bounces[0]) + 0.5 * np.asarray(tr.bounces[1])
    np.testing.assert_allclose(packed[:, : probe.size], expect, rtol=1e-6, atol=1e-7)
    assert np.all(packed[:, probe.size :] == 0)
    np.testing.assert_allclose(accessor(prim["attributes"]["POSITION"]), sphere.vertices, atol=1e-6)
    assert doc["meshes"][0]["extras"]["probeopt"]["m"] == probe.size
    loaded = prt.load_mesh(path)
    assert len(loaded.faces) == len(sphere.faces)
    npz = prt.save_transport_npz(tr, tmp_path / "t.npz", basis=probe)
    back = prt.load_transport_npz(npz)
    assert np.array_equal(np.asarray(back.bounces), np.asarray(tr.bounces))


def test_gltf_y_up(tmp_path, probe, getkey):
    # up="y" writes glTF's own axes (x East, y Up, z South) and records them; T is unchanged.
    box = trimesh.creation.box((1.0, 2.0, 3.0))
    tr = prt.precompute_transport(box, probe, n_directions=8, shadowed=False, key=getkey())
    z_doc, z_acc = read_glb(prt.save_transport_gltf(box, tr, tmp_path / "z.glb"))
    y_doc, y_acc = read_glb(prt.save_transport_gltf(box, tr, tmp_path / "y.glb", up="y"))
    z_prim, y_prim = (d["meshes"][0]["primitives"][0]["attributes"] for d in (z_doc, y_doc))
    p = np.asarray(box.vertices)
    np.testing.assert_allclose(y_acc(y_prim["POSITION"]), p[:, [0, 2, 1]] * [1, 1, -1], atol=1e-6)
    n = np.asarray(tr.normals)
    np.testing.assert_allclose(y_acc(y_prim["NORMAL"]), n[:, [0, 2, 1]] * [1, 1, -1], atol=1e-6)
    assert np.array_equal(y_acc(y_prim["_PROBE_T0"]), z_acc(z_prim["_PROBE_T0"]))
    assert y_doc["meshes"][0]["extras"]["probeopt"]["up"] == "y"
    assert "y Up" in y_doc["meshes"][0]["extras"]["probeopt"]["frame"]
    assert z_doc["meshes"][0]["extras"]["probeopt"]["up"] == "z"
    # The box's height (3, along z) is along glTF's y.
    assert y_doc["accessors"][y_prim["POSITION"]]["max"][1] == pytest.approx(1.5)


def test_texel_transport(tmp_path, probe, getkey):
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                           process=False)  # fmt: skip
    quad.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1], [0, 1]])
    tex = prt.texel_transport(quad, probe, 8, shadowed=False, key=getkey())
    image, mask = tex.image()
    assert image.shape == (1, 8, 8, probe.size) and mask.all()
    up = np.asarray(probe.unshadowed(jax.numpy.array([[0, 0, 1.0]])))[0]
    np.testing.assert_allclose(image[0, 3, 5], up, rtol=1e-12)
    # Texel (row 0, col 0) is the top-left: u = 1/16, v = 1 − 1/16.
    rc = np.asarray(tex.texels)
    first = np.flatnonzero((rc[:, 0] == 0) & (rc[:, 1] == 0))[0]
    np.testing.assert_allclose(np.asarray(tex.transport.points)[first], [1 / 16, 15 / 16, 0])
    out = prt.save_texel_npz(tex, tmp_path / "tex.npz")
    with np.load(out) as f:
        assert f["transport"].shape == (1, 8, 8, probe.size) and f["mask"].all()
    with pytest.raises(ValueError, match="UV"):
        prt.texel_transport(trimesh.creation.box(), probe, 8, key=getkey())


def test_load_mesh(tmp_path):
    box = trimesh.creation.box()
    for ext in ("obj", "ply", "stl", "glb"):
        path = tmp_path / f"box.{ext}"
        box.export(path)
        mesh = prt.load_mesh(path)
        assert isinstance(mesh, trimesh.Trimesh) and len(mesh.faces) == 12
    scene = trimesh.Scene([box, trimesh.creation.box().apply_translation([3, 0, 0])])
    scene.export(tmp_path / "two.glb")
    assert len(prt.load_mesh(tmp_path / "two.glb").faces) == 24
    bad = tmp_path / "bad.ply"
    bad.write_text("this is not a mesh")
    with pytest.raises(ValueError, match=r"bad\.ply"):
        prt.load_mesh(bad)
    with pytest.raises(ValueError, match=r"missing\.obj"):
        prt.load_mesh(tmp_path / "missing.obj")


def test_progress_bar(probe, getkey):
    from rich.progress import Progress

    sphere = trimesh.creation.icosphere(1)
    with Progress(disable=True) as bar:
        prt.precompute_transport(sphere, probe, n_directions=8, key=getkey(), progress=bar)
        assert bar.tasks[0].completed == len(sphere.vertices)


def test_cell_layout_tiles_each_cell(design):
    from probeopt.partition import cell_solid_angles

    probe = model.CellBasis(design, sampling="cells")
    layout = probe.layout(512)
    rng = np.random.default_rng(0)
    d = layout.directions(rng.random((64, 2)))
    # Every sample lies in its own cell, and the weights tile each cell exactly.
    inside = np.argmax(d @ np.asarray(design.directions).T, axis=-1) == layout.cell[None]
    assert inside.all()
    areas = np.asarray(cell_solid_angles(design.directions, probe.topology))
    np.testing.assert_allclose(np.bincount(layout.cell, layout.weight), areas, rtol=1e-12)
    assert probe.n_samples(np.eye(3), 512) == layout.size and abs(layout.size - 1024) < 0.05 * 1024
    # Uniform within the cell: Σ w f(ω) over random shifts averages to ∫_{P_i} f, here
    # f = (n·ω)⁺ for a tilted n, whose integral is the closed form C_i(n).
    n = _unit([0.3, -0.5, 0.8])
    f = np.maximum(d @ n, 0.0) * layout.weight[None]
    per_cell = np.add.reduceat(f, layout.starts, axis=1)
    exact = np.pi * np.asarray(probe.unshadowed(jax.numpy.asarray(n[None])))[0]
    stderr = per_cell.std(axis=0) / np.sqrt(len(f)) + 1e-15
    assert np.all(np.abs(per_cell.mean(axis=0) - exact) < 5 * stderr + 1e-12)


def _wall(x, half_width, height):
    """The wall x = `x`, |y| <= `half_width`, 0 <= z <= `height`, and its visibility from the
    origin (True where a direction misses it)."""
    mesh = trimesh.Trimesh(
        [
            [x, -half_width, 0],
            [x, half_width, 0],
            [x, half_width, height],
            [x, -half_width, height],
        ],
        [[0, 1, 2], [0, 2, 3]],
    )

    def visible(g):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = x / g[:, 0]
            hit = (g[:, 0] > 0) & (np.abs(t * g[:, 1]) <= half_width) & (t * g[:, 2] <= height)
        return ~hit

    return mesh, visible


def _copies_transport(mesh, basis, s, key, copies=48):
    points = np.zeros((copies, 3))
    normals = np.tile([0.0, 0.0, 1.0], (copies, 1))
    t = prt.precompute_transport(mesh, basis, points=points, normals=normals, n_directions=s,
                                 key=key)  # fmt: skip
    return np.asarray(t.bounces[0])


def test_cell_sampling_is_unbiased(getkey):
    """A point beside a wall that covers parts of several cells: 48 independent copies of the
    per-cell estimate average to the brute-force transport, and unoccluded cells are exact."""
    d = preset("110d")
    wall, visible = _wall(0.4, 0.3, 1.0)
    ref = _quadrature_transport(np.asarray(d.directions), np.array([0, 0, 1.0]), visible, 500_000)
    t = _copies_transport(wall, model.CellBasis(d, sampling="cells"), 256, getkey())
    stderr = t.std(axis=0, ddof=1) / np.sqrt(len(t))
    assert np.all(np.abs(t.mean(axis=0) - ref) <= 4.5 * stderr + TOL_TRANSPORT["wall_quadrature"])
    exact = np.asarray(model.CellBasis(d).unshadowed(jax.numpy.array([[0, 0, 1.0]])))[0]
    free = stderr == 0
    assert 0 < free.sum() < d.k
    np.testing.assert_allclose(
        t[:, free], np.broadcast_to(exact[free], t[:, free].shape), rtol=1e-12
    )


def test_cell_sampling_reduces_variance_near_the_horizon(getkey):
    """A low wall (elevations 0–10°) shadows cells near the horizon, where cosine-weighted rays
    are sparse: at the same number of cast rays the per-cell samples' relative variance
    Σ_i Var(t_i)/t_i,unshadowed² is lower (measured 0.27 against 0.45, 128 copies; in the
    zenith cells it is the other way round: see `CellBasis`)."""
    d = preset("110d")
    wall, _ = _wall(2.0, 1.5, 0.35)
    cells = model.CellBasis(d, sampling="cells")
    up = np.array([[0.0, 0.0, 1.0]])
    cast = int(np.sum(cells.sample(up, 512, np.full((1, 2), 0.5))[0] @ up[0] > 0))
    exact = np.asarray(cells.unshadowed(jax.numpy.asarray(up)))[0]
    relative = {}
    for basis, s in ((cells, 512), (model.CellBasis(d, sampling="cosine"), cast)):
        t = _copies_transport(wall, basis, s, getkey(), copies=128)
        relative[basis.sampling] = float(
            np.sum(t.var(axis=0, ddof=1)[exact > 0] / exact[exact > 0] ** 2)
        )
    assert relative["cells"] < 0.8 * relative["cosine"], relative


def test_transport_cli(tmp_path, capsys):
    from probeopt._cli import main
    from probeopt.design import save_design

    save_design(preset("6d"), tmp_path / "d.json")
    sphere = trimesh.creation.icosphere(1)
    sphere.apply_translation([0, 0, 1.0])
    sphere.export(tmp_path / "s.ply")
    out = tmp_path / "out"
    args = ["transport", str(tmp_path / "d.json"), str(tmp_path / "s.ply"), "--ground", "0"]
    args += ["--rays", "32"]
    assert main([*args, "--bounces", "1", "--sh", "9", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    names = ["transport-sh9.glb", "transport-sh9.npz", "transport.glb", "transport.npz"]
    assert summary["files"] == names and sorted(p.name for p in out.iterdir()) == names
    # The files hold what the API computes with the same key (seed 0, basis 0).
    mesh = prt.load_mesh(tmp_path / "s.ply")
    key = jax.random.fold_in(jax.random.key(0), 0)
    ref = prt.precompute_transport(mesh, model.CellBasis(preset("6d")), ground=0.0, bounces=1,
                                   n_directions=32, key=key)  # fmt: skip
    back = prt.load_transport_npz(out / "transport.npz")
    np.testing.assert_array_equal(np.asarray(back.bounces), np.asarray(ref.bounces))
    doc, _ = read_glb(out / "transport.glb")
    assert doc["meshes"][0]["extras"]["probeopt"]["m"] == 6
    # Bad input: exit 2, one line on stderr, and nothing written.
    (tmp_path / "bad.obj").write_text("not a mesh\n")
    nonmanifold = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]],
                                  [[0, 1, 2], [1, 0, 3], [0, 1, 4]], process=False)  # fmt: skip
    nonmanifold.export(tmp_path / "nm.ply")
    design = "transport", str(tmp_path / "d.json")
    cases = [
        ([*design, str(tmp_path / "bad.obj")], "bad.obj"),
        ([*design, str(tmp_path / "missing.ply")], "missing.ply"),
        ([*design, str(tmp_path / "nm.ply"), "--bounces", "1"], "not manifold"),
        ([*design, str(tmp_path / "s.ply"), "--rays", "0"], "--rays"),
        ([*design, str(tmp_path / "s.ply"), "--bounces", "-1"], "--bounces"),
        ([*design, str(tmp_path / "s.ply"), "--ground", "nan"], "finite"),
        ([*design, str(tmp_path / "s.ply"), "--texels", "8"], "UV"),
    ]
    for argv, message in cases:
        target = tmp_path / "never"
        assert main([*argv, "-o", str(target)]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, err
        assert not target.exists()
    assert main([*args, "-o", str(out)]) == 2  # a non-empty folder without --force
    assert "--force" in capsys.readouterr().err
