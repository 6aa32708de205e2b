"""The exported probe as capture needs it: patch geometry, board, conversion, response."""

import dataclasses
import functools
import json
import math
import os
from pathlib import Path

import numpy as np

from ._errors import CaptureError

TABLES_SCHEMA = "probeopt.tables/1"
_MESHES = ("kernel", "shell_top", "shell_bottom")


@dataclasses.dataclass(frozen=True)
class ProbeFiles:
    """An exported probe (`probeopt export` / `probeopt.fabricate.export_probe` folder).

    Probe frame: mm, origin at the probe centre, ENU axes (x East, y North, z Up).

    - `folder`, `name`, `k`.
    - `directions`, `normals`: (k, 3) cell generators d_i and patch normals n_i (unit, ENU).
    - `cosine_integrals`: (k,) C_i = ∫_{P_i}(n_i·ω)⁺dω, sr.
    - `patch_centres`: (k, 3) mm; `patch_frames`: (k, 2, 3) in-plane unit axes (e1, e2) with
      (e1, e2, n_i) right-handed; `patch_radius_mm`: a, the disk radius;
      `circle_segments`: sides of the printed opening (an N-gon circumscribing the disk).
    - `margin_bound_deg`: the analytic bound on how far outside P_i a patch sees.
    - `marker`: the board entry of tables.json; `probe_to_board`: (4, 4), mm.
    - `albedo`, `camera_transfer`: tables.json `conversion` when present, else None.
    - `response`: a `probeopt.render.SimulatedResponse` from response.npz, or None, and
      `response_ideal` (k, n) its ideal matrix B (for refitting the calibration to a subset).
    - `projection`: (25, k) SH projection P_{lm,i} = ∫_{P_i} Y_lm dω (computed on first use
      when the folder has no tables.npz).
    """

    folder: Path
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
    albedo: float | None
    camera_transfer: "str | float | None"
    response: object
    response_ideal: np.ndarray | None
    stored_projection: np.ndarray | None

    @functools.cached_property
    def projection(self) -> np.ndarray:
        """(25, k) the SH projection: tables.npz's, else computed (`sh_projection_matrix`)."""
        if self.stored_projection is not None:
            return self.stored_projection
        from ..prt import sh_projection_matrix

        return np.asarray(sh_projection_matrix(self.directions, 4), dtype=np.float64)

    def mesh_path(self, part: str) -> Path:
        return self.folder / f"{part}.stl"


def in_plane_frames(normals: np.ndarray) -> np.ndarray:
    """(k, 2, 3) unit axes (e1, e2) with (e1, e2, n) right-handed, for unit normals (k, 3)."""
    out = np.zeros((len(normals), 2, 3))
    for i, n in enumerate(normals):
        helper = [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0]
        e1 = np.cross(n, helper)
        e1 /= np.linalg.norm(e1)
        out[i] = (e1, np.cross(n, e1))
    return out


def load_probe(folder: "str | os.PathLike[str]") -> ProbeFiles:
    """Read an exported probe folder: tables.json (schema probeopt.tables/1, with the patch
    centres, radius, marker board and probe-to-board pose), response.npz when present, and the
    SH projection (tables.npz when `write_tables` has run, else computed).

    **Raises:** `CaptureError` naming the folder or file when it is not such an export.
    """
    root = Path(folder)
    path = root / "tables.json"
    if not path.is_file():
        raise CaptureError(
            f"design folder {str(root)!r} has no tables.json; give the folder that "
            "`probeopt export` wrote"
        )
    try:
        tables = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise CaptureError(f"cannot read {str(path)!r}: {e}") from None
    if tables.get("schema") != TABLES_SCHEMA:
        raise CaptureError(
            f"{str(path)!r} has schema {tables.get('schema')!r}, expected {TABLES_SCHEMA!r}"
        )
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
            f"{str(path)!r} lacks the fabrication entries capture needs ({e}); export the "
            "design with `probeopt export`"
        ) from None
    for part in _MESHES:
        if not (root / f"{part}.stl").is_file():
            raise CaptureError(f"design folder {str(root)!r} has no {part}.stl")
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    conversion = tables.get("conversion", {})
    transfer = conversion.get("camera_transfer")
    if isinstance(transfer, dict):
        transfer = float(transfer["gamma"])
    response = ideal = None
    if (root / "response.npz").is_file():
        from ..render import SimulatedResponse

        try:
            response = SimulatedResponse.load(root / "response.npz")
            with np.load(root / "response.npz") as data:
                ideal = np.asarray(data["ideal"], dtype=np.float64)
        except (ValueError, KeyError) as e:
            raise CaptureError(f"cannot read {str(root / 'response.npz')!r}: {e}") from None
    projection = None
    if (root / "tables.npz").is_file():
        with np.load(root / "tables.npz") as data:
            if "projection" in data:
                projection = np.asarray(data["projection"], dtype=np.float64)
    if projection is not None and projection.shape != (25, len(cells)):
        projection = None
    return ProbeFiles(
        folder=root,
        name=str(tables.get("design", {}).get("name", root.name)),
        k=len(cells),
        directions=directions,
        normals=normals,
        cosine_integrals=cosine,
        patch_centres=centres,
        patch_frames=in_plane_frames(normals),
        patch_radius_mm=radius,
        circle_segments=segments,
        margin_bound_deg=float(tables.get("margin_bound_deg", math.degrees(0.1))),
        marker=marker,
        probe_to_board=pose,
        albedo=conversion.get("albedo"),
        camera_transfer=transfer,
        response=response,
        response_ideal=ideal,
        stored_projection=projection,
    )
