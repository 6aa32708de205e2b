"""The PRT tables in the exported probe folder: tables.json's PRT keys (schema
probeopt.tables/1, owned by `probeopt.fabricate.ProbeExport`), tables.npz, lookup maps (PNG +
NPY) and shader snippets; `with_tables` adds them to a `ProbeExport`, `export_with_tables` is the
complete export (fabrication and tables in one write)."""

import dataclasses
import io
import os
from collections.abc import Callable
from pathlib import Path
from types import MappingProxyType
from typing import Literal

import numpy as np

from .._atomic import check_output_folder
from ..design import ProbeDesign
from ..fabricate import (
    TABLES_SCHEMA,
    ExportResult,
    ProbeExport,
    ProbeParameters,
    build_export,
    load_tables,
    save_tables,
)
from ..model import ESTIMATOR_SCHEMA, LinearEstimator
from ._cellpreview import cell_preview
from ._engines import ENGINES
from ._lookup import FACE_FILES, FACES, lookup_dtype
from ._reconstructions import reconstructions_doc
from ._shaders import MAX_ATTRIBUTES, attribute_names, glsl_snippet, hlsl_snippet
from ._storage import _npz_bytes, atomic_write_bytes
from ._tables import Tables, basis_tables

#: The top-level keys this module owns; all others in an existing tables.json are kept.
OWN_KEYS = (
    "conversion",
    "lookup",
    "sh_projection",
    "engines",
    "shaders",
    "arrays",
    "reconstructions",
)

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


def _check_base(base: dict, tables: Tables, where: str) -> None:
    cells = base.get("cells")
    if cells is not None:
        if len(cells) != tables.k:
            raise ValueError(f"{where} describes {len(cells)} cells but the tables have {tables.k}")
        d = np.array([c["direction"] for c in cells], dtype=np.float64)
        if np.max(np.abs(d - tables.directions)) > 1e-9:
            raise ValueError(f"{where} is for a different design (cell directions differ)")


def _table_files(tables: Tables, base: dict) -> tuple[dict, dict]:
    """({file name: bytes} of the PRT files, the tables.json document: ``base``'s keys kept
    but ours, ours added)."""
    files = {}
    dtype = lookup_dtype(tables.k)
    files["cells_equirect.png"] = _png(tables.equirect.astype(dtype))
    files["cells_equirect.npy"] = _npy(tables.equirect.astype(np.int32))
    files["cells_preview.png"] = _png(cell_preview(tables.equirect, tables.directions))
    for face, name in enumerate(FACE_FILES):
        files[f"cells_cube_{name}.png"] = _png(tables.cubemap[face].astype(dtype))
    files["cells_cube.npy"] = _npy(tables.cubemap.astype(np.int32))
    shaders = {}
    if (tables.k + 3) // 4 <= MAX_ATTRIBUTES:
        files["prt_shading.glsl"] = glsl_snippet(tables.k).encode()
        files["prt_shading.hlsl"] = hlsl_snippet(tables.k).encode()
        shaders = {
            "glsl": "prt_shading.glsl",
            "hlsl": "prt_shading.hlsl",
            "m": tables.k,
            "attributes": attribute_names(tables.k),
        }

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
        **tables.reconstructions,
    }
    if tables.calibration is not None:
        arrays["calibration"] = tables.calibration
    files["tables.npz"] = _npz_bytes(**arrays)

    doc = {key: value for key, value in base.items() if key not in OWN_KEYS}
    doc.setdefault("schema", TABLES_SCHEMA)
    doc.setdefault("design", {"name": tables.name, "k": tables.k})
    doc.setdefault("frame", "ENU: x East, y North, z Up (unit directions)")
    doc["cells"] = _merge_cells(base.get("cells"), tables)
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
            "preview": "cells_preview.png",
            "layout": "docs/conventions.md: row 0 zenith, centre column North, East at 3W/4",
        },
        "cubemap": {
            "faces": list(FACES),
            "png": [f"cells_cube_{name}.png" for name in FACE_FILES],
            "npy": "cells_cube.npy",
            "layout": (
                "OpenGL cube map faces; npy (6, R, R) in the face order; texel (row i, col j): "
                "s = (j + 0.5)/R, t = (i + 0.5)/R, row 0 = first row uploaded (t = 0)"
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
        # The same (9, k) matrices as tables.npz, for apps (three.js) that read JSON only.
        "matrices": {name: np.asarray(tables.engines[name]).tolist() for name in ENGINES},
        "definition": (
            "engine_<name> (9, k): per colour channel the engine's nine SH values = A L; "
            "threejs: LightProbe.sh.coefficients[j] (radiance); arcore: 27 floats interleaved "
            "(radiance, (-1)^m basis); arkit: 27 floats planar (radiance, assumed basis); "
            "filament: cmgen --sh-shader pre-scaled irradiance / pi"
        ),
    }
    doc["shaders"] = shaders
    estimator = None
    if tables.estimator is not None:
        files["estimator.json"] = tables.estimator.encode()
        estimator = {"file": "estimator.json", "schema": ESTIMATOR_SCHEMA}
    doc["reconstructions"] = reconstructions_doc(tables.reconstructions, estimator)
    doc["arrays"] = {"file": "tables.npz", "names": sorted(arrays)}
    return files, doc


def with_tables(export: ProbeExport, tables: Tables) -> ProbeExport:
    """``export`` (a `probeopt.fabricate.ProbeExport`) with the PRT tables of ``tables`` added:
    tables.json keeps every key of the export and gains, per cell, ``polygon`` and
    ``coefficient_scale_sr_inv``, and the top-level ``conversion``, ``lookup``,
    ``sh_projection``, ``engines``, ``shaders`` and ``arrays``; the files tables.npz, the
    lookup maps and the shader snippets join `export.files` (see `write_tables`).

    **Raises:** `ValueError` when ``tables`` are for another design.
    """
    _check_base(export.tables, tables, f"the export of {export.name!r}")
    files, doc = _table_files(tables, export.tables)
    return dataclasses.replace(
        export, tables=doc, files=MappingProxyType({**export.files, **files})
    )


def write_tables(tables: Tables, out_dir: "str | os.PathLike[str]") -> dict:
    """Write ``tables`` into ``out_dir`` (created if needed; each file atomically):

    - ``tables.json`` (schema ``probeopt.tables/1``): when the folder already holds one, its
      keys are kept and ours added as in `with_tables` (per cell ``polygon`` and
      ``coefficient_scale_sr_inv``, and direction, normal, solid angle and cosine integral
      when absent); to export a probe with its tables, use `export_with_tables`, which writes
      the folder once;
    - ``tables.npz``: the arrays (listed in tables.json ``arrays``);
    - ``cells_equirect.png``/``.npy`` (H, 2H) and ``cells_cube_{posx,negx,posy,negy,posz,negz}.png``
      + ``cells_cube.npy`` (6, R, R): cell indices, PNG uint8 when k < 256 else uint16;
    - ``cells_preview.png``: the equirect map coloured, each cell numbered (for eyes only);
    - ``prt_shading.glsl`` and ``prt_shading.hlsl`` (when k <= 56).

    **Returns:** {file name: path}. **Raises:** `ValueError` when an existing tables.json has
    another schema or is for another design.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = {}
    if (out / "tables.json").exists():
        base = load_tables(out)
        _check_base(base, tables, repr(str(out / "tables.json")))
    files, doc = _table_files(tables, base)
    written = {name: atomic_write_bytes(out / name, data) for name, data in files.items()}
    written["tables.json"] = save_tables(doc, out)
    return written


def export_with_tables(
    design: ProbeDesign,
    out_dir: "str | os.PathLike[str]",
    *,
    parameters: ProbeParameters | None = None,
    force: bool = False,
    response: bool = True,
    calibration: Literal["prior", "white"] = "prior",
    progress: Callable[[str], None] | None = None,
    estimator: LinearEstimator | None = None,
    estimator_info: dict | None = None,
) -> ExportResult:
    """The complete export: the printable probe of ``design`` (`probeopt.fabricate.build_export`:
    meshes, probe.3mf, marker, preview, simulated response) and its PRT tables (`basis_tables`
    with the kernel's albedo `parameters.kernel_albedo`, the response's calibration Q and sun
    signature, and the prior's reconstructions when an
    `estimator` is given, added by `with_tables`), written into ``out_dir`` as one atomic
    folder (`ProbeExport.save`), tables.json once.

    **Returns:** the `ExportResult` (its `export` holds the tables). **Raises:**
    `FabricationError` (nothing written) for a design that cannot be built; `FileExistsError`
    when ``out_dir`` exists and is not empty, unless ``force``.
    """
    check_output_folder(out_dir, force=force)
    result = build_export(
        design,
        parameters=parameters,
        response=response,
        calibration=calibration,
        progress=progress,
    )
    if progress is not None:
        progress("computing the PRT tables")
    fabricated = result.export
    printed = fabricated.response
    calibration = None if printed is None else printed.calibration
    tables = basis_tables(
        design,
        albedo=(parameters or ProbeParameters()).kernel_albedo,
        calibration=calibration,
        estimator=estimator,
        estimator_info=estimator_info,
        response=printed,
    )
    export = with_tables(fabricated, tables)
    if progress is not None:
        progress("writing files")
    return dataclasses.replace(result, export=export).save(out_dir, force=force)
