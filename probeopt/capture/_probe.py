"""The exported probe as capture needs it: patch geometry, board, conversion, response, all
from one `probeopt.fabricate.ProbeExport`."""

import dataclasses
import functools
import math
import os
from pathlib import Path

import numpy as np

from ..fabricate import ProbeExport, Response, in_plane_frame
from ._errors import CaptureError


@dataclasses.dataclass(frozen=True, eq=False)
class ProbeFiles:
    """An exported probe as capture needs it, derived from its `probeopt.fabricate.ProbeExport`
    (`probeopt export` / `probeopt.fabricate.export_probe` folder).

    Probe frame: mm, origin at the probe centre, ENU axes (x East, y North, z Up).

    - `export`: the `ProbeExport` (meshes, tables, response, marker); `folder`: where it was
      read from (None for an export given in memory); `name`, `k`.
    - `directions`, `normals`: (k, 3) cell generators d_i and patch normals n_i (unit, ENU).
    - `cosine_integrals`: (k,) C_i = ∫_{P_i}(n_i·ω)⁺dω, sr.
    - `patch_centres`: (k, 3) mm; `patch_frames`: (k, 2, 3) in-plane unit axes (e1, e2) with
      (e1, e2, n_i) right-handed; `patch_radius_mm`: a, the disk radius;
      `circle_segments`: sides of the printed opening (an N-gon circumscribing the disk).
    - `margin_bound_deg`: the analytic bound on how far outside P_i a patch sees.
    - `marker`: the board entry of tables.json; `probe_to_board`: (4, 4), mm.
    - `foot_on_board`: (2,) mm, board frame: where the stem's foot stands on the page (the
      centre of its printed footprint), the pivot of a `Placement`'s yaw.
    - `albedo`, `camera_transfer`: tables.json `conversion` when present, else None.
    - `response`: the export's `probeopt.fabricate.Response` (M, its ideal matrix B for
      refitting the calibration to a subset, Q), or None.
    - `projection`: (25, k) SH projection P_{lm,i} = ∫_{P_i} Y_lm dω (computed on first use
      when the export has no tables.npz).
    """

    export: ProbeExport
    folder: Path | None
    name: str
    k: int
    directions: np.ndarray
    normals: np.ndarray
    cosine_integrals: np.ndarray
    patch_centres: np.ndarray
    patch_frames: np.ndarray
    patch_radius_mm: float
    circle_segments: int
    margin_bound_deg: float
    marker: dict
    probe_to_board: np.ndarray
    foot_on_board: np.ndarray
    albedo: float | None
    camera_transfer: "str | float | None"
    response: Response | None
    stored_projection: np.ndarray | None

    @functools.cached_property
    def projection(self) -> np.ndarray:
        """(25, k) the SH projection: tables.npz's, else computed (`sh_projection_matrix`)."""
        if self.stored_projection is not None:
            return self.stored_projection
        from ..prt import sh_projection_matrix

        return np.asarray(sh_projection_matrix(self.directions, 4), dtype=np.float64)


def load_probe(design: "str | os.PathLike[str] | ProbeExport | ProbeFiles") -> ProbeFiles:
    """The exported probe ``design`` as capture needs it: a folder (read once by
    `ProbeExport.load`: tables.json with the patch centres, radius, marker board and
    probe-to-board pose, the meshes, response.npz when present, tables.npz when `write_tables`
    has run), or a `ProbeExport` in memory. The SH projection is tables.npz's, else computed.

    **Raises:** `CaptureError` naming the folder or file when it is not such an export.
    """
    if isinstance(design, ProbeFiles):
        return design
    folder = None
    if isinstance(design, ProbeExport):
        export = design
    else:
        folder = Path(design)
        try:
            export = ProbeExport.load(folder)
        except ValueError as e:
            raise CaptureError(f"design {e}") from None
    where = repr(str(folder / "tables.json")) if folder is not None else "the export's tables"
    tables = export.tables
    try:
        cells = tables["cells"]
        directions = np.array([c["direction"] for c in cells], dtype=np.float64)
        normals = np.array([c.get("patch_normal", c["normal"]) for c in cells], np.float64)
        centres = np.array([c["patch_center_mm"] for c in cells], dtype=np.float64)
        cosine = np.array([c["cosine_integral_sr"] for c in cells], dtype=np.float64)
        radius = float(cells[0]["patch_radius_mm"])
        marker = dict(tables["marker"])
        pose = np.array(tables["probe_to_marker"], dtype=np.float64)
        segments = int(tables.get("parameters", {}).get("circle_segments", 24))
    except (KeyError, IndexError, TypeError, ValueError) as e:
        raise CaptureError(
            f"{where} lacks the fabrication entries capture needs ({e}); export the "
            "design with `probeopt export`"
        ) from None
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    foot = tables.get("assembly", {}).get("foot_mm")
    if foot is not None:
        foot_on_board = (pose[:3, :3] @ np.asarray(foot, np.float64) + pose[:3, 3])[:2]
    else:
        # Older exports: the board centre, where `probeopt.fabricate` puts the foot.
        foot_on_board = np.asarray(marker["squares"], np.float64) * float(marker["square_mm"]) / 2
    conversion = tables.get("conversion", {})
    transfer = conversion.get("camera_transfer")
    if isinstance(transfer, dict):
        transfer = float(transfer["gamma"])
    arrays = export.arrays("tables.npz") or {}
    projection = arrays.get("projection")
    if projection is not None:
        projection = np.asarray(projection, dtype=np.float64)
        if projection.shape != (25, len(cells)):
            projection = None
    return ProbeFiles(
        export=export,
        folder=folder,
        name=str(tables.get("design", {}).get("name", folder.name if folder else "probe")),
        k=len(cells),
        directions=directions,
        normals=normals,
        cosine_integrals=cosine,
        patch_centres=centres,
        patch_frames=np.stack([in_plane_frame(n) for n in normals]),
        patch_radius_mm=radius,
        circle_segments=segments,
        margin_bound_deg=float(tables.get("margin_bound_deg", math.degrees(0.1))),
        marker=marker,
        probe_to_board=pose,
        foot_on_board=foot_on_board,
        albedo=conversion.get("albedo"),
        camera_transfer=transfer,
        response=export.response,
        stored_projection=projection,
    )
