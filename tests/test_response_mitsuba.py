"""The simulated printed-probe response against an independent renderer, Mitsuba 3.

probeopt's `simulate_response` predicts, for patch i of the printed probe in an environment L,
the cosine-weighted irradiance E_i = ∫ L(ω)(n_i·ω)⁺ vis_i(ω) dω (vis_i averaged over the patch
disk) as Σ_j M_ij L(ω_j), so that S_i = ρ/π · E_i. Mitsuba's `irradiancemeter` on a disk of the
patch's radius, sitting on the patch and facing n_i, measures the same E_i by path tracing the
real shell meshes (black, so only direct light counts). Mitsuba is in the `test` extra, so
these checks run wherever the suite does (about 10 s on 2 cores), never skipped.
"""

import mitsuba as mi
import numpy as np
import pytest

from probeopt.design import preset
from probeopt.fabricate import build_probe, simulate_response
from probeopt.lighting.images import engine_to_enu, from_probeopt

TOL_MITSUBA = {
    # Unshielded meters at 262144 spp: the estimator π L(ω) (ω cosine-distributed) has a
    # relative spread ~0.1/√N ≈ 2e-4; the 256 × 512 bitmap and the bilinear remap to Mitsuba's
    # layout add ~1e-3 (measured 0.03–0.09 %). 0.5 % leaves room; mirroring the environment
    # moves E by ≥ 4 % on every axis (checked below), so orientation errors cannot pass.
    "orientation_rtol": 5e-3,
    # Patches at 262144 spp: a ray reaches the sky with probability f ≈ 0.55 of the cosine
    # measure, so the relative spread is √((1 − f)/f)/√N ≈ 0.18 % (measured std 0.18 % over
    # 18 patch × seed draws, max |Δ| 0.31 %); the response grid (6000 directions, 8 patch
    # points) adds ≲ 0.1 % (a 24000 × 32 grid moves M·L by ≤ 0.06 %). 1 % is > 4σ, yet a
    # quarter of the 4–5 % leakage that separates M from the cell-only ideal B.
    "patch_rtol": 1e-2,
}

# L(ω) = 1 + b·ω: smooth, positive (min 1 − |b| ≈ 0.38) and asymmetric along all three axes,
# with the closed form ∫ L (n·ω)⁺ dω = π + (2π/3) b·n for an unshielded meter.
_B = np.array([0.5, 0.2, 0.3])
_HEIGHT = 256
_SPP = 262144


def _radiance(directions):
    return 1.0 + directions @ _B


def _environment():
    """The envmap emitter of L: an equirect in probeopt's layout, remapped to Mitsuba's, with
    `to_world` = the Mitsuba-to-ENU rotation so that the scene itself is in ENU (mm)."""
    h, w = _HEIGHT, 2 * _HEIGHT
    r, c = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    el = 0.5 * np.pi - np.pi * (r + 0.5) / h
    az = 2.0 * np.pi * (c + 0.5) / w - np.pi
    d = np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=-1)
    image = np.repeat(_radiance(d)[..., None], 3, axis=-1).astype(np.float32)
    bitmap = mi.Bitmap(np.ascontiguousarray(from_probeopt(image, "mitsuba")))
    to_world = np.eye(4)
    to_world[:3, :3] = engine_to_enu("mitsuba")
    return {"type": "envmap", "bitmap": bitmap, "to_world": mi.ScalarTransform4f(to_world.tolist())}


def _meter(centre, normal, radius, seed):
    """A disk of ``radius`` at ``centre`` facing ``normal`` carrying an irradiancemeter. The
    sensor is loaded on its own: Mitsuba's parser would share one instance between identical
    sensor dictionaries, and a sensor can be attached to one shape only. Each meter gets its own
    ``seed`` so that the Monte Carlo errors of the patches are independent, not one shared
    offset."""
    up = [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0]
    frame = mi.ScalarTransform4f().look_at(
        origin=centre.tolist(), target=(centre + normal).tolist(), up=up
    )
    sensor = mi.load_dict(
        {
            "type": "irradiancemeter",
            "sampler": {"type": "independent", "sample_count": _SPP, "seed": seed},
            "film": {
                "type": "hdrfilm",
                "width": 1,
                "height": 1,
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
            },
        }
    )
    return {
        "type": "disk",
        "to_world": frame @ mi.ScalarTransform4f().scale([radius, radius, 1.0]),
        "sensor": sensor,
    }


def _render(scene_dict, count):
    """E of each of the ``count`` sensors (the three channels are equal: a grey environment)."""
    scene = mi.load_dict(scene_dict)
    out = []
    for i in range(count):
        rgb = np.asarray(mi.render(scene, sensor=i), dtype=np.float64).ravel()
        np.testing.assert_allclose(rgb, rgb[0], rtol=1e-6)
        out.append(rgb[0])
    return np.array(out)


def _scene():
    # max_depth 1: only emitters seen directly along the meter's rays (the shell is black).
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 1}, "env": _environment()}


@pytest.fixture(scope="module")
def variant():
    mi.set_variant("scalar_rgb")


@pytest.fixture(scope="module")
def probe_6d():
    probe = build_probe(preset("6d"))
    response = simulate_response(
        probe.cells, probe.solids, probe.meshes, probe.parameters, probe.margin_bound_deg
    )
    return probe, response


def test_mitsuba_environment_orientation(variant):
    """Unshielded meters facing ±E, ±N, ±U read π + (2π/3) b·n: the envmap is in ENU."""
    normals = np.vstack([np.eye(3), -np.eye(3)])
    scene = _scene()
    for i, n in enumerate(normals):
        scene[f"meter{i}"] = _meter(10.0 * n, n, 1.0, i)
    measured = _render(scene, len(normals))
    expected = np.pi + 2.0 * np.pi / 3.0 * normals @ _B
    np.testing.assert_allclose(measured, expected, rtol=TOL_MITSUBA["orientation_rtol"])
    # the check can fail: the mirrored environment is ≥ 4 % off on every axis
    mirrored = np.pi - 2.0 * np.pi / 3.0 * normals @ _B
    assert np.all(np.abs(measured / mirrored - 1.0) > 0.04)


def test_printed_probe_response_matches_mitsuba(variant, probe_6d, tmp_path):
    """E_i (Mitsuba, path traced through the shell meshes) = Σ_j M_ij L(ω_j) (probeopt)."""
    probe, response = probe_6d
    scene = _scene()
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
    for name in ("shell_top", "shell_bottom", "kernel"):
        path = tmp_path / f"{name}.ply"
        probe.meshes[name].export(path)
        scene[name] = {"type": "ply", "filename": str(path), "bsdf": black}
    normals = probe.cells.normals
    a = probe.parameters.patch_radius_mm
    for i, n in enumerate(normals):
        # lifted 2 µm off the kernel face so the meter's rays do not start inside it
        scene[f"meter{i}"] = _meter(probe.solids.patch_centres[i] + 2e-3 * n, n, a, i)
    measured = _render(scene, len(normals))

    radiance = _radiance(response.directions)
    predicted = response.matrix @ radiance
    ideal = response.ideal @ radiance
    cosine = np.maximum(response.directions @ normals.T, 0.0).T
    unshielded = (response.weights * cosine) @ radiance

    np.testing.assert_allclose(measured, predicted, rtol=TOL_MITSUBA["patch_rtol"])
    # The leakage Mitsuba sees (the excess over the cell-only ideal) is probeopt's, and small.
    leak_measured = measured / ideal - 1.0
    leak_predicted = predicted / ideal - 1.0
    np.testing.assert_allclose(leak_measured, leak_predicted, atol=TOL_MITSUBA["patch_rtol"])
    assert np.all((leak_measured > 0.02) & (leak_measured < 0.1))
    # The shell does its job: far below the whole-hemisphere value, so the test can fail.
    assert np.all(measured < 0.75 * unshielded)
