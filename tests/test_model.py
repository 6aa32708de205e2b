"""probeopt.model: measurement, reconstruction, SH baseline, losses and their gradients."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import count_traces, random_directions

from probeopt.design import ProbeDesign, preset
from probeopt.lighting import AbstractPrior, EnvironmentBatch
from probeopt.lighting.priors import split_key
from probeopt.model import (
    PiecewiseConstant,
    PriorLinear,
    RadianceLoss,
    RandomOccluders,
    ShadingLoss,
    SunAware,
    basis_coefficients,
    design_metrics,
    measure,
    prepare_loss,
    probe_coefficients,
    reconstruct,
    sh_coefficients,
    sh_metrics,
    sh_window,
)
from probeopt.model._assign import default_temperature
from probeopt.model._discrete import cell_basis
from probeopt.partition import nearest_cell
from probeopt.sphere import fibonacci_grid, gauss_legendre_grid, safe_normalize, sh_basis

TOL_MODEL = {
    # Sums of O(n) float64 terms of size ~1: rounding ~ n·eps ≈ 1e-12 relative.
    "rounding": 1e-10,
    # The brief's bound for an environment constant on the cells.
    "piecewise_exact": 1e-6,
    # Gauss–Legendre with 9 latitude nodes integrates Y_l Y_l' (degree <= 8) exactly.
    "sh_exact": 1e-12,
    # Closed-form vs quadrature C_i on 2^16 Fibonacci nodes: boundary error O(n^-3/4) ≈ 1e-3
    # relative per cell (see tests/helpers.py "cosine_vs_quadrature").
    "exact_vs_quadrature_c": 5e-3,
    # The brief's gradient-quality bound (measured 0.996-0.9996 at 2^14 vs 2^19, k = 8).
    "gradient_cosine": 0.95,
    # jit vs eager: XLA reorders sums; float64.
    "jit_vs_eager": 1e-12,
    # A batch padded with weight-0 environments against the batch alone: sums over more
    # (zero) terms in another order, through the prior estimate's k × k solve (its condition
    # number amplifies the reordering: measured 3e-9); float64.
    "padding": 1e-7,
}


# --- Test priors (the concrete priors live in probeopt.lighting, written separately) ----------


def _unit(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


class SmoothPrior(AbstractPrior):
    """exp of a random SH field (l <= 3) with a random tint, plus a random sun above the
    horizon (irradiance uniform in [0, sun_irradiance])."""

    sun_irradiance: float = 20.0

    def sample(self, key, n, grid, *, split="train"):
        ka, kt, ks, ke = jax.random.split(split_key(key, split), 4)
        a = 0.5 * jax.random.normal(ka, (n, 16))
        field = jnp.exp(sh_basis(grid.directions, 3) @ a.T).T
        tint = jax.random.uniform(kt, (n, 1, 3), minval=0.7, maxval=1.3)
        s = _unit(jax.random.normal(ks, (n, 3)))
        s = s.at[:, 2].set(jnp.abs(s[:, 2]))
        e = self.sun_irradiance * jax.random.uniform(ke, (n, 1)) * jnp.ones((1, 3))
        return EnvironmentBatch(field[..., None] * tint, s, e)

    def describe(self):
        return {"type": "test-smooth", "sun_irradiance": self.sun_irradiance}


class SunPathPrior(AbstractPrior):
    """A gradient sky with circumsolar brightening and dim ground, and a sun on a day's arc at
    latitude 45° N (hour angle within ±75°, declination within ±10°), attenuated by a random
    cloudiness."""

    def sample(self, key, n, grid, *, split="train"):
        kh, kd, kc = jax.random.split(split_key(key, split), 3)
        lat = math.radians(45.0)
        hour = jax.random.uniform(kh, (n,), minval=-1.3, maxval=1.3)
        dec = jax.random.uniform(kd, (n,), minval=-0.17, maxval=0.17)
        east = -jnp.cos(dec) * jnp.sin(hour)
        north = jnp.sin(dec) * jnp.cos(lat) - jnp.cos(dec) * jnp.cos(hour) * jnp.sin(lat)
        up = jnp.sin(dec) * jnp.sin(lat) + jnp.cos(dec) * jnp.cos(hour) * jnp.cos(lat)
        s = jnp.stack([east, north, up], -1)
        z = grid.directions[:, 2][:, None]
        circumsolar = 3.0 * jnp.exp(4 * (grid.directions @ s.T - 1))
        sky = jnp.where(z > 0, 20.0 * (1.0 + 0.5 * (1 - z) + circumsolar), 5.0).T
        cloud = jax.random.uniform(kc, (n, 1), minval=0.3, maxval=1.0)
        e = jnp.where(up[:, None] > 0, 900.0 * jnp.maximum(up, 0)[:, None] ** 0.3 * cloud, 0.0)
        rgb = jnp.asarray([0.8, 0.9, 1.2])
        return EnvironmentBatch(sky[..., None] * rgb[None, None, :], s, e * jnp.ones((1, 3)))

    def describe(self):
        return {"type": "test-sunpath"}


class IndoorPrior(AbstractPrior):
    """A bright upper hemisphere: three ceiling lamps near the zenith and a window on a wall,
    over dim walls and floor; no sun."""

    def sample(self, key, n, grid, *, split="train"):
        kl, kw, ki = jax.random.split(split_key(key, split), 3)
        d = grid.directions
        spread = jnp.asarray([[[0.5, 0.5, 0.2]]])
        zenith = jnp.asarray([[[0.0, 0.0, 1.0]]])
        lamps = _unit(jax.random.normal(kl, (n, 3, 3)) * spread + zenith)
        lamp = jnp.sum(jnp.exp((jnp.einsum("blx,nx->bln", lamps, d) - 1) / 0.02), axis=1)
        az = jax.random.uniform(kw, (n,), maxval=2 * jnp.pi)
        window = _unit(jnp.stack([jnp.sin(az), jnp.cos(az), jnp.full_like(az, 0.25)], -1))
        window = jnp.exp((window @ d.T - 1) / 0.05)
        base = 0.5 + 1.5 * jnp.maximum(d[:, 2], 0)
        power = jax.random.uniform(ki, (n, 2), minval=0.5, maxval=2.0)
        radiance = base[None] + 30 * power[:, :1] * lamp + 10 * power[:, 1:] * window
        return EnvironmentBatch.without_sun(radiance[..., None] * jnp.ones((1, 1, 3)))

    def describe(self):
        return {"type": "test-indoor"}


# --- Helpers ----------------------------------------------------------------------------------


def _random_design(key, k):
    """Uniformly random directions (not all in one hemisphere), mean-direction normals."""
    seed = int(jax.random.randint(key, (), 0, 2**31 - 1))
    return ProbeDesign(jnp.asarray(random_directions(np.random.default_rng(seed), k)))


def _brute_force_reconstruction(design, envs, grid):
    """L̂ on the grid, explicitly: the coefficient of each node's hard cell (numpy)."""
    coeffs = np.asarray(probe_coefficients(design, envs, grid))
    cells = np.asarray(nearest_cell(grid.directions, design.directions))
    return coeffs[:, cells, :]


# --- Measurement and reconstruction -----------------------------------------------------------


def test_piecewise_constant_environment_is_reconstructed_exactly(getkey):
    grid = fibonacci_grid(4096)
    design = _random_design(getkey(), 9)
    cells = np.asarray(nearest_cell(grid.directions, design.directions))
    values = np.asarray(jax.random.uniform(getkey(), (2, 9, 3), minval=0.5, maxval=3.0))
    envs = EnvironmentBatch.without_sun(jnp.asarray(values[:, cells, :]))
    coeffs = probe_coefficients(design, envs, grid)
    np.testing.assert_allclose(coeffs, values, rtol=TOL_MODEL["rounding"])
    l_hat = reconstruct(design, coeffs, grid.directions)
    np.testing.assert_allclose(l_hat, envs.radiance, rtol=TOL_MODEL["rounding"])
    for channels in ("luminance", "rgb"):
        err = RadianceLoss(channels=channels)(design, envs, grid)
        assert abs(float(err)) <= TOL_MODEL["piecewise_exact"]
    # In the orthonormal basis b_i = [ω ∈ P_i]/√|P_i| (exact |P_i|): Σ_i (L_i √|P_i|)² = ∫ L̂².
    from probeopt.partition import cell_solid_angles, voronoi_topology

    omega = cell_solid_angles(design.directions, voronoi_topology(np.asarray(design.directions)))
    np.testing.assert_allclose(
        jnp.sum(basis_coefficients(design, coeffs) ** 2, axis=1),
        jnp.einsum("i,bic->bc", omega, coeffs**2),
        rtol=TOL_MODEL["rounding"],
    )
    # ...and a non-constant environment is not.
    wavy = EnvironmentBatch.without_sun(envs.radiance * (1.5 + grid.directions[None, :, :1]))
    assert float(RadianceLoss()(design, wavy, grid)) > 1e-3


@pytest.mark.slow
def test_design_metadata_does_not_recompile(getkey):
    # A design's name, prior and provenance are static fields: reaching a compiled function,
    # they would compile a new program for every design file. Same arrays, new metadata: no
    # trace at all once the first design has compiled everything.
    grid = fibonacci_grid(512)
    envs = SmoothPrior().sample(getkey(), 2, grid)
    base = preset("6d")
    named = [
        ProbeDesign(
            base.directions, base.normals, name=f"d{i}", prior={"i": i}, provenance={"i": i}
        )
        for i in range(3)
    ]
    key = getkey()

    def use(design):
        coefficients = probe_coefficients(design, envs, grid)
        measure(design, envs, grid)
        reconstruct(design, coefficients, grid.directions[:7])
        design_metrics(design, envs, grid, key=key)
        ShadingLoss(n_transport=4)(design, envs, grid, key=key)

    use(base)
    with count_traces() as traces:
        for design in named:
            use(design)
    assert traces == []


@pytest.mark.parametrize(
    "reconstruction", [pytest.param("piecewise", marks=pytest.mark.slow), "sun+prior"]
)
def test_a_padded_batch_scores_as_its_real_environments(getkey, monkeypatch, reconstruction):
    # design() scores splits of different sizes padded to one batch (`batch_to`): the dark
    # padding environments weigh 0, so every metric is that of the real ones, and a second
    # size reuses the programs the first compiled (no loss is prepared, i.e. traced, again).
    # Two programs per loss (each a few seconds to compile): the 3 environments alone, and the
    # batch of 5, which the first size fills and the second pads.
    grid = fibonacci_grid(512)
    recon = PiecewiseConstant() if reconstruction == "piecewise" else SunAware(PriorLinear())
    design = preset("14d")
    key = getkey()
    losses = {
        "shading": ShadingLoss(n_transport=8, reconstruction=recon),
        "radiance": RadianceLoss(reconstruction=recon),
    }
    traced = []
    for cls in (ShadingLoss, RadianceLoss):
        monkeypatch.setattr(cls, "prepare", _recording(cls.prepare, traced))
    envs = SmoothPrior().sample(getkey(), 3, grid)
    want = design_metrics(design, envs, grid, key=key, **losses)
    full = design_metrics(
        design, SmoothPrior().sample(getkey(), 5, grid), grid, key=key, **losses, batch_to=5
    )
    assert all(np.isfinite(v) for v in full.values())
    before = len(traced)
    got = design_metrics(design, envs, grid, key=key, **losses, batch_to=5)
    assert len(traced) == before  # the second size: no loss is prepared again
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=TOL_MODEL["padding"])
    with pytest.raises(ValueError, match="batch_to"):
        design_metrics(design, envs, grid, key=key, batch_to=2)


@pytest.mark.parametrize(
    "loss, reconstruction",
    [
        ("shading", "sun+prior"),
        pytest.param("shading", "prior", marks=pytest.mark.slow),
        ("radiance", "sun+prior"),
        pytest.param("radiance", "prior", marks=pytest.mark.slow),
    ],
)
def test_an_estimate_fitted_on_the_scored_rows_shares_their_coefficients(
    getkey, loss, reconstruction
):
    """Fitted on the scored rows, the prior estimate reads their coefficients once, for itself
    and for the estimate (`per_row`): the value and the gradient are those of the same fit
    handed the same rows as separate samples (which measures them again)."""
    grid = fibonacci_grid(1024)
    recon = SunAware(PriorLinear()) if reconstruction == "sun+prior" else PriorLinear()
    envs = SunPathPrior().sample(getkey(), 12, grid)
    if loss == "shading":
        shared = prepare_loss(
            ShadingLoss(n_transport=16, reconstruction=recon), envs, grid, key=getkey()
        )
        samples = shared.truth_parts
    else:
        shared = prepare_loss(RadianceLoss(reconstruction=recon), envs, grid)
        samples = (shared.rows, shared.norm2)
    assert shared.fit_data is None
    separate = eqx.tree_at(lambda p: p.fit_data, shared, samples, is_leaf=lambda x: x is None)
    tau = default_temperature(grid.size)
    p = _unit(jax.random.normal(getkey(), (10, 3), dtype=jnp.float64))
    score = jax.jit(
        lambda p, prepared: jax.value_and_grad(lambda p: prepared(cell_basis(p, None, grid, tau)))(
            p
        )
    )
    results = [score(p, prepared) for prepared in (shared, separate)]
    (v0, g0), (v1, g1) = results
    np.testing.assert_allclose(float(v0), float(v1), rtol=TOL_MODEL["rounding"])
    np.testing.assert_allclose(g0, g1, rtol=TOL_MODEL["rounding"], atol=1e-12)


def _recording(prepare, calls):
    def recorded(self, *args, **kwargs):
        calls.append(type(self).__name__)
        return prepare(self, *args, **kwargs)

    return recorded


def test_constant_environment_gives_its_value(getkey):
    grid = fibonacci_grid(2**16)
    design = preset("14d-indoor")
    rgb = jnp.asarray([0.3, 1.0, 2.5])
    envs = EnvironmentBatch.without_sun(jnp.broadcast_to(rgb, (1, grid.size, 3)))
    np.testing.assert_allclose(
        probe_coefficients(design, envs, grid)[0], jnp.broadcast_to(rgb, (14, 3)), rtol=1e-12
    )
    # With the closed-form C_i only the quadrature error of S_i remains.
    exact = probe_coefficients(design, envs, grid, cosine_integrals="exact")[0]
    np.testing.assert_allclose(exact, jnp.broadcast_to(rgb, (14, 3)), rtol=5e-3)
    # S_i = ρ/π L C_i.
    s = measure(design, envs, grid, albedo=0.8)[0]
    c = cell_basis(design.directions, design.normals, grid, 0.01).cosine_integrals
    np.testing.assert_allclose(s, 0.8 / np.pi * c[:, None] * rgb[None], rtol=1e-12)


def test_sun_is_measured_exactly(getkey):
    grid = fibonacci_grid(1024)
    design = preset("14d")
    b = 5
    s = _unit(jax.random.normal(getkey(), (b, 3), dtype=jnp.float64))
    e = jax.random.uniform(getkey(), (b, 3), minval=100.0, maxval=1000.0, dtype=jnp.float64)
    envs = EnvironmentBatch(jnp.zeros((b, grid.size, 3)), s, e)
    readings = np.asarray(measure(design, envs, grid, albedo=0.5))
    d, n = np.asarray(design.directions), np.asarray(design.normals)
    for j in range(b):
        cell = int(np.argmax(d @ np.asarray(s[j])))
        expected = np.zeros((14, 3))
        expected[cell] = 0.5 / np.pi * np.asarray(e[j]) * max(n[cell] @ np.asarray(s[j]), 0.0)
        np.testing.assert_allclose(readings[j], expected, rtol=1e-14, atol=1e-14)


def test_sh25_reproduces_band_limited_environment(getkey):
    grid = gauss_legendre_grid(9)  # exact for Y_l Y_l' with l + l' <= 17
    coeffs = jax.random.normal(getkey(), (3, 25, 3), dtype=jnp.float64)
    radiance = jnp.einsum("nj,bjc->bnc", sh_basis(grid.directions, 4), coeffs)
    envs = EnvironmentBatch.without_sun(radiance)
    got = sh_coefficients(envs, grid)
    np.testing.assert_allclose(got, coeffs, atol=TOL_MODEL["sh_exact"])
    metrics = sh_metrics(envs, grid, key=getkey(), radiance=RadianceLoss(channels="rgb"))
    assert abs(metrics["radiance"]) < TOL_MODEL["sh_exact"]
    # A band-limited environment has nothing above l = 4 for a window to remove...
    hann = sh_coefficients(envs, grid, window="hanning")
    np.testing.assert_allclose(hann, coeffs * sh_window(4, "hanning")[None, :, None], rtol=1e-12)
    # ...while l = 3 truncation of it is not exact.
    assert float(jnp.max(jnp.abs(sh_coefficients(envs, grid, lmax=3) - coeffs[:, :16]))) < 1e-12


def test_sh_window_factors(no_runtime_typecheck):
    np.testing.assert_allclose(sh_window(2, "none"), np.ones(9))
    np.testing.assert_allclose(sh_window(1, "hanning"), [1.0, 0.5, 0.5, 0.5])
    lanczos = sh_window(1, "lanczos")
    np.testing.assert_allclose(lanczos, [1.0] + [2 / np.pi] * 3)
    with pytest.raises(ValueError, match="`window`"):
        sh_window(4, "gauss")


def test_sun_enters_sh_as_a_delta(getkey):
    grid = fibonacci_grid(256)
    s = _unit(jax.random.normal(getkey(), (2, 3), dtype=jnp.float64))
    e = jnp.asarray([[10.0, 20.0, 30.0], [1.0, 1.0, 1.0]])
    envs = EnvironmentBatch(jnp.zeros((2, grid.size, 3)), s, e)
    expected = sh_basis(s, 4)[:, :, None] * e[:, None, :]
    np.testing.assert_allclose(sh_coefficients(envs, grid), expected, rtol=1e-13)


# --- Losses against brute force ---------------------------------------------------------------


@pytest.mark.parametrize("channels", ["luminance", "rgb"])
def test_shading_loss_matches_brute_force(getkey, channels):
    grid = fibonacci_grid(2048)
    envs = SmoothPrior().sample(getkey(), 4, grid)
    design = _random_design(getkey(), 10)
    key = getkey()
    loss = ShadingLoss(n_transport=32, channels=channels)
    value = float(loss(design, envs, grid, key=key))

    # Brute force: explicit L̂ on the grid, T on the grid, the sun added analytically.
    transport = loss.transport.sample(key, 32)
    t = np.asarray(transport(grid.directions))  # (M, n)
    u = np.asarray(transport.unshadowed(grid.directions))
    w = np.asarray(grid.weights)
    l_hat = _brute_force_reconstruction(design, envs, grid)
    sky = np.asarray(envs.radiance)
    s = np.asarray(envs.sun_direction)
    t_sun = np.asarray(transport(jnp.asarray(s)))  # (M, b)
    u_sun = np.asarray(transport.unshadowed(jnp.asarray(s)))
    e = np.asarray(envs.sun_irradiance)
    occluded = np.asarray(transport.occluded)
    luma = np.array([0.2126, 0.7152, 0.0722])
    per_env, shadow = [], []
    for b in range(envs.size):
        pred = np.einsum("mn,nc->mc", t * w, l_hat[b])
        truth = np.einsum("mn,nc->mc", t * w, sky[b]) + t_sun[:, b, None] * e[b]
        lit = np.einsum("mn,nc->mc", u * w, sky[b]) + u_sun[:, b, None] * e[b]
        if channels == "luminance":
            pred, truth, lit = pred @ luma, truth @ luma, lit @ luma
        scale = lit.mean(axis=0)
        err2 = (pred - truth) ** 2
        per_env.append(np.sqrt(err2.mean(axis=0)) / scale)
        shadow.append(np.sqrt(err2[occluded].mean(axis=0)) / scale)
    np.testing.assert_allclose(value, np.mean(per_env), rtol=TOL_MODEL["rounding"])
    metrics = design_metrics(design, envs, grid, key=key, shading=loss)
    np.testing.assert_allclose(metrics["shading"], np.mean(per_env), rtol=TOL_MODEL["rounding"])
    np.testing.assert_allclose(metrics["shadow"], np.mean(shadow), rtol=TOL_MODEL["rounding"])
    assert occluded.any() and not occluded.all()


def test_radiance_loss_matches_brute_force(getkey):
    grid = fibonacci_grid(4096)
    envs = SmoothPrior().sample(getkey(), 3, grid)
    design = _random_design(getkey(), 12)
    w = np.asarray(grid.weights)
    sky = np.asarray(envs.radiance)
    # Exclude: reconstruct from the sky alone.
    sky_only = EnvironmentBatch.without_sun(envs.radiance)
    l_hat = _brute_force_reconstruction(design, sky_only, grid)
    err = [
        np.sum(w[:, None] * (l_hat[b] - sky[b]) ** 2) / np.sum(w[:, None] * sky[b] ** 2)
        for b in range(3)
    ]
    value = float(RadianceLoss(channels="rgb")(design, envs, grid))
    # rgb averages per channel; the brute force above pools channels, so compare per channel.
    per_channel = [
        np.sum(w * (l_hat[b, :, c] - sky[b, :, c]) ** 2) / np.sum(w * sky[b, :, c] ** 2)
        for b in range(3)
        for c in range(3)
    ]
    np.testing.assert_allclose(value, np.mean(per_channel), rtol=1e-9)
    assert np.mean(err) > 0
    # Disk: the sun spread over its disk dominates ‖L‖², so ε is close to 1.
    disk = float(RadianceLoss(sun="disk")(design, SunPathPrior().sample(getkey(), 3, grid), grid))
    assert 0.9 < disk < 1.0 + 1e-9


# --- Gradients --------------------------------------------------------------------------------


def _hard_objective(p, prepared, grid, temperature, normals):
    d = safe_normalize(p)
    return prepared(cell_basis(d, normals, grid, temperature))


@pytest.mark.slow
@pytest.mark.parametrize("which", ["shading", "radiance", "shading, prior"])
def test_gradient_matches_fine_finite_differences(getkey, quick, which):
    """The straight-through gradient on the training grid against central differences of the
    hard objective on a 32x finer grid, the step (0.015) 3x (quick) or 4x the fine spacing.
    "shading, prior": through the prior estimate fitted on the scored environments."""
    k = 6 if quick else 8
    coarse, fine = (
        (fibonacci_grid(2**13), fibonacci_grid(2**18))
        if quick
        else (
            fibonacci_grid(2**14),
            fibonacci_grid(2**19),
        )
    )
    loss = {
        "shading": ShadingLoss(n_transport=32),
        "radiance": RadianceLoss(),
        "shading, prior": ShadingLoss(n_transport=32, reconstruction=PriorLinear()),
    }[which]
    key, env_key = getkey(), getkey()
    prior = SmoothPrior(sun_irradiance=0.0)  # a sun is a point: its hard objective jumps
    n_envs = 16 if which == "shading, prior" else 4  # the estimate fits k² moments on them
    pc = loss.prepare(prior.sample(env_key, n_envs, coarse), coarse, key=key)
    pf = loss.prepare(prior.sample(env_key, n_envs, fine), fine, key=key)
    tau = default_temperature(coarse.size)
    grad = jax.jit(jax.grad(_hard_objective), static_argnums=(3,))
    value = jax.jit(_hard_objective, static_argnums=(3,))
    h = 0.015
    for normals in (None, "fixed"):
        p = _unit(jax.random.normal(getkey(), (k, 3), dtype=jnp.float64))
        n = None if normals is None else p
        g = np.asarray(grad(p, pc, coarse, tau, n))
        fd = np.zeros((k, 3))
        for i in range(k):
            for j in range(3):
                e = jnp.zeros((k, 3)).at[i, j].set(h)
                fd[i, j] = (value(p + e, pf, fine, 1e-3, n) - value(p - e, pf, fine, 1e-3, n)) / (
                    2 * h
                )
        cosine = np.sum(g * fd) / np.linalg.norm(g) / np.linalg.norm(fd)
        assert cosine >= TOL_MODEL["gradient_cosine"], (normals, cosine)


@pytest.mark.slow
def test_loss_gradient_is_finite_at_degenerate_designs(getkey):
    """100 random starts, a third with coincident and a third with near-coincident directions,
    some with a zero vector: every loss value and gradient is finite."""
    grid = fibonacci_grid(512)
    envs = SmoothPrior().sample(getkey(), 2, grid)
    rng = np.random.default_rng(0)
    p = rng.standard_normal((100, 6, 3))
    p[0::3, 1] = p[0::3, 0] * (1 + 1e-12)
    p[1::3, 2] = p[1::3, 0] + 1e-9 * rng.standard_normal(p[1::3, 0].shape)
    p[0::5, 3] = 0.0
    p = jnp.asarray(p)
    shading = ShadingLoss(n_transport=8).prepare(envs, grid, key=getkey())
    radiance = RadianceLoss(sun="disk").prepare(envs, grid)

    def all_losses(p):
        # Every loss, with mean-direction and with fixed (possibly zero) normals, in one jit.
        return jnp.stack(
            [
                _hard_objective(p, prepared, grid, 0.05, normals)
                for prepared in (shading, radiance)
                for normals in (None, p)
            ]
        )

    values, grads = jax.jit(jax.vmap(lambda p: (all_losses(p), jax.jacrev(all_losses)(p))))(p)
    assert values.shape == (100, 4) and grads.shape == (100, 4, 6, 3)
    assert np.all(np.isfinite(np.asarray(values))) and np.all(np.isfinite(np.asarray(grads)))


# --- Transformations and errors ---------------------------------------------------------------


@pytest.mark.slow
def test_jit_matches_eager_and_vmap_matches_loop(getkey):
    grid = fibonacci_grid(256)
    envs = SmoothPrior().sample(getkey(), 3, grid)
    design = _random_design(getkey(), 7)
    key = getkey()
    loss = ShadingLoss(n_transport=8)
    # (Preparing eagerly would spend its time in eager PRNG sampling: score eagerly instead.)
    prepared = eqx.filter_jit(loss.prepare)(envs, grid, key=key)
    with jax.disable_jit():
        eager = prepared(cell_basis(design.directions, design.normals, grid, 0.05))
    jitted = eqx.filter_jit(lambda p: p(cell_basis(design.directions, design.normals, grid, 0.05)))(
        prepared
    )
    np.testing.assert_allclose(jitted, eager, rtol=TOL_MODEL["jit_vs_eager"])

    # vmap over environments: the batch loss is the mean of single-environment losses.
    def single(radiance, sun_d, sun_e):
        one = EnvironmentBatch(radiance[None], sun_d[None], sun_e[None])
        return loss(design, one, grid, key=key)

    per_env = jax.vmap(single)(envs.radiance, envs.sun_direction, envs.sun_irradiance)
    np.testing.assert_allclose(
        jnp.mean(per_env), loss(design, envs, grid, key=key), rtol=TOL_MODEL["rounding"]
    )


def test_bad_configuration_is_a_value_error(getkey, no_runtime_typecheck):
    grid = fibonacci_grid(256)
    envs = SmoothPrior().sample(getkey(), 1, grid)
    with pytest.raises(ValueError, match="`channels`"):
        ShadingLoss(channels="xyz")
    with pytest.raises(ValueError, match="`sun`"):
        RadianceLoss(sun="spread")
    with pytest.raises(ValueError, match="`n_transport`"):
        ShadingLoss(n_transport=0)
    with pytest.raises(ValueError, match="`occluded_fraction`"):
        RandomOccluders(occluded_fraction=1.5)
    with pytest.raises(ValueError, match="needs `key`"):
        ShadingLoss()(preset("14d"), envs, grid)
    with pytest.raises(ValueError, match="sampled on 256 directions"):
        measure(preset("14d"), envs, fibonacci_grid(300))
    with pytest.raises(ValueError, match="`temperature`"):
        RadianceLoss()(preset("14d"), envs, grid, temperature=-1.0)
    with pytest.raises(ValueError, match="`cosine_integrals`"):
        probe_coefficients(preset("14d"), envs, grid, cosine_integrals="closed")


def test_transport_functions_are_clamped_cosines_times_masks(getkey):
    batch = RandomOccluders(occluded_fraction=0.5).sample(getkey(), 64)
    grid = fibonacci_grid(2048)
    t = np.asarray(batch(grid.directions))
    u = np.asarray(batch.unshadowed(grid.directions))
    assert np.all(t >= 0) and np.all(t <= u + 1e-15)
    occluded = np.asarray(batch.occluded)
    # Unoccluded T are exactly the clamped cosine; occluded ones lose some light.
    np.testing.assert_array_equal(t[~occluded], u[~occluded])
    assert np.all((u - t)[occluded].sum(axis=1) > 0)
    assert 0.3 < occluded.mean() < 0.7


# --- the basis hierarchy -------------------------------------------------------------------------


def _rotation(angle):
    from probeopt.model._jitter import random_rotations

    return random_rotations(jax.random.key(7), 1, angle, "fixed")[0]


def test_one_basis_hierarchy_for_model_and_prt():
    """prt's bases are model's (one home, one name), and every concrete basis implements the
    whole interface: nothing raises NotImplementedError, `evaluate` is the one evaluation."""
    from probeopt import model, prt
    from probeopt.render._transport import StackedBasis

    for name in ("AbstractBasis", "CellBasis", "SHBasis", "cosine_lobe_sh"):
        assert not hasattr(prt, name), f"{name} has one public home, probeopt.model"
    r = _rotation(0.3)
    points = jnp.asarray(random_directions(np.random.default_rng(5), 200))
    normals = jnp.asarray(random_directions(np.random.default_rng(6), 7))
    design = preset("14d")
    stacked = StackedBasis((model.CellBasis(design), model.SHBasis(2)))
    for basis in (model.CellBasis(design), model.SHBasis(2), model.SHBasis(2).rotated(r), stacked):
        b = basis.evaluate(points)
        assert b.shape == (200, basis.size)
        assert basis.unshadowed(normals).shape == (7, basis.size)
        turned = basis.rotated(r)
        assert isinstance(turned, model.AbstractBasis)
        # B'(ω) = B(Rᵀω): the rotated basis at R ω is the basis at ω.
        np.testing.assert_allclose(turned.evaluate(points @ r.T), b, rtol=0, atol=1e-12)
        assert isinstance(basis.describe(), dict)


def test_cell_basis_is_the_nearest_cell_indicator():
    from probeopt.model import CellBasis

    design = preset("14d")
    points = jnp.asarray(random_directions(np.random.default_rng(8), 3000))
    one_hot = jax.nn.one_hot(nearest_cell(points, design.directions), design.k)
    np.testing.assert_array_equal(np.asarray(CellBasis(design).evaluate(points)), one_hot)
    # A traced construction (no topology yet) evaluates the same cells.
    traced = jax.jit(lambda d: CellBasis(d).evaluate(points))(design.directions)
    np.testing.assert_array_equal(np.asarray(traced), one_hot)


@pytest.mark.parametrize("k", [6, 40])
def test_cell_sums_gradient_in_both_forms_matches_plain_autodiff(getkey, monkeypatch, k):
    """The straight-through cell sums' gradient in the design, in both of its forms (one
    dense product up to `DENSE_TANGENT_MAX` cells, one segment sum per candidate above),
    against plain autodiff of the same sums written as a dense (n, k) assignment matrix."""
    from probeopt.model import _assign

    grid = fibonacci_grid(2**10)
    tau = default_temperature(grid.size)
    nodes = jax.random.uniform(getkey(), (grid.size, 5), dtype=jnp.float64)
    cotangent = jax.random.normal(getkey(), (5, k), dtype=jnp.float64)
    p = _unit(jax.random.normal(getkey(), (k, 3), dtype=jnp.float64))

    def cells(p):
        return _assign.assign_cells(safe_normalize(p), grid.directions, tau)

    def facing(p, c):
        cos = jnp.einsum("ncx,nx->nc", c.gather(safe_normalize(p)), grid.directions)
        return grid.weights[:, None] * jnp.maximum(cos, 0.0)

    def sums(p):
        c = cells(p)
        return jnp.sum(c.integrate(nodes, facing(p, c)) * cotangent)

    def dense(p):
        c = cells(p)
        return jnp.sum((c.densify(c.weight * facing(p, c)).T @ nodes).T * cotangent)

    # Compiled (eagerly, each of the many small operations would compile on its own); a new
    # `jax.jit` per limit, which is read when the sums are traced.
    reference_value, reference = jax.jit(jax.value_and_grad(dense))(p)
    for limit in (0, 10**6):  # every k by candidate, every k dense
        monkeypatch.setattr(_assign, "DENSE_TANGENT_MAX", limit)
        value, gradient = jax.jit(jax.value_and_grad(sums))(p)
        np.testing.assert_allclose(float(value), float(reference_value), rtol=TOL_MODEL["rounding"])
        np.testing.assert_allclose(gradient, reference, rtol=TOL_MODEL["rounding"], atol=1e-12)


def test_rotated_sh_closed_forms():
    """The rotated SH basis's transport and Gram are real: t(n) = (Â_l/π) Y(Rᵀn) (Funk–Hecke),
    and on a grid exact to degree 2 lmax, ∫ B'_i B'_l = δ_il (a rotated orthonormal basis)."""
    from probeopt.model import SHBasis, cosine_lobe_sh
    from probeopt.model._discrete import sh_grid_basis

    r = _rotation(0.7)
    normals = jnp.asarray(random_directions(np.random.default_rng(2), 9))
    a = cosine_lobe_sh(3)
    per = np.concatenate([np.full(2 * deg + 1, a[deg]) for deg in range(4)]) / np.pi
    want = np.asarray(sh_basis(normals @ r, 3)) * per[None, :]
    np.testing.assert_allclose(SHBasis(3).rotated(r).unshadowed(normals), want, atol=1e-14)
    grid = gauss_legendre_grid(8)  # exact for polynomials of degree < 16 >= 2·3
    nominal = sh_grid_basis(grid, 3, jnp.ones(16))
    turned = nominal.rotated(r, grid)
    c = jnp.asarray(np.random.default_rng(0).normal(size=(5, 16)))
    np.testing.assert_allclose(turned.quadratic(c), jnp.sum(c * c, axis=1), rtol=1e-12)
    np.testing.assert_allclose(nominal.quadratic(c), jnp.sum(c * c, axis=1), rtol=1e-12)


def test_ground_tilt_direction_and_magnitude_are_independent():
    # Drawn from one key, uniform(key, (m, 1))[i] and normal(key, (m, 3)).ravel()[i] are
    # functions of the same random bits: the tilt magnitude of ground normal 3j then follows
    # the tilt direction of normal j (rank correlation 0.80). From independent keys it is noise.
    from scipy.stats import spearmanr

    m = 30_000
    g = np.asarray(RandomOccluders().sample(jax.random.key(0), m).ground_normals)
    magnitude = np.arccos(g[:, 2])  # the tilt from Up
    direction = g[:, 0] / np.hypot(g[:, 0], g[:, 1])  # cos of its azimuth
    j = np.arange(m // 3)
    # 10^4 pairs: the rank correlation of independent samples has a spread of 0.01.
    assert abs(spearmanr(magnitude[3 * j], direction[j])[0]) < 0.05
    assert abs(spearmanr(magnitude, direction)[0]) < 0.05
    # The tilt stays within the documented 15°, its azimuth uniform.
    assert np.degrees(magnitude.max()) <= 15.0 + 1e-9 and abs(direction.mean()) < 0.05
