"""The versioned JSON design file, ``probeopt.design/1``.

.. code-block:: json

    {"schema": "probeopt.design/1",
     "name": "14d",
     "directions": [[x, y, z], ...],
     "normals": [[x, y, z], ...],
     "camera_elevation_deg": [15, 90],
     "prior": {...},
     "provenance": {...}}

Only ``schema`` and ``directions`` are required, so a user can write a design by hand. Vectors are
unit, in the ENU frame (x East, y North, z Up). ``normals`` default to the cells' mean directions;
``camera_elevation_deg``, the camera elevations the probe is photographed from, to 15°–90°.
"""

import json
import os
import pathlib
from typing import Any

import numpy as np

from .._atomic import write_text
from ._design import ProbeDesign
from ._observability import CAMERA_ELEVATION_DEG
from ._validate import check_vectors, validate_design

SCHEMA = "probeopt.design/1"
_KEYS = {"schema", "name", "directions", "normals", "camera_elevation_deg", "prior", "provenance"}


class DesignFileError(ValueError):
    """A design file that cannot be read or does not describe a valid design."""


def _vectors(obj: dict[str, Any], key: str) -> np.ndarray:
    value = obj[key]
    if not isinstance(value, list) or not all(
        isinstance(v, list)
        and len(v) == 3
        and all(isinstance(c, int | float) and not isinstance(c, bool) for c in v)
        for v in value
    ):
        raise ValueError(f"`{key}` must be a list of [x, y, z] number triples")
    return np.asarray(value, dtype=np.float64).reshape(-1, 3)


def design_from_json(obj: Any, *, default_name: str = "custom") -> ProbeDesign:
    """Build and validate a `ProbeDesign` from a parsed ``probeopt.design/1`` object."""
    if not isinstance(obj, dict):
        raise ValueError(f"a design must be a JSON object, got {type(obj).__name__}")
    schema = obj.get("schema")
    if schema != SCHEMA:
        raise ValueError(f"`schema` must be {SCHEMA!r}, got {schema!r}")
    unknown = sorted(set(obj) - _KEYS)
    if unknown:
        raise ValueError(f"unknown key {unknown[0]!r}; expected keys are {sorted(_KEYS)}")
    if "directions" not in obj:
        raise ValueError("`directions` is required: a list of [x, y, z] unit vectors")
    directions = _vectors(obj, "directions")
    if directions.shape[0] < 4:
        raise ValueError(f"`directions` must hold k >= 4 vectors, got k = {directions.shape[0]}")
    normals = None
    if obj.get("normals") is not None:
        normals = _vectors(obj, "normals")
        if normals.shape != directions.shape:
            raise ValueError(
                f"`normals` must hold one vector per direction ({directions.shape[0]}), "
                f"got {normals.shape[0]}"
            )
    name = obj.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise ValueError(f"`name` must be a non-empty string, got {name!r}")
    for key in ("prior", "provenance"):
        if obj.get(key) is not None and not isinstance(obj[key], dict):
            raise ValueError(f"`{key}` must be a JSON object, got {type(obj[key]).__name__}")
    # The partition (and so the default normals) is only defined for valid directions.
    check_vectors("directions", directions)
    camera = obj.get("camera_elevation_deg", CAMERA_ELEVATION_DEG)
    if isinstance(camera, bool) or not (
        isinstance(camera, list | tuple)
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in camera)
    ):
        raise ValueError(
            f"`camera_elevation_deg` must be a list [lo, hi] of degrees, got {camera!r}"
        )
    design = ProbeDesign(
        directions,
        normals,
        name=name,
        prior=obj.get("prior"),
        provenance=obj.get("provenance"),
        camera_elevation_deg=tuple(camera),
    )
    return validate_design(design)


def design_to_json(design: ProbeDesign) -> dict[str, Any]:
    """The ``probeopt.design/1`` object of ``design`` (plain Python types)."""
    obj: dict[str, Any] = {
        "schema": SCHEMA,
        "name": design.name,
        "directions": np.asarray(design.directions, dtype=np.float64).tolist(),
        "normals": np.asarray(design.normals, dtype=np.float64).tolist(),
        "camera_elevation_deg": list(design.camera_elevation_deg),
    }
    if design.prior is not None:
        obj["prior"] = design.prior.to_json()
    obj["provenance"] = design.provenance.to_json()
    return obj


def load_design(path: str | os.PathLike) -> ProbeDesign:
    """Read and validate a design file. Errors are `DesignFileError` naming the file."""
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DesignFileError(f"{path}: no such design file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DesignFileError(f"{path}: cannot read design file: {e}") from None
    try:
        obj = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise DesignFileError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
    except ValueError as e:
        raise DesignFileError(f"{path}: {e}") from None
    try:
        return design_from_json(obj, default_name=path.stem)
    except ValueError as e:
        raise DesignFileError(f"{path}: {e}") from None


def _reject_constant(name: str) -> float:
    raise ValueError(f"`{name}` is not a finite number; design files hold finite numbers only")


def save_design(design: ProbeDesign, path: str | os.PathLike) -> None:
    """Write ``design`` to ``path`` as ``probeopt.design/1`` JSON, atomically."""
    write_text(path, json.dumps(design_to_json(design), indent=1) + "\n")
