"""`build_export` / `export_probe`: every file of a printable probe, built in memory as a
`ProbeExport` and written atomically into one folder."""

import dataclasses
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np

from .._atomic import check_output_folder
from ..design import ProbeDesign
from ._folder import MESH_PARTS, TABLES_SCHEMA, ProbeExport, response_json
from ._parameters import ProbeParameters
from ._probe import Probe, build_probe
from ._stem import stem_geometry, stem_note


@dataclasses.dataclass(frozen=True, eq=False)
class ExportResult:
    """What `build_export` built and `export_probe` wrote.

    - `export`: the `ProbeExport` (every file's content).
    - `out_dir`: the folder (None before it is saved); `files`: {file name: path}.
    - `probe`: the built `Probe` (parameters with r and a filled in, checks).
    - `response`: the `response.json` content (None with ``response=False``).
    - `seconds`: {"geometry", "response", "write"} wall times.
    """

    export: ProbeExport
    out_dir: Path | None
    files: dict
    probe: Probe
    response: dict | None
    seconds: dict

    def save(self, out_dir: "str | os.PathLike[str]", *, force: bool = False) -> "ExportResult":
        """`export.save(out_dir)`, timed: this result with `out_dir`, `files` and the write time."""
        start = time.perf_counter()
        files = self.export.save(out_dir, force=force)
        seconds = {**self.seconds, "write": time.perf_counter() - start}
        return dataclasses.replace(self, out_dir=Path(out_dir), files=files, seconds=seconds)


def build_export(
    design: ProbeDesign,
    *,
    parameters: ProbeParameters | None = None,
    response: bool = True,
    check=None,
    calibration: Literal["prior", "white"] = "prior",
    progress: Callable[[str], None] | None = None,
) -> ExportResult:
    """Build and check the printable probe of ``design`` (a `ProbeDesign`) and every file of
    its export, in memory (nothing written; see `export_probe` for the files).

    With ``response``, the geometry is chosen by the simulated response where it matters
    (`choose_geometry`): when r and a are sized automatically and the automatic sizing's patches
    leak more than `SEARCH_LEAKAGE` of their response from outside their cells, or are smaller
    than the camera resolves (`ProbeParameters.camera_pixels`). ``check`` (a `ShadingCheck`)
    forces the search (still only for automatic r and a) and scores it (default:
    `default_check()`, the sun path and indoor priors). tables.json `geometry` reports what
    was tried and whether the printed, calibrated probe is within `TARGET_RATIO` of the ideal;
    when no printable geometry is, a `UserWarning` says so and why.

    ``calibration``: the Q that response.npz carries and the search scores: "prior", fitted
    on `CALIBRATION_SAMPLES` training environments of the design's prior, or of the check's
    priors when the design records none (`prior_calibration`); "white", the white-noise fit.

    **Raises:** `FabricationError` for a design or parameters that cannot be built.
    """
    from ._calibrate import calibration_priors, calibration_samples, prior_calibration
    from ._check import default_check
    from ._choice import choose_geometry, kept_geometry, needs_search
    from ._marker import corner_count, detect_board, footprint, marker_board, marker_image
    from ._observability import printed_observability
    from ._preview import render_preview, stem_side_view
    from ._response import simulate_response

    say = progress if progress is not None else (lambda message: None)
    seconds = {}
    say("building and checking the geometry")
    start = time.perf_counter()
    probe = build_probe(design, parameters)
    seconds["geometry"] = time.perf_counter() - start
    asked = (parameters or ProbeParameters()).shell_radius_mm
    grown = probe.parameters.shell_radius_mm
    sizing_note = None
    if grown != asked:
        sizing_note = (
            f"the design does not fit in a shell of R = {asked:g} mm: the shell radius was "
            f"raised to {grown:g} mm (a {2 * grown:g} mm probe); set `shell_radius_mm` to "
            "choose it"
        )
        say(sizing_note)

    simulated = None
    geometry = None
    start = time.perf_counter()
    if response:
        say("simulating the patch response")
        simulated = simulate_response(
            probe.cells,
            probe.solids,
            probe.meshes,
            probe.parameters,
            probe.margin_bound_deg,
            page_albedo=probe.parameters.page_albedo,
        )
        fit = None
        if calibration == "prior":
            say("fitting the calibration on the prior's samples")
            priors, source = calibration_priors(design)

            def fit(r, cells):
                radiance = calibration_samples(priors, len(r.weights))
                return prior_calibration(r, radiance, source=source, priors=priors)

            simulated = fit(simulated, probe.cells)
        automatic = parameters is None or (
            parameters.kernel_radius_mm is None and parameters.patch_radius_mm is None
        )
        if automatic and (check is not None or needs_search(probe, simulated, parameters)):
            say("choosing the geometry by the simulated response")
            choice = choose_geometry(
                design,
                probe.parameters if parameters is None else parameters,
                default_check() if check is None else check,
                start=(probe, simulated),
                progress=say,
                calibrate=fit,
            )
            probe, simulated = choice.probe, choice.response
            geometry = choice.report()
            if not choice.target_met:
                warnings.warn(f"export: {choice.reason}", stacklevel=2)
    seconds["response"] = time.perf_counter() - start
    if geometry is None:
        geometry = kept_geometry(probe, simulated, parameters)
    elif probe.parameters.shell_radius_mm != grown:
        grown = probe.parameters.shell_radius_mm
        sizing_note = (
            f"the shell radius was raised from {asked:g} mm to {grown:g} mm (a {2 * grown:g} "
            "mm probe) for a lower simulated calibrated error (tables.json `geometry`); set "
            "`shell_radius_mm` to choose it"
        )
        say(sizing_note)

    say("finding the patches a camera can see")
    start = time.perf_counter()
    observability = printed_observability(probe, design.camera_elevation_deg)
    seconds["observability"] = time.perf_counter() - start

    meshes = probe.meshes
    board = marker_board(probe.solids.foot)
    foot = footprint(
        board,
        probe.solids.foot,
        probe.solids.stem_direction,
        probe.parameters.stem_radius_mm,
        probe.parameters.shell_radius_mm,
        mount=probe.solids.mount,
    )
    page = marker_image(board, foot)
    found = detect_board(page)
    if found < corner_count() // 2:
        raise RuntimeError(
            f"OpenCV finds only {found} of {corner_count()} corners on the marker board"
        )
    exploded = render_preview(
        [
            ("shell", meshes["shell_top"]),
            ("kernel", meshes["kernel"]),
            ("shell", meshes["shell_bottom"]),
        ],
        probe.parameters.shell_radius_mm,
        seated=[("kernel", meshes["base"])],
    )
    side = stem_side_view(
        probe.parameters.shell_radius_mm,
        probe.solids.stem_direction,
        probe.solids.foot,
        probe.parameters.stem_radius_mm,
        height=exploded.shape[0],
    )
    preview = np.concatenate([exploded, side], axis=1)
    tables = _tables_json(probe, board, found, observability)
    tables["marker"]["footprint"] = foot.as_dict()
    if sizing_note is not None:
        tables["sizing_note"] = sizing_note
    tables["geometry"] = geometry
    export = ProbeExport(
        tables=tables,
        meshes={name: meshes[name] for name in MESH_PARTS},
        marker=page,
        preview=preview,
        response=simulated,
    )
    report = None if simulated is None else response_json(simulated, probe.margin_bound_deg)
    return ExportResult(export, None, {}, probe, report, seconds)


def export_probe(
    design: ProbeDesign,
    out_dir: "str | os.PathLike[str]",
    *,
    parameters: ProbeParameters | None = None,
    force: bool = False,
    response: bool = True,
    calibration: Literal["prior", "white"] = "prior",
    progress: Callable[[str], None] | None = None,
) -> ExportResult:
    """Build, check and write the printable probe of ``design`` (a `ProbeDesign`) into
    ``out_dir``: kernel.stl, shell_top.stl, shell_bottom.stl, base.stl (the mount's plate,
    `probeopt.fabricate._mount`), probe.3mf (materials `kernel` white for the kernel and the
    base, `shell` black), tables.json (schema `probeopt.tables/1`), marker.png/.pdf (a
    ChArUco board at true scale), preview.png and, with ``response``, response.json and
    response.npz (the simulated response M and the calibration Q, fitted as ``calibration``
    says: see `build_export`). `probeopt.prt.export_with_tables` adds the PRT tables in the
    same write.

    Everything is in the probe frame: mm, origin at the probe centre, axes of the design's ENU
    frame. Files are written into a temporary folder next to ``out_dir`` and renamed into place,
    so a failure leaves nothing behind (`ProbeExport.save`).

    **Raises:** `FabricationError` (nothing written) for a design or parameters that cannot be
    built; `FileExistsError` when ``out_dir`` exists and is not empty, unless ``force``.
    """
    # Checked before the minutes of work below; atomic_folder checks again when writing.
    check_output_folder(out_dir, force=force)
    result = build_export(
        design,
        parameters=parameters,
        response=response,
        calibration=calibration,
        progress=progress,
    )
    if progress is not None:
        progress("writing files")
    return result.save(out_dir, force=force)


def _vec(x) -> list:
    return [float(v) for v in np.asarray(x)]


def _tables_json(probe: Probe, board, detected: int, observability: dict) -> dict:
    p, cells, solids = probe.parameters, probe.cells, probe.solids
    return {
        "schema": TABLES_SCHEMA,
        "design": {"name": probe.name, "k": cells.k},
        "frame": (
            "probe frame: mm, origin at the probe centre, axes of the design's ENU frame "
            "(x East, y North, z Up)"
        ),
        "parameters": p.as_dict(),
        "cells": [
            {
                "cell": i,
                "direction": _vec(cells.directions[i]),
                "normal": _vec(cells.normals[i]),
                "solid_angle_sr": float(cells.solid_angles[i]),
                "cosine_integral_sr": float(cells.cosine_integrals[i]),
                "patch_center_mm": _vec(solids.patch_centres[i]),
                "patch_normal": _vec(cells.normals[i]),
                "patch_radius_mm": p.patch_radius_mm,
            }
            for i in range(cells.k)
        ],
        "margin_bound_deg": probe.margin_bound_deg,
        "assembly": {
            "split_plane_z_mm": solids.split_z,
            "registration": (
                "the kernel keys both halves: each half's cavity is the kernel (offset by the "
                "clearance) swept vertically to the split plane, so the kernel drops into the "
                "bottom half and the top half slides down onto it, both only along z"
            ),
            "cavity_sweep_extra_mm3": solids.cavity_gap_mm3,
            "stem_direction": _vec(solids.stem_direction),
            "foot_mm": _vec(solids.foot),
            "foot_plane_z_mm": float(solids.foot[2]),
            **stem_geometry(solids.stem_direction, solids.foot),
            "stem_note": stem_note(solids.stem_direction, solids.foot),
            "base": solids.mount.as_dict(),
        },
        "marker": {**board.as_dict(), "corners_detected": detected},
        "probe_to_marker": board.probe_to_board.tolist(),
        "observability": observability,
        "checks": probe.checks,
    }
