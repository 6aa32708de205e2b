"""Capture: the closed loop from rendered photos of the exported probe to coefficients.

The photos come from `SyntheticProbe`: the exported meshes and board page, the patches shaded
with the simulated response's own integral, the camera transfer and 8-bit quantisation.
Everything expensive (exports, environments, ray casts, renders) is made once per module.
"""

import json
import os

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import QUICK

from probeopt.capture import (
    CaptureError,
    CaptureSettings,
    Placement,
    PlacementError,
    SyntheticProbe,
    calibrate_camera,
    camera_pose,
    capture,
    load_intrinsics,
    orbit_cameras,
    project_centres,
    read_frames,
    save_intrinsics,
    transfer_from,
)
from probeopt.design import preset
from probeopt.fabricate import export_probe
from probeopt.lighting import EnvMap
from probeopt.lighting.outdoor import outdoor_environment
from probeopt.lighting.rooms import random_room
from probeopt.render import Camera, Lighting
from probeopt.sphere import equirect_directions

TOL_CAPTURE = {
    # The acceptance: recovered vs simulated-response coefficients, per patch seen.
    # What remains is sampling an inner disk of the patch (the response averages 8 points of
    # the whole disk), 8-bit quantisation with 0.6 code values of noise, and registration.
    "closed_loop_rel": 0.03,
    # A patch in the sun's penumbra (the sun 1° outside its cell): its reading is mostly the
    # sun's lit share of the read disk, which the photo resolves through the render's 12 × 12
    # lookup grid across the patch and its pixels (2.2 % here), against 10 % when the
    # response's sun term averaged the whole disk.
    "penumbra_rel": 0.04,
    # The acceptance: projected patch centres at 1024-px width.
    "registration_px": 1.0,
    # calibrate_camera from 8 synthetic views: the issue asks ~1 % on fx, fy, cx, cy; the
    # corners are exact to ~0.05 px, so what is left is how well 8 views separate f and c.
    "intrinsics_rel": 0.01,
    # The estimated placement against the rendered one. The photos are geometrically exact
    # (the estimate's model is the render's meshes): what is left is the board registration
    # (~0.1 px) and the correlation peak's sub-pixel fit on ~5-px blobs, ~0.02 mm here.
    # 0.1 mm is a sixth of the 0.64-mm sample disk, where readings start to drop.
    "placement_mm": 0.1,
    "placement_yaw_deg": 0.1,
}


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    root = tmp_path_factory.mktemp("capture")
    out = {}
    for name in ("6d", "14d"):
        # The white-noise Q: capture is under test, not the prior fit (tests/test_response.py).
        export_probe(preset(name), root / name, calibration="white")
        out[name] = SyntheticProbe(root / name)
    return out


@pytest.fixture(scope="module")
def lightings():
    el, az = np.radians(40.0), np.radians(135.0)
    sun = jnp.asarray([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
    outdoor = outdoor_environment(sun)
    # A coarse room (6 patches a side) with one window onto the same sky keeps compiling short.
    room = random_room(
        jax.random.key(1), outdoor=outdoor, n_per_side=6, max_windows=1, max_lamps=1, max_panels=2
    )
    # What `as_lighting` does, with the sampling jitted: one program instead of op-by-op.
    sample = eqx.filter_jit(lambda environment, d: environment.radiance(d))
    directions = equirect_directions(64)
    return {
        kind: Lighting(EnvMap(jnp.maximum(sample(env, directions), 0.0)), env.sun)
        for kind, env in (("outdoor", outdoor), ("indoor", room))
    }


def _orbit():
    # A user walking round the probe twice: a low ring (the side cells) and a high one (the
    # top cells), the high ring's azimuths between the low ones.
    n, low, high = (5, (25.0, 25.0), (55.0, 55.0)) if QUICK else (12, (20.0, 35.0), (45.0, 70.0))
    return orbit_cameras(n, elevations_deg=low) + orbit_cameras(
        n, elevations_deg=high, phase_deg=180.0 / n
    )


@pytest.fixture(scope="module")
def shoot(probes, lightings):
    """shoot(name, kind, gain=1, cameras=None) → (frames, exposure, cameras), memoised."""
    cache = {}
    orbit = _orbit()

    def run(name, kind, *, gain=1.0, cameras=None):
        cameras = orbit if cameras is None else cameras
        key = (name, kind, gain, tuple(id(c) for c in cameras))
        if key not in cache:
            synthetic = probes[name]
            textures = synthetic.patch_textures(lightings[kind])
            exposure = gain * 0.8 / float(textures.max())
            frames = [
                (
                    f"f{j}",
                    synthetic.render(c, textures, exposure=exposure, rng=np.random.default_rng(j)),
                )
                for j, c in enumerate(cameras)
            ]
            cache[key] = frames, exposure, cameras
        return cache[key]

    return run


def _capture(synthetic, frames, exposure, cameras, **options):
    """`capture` with the render's true intrinsics, exposure and albedo."""
    return capture(
        synthetic.probe,
        frames,
        intrinsics=camera_pose(cameras[0])[0],
        exposure=1.0 / exposure,
        albedo=synthetic.albedo,
        **options,
    )


def _registration_errors(probe, result, cameras):
    errors = []
    for record, camera in zip(result.frames, cameras, strict=True):
        if record.pose is None:
            errors.append(np.inf)
            continue
        k, r, t = camera_pose(camera)
        true = project_centres(probe, r, t, k)
        errors.append(float(np.linalg.norm(true - record.centres_px, axis=1).max()))
    return np.array(errors)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["6d", "14d"])
@pytest.mark.parametrize("kind", ["outdoor", "indoor"])
def test_closed_loop(probes, lightings, shoot, name, kind):
    synthetic = probes[name]
    frames, exposure, cameras = shoot(name, kind)
    result = _capture(synthetic, frames, exposure, cameras, calibrated=False)
    predicted = synthetic.predicted(lightings[kind])
    seen = result.seen
    # The cells a camera above the board can look into: 6d's top and four sides; 14d's top
    # ring and those of the middle ring that the orbit passes (6 in quick mode, 8 in full).
    assert seen.sum() >= (5 if name == "6d" else 6 if QUICK else 8), result.messages
    rel = np.abs(result.coefficients[seen] - predicted[seen]) / np.abs(predicted[seen])
    assert rel.max() < TOL_CAPTURE["closed_loop_rel"], rel
    assert np.all(np.isnan(result.coefficients[~seen]))
    # Registration: every frame is registered, and its projected patch centres lie within a
    # pixel of those of the true camera.
    errors = _registration_errors(synthetic.probe, result, cameras)
    assert np.all(errors < TOL_CAPTURE["registration_px"]), errors


def _sun_outside_top_cell(probe):
    """(the top cell, a unit sun direction 1° outside its edge with its nearest neighbour)."""
    d = np.asarray(probe.directions)
    top = int(np.argmax(d[:, 2]))
    near = int(np.argsort(-(d @ d[top]))[1])
    mid = (d[top] + d[near]) / np.linalg.norm(d[top] + d[near])
    s = mid + np.radians(1.0) * (d[near] - d[top]) / np.linalg.norm(d[near] - d[top])
    return top, s / np.linalg.norm(s)


@pytest.mark.slow
def test_a_patch_in_the_suns_penumbra_reads_the_printed_sun_response(probes):
    """A sun 1° outside the top cell's edge: the top patch sees it through its tunnel's
    penumbra, partly lit, and capture told the sun reads it with the untrimmed mean (a
    half-lit disk is not an outlier). Its reading is the printed response's, whose sun term
    averages the disk the photo reads (`READ_FRACTION` · a). Averaged over the whole disk, it
    was 10 % off here; read with the trimmed mean, 16 %."""
    synthetic = probes["14d"]
    top, s = _sun_outside_top_cell(synthetic.probe)
    outdoor = outdoor_environment(jnp.asarray(s))
    sky = eqx.filter_jit(lambda environment, x: environment.radiance(x))
    lighting = Lighting(
        EnvMap(jnp.maximum(sky(outdoor, equirect_directions(64)), 0.0)), outdoor.sun
    )
    predicted = synthetic.predicted(lighting)
    sun = synthetic.probe.response.sun_response(s) * float(np.mean(outdoor.sun.irradiance))
    # the sun's share of the top patch's reading: what the test is about
    assert sun[top] > 0.5 * float(np.mean(predicted[top])) * float(
        synthetic.probe.response.cosine_integrals[top]
    )
    textures = synthetic.patch_textures(lighting)
    exposure = 0.8 / float(textures.max())
    cameras = orbit_cameras(6, elevations_deg=(55.0, 70.0))
    frames = [
        (f"f{j}", synthetic.render(c, textures, exposure=exposure, rng=np.random.default_rng(j)))
        for j, c in enumerate(cameras)
    ]
    result = _capture(synthetic, frames, exposure, cameras, calibrated=False, sun=s)
    assert result.seen[top], result.messages
    assert f"read with the untrimmed mean: {top}" in " ".join(result.messages)
    rel = np.abs(result.coefficients[top] / predicted[top] - 1.0)
    assert rel.max() < TOL_CAPTURE["penumbra_rel"], rel


def test_penumbra_patches_are_those_the_shadow_edge_crosses(probes):
    """`penumbra_patches` against the printed sun's lit share of the read disk: a sun at the
    top cell's generator lights the top patch whole and no other patch partly; 1° outside
    the cell's edge it lights the top patch partly."""
    from probeopt.capture import penumbra_patches

    probe = probes["14d"].probe
    top, edge = _sun_outside_top_cell(probe)
    for s, partly in ((np.asarray(probe.directions)[top], False), (edge, True)):
        direct = probe.response.sun_response(s, part="direct")
        cos = np.maximum(np.asarray(probe.normals) @ s, 0.0)
        share = np.divide(direct, cos, out=np.zeros_like(direct), where=cos > 0)
        found = penumbra_patches(probe, s)
        # the printed response's partly lit patches are found (the slack finds more)
        assert np.all(found[(share > 0.02) & (share < 0.98)])
        assert found[top] == partly
    assert not penumbra_patches(probe, np.array([0.0, 0.6, -0.8])).any()


def test_calibrated_coefficients_match_calibrated_prediction(probes, lightings, shoot):
    synthetic = probes["14d"]
    frames, exposure, cameras = shoot("14d", "indoor")
    result = _capture(synthetic, frames, exposure, cameras)
    assert result.conversion["calibrated"] == "refit on the seen patches"
    # Q refit on the seen rows of M_b and the target, applied to the seen S: it must agree
    # with the same refit applied to the predicted S, and differ from the uncalibrated values.
    from probeopt.fabricate import calibration_matrix

    seen = result.seen
    r = synthetic.probe.response
    q = calibration_matrix(r.on_page[seen], r.target[seen], np.asarray(r.weights))
    np.testing.assert_allclose(q, r.calibration_for(seen), atol=1e-12)
    raw = synthetic.predicted(lightings["indoor"]) * np.asarray(r.cosine_integrals)[:, None]
    expected = (q @ raw[seen]) / np.asarray(r.cosine_integrals)[seen, None]
    rel = np.abs(result.coefficients[seen] - expected) / np.abs(expected)
    assert rel.max() < TOL_CAPTURE["closed_loop_rel"], rel
    assert not np.allclose(result.coefficients[seen], raw[seen], rtol=1e-3)


def test_missing_patches_are_null_with_counts(probes, shoot, tmp_path):
    synthetic = probes["6d"]
    frames, exposure, cameras = shoot("6d", "outdoor")
    result = capture(
        synthetic.probe, frames, intrinsics=camera_pose(cameras[0])[0], exposure=1 / exposure
    )
    files = result.write(tmp_path / "out")
    doc = json.loads(files["coefficients.json"].read_text(encoding="utf-8"))
    assert doc["schema"] == "probeopt.coefficients/1"
    down = int(np.argmin(synthetic.probe.normals[:, 2]))  # the nadir patch is never seen
    cell = doc["cells"][down]
    assert cell["coefficient"] is None and doc["coefficients"][down] is None
    assert cell["seen_frames"] == 0 and cell["missing"] and "never seen" in cell["reason"]
    assert down in doc["missing"]
    assert doc["sh25"] is None and len(doc["sh25_seen_cells"]) == 25
    seen = [c for c in doc["cells"] if not c["missing"]]
    assert seen and all(c["seen_frames"] > 0 and len(c["coefficient"]) == 3 for c in seen)
    assert any(f"patch {down}: missing" in m for m in doc["messages"])
    assert all(f["used"] and f["reprojection_rms_px"] < 1.0 for f in doc["frames"])
    assert (tmp_path / "out" / "overlay.png").is_file()


def test_no_board_is_refused(probes):
    grey = np.full((480, 640, 3), 90, np.uint8)
    with pytest.raises(CaptureError, match="no registration board found in any of the 2"):
        capture(
            probes["6d"].probe,
            [("a", grey), ("b", grey)],
            intrinsics=camera_pose(orbit_cameras(1)[0])[0],
        )


def test_saturated_patches_reported(probes, shoot):
    synthetic = probes["14d"]
    cameras = _orbit()[-3:]
    frames, exposure, _ = shoot("14d", "indoor", gain=40.0, cameras=cameras)
    result = capture(
        synthetic.probe, frames, intrinsics=camera_pose(cameras[0])[0], exposure=1 / exposure
    )
    saturated = [r for r in result.reasons if r and "saturated" in r]
    assert saturated, result.messages
    assert any("lower the exposure" in m for m in result.messages)


def test_wrong_design_is_refused(probes, shoot):
    frames, _, cameras = shoot("6d", "indoor")
    with pytest.raises(CaptureError, match="does not match design '14d'"):
        capture(probes["14d"].probe, frames, intrinsics=camera_pose(cameras[0])[0])


def _write_video(path, frames, fourcc):
    h, w = frames[0][1].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 10, (w, h))
    if not writer.isOpened():
        pytest.skip(f"OpenCV has no {fourcc} writer")
    for _, image in frames:
        writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    writer.release()


def test_video_input(probes, shoot, tmp_path):
    """Frames through a lossless video (FFV1 .avi) come back through `read_frames` in order,
    as RGB, and give exactly the stills' coefficients; through MJPG (lossy) every frame still
    registers and the seen patches stay finite."""
    synthetic = probes["14d"]
    frames, exposure, cameras = shoot("14d", "outdoor")
    path = tmp_path / "walk.avi"
    _write_video(path, frames, "FFV1")
    read = list(read_frames([path]))
    assert [label for label, _ in read] == [f"walk.avi#{j}" for j in range(len(frames))]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(read, frames, strict=True))
    assert [label for label, _ in read_frames([path], every=3)] == [
        f"walk.avi#{j}" for j in range(0, len(frames), 3)
    ]
    video = _capture(synthetic, read, exposure, cameras, calibrated=False)
    still = _capture(synthetic, frames, exposure, cameras, calibrated=False)
    np.testing.assert_array_equal(video.coefficients, still.coefficients)
    assert video.seen.sum() >= 6
    # MJPG's 8×8 blocks ring around a 4-px white dot on black: its mean moves by percents,
    # so this only asserts that the lossy path registers and measures.
    _write_video(tmp_path / "walk-mjpg.avi", frames, "MJPG")
    lossy = _capture(
        synthetic, read_frames([tmp_path / "walk-mjpg.avi"]), exposure, cameras, calibrated=False
    )
    assert all(r.pose is not None for r in lossy.frames)
    assert lossy.seen.sum() >= 3 and np.all(np.isfinite(lossy.coefficients[lossy.seen]))
    with pytest.raises(CaptureError, match="does not exist"):
        list(read_frames([tmp_path / "none.avi"]))


def test_calibrate_camera_recovers_intrinsics(probes, lightings):
    synthetic = probes["14d"]
    textures = synthetic.patch_textures(lightings["outdoor"])
    rng = np.random.default_rng(3)
    cameras = []
    # Views tilted 20–70° from the board's normal, from several sides and distances, the
    # optical axis through various board points and the camera rolled about it (as one would
    # wave a phone over the page): without roll every view tilts about the image's x axis
    # and c_y trades off against the tilt.
    for az, el, dist, roll in [
        (0, 30, 260, 0),
        (70, 45, 300, 90),
        (150, 60, 280, -45),
        (220, 35, 320, 30),
        (300, 70, 300, -90),
        (110, 25, 340, 60),
        (260, 50, 270, -30),
        (30, 55, 330, 120),
    ]:
        a, e, r = np.radians(az), np.radians(el), np.radians(roll)
        position = dist * np.array([np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)])
        look = np.array([rng.uniform(-40, 40), rng.uniform(-50, 50), -50.0])
        forward = (look - position) / np.linalg.norm(look - position)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        up = np.cos(r) * np.cross(right / np.linalg.norm(right), forward) + np.sin(r) * right
        cameras.append(Camera(position, look, up=up, fov_deg=50.0, width=1024, height=768))
    exposure = 0.8 / float(textures.max())
    images = [
        synthetic.render(c, textures, exposure=exposure, rng=np.random.default_rng(j))
        for j, c in enumerate(cameras)
    ]
    found = calibrate_camera(images, synthetic.probe.marker)
    true = camera_pose(cameras[0])[0].matrix
    got = found.matrix
    for index in ((0, 0), (1, 1), (0, 2), (1, 2)):
        assert abs(got[index] / true[index] - 1.0) < TOL_CAPTURE["intrinsics_rel"], (got, true)
    assert (found.width, found.height) == (1024, 768) and found.rms_px < 0.5
    with pytest.raises(CaptureError, match="at least 3 views"):
        calibrate_camera(images[:2], synthetic.probe.marker)


def test_transfer_round_trip_and_curve(tmp_path):
    codes = np.arange(256.0)
    for spec in ("srgb", 2.2, "2.2"):
        t = transfer_from(spec)
        np.testing.assert_allclose(t.encode(t.linear(codes)), codes, atol=1e-9)
    curve = tmp_path / "curve.txt"
    np.savetxt(curve, (codes / 255.0) ** 2.0)
    t = transfer_from(str(curve))
    np.testing.assert_allclose(t.linear(codes), (codes / 255.0) ** 2.0, atol=1e-12)
    with pytest.raises(CaptureError, match="gamma must be"):
        transfer_from(9.0)
    with pytest.raises(CaptureError, match="camera transfer must be"):
        transfer_from("linear-ish")


def test_intrinsics_round_trip(tmp_path):
    k = camera_pose(orbit_cameras(1)[0])[0]
    save_intrinsics(k, tmp_path / "k.json")
    back = load_intrinsics(tmp_path / "k.json")
    np.testing.assert_allclose(back.matrix, k.matrix)
    with pytest.raises(CaptureError, match="does not exist"):
        load_intrinsics(tmp_path / "none.json")


def test_cli_end_to_end(probes, shoot, tmp_path, capsys):
    from probeopt._cli import main

    synthetic = probes["14d"]
    frames, exposure, cameras = shoot("14d", "indoor")
    paths = []
    for label, image in frames[:4]:
        paths.append(str(tmp_path / f"{label}.png"))
        cv2.imwrite(paths[-1], cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    save_intrinsics(camera_pose(cameras[0])[0], tmp_path / "k.json")
    folder = str(synthetic.probe.folder)
    args = ["capture", folder, *paths, "--intrinsics", str(tmp_path / "k.json")]
    # The paper's reconstruction: unseen cells stay unknown (the default would train the
    # indoor prior's estimate for them, a minute; the sun-path test below does).
    code = main(
        [*args, "--gamma", "srgb", "--exposure", str(1 / exposure), "-o", str(tmp_path / "o"),
         "--reconstruction", "piecewise"]
    )  # fmt: skip
    assert code == 0
    doc = json.loads((tmp_path / "o" / "coefficients.json").read_text(encoding="utf-8"))
    assert sum(c is not None for c in doc["coefficients"]) >= 2
    capsys.readouterr()
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((100, 100, 3), 80, np.uint8))
    assert (
        main(
            [
                "capture",
                folder,
                str(blank),
                "--intrinsics",
                str(tmp_path / "k.json"),
                "-o",
                str(tmp_path / "p"),
                "--quiet",  # the stage lines before the failure aside
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "no registration board" in err and len(err.strip().splitlines()) == 1
    intrinsics = ["--intrinsics", str(tmp_path / "k.json")]  # else: too few photos, first
    assert main(["capture", str(tmp_path), str(blank), *intrinsics, "-o", str(tmp_path / "q")]) == 2
    assert "has no tables.json" in capsys.readouterr().err
    # One photo and no --intrinsics: say what to give, not what self-calibration needs, before
    # reading the photo (no stage line).
    assert main(["capture", folder, paths[0], "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert (
        "--intrinsics" in err and "at least 3 photos" in err and len(err.strip().splitlines()) == 1
    )
    assert not (tmp_path / "r").exists()


def _save_with_exif(path, image, stamp, offset=None):
    from PIL import Image

    exif = Image.Exif()
    # A base-IFD tag (Make) as cameras write: Pillow's PNG writer drops an Exif IFD alone.
    exif[271] = "probeopt"
    ifd = exif.get_ifd(0x8769)
    ifd[36867] = stamp  # DateTimeOriginal
    if offset is not None:
        ifd[36881] = offset  # OffsetTimeOriginal
    Image.fromarray(image).save(path, exif=exif)


@pytest.mark.slow
def test_cli_readings_and_lighting_with_exif_time(probes, shoot, tmp_path, capsys):
    """capture writes readings.json and lighting.json + its sky map; with --lat/--lon and no
    --time the instant is the photos' EXIF DateTimeOriginal − OffsetTimeOriginal."""
    from probeopt._cli import main
    from probeopt.capture import load_readings
    from probeopt.lighting import load_envmap

    synthetic = probes["14d"]
    frames, exposure, cameras = shoot("14d", "indoor")
    paths = []
    for j, (label, image) in enumerate(frames[:4]):
        paths.append(str(tmp_path / f"{label}.png"))
        _save_with_exif(paths[-1], image, f"2026:06:21 10:0{j}:00", "+02:00")
    save_intrinsics(camera_pose(cameras[0])[0], tmp_path / "k.json")
    folder = str(synthetic.probe.folder)
    args = ["capture", folder, *paths, "--intrinsics", str(tmp_path / "k.json"), "--exposure"]
    site = ["--lat", "47.37", "--lon", "8.54", "--heading", "15"]
    code = main([*args, str(1 / exposure), *site, "-o", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 0, err
    # Patches facing below the cameras were never seen: the default fills them from the
    # site and day's prior estimate (issue 15), flagged as estimated, and saves the estimate.
    assert "reconstruction: sun+prior" in out and "readings.json" in out
    assert "understood: --reconstruction sun+prior" in err and "EXIF time of 4 photo(s)" in err
    o = tmp_path / "o"
    names = {p.name for p in o.iterdir()}
    assert {"readings.json", "lighting.json", "lighting.sky.exr"} <= names
    assert "lighting.estimator.json" in names
    lighting = json.loads((o / "lighting.json").read_text(encoding="utf-8"))
    unseen = [i for i, c in enumerate(load_readings(o / "readings.json", k=14).seen) if not c]
    assert unseen
    estimated = {c["cell"] for c in lighting["cells"] if c["estimated"]}
    assert set(unseen) <= estimated
    # The median of 10:00..10:03 +02:00 is the third photo's, 08:02 UTC.
    assert lighting["sun"]["source"]["time"] == "2026-06-21T08:02:00Z"
    assert lighting["sun"]["source"]["heading_deg"] == 15.0
    assert load_envmap(o / "lighting.sky.exr").radiance.shape == (128, 256, 3)
    # readings.json holds S = exposure · value: converted as capture converts, it gives the
    # coefficients capture reported (the calibration refitted on the same seen patches).
    doc = json.loads((o / "coefficients.json").read_text(encoding="utf-8"))
    readings = load_readings(o / "readings.json", k=14)
    probe = synthetic.probe
    c = readings.coefficients(probe.cosine_integrals, response=probe.response)
    expected = np.array([np.full(3, np.nan) if r is None else r for r in doc["coefficients"]])
    np.testing.assert_allclose(c, expected, rtol=1e-9)
    # A photo with a local time and no offset: its UTC instant is unknown.
    _save_with_exif(paths[0], frames[0][1], "2026:06:21 10:00:00")
    code = main([*args, str(1 / exposure), *site, "-o", str(tmp_path / "n")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "no OffsetTimeOriginal" in err and "--time" in err
    assert not (tmp_path / "n").exists()


def test_probe_folder_read_once(probes, monkeypatch):
    """load_probe reads the export once, through `ProbeExport.load`: response.npz one time."""
    import subprocess
    import sys

    from probeopt.capture import load_probe
    from probeopt.fabricate import ProbeExport

    folder = probes["6d"].probe.folder
    opened = []
    original = np.load

    def spy(file, *args, **kwargs):
        opened.append(os.path.basename(str(file)))
        return original(file, *args, **kwargs)

    monkeypatch.setattr(np, "load", spy)
    probe = load_probe(folder)
    assert opened.count("response.npz") == 1, opened
    assert probe.response.ideal.shape == probe.response.matrix.shape
    # capture takes the export in memory too, with the same content.
    in_memory = load_probe(ProbeExport.load(folder))
    assert in_memory.folder is None and in_memory.export.response is not None
    assert np.array_equal(in_memory.patch_centres, probe.patch_centres)
    assert np.array_equal(in_memory.projection, probe.projection)
    # Reading the export (what capture needs of the folder) does not import the renderer.
    code = (
        "import sys; from probeopt.fabricate import ProbeExport; "
        f"e = ProbeExport.load({str(folder)!r}); assert e.response is not None; "
        "assert 'probeopt.render' not in sys.modules, 'render imported'"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


@pytest.fixture(scope="module")
def placed(probes, lightings):
    """placed(offset_mm, yaw_deg) → (frames, exposure, cameras) of 14d standing off its
    footprint, outdoors, from two rings of three 800 × 600 cameras (memoised)."""
    cache = {}
    size = {"width": 800, "height": 600}
    cameras = orbit_cameras(3, elevations_deg=(25.0, 25.0), **size) + orbit_cameras(
        3, elevations_deg=(55.0, 55.0), phase_deg=60.0, **size
    )
    synthetic = probes["14d"]
    textures = synthetic.patch_textures(lightings["outdoor"])
    exposure = 0.8 / float(textures.max())

    def run(offset_mm, yaw_deg):
        key = (offset_mm, yaw_deg)
        if key not in cache:
            placement = Placement(offset_mm, yaw_deg)
            cache[key] = [
                (
                    f"p{j}",
                    synthetic.render(
                        c, textures, exposure=exposure, rng=np.random.default_rng(j),
                        placement=placement, supersample=2,
                    ),
                )
                for j, c in enumerate(cameras)
            ]  # fmt: skip
        return cache[key], exposure, cameras

    return run


def test_placement_estimated(probes, placed, tmp_path):
    """A probe put down 2 mm and 3° off its footprint: capture finds where it stands, per
    frame and jointly, and records it in coefficients.json."""
    synthetic = probes["14d"]
    true = Placement((1.41, -1.41), 3.0)
    frames, exposure, cameras = placed(true.offset_mm, true.yaw_deg)
    result = _capture(synthetic, frames, exposure, cameras, calibrated=False)
    got = result.placement
    assert got.estimated
    error = np.abs(got.placement.vector() - true.vector())
    assert np.all(error[:2] < TOL_CAPTURE["placement_mm"]), got.placement
    assert error[2] < TOL_CAPTURE["placement_yaw_deg"], got.placement
    for one in got.per_frame:
        assert np.all(np.abs(one.vector() - true.vector())[:2] < TOL_CAPTURE["placement_mm"])
    doc = json.loads(result.write(tmp_path / "out")["coefficients.json"].read_text("utf-8"))
    field = doc["placement"]
    assert field["estimated"] is True
    np.testing.assert_allclose(field["offset_mm"], got.placement.offset_mm, atol=1e-12)
    assert field["yaw_deg"] == pytest.approx(got.placement.yaw_deg)
    assert field["distance_mm"] == pytest.approx(got.placement.distance_mm)
    assert field["limits"] == {"max_offset_mm": 3.0, "max_yaw_deg": 5.0}
    assert field["spread_mm"] is not None and field["spread_mm"] < TOL_CAPTURE["placement_mm"]
    assert len(field["frames"]) == len(frames)
    assert all(f["patches_matched"] >= 1 and f["yaw_from"] for f in field["frames"])


@pytest.mark.slow
def test_misplaced_patches_read_at_the_estimate(probes, lightings, placed):
    """The same photos' patches, read at the estimate, agree with the simulated response
    within the closed loop's tolerance, as a correctly placed probe's do; read at the
    printed footprint (what capture did before), they are lost or read far off."""
    synthetic = probes["14d"]
    frames, exposure, cameras = placed((1.41, -1.41), 3.0)
    result = _capture(synthetic, frames, exposure, cameras, calibrated=False)
    predicted = synthetic.predicted(lightings["outdoor"])
    seen = result.seen
    assert seen.sum() >= 4, result.messages
    rel = np.abs(result.coefficients[seen] - predicted[seen]) / np.abs(predicted[seen])
    assert rel.max() < TOL_CAPTURE["closed_loop_rel"], rel
    # The wrong-design check, which may refuse them, is off.
    before = _capture(
        synthetic, frames, exposure, cameras, calibrated=False, placement=Placement(),
        settings=CaptureSettings(wrong_design_fraction=0.0),
    )  # fmt: skip
    assert not before.placement.estimated
    both = before.seen & seen
    worst = np.abs(before.coefficients[both] - predicted[both]) / np.abs(predicted[both])
    assert before.seen.sum() < seen.sum() or worst.max() > 0.1


def test_placement_on_footprint_estimates_zero(probes, placed):
    synthetic = probes["14d"]
    frames, exposure, cameras = placed((0.0, 0.0), 0.0)
    result = _capture(synthetic, frames, exposure, cameras, calibrated=False)
    p = result.placement.placement
    assert p.distance_mm < TOL_CAPTURE["placement_mm"], p
    assert abs(p.yaw_deg) < TOL_CAPTURE["placement_yaw_deg"], p


def test_placement_beyond_range_is_refused(probes, placed, tmp_path, capsys):
    from probeopt._cli import main

    synthetic = probes["14d"]
    frames, exposure, cameras = placed((3.5, 0.0), 0.0)
    with pytest.raises(PlacementError, match=r"stands 3\.5 mm \(x \+3\.5, y [+-]0\.0 mm") as e:
        _capture(synthetic, frames, exposure, cameras)
    assert abs(e.value.placement.placement.offset_mm[0] - 3.5) < TOL_CAPTURE["placement_mm"]
    # The CLI: exit 2, one error line naming the offset (after the stage line), no output.
    paths = []
    for label, image in frames[:4]:
        paths.append(str(tmp_path / f"{label}.png"))
        cv2.imwrite(paths[-1], cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    save_intrinsics(camera_pose(cameras[0])[0], tmp_path / "k.json")
    out = tmp_path / "o"
    args = [
        "capture",
        str(synthetic.probe.folder),
        *paths,
        "--intrinsics",
        str(tmp_path / "k.json"),
    ]
    capsys.readouterr()
    assert main([*args, "-o", str(out), "--reconstruction", "piecewise"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[:-1] == ["probeopt: reading 4 photo(s)"], err
    assert err[-1].startswith("probeopt: capture: the probe stands 3.5 mm"), err
    assert not out.exists()


def test_placement_transform():
    """P turns about the foot and moves it by the offset; a positive yaw turns the probe's
    North (board −y) towards East (board +x), clockwise seen from above."""
    foot = np.array([90.0, 120.0])
    p = Placement((1.0, -2.0), 90.0).transform(foot)
    np.testing.assert_allclose(p @ [*foot, 0.0, 1.0], [91.0, 118.0, 0.0, 1.0], atol=1e-12)
    yaw = Placement((0.0, 0.0), 90.0).transform(foot)
    north = yaw[:3, :3] @ [0.0, -1.0, 0.0]
    np.testing.assert_allclose(north, [1.0, 0.0, 0.0], atol=1e-12)
    back = Placement.from_vector(Placement((0.3, 0.4), -2.0).vector())
    assert back == Placement((0.3, 0.4), -2.0) and back.distance_mm == pytest.approx(0.5)
