# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Compare lighting bases: probes with 6, 14 and 110 patches against SH-25
#
# A probe of design (d_i, n_i) measures S_i = ρ/π ∫_{P_i} L(ω)(n_i·ω)⁺ dω per patch (the sun
# added exactly) and infers each cell's mean radiance L_i = S_i / (ρ/π C_i); its reconstruction
# is piecewise constant, L̂(ω) = L_{i(ω)}. Spherical harmonics up to l = 4 (SH-25) are the
# usual alternative: c_lm = ∫ L Y_lm dω (the sun as a delta), L̂ = Σ c_lm Y_lm.
#
# This notebook takes two clear skies, measures them with the paper's 6d, 14d and 110d designs
# and with SH-25 (`probeopt.model`), and shows the reconstructions side by side with their
# errors: the radiance error of the sky and the error of the irradiance E(n) = ∫ L (n·ω)⁺ dω
# that an unshadowed diffuse surface of normal n receives (the sun included). For the full
# evaluation with occluded transport, see `probeopt.optimize.compare_designs` (used in
# design_for_your_place.py).

# %%
import os
import pathlib
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from probeopt.design import preset
from probeopt.lighting import EnvironmentBatch, EnvMap
from probeopt.lighting.outdoor import outdoor_environment
from probeopt.lighting.priors import sample_envmap
from probeopt.model import probe_coefficients, reconstruct, sh_coefficients
from probeopt.plot import plot_partition_map, save_figure
from probeopt.sphere import azel_to_direction, equirect_directions, fibonacci_grid, sh_evaluate

QUICK = os.environ.get("PROBEOPT_QUICK", "0") == "1"
OUT = pathlib.Path(os.environ.get("PROBEOPT_NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="probeopt-"))
OUT.mkdir(parents=True, exist_ok=True)
# The quadrature grid of the measurements and the height of the pictures.
GRID, HEIGHT = (2 * 32**2, 32) if QUICK else (2**14, 96)
grid = fibonacci_grid(GRID)
LUMA = np.array([0.2126, 0.7152, 0.0722])

# %% [markdown]
# ## Two skies
#
# Clear Preetham skies over a grey ground (`probeopt.lighting.outdoor.outdoor_environment`): a high
# sun (60°, about a June noon at Zürich) and a low afternoon sun (25°, in the West-South-West). The
# sky radiance is sampled on the grid's nodes; the sun is carried analytically (direction and
# normal irradiance, W/m²), as everywhere in probeopt. `probeopt.lighting.SunPathPrior` draws
# such skies for a place and date (see design_for_your_place.py); fixed suns keep this
# notebook quick.

# %%
SUNS_DEG = [(160.0, 60.0), (250.0, 25.0)]  # (azimuth clockwise from North, elevation)


@jax.jit
def skies(azimuth, elevation):
    """The outdoor environments of the suns at (azimuth, elevation) (radians) on the grid."""

    def one(a, e):
        env = outdoor_environment(azel_to_direction(a, e), turbidity=3.0, ground_albedo=0.2)
        return env.radiance(grid.directions), env.sun.direction, env.sun.irradiance

    return EnvironmentBatch(*jax.vmap(one)(azimuth, elevation))


azimuth, elevation = np.radians(np.asarray(SUNS_DEG)).T
envs = skies(jnp.asarray(azimuth), jnp.asarray(elevation))
labels = [f"sun at {el:.0f}° elevation" for _, el in SUNS_DEG]
print(labels, "sun irradiance (W/m², RGB):", np.round(np.asarray(envs.sun_irradiance)))

# %% [markdown]
# ## Measure and reconstruct
#
# `probe_coefficients` gives L_i (b, k, 3) with the cells taken exactly on the grid;
# `reconstruct` evaluates L̂ at any directions. `sh_coefficients(lmax=4)` projects the sky by
# quadrature and the sun as a delta; `probeopt.sphere.sh_evaluate` evaluates the expansion.
# Both are computed once with the sun (what the instrument sees) and once without (for the sky's
# radiance error, where a 0.5° sun disk would swamp any norm).

# %%
designs = {name: preset(name) for name in ("6d", "14d", "110d")}
sky_only = EnvironmentBatch(envs.radiance, envs.sun_direction, jnp.zeros_like(envs.sun_irradiance))
pixels = equirect_directions(HEIGHT).reshape(-1, 3)


def sh_values(coefficients, directions):
    """Σ c_lm Y_lm at directions (p, 3) for each environment: (b, p, 3)."""
    return jnp.stack([sh_evaluate(c, directions) for c in coefficients])


methods = {}
for name, d in designs.items():
    full, sky = probe_coefficients(d, envs, grid), probe_coefficients(d, sky_only, grid)
    methods[name] = {
        "pixels": reconstruct(d, full, pixels),
        "nodes": reconstruct(d, full, grid.directions),
        "sky_nodes": reconstruct(d, sky, grid.directions),
    }
full, sky = sh_coefficients(envs, grid, lmax=4), sh_coefficients(sky_only, grid, lmax=4)
methods["SH-25"] = {
    "pixels": sh_values(full, pixels),
    "nodes": sh_values(full, grid.directions),
    "sky_nodes": sh_values(sky, grid.directions),
}
print({name: tuple(m["pixels"].shape) for name, m in methods.items()})

# %% [markdown]
# ## The reconstructions
#
# Each row is one sky, tone-mapped with one exposure (the truth's), centre column North. The
# truth has the sun painted in as a one-pixel disk; a probe spreads the sun's energy over the
# cell it falls in, and SH-25 rings around it (its negative lobes are clipped to black here).

# %%
columns = ["truth", *methods]
fig, axes = plt.subplots(
    len(labels), len(columns), figsize=(2.6 * len(columns), 1.5 * len(labels)), layout="constrained"
)
negative = {}
for row in range(len(labels)):
    truth = sample_envmap(envs, row, height=HEIGHT, grid=grid)
    omega = np.asarray(truth.solid_angles)
    log_mean = np.sum(omega * np.log(1e-6 + np.asarray(truth.luminance()))) / np.sum(omega)
    stops = float(np.log2(0.18 / np.exp(log_mean)))
    for col, name in enumerate(columns):
        if name == "truth":
            image = truth
        else:
            values = np.asarray(methods[name]["pixels"][row]).reshape(HEIGHT, 2 * HEIGHT, 3)
            negative[name] = float(np.mean(values @ LUMA < 0))
            image = EnvMap(np.clip(values, 0.0, None))
        ax = axes[row, col]
        ax.imshow(image.preview_srgb(exposure=stops))
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(name if row == 0 else "", fontsize=9)
    axes[row, 0].set_ylabel(labels[row], fontsize=8)
save_figure(fig, OUT / "reconstructions.png")
print("fraction of pixels below zero:", negative)

# %% [markdown]
# ## The errors
#
# - radiance: ε = ∫ (L̂ − L)² dω / ∫ L² dω of the sky (sun excluded), luminance;
# - irradiance: the relative RMS error of E(n) = ∫ L (n·ω)⁺ dω over 256 random normals, with
#   the sun (truth: quadrature of the sky plus E_sun (n·s)⁺; methods: quadrature of L̂).
#
# All integrals use the grid's quadrature weights. This is the shading of an unoccluded point,
# where SH does well: the clamped cosine is nearly band-limited (l ≤ 2 carries all but a few per
# cent of it, Ramamoorthi & Hanrahan 2001), so SH-25's ringing barely reaches E(n). Shadows,
# where the probe's sharp cells pay off, are scored by `compare_designs` with occluded transport.

# %%
w = np.asarray(grid.weights)
nodes = np.asarray(grid.directions)
normals = np.array(jax.random.normal(jax.random.key(3), (256, 3)))
normals /= np.linalg.norm(normals, axis=1, keepdims=True)
cosine = np.maximum(normals @ nodes.T, 0.0) * w  # (m, n): the clamped-cosine quadrature rows
sky_y = np.asarray(envs.radiance) @ LUMA  # (b, n)
sun_y = np.asarray(envs.sun_irradiance) @ LUMA  # (b,)
sun_cos = np.maximum(np.asarray(envs.sun_direction) @ normals.T, 0.0)  # (b, m)
true_e = sky_y @ cosine.T + sun_y[:, None] * sun_cos  # (b, m)

errors = {}
for name, m in methods.items():
    sky_hat = np.asarray(m["sky_nodes"]) @ LUMA
    radiance = np.sum(w * (sky_hat - sky_y) ** 2, axis=1) / np.sum(w * sky_y**2, axis=1)
    e_hat = (np.asarray(m["nodes"]) @ LUMA) @ cosine.T
    irradiance = np.sqrt(np.mean((e_hat - true_e) ** 2, axis=1) / np.mean(true_e**2, axis=1))
    errors[name] = {"radiance": radiance, "irradiance": irradiance}

print(f"{'method':>7}  " + "  ".join(f"{lab:>28}" for lab in labels))
for name, e in errors.items():
    cells = "  ".join(
        f"radiance {100 * r:5.2f} %, E(n) {100 * s:5.2f} %"
        for r, s in zip(e["radiance"], e["irradiance"], strict=True)
    )
    print(f"{name:>7}  {cells}")

fig, axes = plt.subplots(1, 2, figsize=(10, 3), layout="constrained")
x = np.arange(len(errors))
for ax, metric in zip(axes, ("radiance", "irradiance"), strict=True):
    for row, label in enumerate(labels):
        values = [100 * errors[name][metric][row] for name in errors]
        ax.bar(x + 0.4 * row - 0.2, values, width=0.4, label=label)
    ax.set_xticks(x, list(errors))
    ax.set_ylabel(f"{metric} error (%)")
    ax.legend(fontsize=7)
save_figure(fig, OUT / "errors.png")
# More cells follow the sky more closely; SH-25 is smooth and rings around the sun.
assert errors["110d"]["radiance"].mean() < errors["6d"]["radiance"].mean()

# %% [markdown]
# ## Where the cells are
#
# The three presets on the equirect map (azimuth clockwise from North, North in the centre),
# with the first sky's sun marked.

# %%
fig, axes = plt.subplots(1, 3, figsize=(15, 3.2), layout="constrained")
sun = np.asarray(envs.sun_direction[0])
for ax, d in zip(axes, designs.values(), strict=True):
    plot_partition_map(d, ax=ax)
    azimuth = np.degrees(np.arctan2(sun[0], sun[1]))
    ax.plot(azimuth, np.degrees(np.arcsin(sun[2])), "*", color="gold", ms=14, mec="k")
save_figure(fig, OUT / "presets.png")
