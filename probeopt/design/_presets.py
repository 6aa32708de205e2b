"""The paper's hand-made probe designs.

- ``6d``: the six cube-face directions ±x, ±y, ±z (ENU).
- ``14d``: uniform, the 14-point minimal-Coulomb-energy spherical code (Thomson problem; energy
  69.306363297, the published minimum).
- ``14d-indoor``: the paper's indoor heuristic, denser on the upper hemisphere where rooms keep
  their lights and windows: 10 directions spread evenly over the upper hemisphere and 4 over the
  lower (each set is a minimal-energy code of its hemisphere with mirror images in the horizon
  plane), the lower set turned about the vertical to sit between the upper set's directions.
- ``14d-outdoor``: finer along the day's sun path; it needs a place and a date, so it is built by
  `outdoor_preset` in the solar issue's module.
- ``110d``: uniform, a 110-point minimal-energy code (energy 5413.549294, the lowest of the
  deterministic restarts).

The constructions take seconds, so their results are stored in ``presets.json`` beside this
file; the tests rebuild each one and check it matches.
"""

import functools
import json
import pathlib
from typing import Literal

import numpy as np

from .._atomic import write_text
from ._design import ProbeDesign
from ._spherical_code import coulomb_energy, minimal_energy_code
from ._validate import validate_design

PresetName = Literal["6d", "14d", "14d-indoor", "14d-outdoor", "110d"]
PRESET_NAMES: tuple[str, ...] = ("6d", "14d", "14d-indoor", "14d-outdoor", "110d")


def _cube() -> np.ndarray:
    return np.concatenate([np.eye(3), -np.eye(3)])


def _rotate_z(u: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return u @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def _indoor(n_up: int = 10, n_down: int = 4) -> np.ndarray:
    up = minimal_energy_code(n_up, mirror=True)
    down = minimal_energy_code(n_down, mirror=True) * np.array([1.0, 1.0, -1.0])
    # Interleave the two sets: the turn of the lower set that minimises the total energy.
    angles = np.linspace(0.0, 2 * np.pi, 721)[:-1]
    energies = [coulomb_energy(np.concatenate([up, _rotate_z(down, a)])) for a in angles]
    return np.concatenate([up, _rotate_z(down, angles[int(np.argmin(energies))])])


_STORED = pathlib.Path(__file__).with_name("presets.json")


def build_preset_directions(name: str) -> np.ndarray:
    """Run the construction of preset ``name``: seconds for 110d, so `preset` reads the stored
    result instead, which ``tests/test_design.py`` checks against this."""
    builders = {
        "6d": _cube,
        "14d": lambda: minimal_energy_code(14),
        "14d-indoor": _indoor,
        "110d": lambda: minimal_energy_code(110),
    }
    return builders[name]()


def write_stored_presets() -> None:
    """Regenerate ``presets.json`` from the constructions."""
    stored = {n: build_preset_directions(n).tolist() for n in ("6d", "14d", "14d-indoor", "110d")}
    write_text(_STORED, json.dumps(stored) + "\n")


@functools.cache
def _preset_directions(name: str) -> np.ndarray:
    return np.asarray(json.loads(_STORED.read_text(encoding="utf-8"))[name], dtype=np.float64)


def preset(name: PresetName) -> ProbeDesign:
    """The preset design ``name`` (see the module docstring for how each is built).

    Normals are the cells' mean directions. ``14d-outdoor`` needs a place and date: use
    ``probeopt.design.outdoor_preset``.
    """
    if name == "14d-outdoor":
        raise ValueError(
            "preset '14d-outdoor' needs a place and a date: use "
            "probeopt.design.outdoor_preset(latitude, longitude, date) "
            "(CLI: probeopt preset 14d-outdoor --lat LAT --lon LON --date YYYY-MM-DD)"
        )
    if name not in PRESET_NAMES:
        raise ValueError(f"unknown preset {name!r}; expected one of {', '.join(PRESET_NAMES)}")
    directions = _preset_directions(name).copy()
    return validate_design(
        ProbeDesign(directions, name=name, provenance={"preset": name, "built_by": "probeopt"})
    )
