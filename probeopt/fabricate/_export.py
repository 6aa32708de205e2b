"""`export_probe`: every file of a printable probe, written atomically into one folder."""

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._atomic import atomic_folder
from ..design import ProbeDesign
from ._parameters import ProbeParameters
from ._probe import Probe, build_probe

TABLES_SCHEMA = "probeopt.tables/1"
RESPONSE_SCHEMA = "probeopt.response/1"

FILES = (
    "kernel.stl",
    "shell_top.stl",
    "shell_bottom.stl",
    "probe.3mf",
    "tables.json",
    "marker.png",
    "marker.pdf",
    "preview.png",
)
RESPONSE_FILES = ("response.json", "response.npz")


@dataclasses.dataclass(frozen=True)
class ExportResult:
    """What `export_probe` wrote.

    - `out_dir`: the folder; `files`: {file name: path}.
    - `probe`: the built `Probe` (parameters with r and a filled in, checks).
    - `response`: the `response.json` content (None with ``response=False``).
    - `seconds`: {"geometry", "response", "write"} wall times.
    """

    out_dir: Path
    files: dict
    probe: Probe
    response: dict | None
    seconds: dict


def export_probe(
    design: ProbeDesign,
    out_dir: "str | os.PathLike[str]",
    *,
    parameters: ProbeParameters | None = None,
    force: bool = False,
    response: bool = True,
    progress: Callable[[str], None] | None = None,
) -> ExportResult:
    """Build, check and write the printable probe of ``design`` (a `ProbeDesign`) into
    ``out_dir``: kernel.stl, shell_top.stl, shell_bottom.stl, probe.3mf (materials `kernel`
    white and `shell` black), tables.json (schema `probeopt.tables/1`), marker.png/.pdf (a
    ChArUco board at true scale), preview.png and, with ``response``, response.json and
    response.npz (the simulated response M and the calibration Q; see `simulate_response`).

    Everything is in the probe frame: mm, origin at the probe centre, axes of the design's ENU
    frame. Files are written into a temporary folder next to ``out_dir`` and renamed into place,
    so a failure leaves nothing behind.

    **Raises:** `FabricationError` (nothing written) for a design or parameters that cannot be
    built; `FileExistsError` when ``out_dir`` exists and is not empty, unless ``force``.
    """
    from ._marker import corner_count, detect_board, marker_board, marker_image
    from ._pdf import write_image_pdf
    from ._preview import render_preview
    from ._response import simulate_response
    from ._threemf import write_3mf

    say = progress if progress is not None else (lambda message: None)
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not force:
        # Checked before the minutes of work below; atomic_folder checks again when writing.
        raise FileExistsError(
            f"output folder {str(out)!r} exists and is not empty; pass --force (force=True) "
            "to replace it"
        )
    seconds = {}
    say("building and checking the geometry")
    start = time.perf_counter()
    probe = build_probe(design, parameters)
    seconds["geometry"] = time.perf_counter() - start

    result_response = None
    start = time.perf_counter()
    if response:
        say("simulating the patch response")
        simulated = simulate_response(
            probe.cells, probe.solids, probe.meshes, probe.parameters, probe.margin_bound_deg
        )
        result_response = _response_json(probe, simulated)
    seconds["response"] = time.perf_counter() - start

    say("writing files")
    start = time.perf_counter()
    with atomic_folder(out, force=force) as staging:
        meshes = probe.meshes
        for name in ("kernel", "shell_top", "shell_bottom"):
            meshes[name].export(staging / f"{name}.stl")
        write_3mf(
            staging / "probe.3mf",
            [
                ("kernel", "kernel", meshes["kernel"]),
                ("shell_top", "shell", meshes["shell_top"]),
                ("shell_bottom", "shell", meshes["shell_bottom"]),
            ],
        )
        board = marker_board(probe.solids.foot)
        page = marker_image(board, probe.parameters.stem_radius_mm)
        found = detect_board(page)
        if found < corner_count() // 2:
            raise RuntimeError(
                f"OpenCV finds only {found} of {corner_count()} corners on the marker board"
            )
        _write_png(staging / "marker.png", page)
        write_image_pdf(staging / "marker.pdf", page, *board.page_mm)
        preview = render_preview(
            [
                ("shell", meshes["shell_top"]),
                ("kernel", meshes["kernel"]),
                ("shell", meshes["shell_bottom"]),
            ],
            probe.parameters.shell_radius_mm,
        )
        _write_png(staging / "preview.png", preview)
        tables = _tables_json(probe, board, found)
        (staging / "tables.json").write_text(json.dumps(tables, indent=1))
        names = list(FILES)
        if response:
            (staging / "response.json").write_text(json.dumps(result_response, indent=1))
            np.savez_compressed(
                staging / "response.npz",
                matrix=simulated.matrix,
                ideal=simulated.ideal,
                calibration=simulated.calibration,
                directions=simulated.directions,
                weights=simulated.weights,
                cosine_integrals=simulated.cosine_integrals,
            )
            names += list(RESPONSE_FILES)
    seconds["write"] = time.perf_counter() - start
    return ExportResult(out, {n: out / n for n in names}, probe, result_response, seconds)


def _write_png(path: Path, image: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


def _vec(x) -> list:
    return [float(v) for v in np.asarray(x)]


def _tables_json(probe: Probe, board, detected: int) -> dict:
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
        },
        "marker": {**board.as_dict(), "corners_detected": detected},
        "probe_to_marker": board.probe_to_board.tolist(),
        "checks": probe.checks,
    }


def _response_json(probe: Probe, r) -> dict:
    patches = [
        {
            "cell": i,
            "leakage": float(r.leakage[i]),
            "loss": float(r.loss[i]),
            "margin_deg": float(r.margin_deg[i]),
            "response_sr": float(r.matrix[i].sum()),
            "ideal_sr": float(r.cosine_integrals[i]),
        }
        for i in range(probe.cells.k)
    ]
    return {
        "schema": RESPONSE_SCHEMA,
        "grid": {"kind": "fibonacci", "n": len(r.weights)},
        "patches": patches,
        "summary": {
            "leakage_max": float(r.leakage.max()),
            "leakage_mean": float(r.leakage.mean()),
            "loss_max": float(r.loss.max()),
            "margin_deg_max": float(r.margin_deg.max()),
            "margin_bound_deg": probe.margin_bound_deg,
            "rays": int(r.rays),
            "seconds": float(r.seconds),
        },
        "calibration": {
            "file": "response.npz",
            "arrays": [
                "matrix",
                "ideal",
                "calibration",
                "directions",
                "weights",
                "cosine_integrals",
            ],
            "formulation": (
                "S_i = rho/pi sum_j M_ij L(omega_j); Q = argmin_Q int |Q m(omega) - b(omega)|^2 "
                "domega = (B W^-1 M^T)(M W^-1 M^T)^-1 with W = diag(weights); calibrated "
                "coefficients L_i = (Q S)_i / (rho/pi C_i), C_i = cosine_integrals"
            ),
        },
    }
