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
# # Export, print and check a probe design
#
# From a design (k cell directions d_i and patch normals n_i) to the files a printer and an app
# need, and the checks that say whether the printed probe measures what the design promises:
#
# 1. `probeopt.fabricate.build_export`: the white kernel and the two black shell halves (STL and
#    a two-material 3MF), the ChArUco marker board at true scale, a preview and the *simulated
#    response* of the printed patches (rays cast through the real meshes) with its calibration;
# 2. `probeopt.prt.basis_tables` / `with_tables`: cell geometry, the patch-value → coefficient
#    conversion, cell-index lookup maps, the SH projection, engine converters and shaders, added
#    to the export, which `ProbeExport.save` writes as one folder (`probeopt.prt.export_with_tables`
#    does both steps with the default tables);
# 3. a simulated photograph of the probe, turned into coefficients with the tables, and the PRT
#    shading of a small scene with them against Monte Carlo ground truth (`probeopt.render`).
#
# Lengths are in mm in the probe frame (origin at the probe centre, axes of the design's ENU
# frame: x East, y North, z Up). Set `PROBEOPT_DESIGN` to a design file (e.g. the one
# design_for_your_place.py writes) to export it instead of the paper's 14d preset.

# %%
import json
import os
import pathlib
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from probeopt.design import load_design, preset
from probeopt.fabricate import (
    build_export,
    calibration_priors,
    calibration_samples,
    load_response,
)
from probeopt.lighting.images import srgb_oetf
from probeopt.lighting.outdoor import AnalyticSun, outdoor_environment
from probeopt.prt import basis_tables, patch_coefficients, with_tables
from probeopt.render import (
    Lighting,
    as_lighting,
    measured_probe_coefficients,
    probe_readings,
    render_comparison,
)
from probeopt.sphere import azel_to_direction

QUICK = os.environ.get("PROBEOPT_QUICK", "0") == "1"
OUT = pathlib.Path(os.environ.get("PROBEOPT_NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="probeopt-"))
OUT.mkdir(parents=True, exist_ok=True)
design_file = os.environ.get("PROBEOPT_DESIGN")
design = load_design(design_file) if design_file else preset("14d")
print(f"{design.name}: k = {design.k}; writing into {OUT}")

# %% [markdown]
# ## Export the printable probe
#
# `build_export` sizes the kernel inradius r and the patch radius a automatically (the largest
# patch whose margin, the angle a patch can see outside its cell, stays near 4.5°), builds the
# solids with manifold3d, checks them (watertight, one component, wall thickness) and simulates
# the response, all in memory; `save` writes everything atomically. Pass
# `parameters=ProbeParameters(shell_radius_mm=..., ...)` for other sizes.

# %%
probe_dir = OUT / "probe"
result = build_export(design)
# The lookup maps' resolution: 256 rows (and 256² cube faces) by default; quick runs use 64.
calibration = result.export.response.calibration
tables = basis_tables(design, calibration=calibration, lookup_resolution=64 if QUICK else 256)
with_tables(result.export, tables).save(probe_dir, force=True)
for name in sorted(os.listdir(probe_dir)):
    print(f"{name:24s} {os.path.getsize(probe_dir / name) / 1024:8.1f} KiB")
tables_json = json.loads((probe_dir / "tables.json").read_text(encoding="utf-8"))
print(json.dumps(tables_json["parameters"], indent=1))
print("timings (s):", {k: round(v, 2) for k, v in result.seconds.items()})

# %% [markdown]
# ## Print it
#
# Print the kernel in white and the shell halves in black (or `probe.3mf`, which carries both
# materials), and `marker.pdf` at 100 % scale: the board's squares must measure
# `square_mm` on paper. The kernel drops into the bottom half and the top half slides onto it;
# the stem's foot stands on the board at the position `tables.json` records, which gives the
# probe's pose in the board frame (`probe_to_board`).

# %%
marker = tables_json["marker"]
print(
    f"ChArUco {marker['dictionary']}, {marker['squares'][0]} × {marker['squares'][1]} squares "
    f"of {marker['square_mm']} mm on a {marker['page_mm'][0]:g} × {marker['page_mm'][1]:g} mm "
    f"page; {marker['corners_detected']} corners detected in the rendered board"
)
print("mesh checks:", {n: p["watertight"] for n, p in tables_json["checks"]["parts"].items()})
fig, (ax_preview, ax_marker) = plt.subplots(1, 2, figsize=(10, 5), layout="constrained")
ax_preview.imshow(plt.imread(probe_dir / "preview.png"))
ax_preview.set_title("preview")
ax_marker.imshow(plt.imread(probe_dir / "marker.png"), cmap="gray")
ax_marker.set_title("marker board (print at 100 %)")
for ax in (ax_preview, ax_marker):
    ax.set_axis_off()

# %% [markdown]
# ## The simulated response and its calibration
#
# A printed patch is a disk, not a point, so it sees a little outside its cell (leakage) and its
# tunnel may hide a little of it (loss). `response.npz` holds the response matrix M (k × n) on a
# Fibonacci grid, S_i = ρ/π Σ_j M_ij L(ω_j), the ideal matrix B (the cell's clamped cosine), the
# page the probe stands on and the calibration Q. Standing on its page the probe reads M_b
# (`Response.on_page`: below the horizon it sees the page, not the ground), and Q maps those
# readings to the ideal probe's over a Lambertian ground, B_g (`Response.target`). Q is fitted on
# the samples of the priors the probe is made for (`calibration_samples`; response.json says
# which), so on those environments Q M_b L should be much closer to B_g L than M_b L is.

# %%
summary = result.response["summary"]
print(
    f"leakage: mean {100 * summary['leakage_mean']:.1f} %, "
    f"max {100 * summary['leakage_max']:.1f} %; loss max {100 * summary['loss_max']:.2f} %; "
    f"margin {summary['margin_deg_max']:.2f}° "
    f"(analytic bound {summary['margin_bound_deg']:.2f}°)"
)
response = load_response(probe_dir)
m_b, b_g, q = response.on_page, response.target, np.asarray(response.calibration)
priors, _ = calibration_priors(design)
samples = calibration_samples(priors, m_b.shape[1])  # (b, n), drawn once per process
ideal_readings = samples @ b_g.T
raw = np.linalg.norm(samples @ m_b.T - ideal_readings) / np.linalg.norm(ideal_readings)
calibrated = np.linalg.norm(samples @ (q @ m_b).T - ideal_readings) / np.linalg.norm(ideal_readings)
print(
    f"on the priors' {len(samples)} samples: ‖M_b L − B_g L‖/‖B_g L‖ = {raw:.3f}; "
    f"after calibration ‖Q M_b L − B_g L‖/‖B_g L‖ = {calibrated:.3f}"
)
assert calibrated < raw

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
leak = [p["leakage"] for p in result.response["patches"]]
axes[0].bar(range(design.k), 100 * np.asarray(leak))
axes[0].set_xlabel("patch i")
axes[0].set_ylabel("leakage (%)")
image = axes[1].imshow(q, cmap="RdBu_r", vmin=-np.abs(q).max(), vmax=np.abs(q).max())
axes[1].set_title("calibration Q")
fig.colorbar(image, ax=axes[1])

# %% [markdown]
# ## The tables
#
# The cell-index lookup map tells an app which cell each direction belongs to (equirect: row 0
# the zenith, centre column North); the SH projection P (25 × k) gives the SH coefficients of
# the probe's piecewise-constant lighting, c = P L, and the engine matrices turn L into the nine
# SH values of three.js, ARCore, ARKit or Filament.

# %%
with np.load(probe_dir / "tables.npz") as data:
    arrays = {name: data[name] for name in data.files}
cells = np.load(probe_dir / "cells_equirect.npy")
fig, axes = plt.subplots(1, 2, figsize=(12, 3.4), layout="constrained")
axes[0].imshow(cells, cmap="tab20", interpolation="nearest")
axes[0].set_title("cells_equirect (cell index per direction)")
axes[0].set_axis_off()
image = axes[1].imshow(arrays["projection"], cmap="RdBu_r", aspect="auto")
axes[1].set_title("SH projection P (rows: l-major SH, columns: cells)")
fig.colorbar(image, ax=axes[1])
# Σ_i P_00,i = ∫ Y_00 dω over the whole sphere = 4π · (1/(2√π)) = 2√π.
print(f"Σ P[0] = {arrays['projection'][0].sum():.12f} (2√π = {2 * np.sqrt(np.pi):.12f})")
print((probe_dir / "prt_shading.glsl").read_text(encoding="utf-8").splitlines()[0:6])

# %% [markdown]
# ## A photograph of the probe, decoded with the tables
#
# Under a clear sky (the sun at azimuth 160°, 60° up: about a June noon at Zürich; see
# `probeopt.lighting.outdoor.sky_environment` for the sky at a place and time), the printed patches
# read S = ρ/π (M L + the sun's term) (`probeopt.render.probe_readings`, what
# `probeopt.render.measured_probe_coefficients` calibrates). A camera of exposure k records
# v = OETF(S / k) in 16 bits; `probeopt.prt.patch_coefficients` undoes it with the tables:
# L_i = π (Q S)_i / (ρ C_i), S = k · EOTF(v / v_max). The result must agree with the simulated
# calibrated coefficients to the 16-bit quantisation.

# %%
sun_direction = azel_to_direction(jnp.radians(160.0), jnp.radians(60.0))
sky = outdoor_environment(sun_direction, turbidity=3.0, ground_albedo=0.2)
# The sky as an equirect map of this many rows, with the sun kept analytic.
lighting = as_lighting(sky, height=32 if QUICK else 128)
response = load_response(probe_dir)
printed = measured_probe_coefficients(design, lighting, response=response)  # (k, 3)
ideal = measured_probe_coefficients(design, lighting)

albedo = tables_json["conversion"]["albedo"]
readings = probe_readings(response, lighting, albedo=albedo)  # S_i = ρ/π (M L + the sun's term)
exposure = readings.max() / 0.9  # brightest patch at 90 % of the linear range
photo = np.round(65535 * np.asarray(srgb_oetf(readings / exposure))).astype(np.uint16)
decoded = patch_coefficients(
    photo,
    arrays["cosine_integrals"],
    albedo=albedo,
    encoding="uint16",
    exposure=exposure,
    calibration=arrays["calibration"],
)
agreement = np.abs(decoded - printed).max() / np.abs(printed).max()
print(f"decoded vs simulated coefficients: max relative difference {agreement:.1e}")
assert agreement < 1e-3
# The calibration is fitted on the priors' samples (above); only a sun-aware reconstruction
# removes the sun's leakage exactly. Compare the printed probe's coefficients with the ideal
# probe's, with the sky alone and with the sun: the sun's cell is what matters most for shading.
luma = np.array([0.2126, 0.7152, 0.0722])
no_sun = Lighting(lighting.sky, AnalyticSun(lighting.sun.direction, jnp.zeros(3)))
sky_printed = measured_probe_coefficients(design, no_sun, response=response) @ luma
sky_ideal = measured_probe_coefficients(design, no_sun) @ luma
sun_cell = int(np.argmax(np.asarray(design.directions) @ np.asarray(lighting.sun.direction)))
print(f"printed / ideal − 1 per cell (luminance); the sun is in cell {sun_cell}")
print("  sky only: ", np.round(sky_printed / sky_ideal - 1.0, 3))
print("  with sun: ", np.round((printed @ luma) / (ideal @ luma) - 1.0, 3))

# %% [markdown]
# ## PRT shading of a small scene
#
# `render_comparison` renders the built-in "poles" scene with Monte Carlo ground truth and with
# PRT from each method's coefficients: the ideal probe, the printed probe (through
# `response.npz` and its calibration) and SH-25. Quick runs use a tiny image and few samples, so
# the errors there are noise-dominated; full runs use 160 × 120 pixels.

# %%
if QUICK:
    size, spp, rays = (48, 36), 4, 32
else:
    size, spp, rays = (160, 120), 64, 256
comparison = render_comparison(
    {"ideal": design, "printed": design},
    "poles",
    lighting,
    spp=spp,
    size=size,
    key=jax.random.key(0),
    n_directions=rays,
    responses={"printed": probe_dir / "response.npz"},
)
comparison.write(OUT / "render")
print(comparison.markdown())
display(comparison.figure())
