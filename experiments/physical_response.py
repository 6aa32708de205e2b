"""Physical response: how much the printed probe, its calibration and the capture chain add to
the held-out shading error of the ideal basis.

Part A (per preset): on the response's own 6000-direction Fibonacci grid (ω_j, w_j), every
environment (sky L_j, sun s with irradiance E; luminance Y = 0.2126 R + 0.7152 G + 0.0722 B) is
measured three ways,

- ideal: S_i = Σ_j B_ij L_j + E (n_i·s)⁺ [s ∈ P_i], B the response file's ideal matrix
  (w_j (n_i·ω_j)⁺ on P_i);
- printed: S_i = Σ_j M_b,ij L_j + E m_s,i (`probeopt.fabricate.simulate_response`'s M on its
  page, `Response.on_page`, and the exact sun response `Response.sun_response`), the patch
  seeing through its tunnel;
- printed + calibrated: Q S, Q the export's (`probeopt export`'s default: fitted on 256
  training samples of each of the geometry check's priors, `prior_calibration`; for an export
  with the white-noise Q, the least squares of M_b onto the ideal target with the ground below
  the horizon of albedo `GROUND_ALBEDOS` for the kind, `Response.with_ground`),

each giving L_i = S_i / C_i. The error is `probeopt.model.ShadingLoss`'s: with M_t random
occluded cosines T_m (`RandomOccluders`),

    e_m = Σ_i L_i Σ_{j∈P_i} w_j T_m(ω_j) − (Σ_j w_j T_m(ω_j) L_j + E T_m(s)),
    ε = √(mean_m e_m²) / mean_m(∫ (n_m·ω)⁺ L dω),

averaged over held-out environments of the Zürich sun path (21 June) and of the indoor prior.
--quick runs 14d only, on clear skies and two rooms instead of the priors' samples.

Part B (the closed capture loop): for a few of those environments, photos of the printed
probe are rendered (`probeopt.capture.SyntheticProbe`: the exported meshes and board, sRGB,
8 bits, noise), captured (`probeopt.capture.capture`), and the captured S turned into L with
the full Q; patches the orbit cannot see (those facing below the board) take the printed
prediction, so the end-to-end error adds exactly what capture loses on the seen ones. The
"virtual object" is the set of T_m: each is a diffuse surface point with its own occluders.

Part C (a 1° sun anywhere in a cell, 14d): clear skies (`outdoor_environment`) with the sun
at several positions in every cell that reaches above 3° of elevation: its generator pushed up,
and the grid nodes nearest 0.5°, 1°, 2°, 4° and 8° inside its edges (`SUN_DEPTHS_DEG`). Each
cell's reading is compared with the ideal basis, (B L + E b_s)/C (b_s = (n·s)⁺ [s ∈ P]):

- before (today's files: no page in M, Q the white-noise fit of M, the sun at its nearest
  grid node): piecewise Q S / C, and SunAware with that Q and the nearest-node signature;
- after (M_b with the page, Q fitted on the sun-path prior's own training samples,
  `Response.fitted_on`, the sun removed exactly, `Response.sun_response`): SunAware's sky
  x plus the ideal sun E b_s / C;

on the response (S = M_b L + E m_s, the page and the exact sun) and, for the seen patches, in
rendered photos (`SyntheticProbe` with the page, captured, told the sun). Per cell: the largest
and the median relative error over its sun positions and all cells' readings; and over the
readings outside the sun's penumbra (`probeopt.capture.penumbra_patches`: the cells whose read
disk the shadow edge misses, for the sun or a sun 1° off it).

Writes ``results.md``, ``results.json`` and ``shading_error.png``.

    python experiments/physical_response.py -o out/physical-response [--quick] [--part sun]
"""

import argparse
import json
import pathlib
import time

import jax
import numpy as np

PRESETS = ("6d", "14d", "14d-indoor", "110d")
ZURICH = (47.3769, 8.5417)
DATE = "2026-06-21"
METHODS = ("ideal", "printed", "printed + calibrated")


def luminance(rgb) -> np.ndarray:
    from probeopt.lighting.images import LUMA

    return np.asarray(rgb, dtype=np.float64) @ np.asarray(LUMA)


class Shading:
    """The shading error of piecewise-constant reconstructions on the response grid."""

    def __init__(self, grid, key, n_transport: int):
        import equinox as eqx

        from probeopt.model import RandomOccluders

        @eqx.filter_jit
        def evaluate(points):
            # One program (not op by op); the same key draws the same T_m at every call.
            batch = RandomOccluders().sample(key, n_transport)
            return batch(points), batch.unshadowed(points)

        self.evaluate = lambda points: tuple(
            np.asarray(a, dtype=np.float64) for a in evaluate(jax.numpy.asarray(points))
        )
        self.directions = np.asarray(grid.directions, dtype=np.float64)
        self.weights = np.asarray(grid.weights, dtype=np.float64)
        self.t, self.u = self.evaluate(self.directions)  # (M, n) each

    def errors(self, coefficients, owner, k, y, sun, e) -> np.ndarray:
        """(b,) ε for luminance coefficients (b, k), cell owner (n,), sky y (b, n), sun (b, 3)
        and its luminance irradiance e (b,)."""
        onehot = np.zeros((len(owner), k))
        onehot[np.arange(len(owner)), owner] = 1.0
        cell_t = self.t @ (self.weights[:, None] * onehot)  # (M, k)
        t_sun, u_sun = (a.T for a in self.evaluate(sun))  # (b, M) each
        truth = (y * self.weights) @ self.t.T + e[:, None] * t_sun
        lit = (y * self.weights) @ self.u.T + e[:, None] * u_sun
        err = coefficients @ cell_t.T - truth
        return np.sqrt(np.mean(err**2, axis=1)) / np.mean(lit, axis=1)


def measurements(probe, y, sun, e) -> dict:
    """Luminance coefficients (b, k) of each method for skies y (b, n) and suns (b, 3), e (b,)."""
    r = probe.response
    m, q, c = r.on_page, np.asarray(r.calibration), np.asarray(r.cosine_integrals)
    b_ideal = np.asarray(r.ideal)
    owner_sun = np.argmax(sun @ probe.directions.T, axis=1)
    cos_sun = np.maximum(np.einsum("bx,bx->b", probe.normals[owner_sun], sun), 0.0)
    s_ideal = y @ b_ideal.T
    s_ideal[np.arange(len(y)), owner_sun] += e * cos_sun
    m_sun = np.stack([r.sun_response(s) for s in sun])  # (b, k), exact
    s_print = y @ m.T + e[:, None] * m_sun
    return {
        "ideal": s_ideal / c,
        "printed": s_print / c,
        "printed + calibrated": (s_print @ q.T) / c,
    }


def environments(kind: str, n: int, key, grid, quick: bool):
    """(radiance (b, n, 3), sun direction (b, 3), sun irradiance (b, 3)) as NumPy, held out.

    Full: the priors (`SunPathPrior` of Zürich on 21 June, `IndoorPrior`), split "test". Quick:
    the same models without the priors' sampling machinery (its compilation alone exceeds the
    quick budget): clear skies at four sun positions of that day, and two random rooms.
    """
    import equinox as eqx
    import jax.numpy as jnp

    from probeopt.lighting import IndoorPrior, SunPathPrior
    from probeopt.lighting.outdoor import outdoor_environment
    from probeopt.lighting.rooms import random_room

    if not quick:
        prior = SunPathPrior(*ZURICH, dates=[DATE]) if kind == "sunpath" else IndoorPrior()
        envs = prior.sample(key, n, grid, split="test")
        return tuple(
            np.asarray(a, dtype=np.float64)
            for a in (envs.radiance, envs.sun_direction, envs.sun_irradiance)
        )
    directions = grid.directions
    if kind == "sunpath":
        # (azimuth, elevation) of the sun in Zürich on 21 June at about 7, 10, 13 and 17 h.
        positions = np.radians([[80.0, 20.0], [120.0, 48.0], [180.0, 65.0], [265.0, 33.0]])
        az, el = positions[:, 0], positions[:, 1]
        suns = np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=1)

        @eqx.filter_jit
        def sample(suns):
            def one(s):
                env = outdoor_environment(s)
                return env.radiance(directions), env.sun.direction, env.sun.irradiance

            return jax.vmap(one)(suns)

        out = sample(jnp.asarray(suns))
    else:
        outdoor = outdoor_environment(jnp.asarray([0.3, -0.5, 0.8]))

        @eqx.filter_jit
        def sample(keys):
            def one(k):
                room = random_room(k, outdoor=outdoor, n_per_side=6)
                return room.radiance(directions), room.sun.direction, room.sun.irradiance

            return jax.vmap(one)(keys)

        out = sample(jax.random.split(key, 2))
    return tuple(np.asarray(a, dtype=np.float64) for a in out)


#: The ground's albedo a_g below the horizon per kind of environment (`Response.with_ground`):
#: outdoors the library's default (0.2, the sun-path prior's middle); in a room floor and walls
#: below the horizon are about as bright as the room above (measured on the quick rooms: mean
#: radiance below/above 1.05 and 0.60), so the page's own albedo.
GROUND_ALBEDOS = {"sunpath": 0.2, "indoor": 0.85}


def scene_probe(probe, kind: str):
    """``probe`` with the Q the scene reads it with: the export's own when it was fitted on the
    priors' samples (`prior_calibration`: those samples' ground below the horizon is learnt
    from them), else the white-noise Q aimed at the ground of ``kind`` (`GROUND_ALBEDOS`)."""
    import dataclasses

    if probe.response.calibration_fit == "prior":
        return probe
    return dataclasses.replace(probe, response=probe.response.with_ground(GROUND_ALBEDOS[kind]))


def photographed(synthetic, lighting, cameras, probe, settings=None):
    """`capture` (uncalibrated) of the synthetic probe's photos from every camera under
    `lighting`, exposed so the brightest patch sits at 0.8 of white, told the sun's
    direction (the probe frame is ENU here) as `probeopt capture` is with a time and site."""
    from probeopt.capture import CaptureSettings, camera_pose, capture

    textures = synthetic.patch_textures(lighting)
    exposure = 0.8 / float(textures.max())
    frames = [
        (f"f{j}", synthetic.render(c, textures, exposure=exposure, rng=np.random.default_rng(j)))
        for j, c in enumerate(cameras)
    ]
    return capture(
        probe,
        frames,
        intrinsics=camera_pose(cameras[0])[0],
        exposure=1.0 / exposure,
        albedo=synthetic.albedo,
        calibrated=False,
        settings=CaptureSettings() if settings is None else settings,
        sun=np.asarray(lighting.sun.direction, np.float64) if lighting.has_sun else None,
    )


def capture_loop(synthetic, lighting, shading, cameras, probe) -> dict:
    """End-to-end shading error through rendered photos, with the printed and ideal errors
    of the same lighting, and the captured coefficients' error on the seen patches
    (``probe``: the synthetic probe's export with the scene's Q, `scene_probe`)."""

    directions = shading.directions
    y = luminance(lighting.radiance(directions))[None]
    sun = np.asarray(lighting.sun.direction, dtype=np.float64)[None]
    e = np.atleast_1d(luminance(np.asarray(lighting.sun.irradiance)))
    result = photographed(synthetic, lighting, cameras, probe)
    seen = result.seen
    predicted = luminance(synthetic.predicted(lighting))  # printed, uncalibrated L_i
    captured = np.where(seen, luminance(np.nan_to_num(result.coefficients)), predicted)
    r = probe.response
    c, q = np.asarray(r.cosine_integrals), np.asarray(r.calibration)
    end_to_end = (q @ (captured * c)) / c
    methods = measurements(probe, y, sun, e)
    owner = np.argmax(directions @ probe.directions.T, axis=1)
    errors = {
        name: float(shading.errors(v, owner, probe.k, y, sun, e)[0]) for name, v in methods.items()
    }
    errors["captured + calibrated"] = float(
        shading.errors(end_to_end[None], owner, probe.k, y, sun, e)[0]
    )
    rel = np.abs(captured[seen] / predicted[seen] - 1.0)
    return {
        "errors": errors,
        "seen": int(seen.sum()),
        "k": probe.k,
        "frames": len(result.frames),
        "frames_registered": sum(f.pose is not None for f in result.frames),
        "coefficient_error_max": float(rel.max()) if seen.any() else None,
    }


#: Part C: the sun's depth inside its cell's edges (degrees), besides the generator itself.
SUN_DEPTHS_DEG = (0.5, 1.0, 2.0, 4.0, 8.0)
#: Part C's methods (see the module docstring).
SUN_METHODS = (
    "piecewise (today)",
    "sun-aware (today)",
    "sun-aware (after)",
    "known E (after)",
    "after, penumbra filled",
    "after, joint E",
)
#: Part C, "after, penumbra filled": a cell whose leaked sun exceeds this × its sky is filled.
LEAK_LIMIT = 1.0
#: Part C: the lowest sun (degrees of elevation) a cell's positions may take.
SUN_MIN_ELEVATION_DEG = 3.0


def sun_positions(probe, depths=SUN_DEPTHS_DEG, *, n_grid: int = 40000) -> list:
    """[(cell, depth_deg or None for the generator, direction (3,))]: for every cell that
    reaches above `SUN_MIN_ELEVATION_DEG`, its generator raised to that elevation if below it,
    and the fine-grid nodes in the cell (above that elevation) nearest each depth inside its
    edges (the signed angle to the nearest neighbour's bisector plane)."""
    from probeopt.sphere import fibonacci_grid

    d = probe.directions
    omega = np.asarray(fibonacci_grid(n_grid).directions, dtype=np.float64)
    low = np.sin(np.radians(SUN_MIN_ELEVATION_DEG))
    owner = np.argmax(omega @ d.T, axis=1)
    out = []
    for i in range(len(d)):
        mine = np.flatnonzero((owner == i) & (omega[:, 2] > low))
        if not len(mine):
            continue
        g = d[i].copy()
        if g[2] <= low or owner[np.argmax(omega @ g)] != i:
            g = omega[mine[np.argmax(omega[mine] @ d[i])]]
        out.append((i, None, g / np.linalg.norm(g)))
        diff = d[i] - np.delete(d, i, axis=0)
        depth = np.degrees(
            np.arcsin(
                np.clip(omega[mine] @ (diff / np.linalg.norm(diff, axis=1)[:, None]).T, -1, 1)
            )
        ).min(axis=1)
        for t in depths:
            j = int(np.argmin(np.abs(depth - t)))
            if abs(depth[j] - t) < 0.25 * t + 0.1:
                out.append((i, t, omega[mine[j]]))
    return out


def ideal_readings(probe, y, sun, e):
    """(b, k) the ideal basis, (B L + E b_s)/C, b_s = (n·s)⁺ [s ∈ P]."""
    r = probe.response
    c = np.asarray(r.cosine_integrals)
    owner = np.argmax(sun @ probe.directions.T, axis=1)
    s = y @ np.asarray(r.ideal).T
    rows = np.arange(len(y))
    s[rows, owner] += e * np.maximum(np.einsum("bx,bx->b", probe.normals[owner], sun), 0.0)
    return s / c


def joint_irradiance(directions, calibrated, signature, seen) -> float:
    """Ê by least squares over every seen cell, not the sun's alone: with A the mean of each
    cell's 3 nearest seen cells (SunAware's sky model, `sun_neighbour_weights`) and G = I − A,
    a smooth sky has G x ≈ 0 in every row, so from c = x + E v,

        Ê = (G v)·(G c) / |G v|²,

    which weights each cell by how much of the sun it sees relative to its neighbours: the
    neighbour that a sun near the edge leaks into carries as much of E as the sun's own cell.
    SunAware's estimate is this with row i* alone. 0 when no sun is seen."""
    index = np.flatnonzero(seen)
    d = directions[index]
    near = np.argsort(-(d @ d.T), axis=1)[:, 1:4]  # the 3 nearest other seen cells
    g = np.eye(len(index))
    np.add.at(g, (np.repeat(np.arange(len(index)), 3), near.ravel()), -1.0 / 3.0)
    gv, gc = g @ signature[index], g @ calibrated[index]
    e = float(gv @ gc / max(gv @ gv, 1e-300))
    return max(e, 0.0)


def sun_aware_readings(
    probe,
    response,
    readings,
    sun,
    seen=None,
    *,
    irradiance=None,
    fill_leaky: bool = False,
    joint: bool = False,
):
    """(k,) what the ideal probe would read, from one row of readings S (k,) (over ρ/π, NaN
    unseen) with Q of ``response``: SunAware's sky x plus the ideal sun E b_s / C; with
    ``irradiance`` E given (known, e.g. measured), x = Q S / C − E v instead of SunAware's
    estimate of E. ``fill_leaky``: cells other than the sun's whose leaked sun E v_j exceeds
    `LEAK_LIMIT` × their sky x_j take the mean of the 3 nearest seen cells that do not (as
    SunAware fills the sun's own cell): their reading is mostly the sun's penumbra, which
    a photo measures to a few per cent of itself at best."""
    from probeopt.model import SunAware, ideal_sun_signature, reconstruct_lighting

    k = probe.k
    seen = np.isfinite(readings) if seen is None else seen
    c = np.asarray(response.cosine_integrals)
    q = response.calibration_for(seen)
    cal = np.full(k, np.nan)
    cal[seen] = q @ readings[seen] / c[seen]
    v = response.sun_signature(sun, seen=seen)
    design = probe.export.design
    ideal_v = np.asarray(ideal_sun_signature(design, sun, cosine_integrals=c), np.float64)
    if irradiance is not None:
        return np.where(seen, cal - irradiance * v + irradiance * ideal_v, np.nan)
    if joint:
        d = probe.directions
        e = joint_irradiance(d, cal, v, seen)
        x = np.where(seen, cal - e * v, np.nan)
        own = int(np.argmax(d @ sun))
        if e > 0 and seen[own]:
            # the sun's own cell: its sky from the 3 nearest seen cells, as SunAware fills it
            good = np.flatnonzero(seen & (np.arange(k) != own))
            x[own] = x[good[np.argsort(-(d[good] @ d[own]))[:3]]].mean()
        return x + e * ideal_v
    out = reconstruct_lighting(
        design,
        np.repeat(cal[:, None], 3, axis=1),
        reconstruction=SunAware(),
        sun_direction=sun,
        sun_signature=v,
    )
    e = float(out.sun_irradiance[0]) if out.sun_detected else 0.0
    x = np.array(out.coefficients[:, 0])
    if fill_leaky and e > 0:
        d = probe.directions
        own = int(np.argmax(d @ sun))
        leaky = seen & (e * v > LEAK_LIMIT * np.abs(x)) & (np.arange(k) != own)
        good = seen & ~leaky & (np.arange(k) != own)
        for j in np.flatnonzero(leaky):
            near = np.flatnonzero(good)[np.argsort(-(d[good] @ d[j]))[:3]]
            x[j] = x[near].mean()
        return x + e * ideal_v
    return out.coefficients[:, 0] + e * ideal_v


def old_response(response):
    """Today's response (format /1): no page, Q the white-noise fit of M, nearest-node sun."""
    import dataclasses

    from probeopt.fabricate import calibration_matrix

    m = np.asarray(response.matrix)
    return dataclasses.replace(
        response,
        page=None,
        page_albedo=None,
        normal_matrix=None,
        cross_matrix=None,
        calibration=calibration_matrix(m, np.asarray(response.ideal), response.weights),
        calibration_fit="white",
        sunlight=None,
    )


def sun_in_cells(probe, fit, *, photos: dict | None = None) -> dict:
    """Part C (see the module docstring): {"positions", "response": {method: per cell
    {"max", "p50", "p95"}}, "photos": ...}. ``photos``:
    {"synthetic", "cameras", "depths"} renders the positions at those depths (None: the
    generator) in photos (None: response level only). ``fit``:
    (radiance (b, n, 3), sun directions (b, 3), sun irradiance (b, 3)) of the prior's
    training samples on the response grid, for `Response.fitted_on`."""
    import jax.numpy as jnp

    from probeopt.lighting.outdoor import outdoor_environment

    fit_radiance = fit[0]
    after = probe.response.fitted_on(luminance(fit_radiance))
    before = old_response(probe.response)
    positions = sun_positions(probe)
    directions = np.asarray(after.directions)
    rows = {name: [] for name in SUN_METHODS}
    envs = []
    for _, _, s in positions:
        env = outdoor_environment(jnp.asarray(s))
        y = luminance(np.asarray(env.radiance(jnp.asarray(directions))))
        e = float(luminance(np.asarray(env.sun.irradiance)))
        envs.append((env, y, e))
        truth = after.on_page @ y + e * after.sun_response(s)  # the probe on its page
        ideal = ideal_readings(probe, y[None], s[None], np.array([e]))[0]
        c = np.asarray(after.cosine_integrals)
        got = {
            "piecewise (today)": before.calibration @ truth / c,
            "sun-aware (today)": sun_aware_readings(probe, before, truth, s),
            "sun-aware (after)": sun_aware_readings(probe, after, truth, s),
            "known E (after)": sun_aware_readings(probe, after, truth, s, irradiance=e),
            "after, penumbra filled": sun_aware_readings(probe, after, truth, s, fill_leaky=True),
            "after, joint E": sun_aware_readings(probe, after, truth, s, joint=True),
        }
        for name, v in got.items():
            rows[name].append(np.abs(v / ideal - 1.0))
    penumbra = _penumbra(probe, positions)
    table = {name: _per_cell(positions, np.array(v), penumbra) for name, v in rows.items()}
    # The board: the cells that reach below the horizon (G_i > 0) see the page, not the
    # ground; their readings over every sun position, per method.
    z = directions[:, 2]
    below = np.flatnonzero(np.asarray(after.ideal)[:, z < 0].sum(axis=1) > 0)
    board = {name: _stats(np.array(v)[:, below]) for name, v in rows.items()}
    result = {
        "positions": [
            {"cell": c, "depth_deg": t, "direction": s.tolist()} for c, t, s in positions
        ],
        "response": table,
        "below_horizon": {"cells": below.tolist(), "errors": board},
        "by_reading_cell": {
            name: np.nanmax(np.array(v), axis=0).tolist() for name, v in rows.items()
        },
        "fit": {"samples": len(fit_radiance), "fit": after.calibration_fit},
    }
    if photos is not None:
        result["photos"] = _sun_photos(probe, before, after, positions, envs, photos)
    return result


def _stats(err) -> dict:
    """{"max", "p50", "p95"} of the finite values of ``err``."""
    e = np.asarray(err)[np.isfinite(err)]
    return {"max": float(e.max()), "p50": float(np.median(e)), "p95": float(np.percentile(e, 95))}


def _per_cell(positions, err, penumbra) -> dict:
    """{cell: {"max", "p50", "p95"}} over a cell's sun positions, every cell's reading; "all"
    over every position, and "outside the penumbra" over the readings of the cells whose read
    disk the sun's shadow edge misses (``penumbra`` (positions, k): `penumbra_patches`, which
    capture reads untrimmed)."""
    cells = np.array([c for c, _, _ in positions])
    out = {int(i): _stats(err[cells == i]) for i in np.unique(cells)}
    out["all"] = _stats(err)
    out["outside the penumbra"] = _stats(np.where(penumbra, np.nan, err))
    return out


def _penumbra(probe, positions) -> np.ndarray:
    """(positions, k) bool: `penumbra_patches` at each position's sun."""
    from probeopt.capture import penumbra_patches

    return penumbra_patches(probe, np.stack([s for _, _, s in positions]))


def _sun_photos(probe, before, after, positions, envs, photos) -> dict:
    """The same comparison through rendered photos of the seen patches (`capture`)."""
    from probeopt.capture import CaptureSettings
    from probeopt.render import as_lighting

    synthetic, cameras = photos["synthetic"], photos["cameras"]
    depths = photos["depths"]
    c = np.asarray(after.cosine_integrals)
    rows = {name: [] for name in SUN_METHODS}
    picked = []
    for index, (cell, depth, s) in enumerate(positions):
        if depth not in depths or not synthetic_sees(synthetic, cell):
            continue
        env, y, e = envs[index]
        lighting = as_lighting_env(env, as_lighting, after)
        result = photographed(
            synthetic, lighting, cameras, probe, photos.get("settings", CaptureSettings())
        )
        seen = result.seen
        if not seen[cell]:
            continue
        picked.append((cell, depth, s))
        readings = np.where(seen, luminance(np.nan_to_num(result.coefficients)) * c, np.nan)
        y = luminance(lighting.radiance(np.asarray(after.directions)))  # the rendered sky
        ideal = ideal_readings(probe, y[None], s[None], np.array([e]))[0]
        got = {
            "piecewise (today)": np.where(seen, np.nan, 0.0),
            "sun-aware (today)": sun_aware_readings(probe, before, readings, s, seen),
            "sun-aware (after)": sun_aware_readings(probe, after, readings, s, seen),
            "known E (after)": sun_aware_readings(probe, after, readings, s, seen, irradiance=e),
            "after, penumbra filled": sun_aware_readings(
                probe, after, readings, s, seen, fill_leaky=True
            ),
            "after, joint E": sun_aware_readings(probe, after, readings, s, seen, joint=True),
        }
        q = before.calibration_for(seen)
        pw = np.full(probe.k, np.nan)
        pw[seen] = q @ readings[seen] / c[seen]
        got["piecewise (today)"] = pw
        for name, v in got.items():
            err = np.abs(v / ideal - 1.0)
            err[~seen] = np.nan
            rows[name].append(err)
    penumbra = _penumbra(probe, picked)
    return {name: _per_cell(picked, np.array(v), penumbra) for name, v in rows.items()}


def synthetic_sees(synthetic, cell: int) -> bool:
    """Whether the export says a camera of its elevation range sees ``cell``'s patch."""
    hidden = synthetic.probe.export.tables.get("observability", {}).get("unobservable", [])
    return cell not in hidden


def part_c(out: pathlib.Path, quick: bool, key, *, trim: float | None = None) -> tuple[list, dict]:
    """Part C on 14d (the export under ``out``/probes): markdown lines and the JSON blob."""
    from probeopt.capture import CaptureSettings, SyntheticProbe, load_probe, orbit_cameras
    from probeopt.design import preset
    from probeopt.fabricate import export_probe
    from probeopt.lighting import SunPathPrior
    from probeopt.sphere import fibonacci_grid

    folder = out / "probes" / "14d"
    if not (folder / "response.npz").is_file():
        export_probe(preset("14d"), folder, force=True)
    probe = load_probe(folder)
    n_fit, depths, ring = (32, (None, 1.0), 3) if quick else (256, (None, 1.0, 4.0), 6)
    prior = SunPathPrior(*ZURICH, dates=[DATE])
    grid = fibonacci_grid(len(probe.response.weights))
    fit = prior.sample(key, n_fit, grid, split="train")
    cameras = orbit_cameras(ring, elevations_deg=(20.0, 35.0)) + orbit_cameras(
        ring, elevations_deg=(45.0, 70.0), phase_deg=180.0 / ring
    )
    photos = {"synthetic": SyntheticProbe(probe), "cameras": cameras, "depths": depths}
    if trim is not None:
        photos["settings"] = CaptureSettings(trim=trim)
    result = sun_in_cells(probe, (np.asarray(fit.radiance),), photos=photos)
    lines = [
        "## A 1° sun anywhere in a cell (14d)",
        "",
        f"{len(result['positions'])} sun positions (the generators and the grid nodes "
        f"{', '.join(f'{t:g}°' for t in SUN_DEPTHS_DEG)} inside each cell's edges, above "
        f"{SUN_MIN_ELEVATION_DEG:g}° elevation) in clear skies; Q fitted on {n_fit} training "
        "samples of the sun-path prior. Relative error of every cell's reading against the "
        'ideal basis (B L + E b_s)/C, per cell of the sun: max / median. "outside the '
        "penumbra\": every reading but those of the cells whose read disk the sun's shadow "
        "edge crosses (`penumbra_patches`, which capture reads untrimmed).",
        "",
        "On the response:",
        "",
        *sun_table(result["response"]),
        "",
        "The board: the readings of the cells reaching below the horizon "
        f"({', '.join(str(c) for c in result['below_horizon']['cells'])}), every sun position, "
        "on the response: max / p95 / median.",
        "",
        "| method | max | p95 | median |",
        "| --- | ---: | ---: | ---: |",
        *[
            f"| {name} | {100 * v['max']:.1f} % | {100 * v['p95']:.1f} % | {100 * v['p50']:.2f} % |"
            for name, v in result["below_horizon"]["errors"].items()
        ],
        "",
        f"In rendered photos ({len(cameras)} frames, the seen patches"
        f"{'' if trim is None else f', capture trim {trim:g}'}; the sun at depths "
        f"{', '.join('generator' if t is None else f'{t:g}°' for t in depths)}):",
        "",
        *sun_table(result["photos"]),
        "",
    ]
    return lines, result


def as_lighting_env(env, as_lighting, response):
    """A `probeopt.render.Lighting` of one outdoor environment (its sky on an equirect map
    and its sun as a directional light)."""
    import jax.numpy as jnp

    from probeopt.lighting import EnvironmentBatch
    from probeopt.sphere import fibonacci_grid

    grid = fibonacci_grid(len(response.weights))
    batch = EnvironmentBatch(
        jnp.asarray(env.radiance(grid.directions))[None],
        jnp.asarray(env.sun.direction)[None],
        jnp.asarray(env.sun.irradiance)[None],
    )
    return as_lighting(batch, grid=grid, index=0, height=64)


def sun_table(result: dict) -> list:
    """Markdown rows of Part C: per cell, max / median of each method."""
    names = list(result)
    lines = [
        "| cell | " + " | ".join(f"{n}: max / p50" for n in names) + " |",
        "| --- |" + " ---: |" * len(names),
    ]
    for cell in result[names[0]]:
        row = " | ".join(
            f"{100 * result[n][cell]['max']:.1f} % / {100 * result[n][cell]['p50']:.1f} %"
            for n in names
        )
        lines.append(f"| {cell} | {row} |")
    return lines


def error_figure(table: dict, kinds: dict):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 3.2))
    names = list(table)
    x = np.arange(len(names))
    for a, (kind, label) in enumerate(kinds.items()):
        ax = fig.add_subplot(1, len(kinds), a + 1)
        for j, method in enumerate(METHODS):
            values = [100 * table[name][kind][method] for name in names]
            ax.bar(x + (j - 1) * 0.27, values, 0.27, label=method, color=f"C{j}")
        ax.set_xticks(x, names, fontsize=8)
        ax.set_ylabel("held-out shading error (%)")
        ax.set_title(label, fontsize=9)
        if a == 0:
            ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "-o", "--output", type=pathlib.Path, default=pathlib.Path("out/physical-response")
    )
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--part",
        choices=("all", "sun"),
        default="all",
        help="'sun': part C alone (writes sun_in_cells.md and .json)",
    )
    parser.add_argument(
        "--trim",
        type=float,
        default=None,
        help="part C's capture: the trimmed mean's fraction (default the library's)",
    )
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)

    from probeopt._atomic import write_text
    from probeopt.capture import SyntheticProbe, load_probe, orbit_cameras
    from probeopt.design import preset
    from probeopt.fabricate import export_probe
    from probeopt.lighting import EnvironmentBatch
    from probeopt.plot import save_figure
    from probeopt.render import as_lighting
    from probeopt.sphere import fibonacci_grid

    started = time.perf_counter()
    out = args.output
    key = jax.random.key(args.seed)
    if args.part == "sun":
        out.mkdir(parents=True, exist_ok=True)
        lines, result = part_c(out, args.quick, jax.random.fold_in(key, 9), trim=args.trim)
        result["seconds"] = time.perf_counter() - started
        write_text(out / "sun_in_cells.md", "\n".join(lines) + "\n")
        write_text(out / "sun_in_cells.json", json.dumps(result, indent=1) + "\n")
        print("\n".join(lines))
        return 0
    # presets (part A), presets through the capture loop, held-out environments per kind
    # (quick: fixed), loop environments per kind, transport functions, frames per ring
    if args.quick:
        presets, loop_presets, n_env, n_loop, n_transport, ring = ("14d",), ("14d",), 0, 1, 32, 3
    else:
        presets, loop_presets, n_env, n_loop, n_transport, ring = (
            PRESETS,
            PRESETS[:3],
            64,
            2,
            64,
            12,
        )
    out.mkdir(parents=True, exist_ok=True)
    grid = fibonacci_grid(6000)  # the response's grid (`simulate_response`'s n_grid)
    shading = Shading(grid, jax.random.fold_in(key, 1), n_transport)
    kinds = {"sunpath": f"Sun path, Zürich, {DATE}", "indoor": "Indoor rooms"}
    envs = {
        kind: environments(kind, n_env, jax.random.fold_in(key, 2 + j), grid, args.quick)
        for j, kind in enumerate(kinds)
    }

    probes, table = {}, {}
    for name in presets:
        folder = out / "probes" / name
        if not (folder / "response.npz").is_file():
            export_probe(preset(name), folder, force=True)
        probes[name] = probe = load_probe(folder)
        owner = np.argmax(shading.directions @ probe.directions.T, axis=1)
        table[name] = {}
        for kind, (radiance, sun, irradiance) in envs.items():
            y, e = luminance(radiance), luminance(irradiance)
            coefficients = measurements(scene_probe(probe, kind), y, sun, e)
            table[name][kind] = {
                method: float(np.mean(shading.errors(v, owner, probe.k, y, sun, e)))
                for method, v in coefficients.items()
            }

    cameras = orbit_cameras(ring, elevations_deg=(20.0, 35.0)) + orbit_cameras(
        ring, elevations_deg=(45.0, 70.0), phase_deg=180.0 / ring
    )
    loop = {}
    for name in loop_presets:
        synthetic = SyntheticProbe(probes[name])
        loop[name] = {}
        for kind, (radiance, sun, irradiance) in envs.items():
            batch = EnvironmentBatch(
                *(jax.numpy.asarray(a[:n_loop]) for a in (radiance, sun, irradiance))
            )
            for index in range(n_loop):
                lighting = as_lighting(batch, grid=grid, index=index, height=64)
                loop[name][f"{kind} #{index}"] = capture_loop(
                    synthetic, lighting, shading, cameras, scene_probe(probes[name], kind)
                )
    save_figure(error_figure(table, kinds), out / "shading_error.png")

    lines = [
        "| preset | environments | ideal | printed | printed + calibrated |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    for name, rows in table.items():
        for kind, errors in rows.items():
            cells = " | ".join(f"{100 * errors[m]:.2f} %" for m in METHODS)
            lines.append(f"| {name} | {kind} | {cells} |")
    loop_lines = [
        "| preset | environment | patches seen | frames | max coefficient error (seen) "
        "| ideal | printed + calibrated | captured + calibrated |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, rows in loop.items():
        for env, r in rows.items():
            err = r["errors"]
            worst = r["coefficient_error_max"]
            loop_lines.append(
                f"| {name} | {env} | {r['seen']}/{r['k']} | {r['frames_registered']}/"
                f"{r['frames']} | {'—' if worst is None else f'{100 * worst:.2f} %'} | "
                f"{100 * err['ideal']:.2f} % | {100 * err['printed + calibrated']:.2f} % | "
                f"{100 * err['captured + calibrated']:.2f} % |"
            )
    n_held = {kind: len(v[0]) for kind, v in envs.items()}
    report = [
        "# Physical response: ideal basis, printed probe, calibration, capture",
        "",
        "## Held-out shading error per preset",
        "",
        f"Mean ε over held-out environments ({n_held['sunpath']} sun-path, {n_held['indoor']} "
        f"indoor{'; quick: clear skies and random rooms, not the priors' if args.quick else ''}"
        f"), luminance, {n_transport} random occluded cosines, on the response's 6000-direction "
        "grid.",
        "",
        "\n".join(lines),
        "",
        "## Closed capture loop",
        "",
        f"Rendered photos ({len(cameras)} frames, 1024 × 768, two rings at 20–35° and 45–70° "
        "elevation, sRGB 8 bits) → `capture` → L = Q S / C. Unseen patches (facing below the "
        "board) take the printed prediction, so the last column differs from the one before "
        "only by what capture loses on the seen patches.",
        "",
        "\n".join(loop_lines),
        "",
        "Figure: `shading_error.png`.",
        "",
    ]
    sun_lines, sun_result = part_c(out, args.quick, jax.random.fold_in(key, 9), trim=args.trim)
    report += sun_lines
    settings = {
        "quick": args.quick,
        "seed": args.seed,
        "presets": list(presets),
        "loop_presets": list(loop_presets),
        "environments": n_held,
        "loop_environments_per_kind": n_loop,
        "n_transport": n_transport,
        "frames": len(cameras),
        "grid_size": int(grid.size),
        "site": {"latitude": ZURICH[0], "longitude": ZURICH[1], "date": DATE},
        "seconds": time.perf_counter() - started,
    }
    text = "\n".join(report) + "\n"
    write_text(out / "results.md", text)
    blob = {
        "settings": settings,
        "shading_error": table,
        "capture_loop": loop,
        "sun_in_cells": sun_result,
    }
    write_text(out / "results.json", json.dumps(blob, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
