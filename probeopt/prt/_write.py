"""`write_tables`: tables.json (extending fabricate's, schema probeopt.tables/1), tables.npz,
lookup maps (PNG + NPY) and shader snippets."""

import io
import json
import os
from pathlib import Path

import numpy as np

from ._engines import ENGINES
from ._lookup import FACE_FILES, FACES, lookup_dtype
from ._shaders import MAX_ATTRIBUTES, glsl_snippet, hlsl_snippet
from ._storage import _npz_bytes, atomic_write_bytes
from ._tables import Tables

#: The schema of tables.json, shared with `probeopt.fabricate` (whose keys are kept).
TABLES_SCHEMA = "probeopt.tables/1"
#: The top-level keys this module owns; all others in an existing tables.json are kept.
OWN_KEYS = ("conversion", "lookup", "sh_projection", "engines", "shaders", "arrays")

CONVERSION_FORMULA = (
    "v -> u = EOTF(v / v_max) (v_max = 255 for 8-bit, 65535 for 16-bit; u = v for linear "
    "captures); S = k * u with k the exposure / white-balance scale (user-supplied, or "
    "k = S_ref / u_ref from a reference of known radiance); L_i = pi * (Q S)_i / (albedo * C_i) "
    "= coefficient_scale_sr_inv_i * (Q S)_i, Q = calibration (identity when absent)"
)


def _png(image: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OSError("could not encode a PNG")
    return data.tobytes()


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _vec(x) -> list:
    return [float(v) for v in np.asarray(x)]


def _merge_cells(existing: list | None, tables: Tables) -> list:
    cells = []
    for i in range(tables.k):
        cell = dict(existing[i]) if existing else {"cell": i}
        cell.setdefault("direction", _vec(tables.directions[i]))
        cell.setdefault("normal", _vec(tables.normals[i]))
        cell.setdefault("solid_angle_sr", float(tables.solid_angles[i]))
        cell.setdefault("cosine_integral_sr", float(tables.cosine_integrals[i]))
        cell["polygon"] = [_vec(v) for v in tables.polygons[i]]
        cell["coefficient_scale_sr_inv"] = float(tables.coefficient_scale[i])
        cells.append(cell)
    return cells


def _check_existing(existing: dict, tables: Tables, path: Path) -> None:
    if existing.get("schema") != TABLES_SCHEMA:
        raise ValueError(
            f"{str(path)!r} has schema {existing.get('schema')!r}, expected {TABLES_SCHEMA!r}"
        )
    cells = existing.get("cells")
    if cells is not None:
        if len(cells) != tables.k:
            raise ValueError(
                f"{str(path)!r} describes {len(cells)} cells but the tables have {tables.k}"
            )
        d = np.array([c["direction"] for c in cells], dtype=np.float64)
        if np.max(np.abs(d - tables.directions)) > 1e-9:
            raise ValueError(f"{str(path)!r} is for a different design (cell directions differ)")


def write_tables(tables: Tables, out_dir: "str | os.PathLike[str]") -> dict:
    """Write ``tables`` into ``out_dir`` (created if needed; each file atomically):

    - ``tables.json`` (schema ``probeopt.tables/1``): when the folder already holds one (from
      `probeopt.fabricate.export_probe`), its keys are kept and ours added: per cell
      ``polygon`` and ``coefficient_scale_sr_inv`` (and direction, normal, solid angle and
      cosine integral when absent), and the top-level ``conversion``, ``lookup``,
      ``sh_projection``, ``engines``, ``shaders`` and ``arrays``;
    - ``tables.npz``: the arrays (listed in tables.json ``arrays``);
    - ``cells_equirect.png``/``.npy`` (H, 2H) and ``cells_cube_{posx,negx,posy,negy,posz,negz}.png``
      + ``cells_cube.npy`` (6, R, R): cell indices, PNG uint8 when k < 256 else uint16;
    - ``prt_shading.glsl`` and ``prt_shading.hlsl`` (when k <= 56).

    **Returns:** {file name: path}. **Raises:** `ValueError` when an existing tables.json has
    another schema or is for another design.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "tables.json"
    existing = {}
    if json_path.exists():
        existing = json.loads(json_path.read_text(encoding="utf-8"))
        _check_existing(existing, tables, json_path)
    written = {}

    def put(name: str, data: bytes) -> None:
        written[name] = atomic_write_bytes(out / name, data)

    dtype = lookup_dtype(tables.k)
    put("cells_equirect.png", _png(tables.equirect.astype(dtype)))
    put("cells_equirect.npy", _npy(tables.equirect.astype(np.int32)))
    for face, name in enumerate(FACE_FILES):
        put(f"cells_cube_{name}.png", _png(tables.cubemap[face].astype(dtype)))
    put("cells_cube.npy", _npy(tables.cubemap.astype(np.int32)))
    shaders = {}
    if (tables.k + 3) // 4 <= MAX_ATTRIBUTES:
        put("prt_shading.glsl", glsl_snippet(tables.k).encode())
        put("prt_shading.hlsl", hlsl_snippet(tables.k).encode())
        shaders = {"glsl": "prt_shading.glsl", "hlsl": "prt_shading.hlsl", "m": tables.k}

    offsets = np.cumsum([0] + [len(p) for p in tables.polygons])
    arrays = {
        "directions": tables.directions,
        "normals": tables.normals,
        "solid_angles": tables.solid_angles,
        "cosine_integrals": tables.cosine_integrals,
        "coefficient_scale": tables.coefficient_scale,
        "polygon_vertices": np.concatenate(tables.polygons),
        "polygon_offsets": offsets,
        "projection": tables.projection,
        "projection_pinv": tables.projection_pinv,
        **{f"engine_{name}": tables.engines[name] for name in ENGINES},
    }
    if tables.calibration is not None:
        arrays["calibration"] = tables.calibration
    put("tables.npz", _npz_bytes(**arrays))

    doc = {key: value for key, value in existing.items() if key not in OWN_KEYS}
    doc.setdefault("schema", TABLES_SCHEMA)
    doc.setdefault("design", {"name": tables.name, "k": tables.k})
    doc.setdefault("frame", "ENU: x East, y North, z Up (unit directions)")
    doc["cells"] = _merge_cells(existing.get("cells"), tables)
    transfer = tables.camera_transfer
    doc["conversion"] = {
        "albedo": tables.albedo,
        "camera_transfer": "srgb" if transfer == "srgb" else {"gamma": transfer},
        "eotf": (
            "sRGB: u = v/12.92 if v <= 0.04045 else ((v + 0.055)/1.055)^2.4"
            if transfer == "srgb"
            else f"gamma: u = v^{transfer}"
        ),
        "formula": CONVERSION_FORMULA,
        "calibrated": tables.calibration is not None,
        "exposure": "user-supplied scale k (scalar or RGB); 1 gives relative radiance",
    }
    doc["lookup"] = {
        "resolution": tables.lookup_resolution,
        "dtype": np.dtype(dtype).name,
        "equirect": {
            "png": "cells_equirect.png",
            "npy": "cells_equirect.npy",
            "layout": "docs/conventions.md: row 0 zenith, centre column North, East at 3W/4",
        },
        "cubemap": {
            "faces": list(FACES),
            "png": [f"cells_cube_{name}.png" for name in FACE_FILES],
            "npy": "cells_cube.npy (6, R, R) in the face order",
            "layout": (
                "OpenGL cube map faces; texel (row i, col j): s = (j + 0.5)/R, t = (i + 0.5)/R, "
                "row 0 = first row uploaded (t = 0)"
            ),
            "world": (
                "GL = R ENU: ENU x (East) -> GL +X, ENU z (Up) -> GL +Y, ENU y (North) -> GL -Z, "
                f"then turned so that GL -Z points at azimuth {tables.heading_deg} deg"
            ),
        },
    }
    doc["sh_projection"] = {
        "arrays": ["projection", "projection_pinv"],
        "definition": (
            "P[lm, i] = integral over cell P_i of Y_lm (real orthonormal SH, l-major, ENU), "
            "l <= 4 (rows 0..8 are SH-9); SH coefficients of the probe lighting c = P L; "
            "projection_pinv = pinv(P)"
        ),
    }
    doc["engines"] = {
        "heading_deg": tables.heading_deg,
        "arrays": [f"engine_{name}" for name in ENGINES],
        "definition": (
            "engine_<name> (9, k): per colour channel the engine's nine SH values = A L; "
            "threejs: LightProbe.sh.coefficients[j] (radiance); arcore: 27 floats interleaved "
            "(radiance, (-1)^m basis); arkit: 27 floats planar (radiance, assumed basis); "
            "filament: cmgen --sh-shader pre-scaled irradiance / pi"
        ),
    }
    doc["shaders"] = shaders
    doc["arrays"] = {"file": "tables.npz", "names": sorted(arrays)}
    put("tables.json", json.dumps(doc, indent=1).encode())
    return written
