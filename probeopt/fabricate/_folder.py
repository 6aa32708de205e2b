"""`ProbeExport`: the exported probe folder as one object, its schemas, its reader and writer.

Every file of the folder that `export_probe` (and `probeopt.prt.export_with_tables`) writes is
encoded here and written through `probeopt._atomic`, so a folder is replaced whole or not at
all and its files get the permissions of ordinary new files (0o666 & ~umask).
"""

import dataclasses
import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import numpy as np
from jaxtyping import UInt8

from .._atomic import atomic_folder, write_text
from ..design import ProbeDesign
from ._response import Response

TABLES_SCHEMA = "probeopt.tables/1"
RESPONSE_SCHEMA = "probeopt.response/2"
#: Response files this version reads: /1 has no page and a white-noise Q.
RESPONSE_SCHEMAS = ("probeopt.response/1", RESPONSE_SCHEMA)

#: The printed parts, each written as ``<part>.stl`` and together as probe.3mf. The base (the
#: mount's plate, `probeopt.fabricate._mount`) is optional: exports written before it have none.
MESH_PARTS = ("kernel", "shell_top", "shell_bottom", "base")
_OPTIONAL_PARTS = ("base",)
#: (object name, 3MF material) of each part in probe.3mf: the base is white, like the page.
_MATERIALS = {"kernel": "kernel", "shell_top": "shell", "shell_bottom": "shell", "base": "kernel"}
FILES = (
    "kernel.stl",
    "shell_top.stl",
    "shell_bottom.stl",
    "base.stl",
    "probe.3mf",
    "tables.json",
    "marker.png",
    "marker.pdf",
    "preview.png",
)
RESPONSE_FILES = ("response.json", "response.npz")
#: The arrays of response.npz: the `Response` fields of the same names.
RESPONSE_ARRAYS = ("matrix", "ideal", "calibration", "directions", "weights", "cosine_integrals")
#: Arrays of response.npz that /2 adds when present (the page's share of M_b, the fit's G, X).
RESPONSE_OPTIONAL = ("page", "normal_matrix", "cross_matrix")
_RESPONSE_FORMULATION = (
    "on the page: S_i = rho/pi sum_j Mb_ij L(omega_j), Mb_ij = M_ij [omega_j,z >= 0] + "
    "page_ij (no page array: Mb = M); Q = X G^-1 with G = Mb W^-1 Mb^T, X = B W^-1 Mb^T "
    "(white noise, W = diag(weights)), or with a prior's samples added (fit 'prior', G and X "
    "stored as normal_matrix, cross_matrix); calibrated coefficients L_i = (Q S)_i / "
    "(rho/pi C_i), C_i = cosine_integrals"
)


@dataclasses.dataclass(frozen=True, eq=False)
class ProbeExport:
    """An exported probe folder (`probeopt export`, `export_probe`), in memory.

    Probe frame: mm, origin at the probe centre, the design's ENU axes (x East, y North, z Up).

    - `tables`: the tables.json document (schema `probeopt.tables/1`; see docs/formats.md).
    - `meshes`: {"kernel", "shell_top", "shell_bottom", "base"}: trimesh.Trimesh, mm, probe
      frame (kernel.stl, shell_top.stl, shell_bottom.stl, base.stl and together probe.3mf;
      "base" is absent from exports written before the mount had one).
    - `marker`: (H, W) uint8, the ChArUco page at 10 px/mm (marker.png; marker.pdf at the true
      size ``tables["marker"]["page_mm"]``).
    - `preview`: (H, W, 3) uint8 BGR, preview.png.
    - `response`: the simulated `Response` (response.npz + response.json), or None.
    - `files`: {file name: bytes} of further files written as given, such as the PRT tables
      that `probeopt.prt.with_tables` adds (tables.npz, lookup maps, shader snippets).

    `save(path)` writes the folder; `ProbeExport.load(path)` reads it back.
    """

    tables: dict
    meshes: Mapping
    marker: UInt8[np.ndarray, "h w"]
    preview: UInt8[np.ndarray, "h2 w2 3"]
    response: Response | None = None
    files: Mapping = dataclasses.field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self):
        if self.tables.get("schema") != TABLES_SCHEMA:
            raise ValueError(
                f"`tables` must have schema {TABLES_SCHEMA!r}, got {self.tables.get('schema')!r}"
            )
        missing = [p for p in MESH_PARTS if p not in self.meshes and p not in _OPTIONAL_PARTS]
        if missing:
            raise ValueError(f"`meshes` lacks the parts {missing}")
        clash = set(self.files) & {*FILES, *RESPONSE_FILES}
        if clash:
            raise ValueError(f"`files` must not hold the export's own files, got {sorted(clash)}")
        if self.response is not None and self.response.sunlight is None:
            # The exact sun response needs the meshes, which the export holds.
            object.__setattr__(
                self, "response", dataclasses.replace(self.response, sunlight=self._sunlight())
            )

    def _sunlight(self):
        from ._sunlight import PrintedSun

        cells = self.tables["cells"]
        normals = np.array([c.get("patch_normal", c["normal"]) for c in cells], np.float64)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        r = self.response
        return PrintedSun(
            self.meshes,
            normals,
            np.array([c["patch_center_mm"] for c in cells], np.float64),
            float(cells[0]["patch_radius_mm"]),
            None if r.page is None else float(self.tables["assembly"]["foot_plane_z_mm"]),
            r.page_albedo,
            np.asarray(r.directions, np.float64),
            np.asarray(r.weights, np.float64),
        )

    @property
    def name(self) -> str:
        return str(self.tables["design"]["name"])

    @property
    def k(self) -> int:
        return len(self.tables["cells"])

    @property
    def design(self) -> ProbeDesign:
        """The design it was exported from: tables.json's cell generators and patch normals
        (ENU) and name (the design's prior and provenance are not part of an export)."""
        cells = self.tables["cells"]
        directions = np.array([c["direction"] for c in cells], np.float64)
        normals = np.array([c.get("patch_normal", c["normal"]) for c in cells], np.float64)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        camera = self.tables.get("observability", {}).get("camera_elevation_deg")
        if camera is None:
            return ProbeDesign(directions, normals, name=self.name)
        return ProbeDesign(directions, normals, name=self.name, camera_elevation_deg=tuple(camera))

    @property
    def parts(self) -> tuple[str, ...]:
        """The printed parts it holds, of `MESH_PARTS`."""
        return tuple(p for p in MESH_PARTS if p in self.meshes)

    @property
    def names(self) -> tuple[str, ...]:
        """Every file name `save` writes."""
        absent = {f"{p}.stl" for p in MESH_PARTS if p not in self.meshes}
        own = tuple(n for n in FILES if n not in absent)
        own += RESPONSE_FILES if self.response is not None else ()
        return own + tuple(sorted(self.files))

    def save(self, path: "str | os.PathLike[str]", *, force: bool = False) -> dict:
        """Write the folder ``path`` atomically as a whole (`probeopt._atomic.atomic_folder`).

        **Returns:** {file name: path}. **Raises:** `FileExistsError` when ``path`` exists and
        is not empty, unless ``force`` (it is then replaced).
        """
        out = Path(path)
        with atomic_folder(out, force=force) as staging:
            self._write(staging)
        return {name: out / name for name in self.names}

    def _write(self, folder: Path) -> None:
        from ._pdf import write_image_pdf
        from ._threemf import write_3mf

        for part in self.parts:
            self.meshes[part].export(folder / f"{part}.stl")
        write_3mf(
            folder / "probe.3mf",
            [(name, _MATERIALS[name], self.meshes[name]) for name in self.parts],
        )
        (folder / "tables.json").write_text(encode_json(self.tables), encoding="utf-8")
        _write_png(folder / "marker.png", self.marker)
        write_image_pdf(folder / "marker.pdf", self.marker, *self.tables["marker"]["page_mm"])
        _write_png(folder / "preview.png", self.preview)
        if self.response is not None:
            report = response_json(self.response, self.tables["margin_bound_deg"])
            (folder / "response.json").write_text(encode_json(report), encoding="utf-8")
            optional = {
                name: getattr(self.response, name)
                for name in RESPONSE_OPTIONAL
                if getattr(self.response, name) is not None
            }
            np.savez_compressed(
                folder / "response.npz",
                **{name: getattr(self.response, name) for name in RESPONSE_ARRAYS},
                **optional,
            )
        for name, data in self.files.items():
            (folder / name).write_bytes(data)

    @classmethod
    def load(cls, path: "str | os.PathLike[str]") -> "ProbeExport":
        """Read an exported folder: every file `save` writes; any other (non-hidden) file of
        the folder is kept in `files`.

        **Raises:** `ValueError` naming the folder or file when it is not such an export.
        """
        import cv2

        root = Path(path)
        tables = load_tables(root)
        meshes = {
            part: _load_mesh(root / f"{part}.stl")
            for part in MESH_PARTS
            if part not in _OPTIONAL_PARTS or (root / f"{part}.stl").is_file()
        }
        images = {}
        for name in ("marker.png", "preview.png"):
            image = cv2.imread(str(root / name), cv2.IMREAD_UNCHANGED)
            if image is None:
                raise ValueError(f"cannot read {str(root / name)!r}")
            images[name] = image
        response = load_response(root) if (root / "response.npz").is_file() else None
        own = {*FILES, *RESPONSE_FILES}
        files = {
            p.name: p.read_bytes()
            for p in sorted(root.iterdir())
            if p.is_file() and p.name not in own and not p.name.startswith(".")
        }
        return cls(
            tables=tables,
            meshes=meshes,
            marker=images["marker.png"],
            preview=images["preview.png"],
            response=response,
            files=MappingProxyType(files),
        )

    def arrays(self, name: str) -> dict | None:
        """The arrays of the NPZ file ``name`` in `files` (e.g. "tables.npz"), or None."""
        if name not in self.files:
            return None
        with np.load(io.BytesIO(self.files[name])) as data:
            return {key: np.asarray(data[key]) for key in data.files}


def encode_json(document: dict) -> str:
    """The text of the folder's JSON files (one indent per level, as always written)."""
    return json.dumps(document, indent=1)


def load_tables(folder: "str | os.PathLike[str]") -> dict:
    """The tables.json document of ``folder`` (schema checked).

    **Raises:** `ValueError` naming the file when it is missing, unreadable or of another schema.
    """
    path = Path(folder) / "tables.json"
    if not path.is_file():
        raise ValueError(
            f"folder {str(Path(folder))!r} has no tables.json; give the folder that "
            "`probeopt export` wrote"
        )
    try:
        tables = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ValueError(f"cannot read {str(path)!r}: {e}") from None
    if not isinstance(tables, dict) or tables.get("schema") != TABLES_SCHEMA:
        schema = tables.get("schema") if isinstance(tables, dict) else None
        raise ValueError(f"{str(path)!r} has schema {schema!r}, expected {TABLES_SCHEMA!r}")
    return tables


def save_tables(document: dict, folder: "str | os.PathLike[str]") -> Path:
    """Write ``document`` as ``folder``/tables.json alone, atomically (`probeopt._atomic`): for
    a folder that holds tables but no export; `ProbeExport.save` writes it in an export."""
    if document.get("schema") != TABLES_SCHEMA:
        raise ValueError(
            f"`document` must have schema {TABLES_SCHEMA!r}, got {document.get('schema')!r}"
        )
    path = Path(folder) / "tables.json"
    write_text(path, encode_json(document))
    return path


def load_response(path: "str | os.PathLike[str]") -> Response:
    """The `Response` stored in an export: ``path`` is the folder or its response.npz; the
    arrays come from response.npz, leakage, loss, margins, rays and seconds from response.json.

    **Raises:** `ValueError` naming the file when it is missing or not such a file.
    """
    npz = _response_npz(path)
    folder, report = npz.parent, npz.parent / "response.json"
    try:
        with np.load(npz) as data:
            arrays = {name: np.asarray(data[name]) for name in RESPONSE_ARRAYS}
            arrays |= {name: np.asarray(data[name]) for name in RESPONSE_OPTIONAL if name in data}
        doc = json.loads(report.read_text(encoding="utf-8"))
        if doc.get("schema") not in RESPONSE_SCHEMAS:
            raise ValueError(f"schema {doc.get('schema')!r}, expected one of {RESPONSE_SCHEMAS}")
        fit = doc.get("calibration", {})
        patches, summary = doc["patches"], doc["summary"]
        per_patch = {
            key: np.array([patch[key] for patch in patches], dtype=np.float64)
            for key in ("leakage", "loss", "margin_deg")
        }
        return Response(
            **arrays,
            **per_patch,
            rays=int(summary["rays"]),
            seconds=float(summary["seconds"]),
            page_albedo=(doc.get("page") or {}).get("albedo"),
            ground_albedo=(doc.get("page") or {}).get("ground_albedo"),
            calibration_fit=str(fit.get("fit", "white")),
            calibration_priors=fit.get("priors"),
        )
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"cannot read the probe response in {str(folder)!r}: {e}") from None


def load_calibration(path: "str | os.PathLike[str]") -> np.ndarray:
    """The calibration Q (k, k), float64, of an export's response.npz (``path``: the file or
    its folder), the one array that `probeopt.prt.basis_tables` needs.

    **Raises:** `ValueError` naming the file when it is missing or has no `calibration`.
    """
    npz = _response_npz(path)
    if not npz.is_file():
        raise ValueError(f"no fabrication response at {str(npz)!r}")
    with np.load(npz) as data:
        if "calibration" not in data:
            raise ValueError(f"{str(npz)!r} has no `calibration` array")
        return np.asarray(data["calibration"], dtype=np.float64)


def _response_npz(path: "str | os.PathLike[str]") -> Path:
    p = Path(path)
    return p / "response.npz" if p.is_dir() else p


def response_json(r: Response, margin_bound_deg: float) -> dict:
    """The response.json document of ``r`` (schema `RESPONSE_SCHEMA`, probeopt.response/2)."""
    patches = [
        {
            "cell": i,
            "leakage": float(r.leakage[i]),
            "loss": float(r.loss[i]),
            "margin_deg": float(r.margin_deg[i]),
            "response_sr": float(r.matrix[i].sum()),
            "ideal_sr": float(r.cosine_integrals[i]),
        }
        for i in range(len(r.matrix))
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
            "margin_bound_deg": margin_bound_deg,
            "rays": int(r.rays),
            "seconds": float(r.seconds),
        },
        "page": (
            None
            if r.page is None
            else {
                "albedo": r.page_albedo,
                "ground_albedo": r.ground_albedo,
                "model": "infinite Lambertian plane at the foot plane",
            }
        ),
        "calibration": {
            "file": "response.npz",
            "arrays": list(RESPONSE_ARRAYS)
            + [name for name in RESPONSE_OPTIONAL if getattr(r, name) is not None],
            "fit": r.calibration_fit,
            "priors": r.calibration_priors,
            "formulation": _RESPONSE_FORMULATION,
        },
    }


def _load_mesh(path: Path):
    import trimesh

    if not path.is_file():
        raise ValueError(f"export folder {str(path.parent)!r} has no {path.name}")
    try:
        return trimesh.load(path, process=False, force="mesh")
    except Exception as e:  # trimesh raises many types for bad files
        raise ValueError(f"cannot read {str(path)!r}: {e}") from None


def _write_png(path: Path, image: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")
