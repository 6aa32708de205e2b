"""The viewer's folder: a static page that lights a mesh with a probe in the browser.

The folder holds the page (index.html, viewer.js, viewer.css), the vendored three.js (three/),
and the probe's data as the other commands export it, read by the page as they are:

- ``probe/tables.json`` and ``probe/prt_shading.glsl``: the export folder's own files (or the
  design's tables, `probeopt.prt.write_tables`);
- ``transport.glb``: the mesh with its per-vertex transport (`probeopt.prt.save_transport_gltf`,
  y-up);
- ``lighting.json`` (+ its sky map): the `probeopt.lighting/1` lighting;
- ``reference_prt.png``: the reference renderer's image of the same per-vertex PRT
  (`probeopt.render.render_vertex_prt`), and ``ground_truth.png``: its Monte Carlo ground
  truth when the true environment is known, both tone-mapped with the page's exposure;
- ``viewer.json`` (`VIEWER_SCHEMA`): the camera, albedo, exposure, file names and the sun path.
"""

import dataclasses
import json
import os
import shutil
from pathlib import Path

import jax
import numpy as np
from jaxtyping import PRNGKeyArray

from .._atomic import atomic_folder, check_output_folder
from .._progress import progress_bar
from ..design import ProbeDesign
from ..lighting.images import write_png
from ..model import CellBasis
from ..prt import (
    attribute_names,
    basis_tables,
    enu_to_gl,
    packed_transport,
    precompute_transport,
    save_transport_gltf,
    write_tables,
)
from ..render import (
    Camera,
    Lighting,
    Scene,
    exposure_scale,
    make_view,
    render_ground_truth,
    render_vertex_prt,
    tonemap,
)
from ._assets import PAGE_FILES, THREE_FILES, static_folder, three_folder
from ._lighting import lighting_coefficients, lighting_sun

VIEWER_SCHEMA = "probeopt.viewer/1"
#: Visibility rays per vertex for the page's transport (`precompute_transport`).
VIEWER_RAYS = 256
#: Most sun positions the time slider steps through (the path is subsampled evenly).
SUN_PATH_STEPS = 97


@dataclasses.dataclass(frozen=True)
class ViewerResult:
    """What `write_viewer` wrote: the `folder`, its `files`, the `exposure` k of the page and
    the reference images, and the `camera`."""

    folder: Path
    files: tuple[str, ...]
    exposure: float
    camera: Camera


def _gl(v) -> list:
    return [float(x) for x in enu_to_gl(0.0) @ np.asarray(v, dtype=np.float64)]


def sun_path_steps(design: ProbeDesign, *, steps: int = SUN_PATH_STEPS) -> list[dict] | None:
    """The sun path of a sun-path design's prior, for the page's time slider: up to `steps`
    daylight instants evenly spread over the path, each {"time" (UTC ISO), "direction" (ENU
    unit, towards the sun), "elevation_deg", "azimuth_deg"}; None for other designs."""
    prior = design.prior
    if prior is None or prior.get("kind") != "sunpath":
        return None
    from ..lighting.priors import prior_from_json

    path = prior_from_json(prior)
    day = np.flatnonzero(np.asarray(path.weights) > 0)
    if len(day) == 0:
        return None
    pick = day[np.unique(np.round(np.linspace(0, len(day) - 1, min(steps, len(day)))).astype(int))]
    times = np.asarray(path.times_ns)[pick].astype("datetime64[ns]")
    d = np.asarray(path.directions)[pick]
    return [
        {
            "time": str(np.datetime_as_string(t, unit="m")) + "Z",
            "direction": [float(x) for x in v],
            "elevation_deg": float(np.asarray(path.elevation_deg)[i]),
            "azimuth_deg": float(np.asarray(path.azimuth_deg)[i]),
        }
        for t, v, i in zip(times, d, pick, strict=True)
    ]


def _uniform_albedo(scene: Scene) -> float:
    albedo = np.asarray(scene.face_albedo, dtype=np.float64)
    if np.ptp(albedo) > 0:
        raise ValueError(
            "the viewer shades one albedo (the glTF carries no material): the scene's faces "
            f"have albedos {albedo.min():g}..{albedo.max():g}"
        )
    return float(albedo[0])


def _copy_page(staging: Path) -> list[str]:
    files = []
    for name in PAGE_FILES:
        shutil.copyfile(static_folder() / name, staging / name)
        files.append(name)
    for name in (*THREE_FILES, "VENDOR.json"):
        target = staging / "three" / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(three_folder() / name, target)
        files.append(f"three/{name}")
    return files


def _probe_files(staging: Path, design: ProbeDesign, export: Path | None) -> list[str]:
    probe = staging / "probe"
    probe.mkdir()
    if export is None:
        write_tables(basis_tables(design), probe)
    else:
        for name in ("tables.json", "prt_shading.glsl"):
            if not (export / name).is_file():
                raise ValueError(f"the export folder {str(export)!r} has no {name}")
            shutil.copyfile(export / name, probe / name)
    return [f"probe/{name}" for name in ("tables.json", "prt_shading.glsl")]


def write_viewer(
    out_dir: "str | os.PathLike[str]",
    design: ProbeDesign,
    scene: Scene,
    write_lighting,
    *,
    export: "str | os.PathLike[str] | None" = None,
    camera: Camera | None = None,
    truth: Lighting | None = None,
    spp: int = 16,
    rays: int = VIEWER_RAYS,
    key: PRNGKeyArray,
    force: bool = False,
    progress=None,
) -> ViewerResult:
    """Write the viewer's folder (module docstring) for `design` on `scene`, atomically.

    - `write_lighting`: a function of the staging folder that writes ``lighting.json`` (and
      its sky map) there and returns the document (`probeopt.capture.save_lighting`, or a
      copy of a capture's file);
    - `export`: the probe's export folder, whose tables.json and prt_shading.glsl the page
      reads as they are (None: the design's tables are computed);
    - `camera`: the view (default the scene's own, `probeopt.render.Scene`), recorded in ENU
      and in the page's y-up frame; the page's canvases take its size;
    - `truth`: the true lighting, for the Monte Carlo ground truth (`spp` samples per pixel);
    - `rays`: visibility rays per vertex of the transport (the sky's shadows).

    The exposure k (`probeopt.render` images' Reinhard key of the reference PRT image over the
    scene's pixels) is the page's too, so the page and the PNGs tone-map alike:
    sRGB(ACES(k L)).

    **Raises:** `ValueError` for a scene of several albedos, a design of k > 56 (more
    transport attributes than GL guarantees), or an export folder without its tables;
    `FileExistsError` for a non-empty `out_dir` unless `force`.
    """
    check_output_folder(out_dir, force=force)  # before minutes of transport, not after
    try:
        attribute_names(design.k)
    except ValueError as error:
        raise ValueError(f"the page shades with the exported GLSL, which k = {design.k} "
                         f"exceeds: {error}") from None  # fmt: skip
    albedo = _uniform_albedo(scene)
    camera = scene.camera if camera is None else camera
    export = None if export is None else Path(export)
    k_transport, k_truth = jax.random.split(key)
    transport = precompute_transport(
        scene.mesh, CellBasis(design), n_directions=rays, key=k_transport, progress=progress
    )
    with atomic_folder(out_dir, force=force) as staging:
        files = _copy_page(staging)
        files += _probe_files(staging, design, export)
        save_transport_gltf(scene.mesh, transport, staging / "transport.glb",
                            basis=CellBasis(design), up="y")  # fmt: skip
        files.append("transport.glb")
        document = write_lighting(staging)
        files += ["lighting.json"]
        if document.get("sky_map") and (staging / document["sky_map"]).is_file():
            files.append(document["sky_map"])
        view = make_view(scene, camera=camera, size=(camera.width, camera.height))
        sun = lighting_sun(document)
        image = render_vertex_prt(
            view,
            packed_transport(transport)[:, : design.k],
            lighting_coefficients(document),
            sun_direction=None if sun is None else sun[0],
            sun_irradiance=None if sun is None else sun[1],
        )
        exposure = exposure_scale(image, view.surface)
        write_png(staging / "reference_prt.png", tonemap(image, exposure))
        files.append("reference_prt.png")
        ground_truth = None
        if truth is not None:
            with progress_bar(progress, spp, "ground truth") as advance:
                gt = render_ground_truth(
                    view, truth, spp=spp, key=k_truth, progress=lambda done, total: advance(1)
                )
            write_png(staging / "ground_truth.png", tonemap(gt, exposure))
            ground_truth = "ground_truth.png"
            files.append(ground_truth)
        lo, hi = scene.mesh.bounds
        config = {
            "schema": VIEWER_SCHEMA,
            "design": {"name": design.name, "k": design.k},
            "frame": "page: glTF y-up, x East, y Up, z South (probeopt.prt.enu_to_gl, heading 0)",
            "tables": "probe/tables.json",
            "glsl": "probe/prt_shading.glsl",
            "mesh": "transport.glb",
            "lighting": "lighting.json",
            "albedo": albedo,
            "exposure": exposure,
            "tone_map": "sRGB(ACES(k L)), probeopt.render's tonemap: Narkowicz's fit at 0.6 k L",
            "camera": {
                "enu": camera.describe(),
                "position": _gl(camera.position),
                "target": _gl(camera.look_at),
                "up": _gl(camera.up),
                "fov_deg": camera.fov_deg,
                "width": camera.width,
                "height": camera.height,
            },
            "bounds": {
                "centre": _gl(0.5 * (lo + hi)),
                "radius": float(0.5 * np.linalg.norm(hi - lo)),
            },
            "reference_prt": "reference_prt.png",
            "ground_truth": ground_truth,
            "sun_path": sun_path_steps(design),
            "rays": rays,
            "spp": spp if truth is not None else None,
        }
        (staging / "viewer.json").write_text(json.dumps(config, indent=1) + "\n", encoding="utf-8")
        files.append("viewer.json")
    return ViewerResult(Path(out_dir), tuple(files), exposure, camera)
