"""Reconstructions beyond piecewise-constant: the sun as a light, the prior's linear estimate.

References: closed forms (a constant sky plus a sun is recovered exactly), NumPy's weighted
least squares for the Wiener filter, and the paper's piecewise-constant estimate as the limit
of full shrinkage.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from probeopt.design import preset
from probeopt.lighting import EnvironmentBatch
from probeopt.model import (
    ESTIMATOR_SCHEMA,
    LinearEstimator,
    PiecewiseConstant,
    PriorLinear,
    RadianceLoss,
    ShadingLoss,
    SunAware,
    design_metrics,
    evaluation_loss,
    fit_estimator,
    ideal_sun_signature,
    load_estimator,
    probe_coefficients,
    reconstruct_lighting,
    reconstruction_from_name,
    save_estimator,
)
from probeopt.model._estimator import SUN_ANCHORS, SUN_KERNEL_DEG
from probeopt.sphere import fibonacci_grid

TOL_RECONSTRUCTION = {
    # The sun-conditioned regression against a NumPy solve of the same normal equations.
    "sun_moments": 1e-8,
    # The sun's signature takes the exact C_i, the readings a 4096-node quadrature of the same
    # cells: a boundary error up to ~1 % in a cell's C_i.
    "quadrature": 2e-2,
    # Sums of O(k) float64 terms: rounding.
    "rounding": 1e-9,
}


def _sun_env(grid, sky: float, sun_direction, irradiance: float) -> EnvironmentBatch:
    n = grid.size
    radiance = jnp.full((1, n, 3), sky)
    s = jnp.asarray(sun_direction, jnp.float64)[None] / np.linalg.norm(sun_direction)
    return EnvironmentBatch(radiance, s, jnp.full((1, 3), irradiance))


@pytest.fixture(scope="module")
def grid():
    return fibonacci_grid(4096)


def test_constant_sky_and_sun_are_recovered_exactly(grid):
    """A constant sky L0 plus a sun E: the sun's neighbours read L0, so Ê = E and every sky
    cell is L0 (closed form); the shading error of `SunAware` vanishes, piecewise does not."""
    design = preset("14d")
    env = _sun_env(grid, 2.0, [0.3, 0.5, 0.8], 700.0)
    key = jax.random.key(0)
    loss = lambda r: evaluation_loss(ShadingLoss(reconstruction=r))
    sun = design_metrics(design, env, grid, key=key, shading=loss(SunAware()))["shading"]
    flat = design_metrics(design, env, grid, key=key, shading=loss(PiecewiseConstant()))["shading"]
    assert sun < TOL_RECONSTRUCTION["rounding"] * 1e3
    assert flat > 0.1
    c = np.asarray(probe_coefficients(design, env, grid)[0])  # a constant sky: L0 exactly
    s = np.asarray(env.sun_direction[0])
    out = reconstruct_lighting(design, c, reconstruction=SunAware(), sun_direction=s)
    assert out.sun_detected
    np.testing.assert_allclose(out.sun_irradiance, 700.0, rtol=TOL_RECONSTRUCTION["quadrature"])
    np.testing.assert_allclose(out.coefficients, 2.0, rtol=TOL_RECONSTRUCTION["quadrature"])
    others = np.delete(out.coefficients, np.flatnonzero(out.estimated), axis=0)
    np.testing.assert_allclose(others, 2.0, rtol=TOL_RECONSTRUCTION["rounding"])
    assert out.estimated.sum() == 1  # the sun's cell: its sky from the neighbours


def test_sun_below_horizon_or_behind_cloud_gives_no_sun_term(grid):
    design = preset("14d")
    c = np.full((14, 3), 3.0)
    below = reconstruct_lighting(
        design, c, reconstruction=SunAware(), sun_direction=np.array([0.0, 0.6, -0.8])
    )
    assert not below.sun_detected and np.all(below.sun_irradiance == 0)
    np.testing.assert_allclose(below.coefficients, 3.0)
    # A uniform sky and a sun up but no excess in its cell: Ê = 0, not detected.
    cloud = reconstruct_lighting(
        design, c, reconstruction=SunAware(), sun_direction=np.array([0.0, 0.6, 0.8])
    )
    assert not cloud.sun_detected
    np.testing.assert_allclose(cloud.coefficients, 3.0)


def _samples(rng, e=400, k=6):
    c = np.abs(rng.normal(size=(e, k))) + 0.1
    mix = rng.normal(size=(k, k))
    y = c @ mix.T
    w = rng.uniform(0.5, 2.0, e)
    return c, y, w


def test_wiener_filter_matches_weighted_least_squares():
    """With σ = 0 the estimate is the weighted least-squares fit y ≈ A c (NumPy's lstsq), on all
    cells and on a subset of seen cells."""
    rng = np.random.default_rng(1)
    c, y, w = _samples(rng)
    y = y + 0.1 * rng.normal(size=y.shape)
    est = fit_estimator(jnp.asarray(c), jnp.asarray(y), jnp.asarray(w), noise=0.0)
    sw = np.sqrt(w)[:, None]
    for seen in (np.ones(6, bool), np.array([1, 0, 1, 1, 0, 1], bool)):
        ref = np.linalg.lstsq(sw * c[:, seen], sw * y, rcond=None)[0].T
        a = np.asarray(est.regression(jnp.asarray(seen)))
        np.testing.assert_allclose(a[:, seen], ref, rtol=1e-8, atol=1e-10)
        assert np.all(a[:, ~seen] == 0)


def test_shrinkage_is_chosen_by_cross_validation():
    """A prior that predicts the targets exactly gets λ = 0; targets unrelated to the readings
    beyond the readings themselves (y = c + independent noise, few samples) push λ to 1, the
    piecewise-constant estimate, and λ = 1 is the identity on seen cells."""
    rng = np.random.default_rng(2)
    c, y, w = _samples(rng)
    exact = fit_estimator(jnp.asarray(c), jnp.asarray(y), jnp.asarray(w), noise=0.0)
    assert float(exact.shrinkage) == 0.0
    c2 = np.abs(rng.normal(size=(20, 6))) + 0.1
    y2 = c2 + 0.5 * rng.normal(size=c2.shape)
    noisy = fit_estimator(jnp.asarray(c2), jnp.asarray(y2), jnp.ones(20), noise=0.0)
    assert float(noisy.shrinkage) >= 0.7
    full = LinearEstimator(exact.second_moment, exact.cross_moment, jnp.asarray(1.0), 0.0)
    np.testing.assert_allclose(np.asarray(full.matrix(jnp.ones(6, bool))), np.eye(6), atol=1e-12)


def _smooth_rooms(key, n, grid) -> EnvironmentBatch:
    """Bright-ceiling, dim-floor fields exp(SH l <= 3) with a random scale: correlated cells."""
    from probeopt.sphere import sh_basis

    ka, ks = jax.random.split(key)
    a = 0.6 * jax.random.normal(ka, (n, 16)).at[:, 2].add(1.0)  # Y_10 ∝ z: brighter above
    scale = jnp.exp(jax.random.uniform(ks, (n, 1), minval=-2.0, maxval=2.0))
    field = scale * jnp.exp(sh_basis(grid.directions, 3) @ a.T).T
    return EnvironmentBatch.without_sun(jnp.repeat(field[..., None], 3, axis=2))


@pytest.mark.slow
def test_prior_fills_hidden_patches_and_beats_piecewise(grid):
    """Held out: the prior's estimate lowers the shading error of 14d-indoor; with the
    downward patches hidden it still gives every cell a value (piecewise leaves them at 0).
    (Real rooms take a minute to sample; experiments/reconstructions.py measures them.)"""
    design = preset("14d-indoor")
    key = jax.random.key(3)
    coarse = fibonacci_grid(1024)
    train = _smooth_rooms(jax.random.key(7), 256, coarse)
    test = _smooth_rooms(jax.random.key(8), 64, coarse)
    hidden = tuple(int(i) for i in np.flatnonzero(np.asarray(design.normals)[:, 2] < -0.05))
    assert hidden

    def shading(r, hidden=()):
        loss = evaluation_loss(ShadingLoss(reconstruction=r, hidden=hidden))
        return design_metrics(design, test, coarse, key=key, shading=loss)["shading"]

    flat, prior_r = shading(PiecewiseConstant()), shading(PriorLinear(samples=train))
    assert prior_r < flat
    flat_hidden = shading(PiecewiseConstant(), hidden)
    prior_hidden = shading(PriorLinear(samples=train), hidden)
    assert prior_hidden < flat_hidden


@pytest.mark.slow
def test_sun_aware_beats_piecewise_outdoors(grid):
    """Zürich, 21 June, held out: the sun as a light takes 14d's shading error from ~40 % to a
    few percent (experiments/reconstructions.py has the full figures)."""
    from probeopt.lighting import SunPathPrior

    prior = SunPathPrior(47.37, 8.54, dates="2026-06-21", tz="Europe/Zurich")
    key = jax.random.key(4)
    test = prior.sample(key, 32, grid, split="test")
    train = prior.sample(key, 128, grid, split="train")
    design = preset("14d")
    errors = {}
    for r in (PiecewiseConstant(), SunAware(), SunAware(PriorLinear(samples=train))):
        loss = evaluation_loss(ShadingLoss(reconstruction=r))
        errors[r.name] = design_metrics(design, test, grid, key=key, shading=loss)["shading"]
    assert errors["piecewise"] > 0.3
    assert errors["sun"] < 0.05
    assert errors["sun+prior"] < 0.05
    # The radiance loss scores a sun-aware reconstruction's sky.
    radiance = RadianceLoss(reconstruction=SunAware())
    assert design_metrics(design, test, grid, key=key, radiance=radiance)["radiance"] < 0.5


def test_estimator_file_round_trip_and_mismatch(tmp_path, grid):
    from probeopt.lighting import SunPathPrior
    from probeopt.model import train_estimator

    design = preset("6d")
    prior = SunPathPrior(47.37, 8.54, dates="2026-06-21", tz="Europe/Zurich")
    r = SunAware(PriorLinear())
    est = train_estimator(design, prior, r, fibonacci_grid(1024), key=jax.random.key(5), n=64)
    path = tmp_path / "e.json"
    save_estimator(path, est, design, reconstruction=r.describe(), prior=prior.describe())
    assert ESTIMATOR_SCHEMA in path.read_text()
    back, header = load_estimator(path, design)
    np.testing.assert_allclose(np.asarray(back.second_moment), np.asarray(est.second_moment))
    assert header["design"] == design.name
    # A sun-aware estimate keeps its sun-conditioned moments.
    for field in ("anchors", "second_moments"):
        np.testing.assert_allclose(getattr(back.sun, field), getattr(est.sun, field))
    with pytest.raises(ValueError, match="fitted to design"):
        load_estimator(path, preset("14d"))
    # The fitted estimate applies to real readings, with the sun.
    c = np.full((6, 3), 1.0)
    s = np.array([0.0, -0.5, 0.8]) / np.linalg.norm([0.0, -0.5, 0.8])
    c[int(np.argmax(np.asarray(design.directions) @ s))] += (
        300 * ideal_sun_signature(design, s).max()
    )
    out = reconstruct_lighting(design, c, reconstruction=r, sun_direction=s, estimator=back)
    assert out.sun_detected and np.all(np.isfinite(out.coefficients))
    # Version 1 (no sun moments) still reads, as an estimate without them.
    old = json.loads(path.read_text())
    old.update(schema="probeopt.estimator/1")
    del old["sun"]
    path.write_text(json.dumps(old))
    assert load_estimator(path, design)[0].sun is None
    # Sun moments of the wrong shape are refused, with the file named.
    old.update(schema=ESTIMATOR_SCHEMA, sun={"anchors": [[0, 0, 1]], "second_moments": [[1.0]]})
    path.write_text(json.dumps(old))
    with pytest.raises(ValueError, match=r"e\.json: malformed.*second_moments"):
        load_estimator(path, design)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"coefficients": np.ones((5, 3))}, "shape"),
        ({"reconstruction": SunAware()}, "sun_direction"),
        ({"reconstruction": PriorLinear()}, "LinearEstimator"),
    ],
)
def test_reconstruct_lighting_refuses_bad_input(kwargs, match):
    args = {"coefficients": np.ones((6, 3)), "reconstruction": PiecewiseConstant()} | kwargs
    with pytest.raises(ValueError, match=match):
        reconstruct_lighting(preset("6d"), **args)


def test_names_and_unseen_patches_under_piecewise():
    assert [reconstruction_from_name(n).name for n in ("piecewise", "sun", "prior", "sun+prior")]
    with pytest.raises(ValueError, match="reconstruction"):
        reconstruction_from_name("smooth")
    c = np.ones((6, 3))
    c[2] = np.nan
    out = reconstruct_lighting(preset("6d"), c, reconstruction=PiecewiseConstant())
    assert np.isnan(out.coefficients[2]).all() and not out.estimated.any()


@pytest.mark.parametrize("k", [1, 3, 14, 110])
def test_spd_solve_matches_lapack(k):
    """The loop-written Cholesky solve against NumPy's LAPACK solve, and its gradient along a
    symmetric direction against `jnp.linalg.solve`'s."""
    from probeopt.model._estimator import spd_solve

    rng = np.random.default_rng(k)
    m = rng.standard_normal((k, k + 5))
    a, b = m @ m.T + 1e-3 * np.eye(k), rng.standard_normal((k, 4))
    x = np.asarray(jax.jit(spd_solve)(jnp.asarray(a), jnp.asarray(b)))
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-9, atol=1e-9 * np.abs(x).max())
    d = rng.standard_normal((k, k))
    d = jnp.asarray(d + d.T)
    b = jnp.asarray(b)

    def along(solve):
        return jnp.sum(jax.grad(lambda a: jnp.sum(jnp.sin(solve(a, b))))(jnp.asarray(a)) * d)

    np.testing.assert_allclose(float(along(spd_solve)), float(along(jnp.linalg.solve)), rtol=1e-9)


def test_held_out_estimates_match_one_solve_each():
    """The rank-one downdate behind `readings` against one solve per held-out cell
    (`reading`), with an unseen cell among them."""
    from probeopt.model._estimator import LinearEstimator

    rng = np.random.default_rng(3)
    k = 9
    c = rng.standard_normal((200, k)) + 2.0
    y = c @ rng.standard_normal((k, k)) * 0.1 + c
    est = LinearEstimator(jnp.asarray(c.T @ c / 200), jnp.asarray(y.T @ c / 200), jnp.asarray(0.3))
    seen = jnp.ones(k, bool).at[4].set(False)
    np.testing.assert_allclose(
        est.readings(seen), np.stack([est.reading(i, seen) for i in range(k)]), atol=1e-10
    )


def _aureole_samples(rng, n: int, k: int = 6):
    """Sky coefficients along a sun path whose cell 0 holds an aureole that grows as the sun
    moves along: c_0 = (1 + 2u) · mean(c_1..c_{k−1}), u ∈ [0, 1] the sun's place on the path
    (at elevation 40°), so the best linear reading of cell 0 depends on where the sun is."""
    u = rng.uniform(0.0, 1.0, n)
    t, h = np.pi * u, np.radians(40.0)
    suns = np.stack([np.cos(t) * np.cos(h), np.sin(t) * np.cos(h), np.full(n, np.sin(h))], 1)
    others = np.exp(rng.normal(size=(n, k - 1))) * np.exp(rng.uniform(-1, 1, (n, 1)))
    c0 = (1.0 + 2.0 * u) * others.mean(axis=1)
    return np.concatenate([c0[:, None], others], axis=1), suns


def test_sun_conditioned_regression_matches_a_weighted_solve():
    """`sun_readings` with `SunMoments` against NumPy: the weights of the docstring (the
    kernel around the nearest anchor, shrunk toward the pooled moment as k samples), then the
    normal equations solved for cell 0 from the others. The anchors are lit samples' suns;
    samples without a sun count only in the pooled moment."""
    rng = np.random.default_rng(7)
    c, suns = _aureole_samples(rng, 300)
    suns[:20] = 0.0  # no sun
    w = rng.uniform(0.5, 2.0, len(c))
    est = fit_estimator(
        jnp.asarray(c), jnp.asarray(c), jnp.asarray(w), noise=0.01, suns=jnp.asarray(suns)
    )
    anchors = np.asarray(est.sun.anchors)
    assert anchors.shape == (SUN_ANCHORS, 3)
    assert np.all(np.min(np.linalg.norm(anchors[:, None] - suns[None, 20:], axis=2), 1) == 0)
    lit = np.arange(len(c)) >= 20
    fill = np.max(1 - np.max(suns[lit] @ anchors.T, axis=1))
    width = max(1 - np.cos(np.radians(SUN_KERNEL_DEG)), fill)
    pooled = (c * (w / w.sum())[:, None]).T @ c
    seen = np.ones(6, bool)
    cells = jnp.asarray(preset("6d").directions, jnp.float64)
    for s in suns[[25, 120, 290]]:
        b = int(np.argmax(anchors @ s))
        kernel = np.where(lit, np.exp((suns @ anchors[b] - 1) / width), 0.0)
        wk = kernel * w / np.sum(kernel * w)
        share = kernel.sum() / (kernel.sum() + 6)
        m = share * (c * wk[:, None]).T @ c + (1 - share) * pooled
        o = np.arange(1, 6)
        normal = m[np.ix_(o, o)] + 0.01**2 * np.diag(np.diag(m)[o])
        ref = np.linalg.solve(normal, m[o, 0])
        got = np.asarray(
            est.sun_readings(jnp.asarray(seen), jnp.array([0]), jnp.asarray(s[None]), cells)
        )
        np.testing.assert_allclose(got[0, o], ref, rtol=TOL_RECONSTRUCTION["sun_moments"])
        assert got[0, 0] == 0.0


def test_sun_conditioned_regression_reads_what_the_pooled_one_averages_away():
    """Cell 0's sky depends on where the sun is (`_aureole_samples`): read from the other
    cells on held-out samples, the sun-conditioned regression is within 3 % at the median,
    the pooled one (the same estimate without suns) over 15 %, and 5× further off at the 95th
    percentile. Without a lit sample the sun-conditioned moments are the pooled one."""
    rng = np.random.default_rng(8)
    c, suns = _aureole_samples(rng, 1000)
    test_c, test_suns = _aureole_samples(rng, 200)
    ones = jnp.ones(len(c))
    fitted = fit_estimator(jnp.asarray(c), jnp.asarray(c), ones, suns=jnp.asarray(suns))
    pooled = fit_estimator(jnp.asarray(c), jnp.asarray(c), ones)
    seen, cell = jnp.ones(6, bool), jnp.zeros(len(test_c), int)
    cells = jnp.asarray(preset("6d").directions, jnp.float64)
    errors = {}
    for name, est in (("sun", fitted), ("pooled", pooled)):
        a = np.asarray(est.sun_readings(seen, cell, jnp.asarray(test_suns), cells))
        errors[name] = np.abs(np.sum(a * test_c, 1) / test_c[:, 0] - 1)
    # Measured: median 1.7 % against 21 %, 95th percentile 14 % (the path's ends, where the
    # kernel is one-sided) against 89 %.
    assert np.median(errors["sun"]) < 0.03 < 0.15 < np.median(errors["pooled"])
    assert 5 * np.percentile(errors["sun"], 95) < np.percentile(errors["pooled"], 95)
    dark = fit_estimator(jnp.asarray(c), jnp.asarray(c), ones, suns=jnp.zeros_like(suns))
    np.testing.assert_allclose(
        dark.sun.second_moments, np.broadcast_to(pooled.second_moment, (SUN_ANCHORS, 6, 6))
    )


def test_sun_conditioned_regression_reads_the_nearest_cells_at_large_k():
    """Beyond `SUN_PREDICTORS` + 1 cells, the sun's cell is read from its `SUN_PREDICTORS`
    nearest seen cells alone: against NumPy's solve of the normal equations on that subset
    (110d, one cell hidden among the nearest)."""
    from probeopt.model._estimator import SUN_PREDICTORS

    rng = np.random.default_rng(9)
    d = np.asarray(preset("110d").directions, np.float64)
    k = len(d)
    c = np.exp(rng.normal(size=(400, k)))
    suns = np.tile(d[40], (400, 1))  # one sun: every moment is the same
    est = fit_estimator(jnp.asarray(c), jnp.asarray(c), jnp.ones(400), suns=jnp.asarray(suns))
    order = np.argsort(-(d @ d[40]))
    seen = np.ones(k, bool)
    seen[order[3]] = False
    near = [i for i in order[1:] if seen[i]][:SUN_PREDICTORS]
    m = np.asarray(est.sun.second_moments[0])
    normal = m[np.ix_(near, near)] + 0.01**2 * np.diag(np.diag(m)[near])
    ref = np.zeros(k)
    ref[near] = np.linalg.solve(normal, m[near, 40])
    got = est.sun_readings(
        jnp.asarray(seen), jnp.array([40]), jnp.asarray(d[40][None]), jnp.asarray(d)
    )
    np.testing.assert_allclose(got[0], ref, rtol=TOL_RECONSTRUCTION["sun_moments"], atol=1e-14)
