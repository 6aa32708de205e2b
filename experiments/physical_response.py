"""Physical response: how much the printed probe, its calibration and the capture chain add to
the held-out shading error of the ideal basis.

Part A (per preset): on the response's own 6000-direction Fibonacci grid (ω_j, w_j), every
environment (sky L_j, sun s with irradiance E; luminance Y = 0.2126 R + 0.7152 G + 0.0722 B) is
measured three ways,

- ideal: S_i = Σ_j B_ij L_j + E (n_i·s)⁺ [s ∈ P_i], B the response file's ideal matrix
  (w_j (n_i·ω_j)⁺ on P_i);
- printed: S_i = Σ_j M_ij L_j + E M_ij*/w_j* (`probeopt.fabricate.simulate_response`'s M, the
  sun at its nearest node j*), the patch seeing through its tunnel;
- printed + calibrated: Q S (Q = `calibration_matrix`, least squares of M onto B),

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

Writes ``results.md``, ``results.json`` and ``shading_error.png``.

    python experiments/physical_response.py -o out/physical-response [--quick]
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
    m, q, c = np.asarray(r.matrix), np.asarray(r.calibration), np.asarray(r.cosine_integrals)
    w = np.asarray(r.weights)
    b_ideal = np.asarray(r.ideal)
    owner_sun = np.argmax(sun @ probe.directions.T, axis=1)
    cos_sun = np.maximum(np.einsum("bx,bx->b", probe.normals[owner_sun], sun), 0.0)
    s_ideal = y @ b_ideal.T
    s_ideal[np.arange(len(y)), owner_sun] += e * cos_sun
    node = np.argmax(sun @ np.asarray(r.directions).T, axis=1)
    s_print = y @ m.T + e[:, None] * (m[:, node] / w[node]).T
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


def capture_loop(synthetic, lighting, shading, cameras) -> dict:
    """End-to-end shading error through rendered photos, with the printed and ideal errors
    of the same lighting, and the captured coefficients' error on the seen patches."""
    from probeopt.capture import camera_pose, capture

    probe = synthetic.probe
    directions = shading.directions
    y = luminance(lighting.radiance(directions))[None]
    sun = np.asarray(lighting.sun.direction, dtype=np.float64)[None]
    e = np.atleast_1d(luminance(np.asarray(lighting.sun.irradiance)))
    textures = synthetic.patch_textures(lighting)
    exposure = 0.8 / float(textures.max())
    frames = [
        (f"f{j}", synthetic.render(c, textures, exposure=exposure, rng=np.random.default_rng(j)))
        for j, c in enumerate(cameras)
    ]
    result = capture(
        probe,
        frames,
        intrinsics=camera_pose(cameras[0])[0],
        exposure=1.0 / exposure,
        albedo=synthetic.albedo,
        calibrated=False,
    )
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
        "frames": len(frames),
        "frames_registered": sum(f.pose is not None for f in result.frames),
        "coefficient_error_max": float(rel.max()) if seen.any() else None,
    }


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
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    key = jax.random.key(args.seed)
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
            coefficients = measurements(probe, y, sun, e)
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
                loop[name][f"{kind} #{index}"] = capture_loop(synthetic, lighting, shading, cameras)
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
    ]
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
    blob = {"settings": settings, "shading_error": table, "capture_loop": loop}
    write_text(out / "results.json", json.dumps(blob, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
