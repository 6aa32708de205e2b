"""The lighting a viewer page shows: a `probeopt.lighting/1` document, read from a file or made
from an environment as an ideal (or printed) probe would read it."""

import json
import os
from pathlib import Path

import numpy as np

from ..capture import LIGHTING_SCHEMA, ProbeSun, given_sun
from ..design import ProbeDesign
from ..fabricate import Response
from ..model import AbstractReconstruction, ReconstructedLighting
from ..render import Lighting, reconstructed_probe_lighting


def load_lighting_document(path: "str | os.PathLike[str]", *, k: int) -> dict:
    """The `probeopt.lighting/1` document at `path` (`probeopt reconstruct`/`capture`).

    **Raises:** `ValueError` naming the file when it is unreadable, of another schema, or for a
    design of another k."""
    p = Path(path)
    try:
        document = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ValueError(f"cannot read lighting {str(p)!r}: {error}") from None
    if not isinstance(document, dict) or document.get("schema") != LIGHTING_SCHEMA:
        raise ValueError(f"{str(p)!r} is not a {LIGHTING_SCHEMA} file")
    cells = document.get("cells")
    if not isinstance(cells, list) or len(cells) != k:
        n = len(cells) if isinstance(cells, list) else "no"
        raise ValueError(f"lighting {str(p)!r} has {n} cells, the probe has k = {k}")
    return document


def environment_reconstruction(
    design: ProbeDesign,
    lighting: Lighting,
    reconstruction: AbstractReconstruction,
    *,
    response: Response | None = None,
) -> tuple[ReconstructedLighting, ProbeSun | None]:
    """What a probe of `design` reads under `lighting` and `reconstruction` makes of it
    (`probeopt.render.reconstructed_probe_lighting`: ideal, or through the printed
    `response`), and the lighting's sun in the probe frame (heading 0: the environment's ENU),
    None without one: the arguments of `probeopt.capture.save_lighting`."""
    made = reconstructed_probe_lighting(design, lighting, reconstruction, response=response)
    if not lighting.has_sun:
        return made, None
    s = np.asarray(lighting.sun.direction, dtype=np.float64)
    azimuth = float(np.degrees(np.arctan2(s[0], s[1])))
    elevation = float(np.degrees(np.arcsin(np.clip(s[2], -1.0, 1.0))))
    return made, given_sun(azimuth, elevation)


def lighting_coefficients(document: dict) -> np.ndarray:
    """(k, 3) the sky's cell radiances ĉ of a lighting document, 0 where unknown (null)."""
    rows = [c["radiance"] if c["radiance"] is not None else [0.0] * 3 for c in document["cells"]]
    return np.asarray(rows, dtype=np.float64)


def lighting_sun(document: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """(s ENU unit (3,), Ê (3,) W·m⁻²) of a lighting document's detected sun, else None."""
    sun = document.get("sun")
    if not sun or not sun.get("detected"):
        return None
    return np.asarray(sun["direction"], np.float64), np.asarray(sun["irradiance"], np.float64)
