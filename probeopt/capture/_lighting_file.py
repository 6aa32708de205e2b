"""The reconstructed lighting's file, `probeopt.lighting/1`: the sky, the sun, and what real-time
engines need to shade with them (docs/formats.md).

```json
{"schema": "probeopt.lighting/1", "design": {"name", "k"}, "frame": "...",
 "reconstruction": {...}, "units": "...",
 "cells": [{"cell": 0, "radiance": [r, g, b] | null, "estimated": false}, ...],
 "sky_map": "lighting.sky.exr",
 "sun": {"direction": [x, y, z], "azimuth_deg", "elevation_deg", "irradiance": [r, g, b],
         "detected": true, "note"?: "...", "source": {...}} | null,
 "sh9": [[r, g, b] × 9],
 "engines": {"threejs": {...}, "filament": {...}, "arcore": {...}}}
```

Everything is in the probe frame (the design's ENU axes: x East, y the probe's north mark, z
Up). The sky L̂(ω) = ĉ_{i(ω)} is piecewise constant on the cells and *excludes* the sun, which
is a directional light of normal irradiance Ê (W·m⁻²) at its direction s. A diffuse surface of
albedo ρ and normal n then reflects ρ/π [E_sky(n) + Ê (n·s)⁺] with E_sky(n) = ∫ L̂(ω)(n·ω)⁺ dω.
The sky's SH-9 are its exact projection c_lm = Σ_i P_{lm,i} ĉ_i (`probeopt.prt.
sh_projection_matrix`), converted for each engine by `probeopt.prt.sh_to_engine` (heading 0: the
engines' −Z axis is the probe's north mark; GL = (x East, y Up, z South)). Cells without a value
(unseen under the piecewise reconstruction) count as black in the map and the SH.

The sky map is an equirect EXR beside the JSON (`probeopt.lighting.save_envmap`'s layout:
row 0 at the zenith, centre column towards the north mark). `save_lighting` writes the map
first and renames the JSON into place only after it: a reader that finds the JSON finds its
map, and a failed map leaves no JSON.
"""

import json
import os
from pathlib import Path

import numpy as np

from .._atomic import atomic_path
from ..design import ProbeDesign
from ..model import ReconstructedLighting
from ._sun import ProbeSun

LIGHTING_SCHEMA = "probeopt.lighting/1"
#: Rows of the sky map (width twice that): 1.4° pixels, far finer than any probe's cells
#: (14 cells are ~54° across, 110 cells ~19°), at 0.4 MB of float32 EXR.
SKY_MAP_HEIGHT = 128
#: Luminous efficacy (lm/W) that turns probeopt's broadband irradiance (W·m⁻² per channel,
#: linear Rec.709) into Filament's lux: the direct beam of the clear sun carries ~93–105 lm/W
#: (Littlefair 1985, Lighting Res. Technol. 17(4) 162–182); 100 lm/W. The sky's Filament
#: `IndirectLight` intensity is the same factor, so the sun-to-sky ratio is kept.
LUMINOUS_EFFICACY = 100.0


def _known(lighting: ReconstructedLighting) -> np.ndarray:
    return np.all(np.isfinite(lighting.coefficients), axis=1)


def _sky_coefficients(lighting: ReconstructedLighting) -> np.ndarray:
    return np.where(_known(lighting)[:, None], lighting.coefficients, 0.0)


def sky_envmap(
    design: ProbeDesign, lighting: ReconstructedLighting, *, height: int = SKY_MAP_HEIGHT
):
    """The reconstructed sky (no sun) as an `EnvMap`: each pixel max(ĉ_i, 0) of the cell i that
    holds its centre (`probeopt.partition.nearest_cell`), black where ĉ_i is unknown. A prior's
    linear estimate is the best *shading* estimate and may dip below zero on a cell; a map
    holds radiance, so those channels are 0 there (`negative_cells` in the document)."""
    from ..lighting import EnvMap
    from ..partition import nearest_cell
    from ..sphere import equirect_directions

    d = np.asarray(equirect_directions(height), np.float64)
    cells = nearest_cell(d, np.asarray(design.directions, np.float64))
    return EnvMap(np.maximum(_sky_coefficients(lighting), 0.0)[cells])


def sky_sh9(design: ProbeDesign, lighting: ReconstructedLighting) -> np.ndarray:
    """(9, 3) the sky's real orthonormal SH (l ≤ 2, l-major, ENU): c = P ĉ, P the exact
    projection of the cells (`probeopt.prt.sh_projection_matrix`)."""
    from ..prt import sh_projection_matrix

    p = sh_projection_matrix(np.asarray(design.directions, np.float64), 2)
    return p @ _sky_coefficients(lighting)


def _colour(e: np.ndarray) -> tuple[list, float]:
    """(linear RGB with its largest channel 1, that largest channel): colour × intensity = e."""
    peak = float(np.max(e))
    return ([float(v) for v in e / peak] if peak > 0 else [1.0, 1.0, 1.0]), max(peak, 0.0)


def engine_lighting(
    sh9: np.ndarray, sun_direction: np.ndarray | None, sun_irradiance: np.ndarray
) -> dict:
    """The engines' lighting from the sky's SH-9 `sh9` (9, 3) (radiance, ENU) and a sun of
    normal irradiance `sun_irradiance` (3,) W·m⁻² at the ENU unit `sun_direction` (None or
    zero irradiance: no directional light). See docs/formats.md for each engine's use."""
    from ..prt import enu_to_gl, sh_to_engine

    e = np.asarray(sun_irradiance, np.float64)
    lit = sun_direction is not None and float(np.max(e)) > 0
    gl = None if not lit else enu_to_gl(0.0) @ np.asarray(sun_direction, np.float64)
    colour, peak = _colour(e)
    frame = "GL world: x East, y Up, z South (-Z is the probe's north mark)"
    threejs = {
        "frame": frame,
        "light_probe_sh": sh_to_engine(sh9, "threejs").tolist(),
        "directional_light": None
        if not lit
        else {"position": gl.tolist(), "color": colour, "intensity": peak},
    }
    filament = {
        "frame": frame,
        "indirect_light": {
            "irradiance_sh": sh_to_engine(sh9, "filament").tolist(),
            "intensity": LUMINOUS_EFFICACY,
        },
        "sun": None
        if not lit
        else {
            "type": "SUN",
            "direction": (-gl).tolist(),
            "color": colour,
            "intensity_lux": LUMINOUS_EFFICACY * peak,
        },
    }
    arcore = {
        "frame": frame,
        "ambient_spherical_harmonics": sh_to_engine(sh9, "arcore").tolist(),
        "main_light_direction": None if not lit else gl.tolist(),
        "main_light_intensity": [float(v) for v in e] if lit else [0.0, 0.0, 0.0],
    }
    return {"threejs": threejs, "filament": filament, "arcore": arcore}


def _sun_entry(lighting: ReconstructedLighting, sun: ProbeSun | None) -> dict | None:
    if sun is None:
        return None
    entry = {
        "direction": [float(v) for v in sun.direction],
        "azimuth_deg": sun.azimuth_deg,
        "elevation_deg": sun.elevation_deg,
        "irradiance": [float(v) for v in lighting.sun_irradiance],
        "detected": bool(lighting.sun_detected),
    }
    if not lighting.sun_detected:
        entry["irradiance"] = [0.0, 0.0, 0.0]
        if not sun.above_horizon:
            note = f"below the horizon (elevation {sun.elevation_deg:.2f}°): no sun term"
        elif lighting.sun_direction is None:
            name = lighting.reconstruction.get("name")
            note = f"the {name!r} reconstruction has no sun term (its light is in the cells)"
        else:
            note = (
                "not detected: its cell's patch barely faces it, or that cell reads no brighter "
                "than its neighbours predict (a cloud over the sun): no sun term"
            )
        entry["note"] = note
    entry["source"] = sun.source
    return entry


def lighting_document(
    design: ProbeDesign,
    lighting: ReconstructedLighting,
    *,
    sun: ProbeSun | None,
    sky_map: str,
    extra: dict | None = None,
) -> dict:
    """The `probeopt.lighting/1` document (see the module docstring); `extra`: further
    top-level keys (e.g. where the readings came from)."""
    known = _known(lighting)
    cells = [
        {
            "cell": i,
            "radiance": [float(v) for v in lighting.coefficients[i]] if known[i] else None,
            "estimated": bool(lighting.estimated[i]),
        }
        for i in range(design.k)
    ]
    sh9 = sky_sh9(design, lighting)
    sky = _sky_coefficients(lighting)
    entry = _sun_entry(lighting, sun)
    direct = None if entry is None or not entry["detected"] else sun.direction
    e = lighting.sun_irradiance if direct is not None else np.zeros(3)
    return {
        "schema": LIGHTING_SCHEMA,
        "design": {"name": design.name, "k": design.k},
        "frame": "probe frame, ENU: x East, y the probe's north mark, z Up",
        "reconstruction": lighting.reconstruction,
        "units": (
            "cell radiance W sr^-1 m^-2 (the sky, without the sun), sun irradiance W m^-2 at "
            "normal incidence, linear Rec.709 RGB (times the capture's exposure scale)"
        ),
        "cells": cells,
        "unknown_cells": [int(i) for i in np.flatnonzero(~known)],
        "negative_cells": [int(i) for i in np.flatnonzero(np.any(sky < 0, axis=1))],
        "sky_map": sky_map,
        "sun": entry,
        "sh9": sh9.tolist(),
        "sh_note": "real orthonormal SH of the sky (l-major, ENU), exact projection of the cells",
        "engines": engine_lighting(sh9, direct, e),
        **(extra or {}),
    }


def sky_map_name(path: str | os.PathLike) -> str:
    """The sky map's file name beside the lighting JSON `path`: `<stem>.sky.exr`."""
    return Path(path).with_suffix("").name + ".sky.exr"


def save_lighting(
    path: str | os.PathLike,
    design: ProbeDesign,
    lighting: ReconstructedLighting,
    *,
    sun: ProbeSun | None = None,
    height: int = SKY_MAP_HEIGHT,
    extra: dict | None = None,
) -> dict:
    """Write the lighting JSON `path` and its sky map `<stem>.sky.exr` beside it, atomically
    (the map is renamed into place first, the JSON last; see the module docstring). Returns
    the document written."""
    from ..lighting import save_envmap
    from ..lighting.images import check_format_available

    path = Path(path)
    exr = path.with_name(sky_map_name(path))
    check_format_available(exr)
    document = lighting_document(design, lighting, sun=sun, sky_map=exr.name, extra=extra)
    text = json.dumps(document, indent=1, allow_nan=False) + "\n"
    env = sky_envmap(design, lighting, height=height)
    with atomic_path(path) as tmp_json:
        with atomic_path(exr) as tmp_exr:
            save_envmap(tmp_exr, env)
            tmp_json.write_text(text, encoding="utf-8")
    return document


def lighting_summary(document: dict) -> str:
    """One line per fact: the sun's irradiance and which cells were estimated."""
    lines = [f"reconstruction: {document['reconstruction'].get('name')}"]
    sun = document["sun"]
    if sun is None:
        lines.append(
            "sun: none in this lighting (its direction in the probe frame needs --time, "
            "--lat, --lon and --heading, or --sun-azimuth and --sun-elevation)"
        )
    elif sun["detected"]:
        e = sun["irradiance"]
        lines.append(
            f"sun: azimuth {sun['azimuth_deg']:.2f}°, elevation {sun['elevation_deg']:.2f}° "
            f"(probe frame), irradiance {e[0]:.4g} {e[1]:.4g} {e[2]:.4g} W/m^2 (RGB)"
        )
    else:
        lines.append(
            f"sun: azimuth {sun['azimuth_deg']:.2f}°, elevation {sun['elevation_deg']:.2f}°, "
            f"{sun['note']}"
        )
    estimated = [c["cell"] for c in document["cells"] if c["estimated"]]
    unknown = document["unknown_cells"]
    lines.append(f"estimated cells: {estimated if estimated else 'none'}")
    if unknown:
        lines.append(f"unknown cells (black in the sky map): {unknown}")
    if document["negative_cells"]:
        lines.append(
            f"cells whose estimate dips below 0 (0 in the sky map; kept in the cells and the "
            f"SH, which shade linearly): {document['negative_cells']}"
        )
    lines.append(f"sky map: {document['sky_map']}")
    return "\n".join(lines)
