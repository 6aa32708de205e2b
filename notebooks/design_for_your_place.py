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
# # Design a shading probe for your place and date
#
# A shading probe (Calian et al. 2013) is a sphere split into k spherical-Voronoi cells P_i;
# patch i reads S_i = ρ/π ∫_{P_i} L(ω)(n_i·ω)⁺ dω. Outdoors the lighting is dominated by the sun,
# and at a given place and date the sun only ever sits on one arc of the sky. This notebook
#
# 1. computes that arc with the NREL SPA (`probeopt.solar`),
# 2. builds a sun-path lighting prior from it (`probeopt.lighting.SunPathPrior`),
# 3. optimizes a k = 14 partition for the prior (`probeopt.optimize.design`),
# 4. compares it on held-out skies with the paper's `14d` and the hand-made `14d-outdoor`
#    preset (`probeopt.optimize.compare_designs`), and
# 5. plots the partition with the sun path and saves the design.
#
# Set `PROBEOPT_QUICK=1` for a run of a few seconds at toy sizes (what CI does); the numbers are
# then only a smoke test. Frames and units follow docs/conventions.md: ENU (x East, y North,
# z Up), azimuth clockwise from North, radiance in W·sr⁻¹·m⁻².

# %%
import os
import pathlib
import tempfile

import jax

# The solar position algorithm and the design metrics need float64; enable it before any array
# is made.
jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from probeopt.design import load_design, outdoor_preset, preset, save_design
from probeopt.lighting import SunPathPrior
from probeopt.optimize import compare_designs, design, table_markdown
from probeopt.plot import partition_figure, plot_loss_history, prior_gallery, save_figure
from probeopt.solar import local_sun_path
from probeopt.sphere import fibonacci_grid

QUICK = os.environ.get("PROBEOPT_QUICK", "0") == "1"
OUT = pathlib.Path(os.environ.get("PROBEOPT_NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="probeopt-"))
OUT.mkdir(parents=True, exist_ok=True)
print(f"quick mode: {QUICK}; writing into {OUT}")

# %% [markdown]
# ## Your place and date
#
# Latitude and longitude in degrees (North and East positive), the day as `YYYY-MM-DD` and the
# IANA time zone of the day (the prior's day runs from local midnight to midnight). The default
# is Zürich on the June solstice.

# %%
LATITUDE, LONGITUDE = 47.3769, 8.5417
DATE = "2026-06-21"
TZ = "Europe/Zurich"
K = 14

# %% [markdown]
# ## The sun path
#
# `local_sun_path` samples the apparent sun (NREL SPA) over the local solar day; each sample
# carries the hours of daylight it stands for (zero at night). A 2-minute step is what the
# `14d-outdoor` preset uses, so the SPA is compiled once for both. (`probeopt.solar.sun_times`
# gives sunrise, transit and sunset to seconds by SPA Appendix A.2; here the samples suffice.)

# %%
path = local_sun_path(LATITUDE, LONGITUDE, DATE, step_minutes=2.0)
print(path.message)
up = np.asarray(path.weights) > 0
highest = np.argmax(np.where(up, np.asarray(path.elevation_deg), -90.0))
print(
    f"first and last daylight samples: {np.datetime_as_string(path.times[up][0], unit='m')}, "
    f"{np.datetime_as_string(path.times[up][-1], unit='m')} UTC; highest sun "
    f"{float(path.elevation_deg[highest]):.1f}° at "
    f"{np.datetime_as_string(path.times[highest], unit='m')}"
)
hours_utc = (path.times[up] - np.datetime64(DATE)) / np.timedelta64(1, "h")
fig, (ax_t, ax_sky) = plt.subplots(1, 2, figsize=(11, 3.5), layout="constrained")
ax_t.plot(hours_utc, np.asarray(path.elevation_deg)[up])
ax_t.set_xlabel(f"hours after {DATE} 00:00 UTC")
ax_t.set_ylabel("apparent elevation (°)")
ax_t.set_title("elevation over the day")
# Azimuth in (−180°, 180°] so North sits in the middle, as on the partition maps below.
azimuth = (np.asarray(path.azimuth_deg)[up] + 180.0) % 360.0 - 180.0
ax_sky.scatter(azimuth, np.asarray(path.elevation_deg)[up], c=hours_utc, s=6, cmap="viridis")
ax_sky.set_xlim(-180, 180)
ax_sky.set_xticks([-180, -90, 0, 90, 180], ["S", "W", "N", "E", "S"])
ax_sky.set_xlabel("azimuth (clockwise from North)")
ax_sky.set_ylabel("elevation (°)")
ax_sky.set_title("the arc on the sky (colour: time)")
plt.show()

# %% [markdown]
# ## The sun-path prior
#
# Each sample draws an instant of the day's daylight (probability ∝ time), a turbidity, a
# ground albedo and (here none) cloud cover, and renders the Preetham sky with the analytic sun
# (see docs/lighting.md). The gallery shows a few samples, tone-mapped, centre column North.

# %%
prior = SunPathPrior(LATITUDE, LONGITUDE, dates=[DATE], tz=TZ, step_minutes=2.0)
print(prior.describe())

# Sizes: full runs use the library defaults; quick runs are a smoke test. The quick grid has
# as many nodes as the gallery's 32-row equirect grid (2·32²), and the gallery and the
# validation and held-out sets as many samples as the training set, so the compiled sky sampler
# is reused between them.
# Quick runs also skip the preset starts and the SH-25 row (each costs compilations).
if QUICK:
    GRID, N_TRAIN, N_TEST, STEPS, STARTS, GALLERY_HEIGHT = 2 * 32**2, 8, 8, 30, 1, 32
    PRESET_STARTS, SH_LMAX = False, ()
else:
    GRID, N_TRAIN, N_TEST, STEPS, STARTS, GALLERY_HEIGHT = 2**14, 256, 256, 200, 2, 64
    PRESET_STARTS, SH_LMAX = True, (4,)
grid = fibonacci_grid(GRID)

gallery = prior_gallery(prior, jax.random.key(0), N_TRAIN, height=GALLERY_HEIGHT)
save_figure(gallery, OUT / "prior_gallery.png")
display(gallery)

# %% [markdown]
# ## Optimize a k = 14 design
#
# `design` minimizes the held-out-style shading error (`ShadingLoss`: relative RMSE of diffuse
# shading under random occluded transport) over the training skies, from the presets with k
# directions (when `PRESET_STARTS`) and `STARTS` random starts, all at once, subject to the
# fabrication constraints (each cell at least 20 % of the mean solid angle, every cell within
# 80° of its normal). The winner is the start with the lowest loss on `n_val` validation skies;
# the held-out (`n_test`) metrics are reported. See docs/model.md for the loss and the
# straight-through gradient.

# %%
solution = design(
    prior,
    K,
    key=jax.random.key(0),
    n_train=N_TRAIN,
    n_val=N_TEST,
    n_test=N_TEST,
    grid=grid,
    starts=STARTS,
    presets=PRESET_STARTS,
    steps=STEPS,
    progress=False,
)
print(solution.message)
for start in solution.starts:
    print("  start", dict(start))
print("held-out metrics:", {m: round(v, 4) for m, v in solution.test_metrics.items()})
history = plot_loss_history(
    solution.history,
    name=solution.design.name,
    start=solution.design.provenance["start"],
    starts=solution.starts,
)
display(history.figure)

# %% [markdown]
# ## Compare with the presets (and SH-25)
#
# Every method is scored on the same held-out skies and the same transport functions. `14d` is
# the paper's general-purpose design; `14d-outdoor` puts 9 of its 14 directions along this
# day's sun arc; SH-25 (full runs) is the usual spherical-harmonics baseline, 25 coefficients
# against the probe's 14. The errors are relative (lower is better): radiance ‖L̂ − L‖²/‖L‖² of
# the sky, shading the relative RMSE of ∫T L̂ over all transport functions T, shadow the same
# over the occluded T only.

# %%
candidates = {
    "optimized": solution.design,
    "14d": preset("14d"),
    "14d-outdoor": outdoor_preset(LATITUDE, LONGITUDE, DATE, tz=TZ),
}
rows = compare_designs(
    candidates, prior, key=jax.random.key(1), n=N_TEST, grid=grid, sh_lmax=SH_LMAX
)
print(table_markdown(rows))
shading = {row["method"]: row["shading"] for row in rows}
print(f"optimized / 14d shading error: {shading['optimized'] / shading['14d']:.2f}")

# %% [markdown]
# ## The partition
#
# The equirect map (North in the centre, East right of it, zenith at the top) with the sun path
# in orange (its day and clock hours in the legend, dots at whole hours), and the same cells on
# the sphere. Dots are the cell directions d_i, crosses the
# patch normals n_i.

# %%
path = prior.sun_path()
figure = partition_figure(solution.design, sun_path=path.directions, sun_times=path.times, tz=TZ)
save_figure(figure, OUT / "partition.png")
display(figure)

# %% [markdown]
# ## Save the design
#
# The `probeopt.design/1` JSON records the prior and how the design was made (loss, key, sizes,
# metrics, versions), so `probeopt evaluate`, `probeopt plot` and `probeopt export` can take it
# from here; the notebook `export_and_check.py` turns a design into printable parts.

# %%
design_path = OUT / "design.json"
save_design(solution.design, design_path)
reloaded = load_design(design_path)
assert np.allclose(reloaded.directions, solution.design.directions)
print(f"wrote {design_path} ({reloaded.name}, k = {reloaded.k})")
