"""probeopt.model.RotationJitter: a loss averaged over rotations of the probe (misregistration)."""

import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from probeopt.design import ProbeDesign, preset
from probeopt.lighting import EnvironmentBatch
from probeopt.model import (
    RadianceLoss,
    RotationJitter,
    ShadingLoss,
    measure,
    prepare_loss,
    probe_coefficients,
)
from probeopt.model._assign import default_temperature
from probeopt.model._discrete import cell_basis, sh_grid_basis
from probeopt.partition import nearest_cell
from probeopt.sphere import fibonacci_grid, safe_normalize, sh_basis

TOL_JITTER = {
    # Sums of O(n) float64 terms: rounding ~ n·eps relative.
    "rounding": 1e-10,
    # A 1e-9° rotation moves the cells by 2e-11 rad: no node of a 2^11 grid changes cell (the
    # nearest is ~1e-4 rad from a boundary), so only rounding of the rotated products differs.
    "tiny_angle": 1e-9,
    # Central differences (h = 1e-6) of a function that is smooth in the normals away from the
    # terminator kinks (no node crosses n·ω = 0 within h): truncation + rounding ~ 1e-9.
    "fd_normals_rtol": 1e-6,
    "fd_normals_atol": 1e-9,
    # Straight-through gradient vs central differences on a 16x finer grid (the model's own
    # gradient test uses 0.95 at 32x; a coarser fine grid leaves more boundary noise).
    "gradient_cosine": 0.9,
}
LUMA = np.array([0.2126, 0.7152, 0.0722])
# One grid size, design size and transport count for every test: they share compiled programs.
GRID = 1024


def _envs(key, n, grid, *, sun=20.0):
    """exp of a random SH field (l <= 3) times a tint, and a sun above the horizon."""
    ka, kt, ks = jax.random.split(key, 3)
    a = 0.5 * jax.random.normal(ka, (n, 16))
    field = jnp.exp(sh_basis(grid.directions, 3) @ a.T).T
    tint = jax.random.uniform(kt, (n, 1, 3), minval=0.7, maxval=1.3)
    s = safe_normalize(jax.random.normal(ks, (n, 3)))
    s = s.at[:, 2].set(jnp.abs(s[:, 2]))
    return EnvironmentBatch(field[..., None] * tint, s, sun * jnp.ones((n, 3)))


def _rotation(axis, angle_deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = math.radians(angle_deg)
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k


@pytest.mark.slow
def test_zero_jitter_is_the_wrapped_loss_exactly(getkey):
    grid = fibonacci_grid(GRID)
    envs = _envs(getkey(), 2, grid)
    design = preset("14d")
    key = getkey()
    inner = ShadingLoss(n_transport=8)
    base = float(inner(design, envs, grid, key=key))
    assert float(RotationJitter(inner, 0, 4)(design, envs, grid, key=key)) == base
    # The general path (rotations drawn and applied) agrees to rounding at a tiny angle.
    tiny = float(RotationJitter(inner, 1e-9, 2)(design, envs, grid, key=key))
    np.testing.assert_allclose(tiny, base, rtol=TOL_JITTER["tiny_angle"])
    radiance = RadianceLoss()
    assert float(RotationJitter(radiance, 0.0)(design, envs, grid)) == float(
        radiance(design, envs, grid)
    )


def _direct_shading(design, rotation, envs, grid, transport):
    """The rotated probe's shading error, explicitly: its coefficients from the rotated design
    (cells R·P_i, normals R·n_i), reconstruction on the nominal cells, luminance rows."""
    rotated = ProbeDesign(
        np.asarray(design.directions) @ rotation.T, np.asarray(design.normals) @ rotation.T
    )
    c = np.asarray(probe_coefficients(rotated, envs, grid)) @ LUMA  # (b, k)
    cells = np.asarray(nearest_cell(grid.directions, design.directions))
    l_hat = c[:, cells]  # (b, n), nominal cells
    w = np.asarray(grid.weights)
    t = np.asarray(transport(grid.directions))  # (M, n)
    u = np.asarray(transport.unshadowed(grid.directions))
    s = np.asarray(envs.sun_direction)
    e = np.asarray(envs.sun_irradiance) @ LUMA
    sky = np.asarray(envs.radiance) @ LUMA
    t_sun = np.asarray(transport(jnp.asarray(s)))
    u_sun = np.asarray(transport.unshadowed(jnp.asarray(s)))
    out = []
    for b in range(envs.size):
        pred = (t * w) @ l_hat[b]
        truth = (t * w) @ sky[b] + t_sun[:, b] * e[b]
        lit = (u * w) @ sky[b] + u_sun[:, b] * e[b]
        out.append(np.sqrt(np.mean((pred - truth) ** 2)) / lit.mean())
    return float(np.mean(out))


def test_rotated_measurement_matches_a_direct_computation(getkey):
    grid = fibonacci_grid(GRID)
    envs = _envs(getkey(), 2, grid)
    design = preset("14d")
    key = getkey()
    inner = ShadingLoss(n_transport=8)
    jitter = RotationJitter(inner, 4.0, 1, angles="fixed")
    prepared = prepare_loss(jitter, envs, grid, key=key)
    rotation = np.asarray(prepared.rotations[0])
    # A proper rotation by exactly 4°.
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-14)
    assert abs(np.linalg.det(rotation) - 1) < 1e-14
    np.testing.assert_allclose(math.degrees(math.acos((np.trace(rotation) - 1) / 2)), 4.0)

    direct = _direct_shading(design, rotation, envs, grid, inner.transport.sample(key, 8))
    value = float(jitter(design, envs, grid, key=key))
    np.testing.assert_allclose(value, direct, rtol=TOL_JITTER["rounding"])
    assert abs(value - float(inner(design, envs, grid, key=key))) > 1e-3 * value


def test_rotated_probe_sees_the_counter_rotated_sun():
    """Physics: a probe rotated by R under a sun at s reads what the nominal probe reads under
    a sun at Rᵀs: S_i = E (R n_i·s)⁺ [s ∈ R P_i] = E (n_i·Rᵀs)⁺ [Rᵀs ∈ P_i] (sun-only, exact)."""
    grid = fibonacci_grid(GRID)
    design = preset("14d")
    rotation = _rotation([0.3, -0.5, 0.8], 7.0)
    s = np.asarray(safe_normalize(jnp.asarray([[0.4, 0.2, 0.9], [-0.7, 0.1, 0.3]])))
    e = jnp.asarray([[900.0, 800.0, 700.0], [500.0, 500.0, 500.0]])
    sky = jnp.zeros((2, grid.size, 3))
    rotated = ProbeDesign(
        np.asarray(design.directions) @ rotation.T, np.asarray(design.normals) @ rotation.T
    )
    lhs = measure(rotated, EnvironmentBatch(sky, jnp.asarray(s), e), grid)
    rhs = measure(design, EnvironmentBatch(sky, jnp.asarray(s @ rotation), e), grid)
    np.testing.assert_allclose(lhs, rhs, rtol=TOL_JITTER["rounding"], atol=1e-9)
    nominal = measure(design, EnvironmentBatch(sky, jnp.asarray(s), e), grid)
    assert float(jnp.max(jnp.abs(lhs - nominal))) > 1.0  # the rotation changes the readings


def test_sh_baseline_under_rotation_matches_a_direct_computation(getkey):
    grid = fibonacci_grid(GRID)
    envs = _envs(getkey(), 2, grid)
    key = getkey()
    inner = ShadingLoss(n_transport=8)
    jitter = RotationJitter(inner, 3.0, 1, angles="fixed")
    rotation = np.asarray(jitter.prepare(envs, grid, key=key).rotations[0])
    # design_metrics/sh_metrics are annotated for ShadingLoss: score the SH basis directly.
    sh = sh_grid_basis(grid, 4, jnp.ones(25))
    value = float(jitter.prepare(envs, grid, key=key).metrics(sh)["shading"])

    transport = inner.transport.sample(key, 8)
    d, w = np.asarray(grid.directions), np.asarray(grid.weights)
    y_rot = np.asarray(sh_basis(jnp.asarray(d @ rotation), 4))
    y = np.asarray(sh_basis(grid.directions, 4))
    t = np.asarray(transport(grid.directions))
    u = np.asarray(transport.unshadowed(grid.directions))
    s = np.asarray(envs.sun_direction)
    sky, e = np.asarray(envs.radiance) @ LUMA, np.asarray(envs.sun_irradiance) @ LUMA
    out = []
    for b in range(envs.size):
        c = (w * sky[b]) @ y_rot + e[b] * np.asarray(sh_basis(jnp.asarray(s[b] @ rotation), 4))
        pred = (t * w) @ (y @ c)
        truth = (t * w) @ sky[b] + np.asarray(transport(jnp.asarray(s)))[:, b] * e[b]
        lit = (u * w) @ sky[b] + np.asarray(transport.unshadowed(jnp.asarray(s)))[:, b] * e[b]
        out.append(np.sqrt(np.mean((pred - truth) ** 2)) / lit.mean())
    np.testing.assert_allclose(value, np.mean(out), rtol=TOL_JITTER["rounding"])


@pytest.mark.slow
def test_deterministic_in_the_key_and_jit_safe(getkey):
    grid = fibonacci_grid(GRID)
    envs = _envs(getkey(), 2, grid)
    design = preset("14d")
    jitter = RotationJitter(ShadingLoss(n_transport=8), 3.0, 4)
    k1, k2 = getkey(), getkey()
    a = float(jitter(design, envs, grid, key=k1))
    assert float(jitter(design, envs, grid, key=k1)) == a
    assert float(jitter(design, envs, grid, key=k2)) != a
    tau = default_temperature(grid.size)

    @eqx.filter_jit
    def value_and_grad(p):
        def f(p):
            prepared = jitter.prepare(envs, grid, key=k1)
            return prepared(cell_basis(safe_normalize(p), None, grid, tau))

        return jax.value_and_grad(f)(p)

    v, g = value_and_grad(design.directions)
    assert np.isfinite(float(v)) and np.all(np.isfinite(np.asarray(g)))
    assert float(jnp.linalg.norm(g)) > 0
    # Degenerate design: two coincident directions, a zero vector; still finite.
    p = design.directions.at[1].set(design.directions[0]).at[2].set(0.0)
    v, g = value_and_grad(p)
    assert np.isfinite(float(v)) and np.all(np.isfinite(np.asarray(g)))
    assert json.loads(json.dumps(jitter.describe()))["loss"]["type"] == "ShadingLoss"


def test_gradient_in_the_normals_matches_finite_differences(getkey):
    """With fixed normals the hard loss is smooth in them (the cells do not move): the rotated
    branch's gradient against central differences."""
    grid = fibonacci_grid(GRID)
    envs = _envs(getkey(), 2, grid)
    design = preset("14d")
    jitter = RotationJitter(ShadingLoss(n_transport=8), 4.0, 3)
    prepared = prepare_loss(jitter, envs, grid, key=getkey())
    tau = default_temperature(grid.size)
    f = jax.jit(lambda q: prepared(cell_basis(design.directions, safe_normalize(q), grid, tau)))
    q = design.normals
    for k in jax.random.split(getkey(), 3):
        v = jax.random.normal(k, q.shape)
        _, ad = jax.jvp(f, (q,), (v,))
        h = 1e-6
        fd = (f(q + h * v) - f(q - h * v)) / (2 * h)
        np.testing.assert_allclose(
            float(ad),
            float(fd),
            rtol=TOL_JITTER["fd_normals_rtol"],
            atol=TOL_JITTER["fd_normals_atol"],
        )
        assert abs(float(ad)) > 1e-6


@pytest.mark.slow
def test_gradient_in_the_directions_matches_fine_finite_differences(getkey, quick):
    """Straight-through gradient on the training grid vs central differences of the hard
    jittered objective on a 16x finer grid (no sun: a point sun makes the hard value jump)."""
    k = 6
    coarse, fine = (
        (fibonacci_grid(2**11), fibonacci_grid(2**15))
        if quick
        else (fibonacci_grid(2**12), fibonacci_grid(2**16))
    )
    env_key, key = getkey(), getkey()
    jitter = RotationJitter(ShadingLoss(n_transport=8), 5.0, 2 if quick else 4)
    pc = jitter.prepare(_envs(env_key, 3, coarse, sun=0.0), coarse, key=key)
    pf = jitter.prepare(_envs(env_key, 3, fine, sun=0.0), fine, key=key)
    tau = default_temperature(coarse.size)

    def hard(p, prepared, grid, temperature):
        return prepared(cell_basis(safe_normalize(p), None, grid, temperature))

    grad = jax.jit(jax.grad(hard), static_argnums=(3,))
    value = jax.jit(hard, static_argnums=(3,))
    p = safe_normalize(jax.random.normal(getkey(), (k, 3)))
    g = np.asarray(grad(p, pc, coarse, tau))
    h = 0.02
    fd = np.zeros((k, 3))
    for i in range(k):
        for j in range(3):
            e = jnp.zeros((k, 3)).at[i, j].set(h)
            fd[i, j] = (value(p + e, pf, fine, 1e-3) - value(p - e, pf, fine, 1e-3)) / (2 * h)
    cosine = np.sum(g * fd) / np.linalg.norm(g) / np.linalg.norm(fd)
    assert cosine >= TOL_JITTER["gradient_cosine"], cosine


def test_bad_configuration_is_a_value_error(getkey, no_runtime_typecheck):
    with pytest.raises(ValueError, match="`loss`"):
        RotationJitter("shading", 1.0)
    with pytest.raises(ValueError, match="`max_angle_deg`"):
        RotationJitter(ShadingLoss(), -1.0)
    with pytest.raises(ValueError, match="`n_rotations`"):
        RotationJitter(ShadingLoss(), 1.0, 0)
    with pytest.raises(ValueError, match="`angles`"):
        RotationJitter(ShadingLoss(), 1.0, angles="gaussian")
    grid = fibonacci_grid(256)
    envs = _envs(getkey(), 1, grid)
    with pytest.raises(ValueError, match="needs `key`"):
        RotationJitter(RadianceLoss(), 2.0).prepare(envs, grid)
