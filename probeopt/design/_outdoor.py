"""The ``14d-outdoor`` preset: the paper's outdoor heuristic, finer along the day's sun path.

Construction (deterministic):

1. The sun path of the date at the place: apparent sun directions every 2 minutes over the
   local solar day (or the given clock hours), daylight only (`probeopt.solar.sun_path`).
2. ``n_path`` directions (9 of 14 by default) spread along that daylight arc at equal arc-length
   spacing, at the midpoints of ``n_path`` equal pieces of the arc.
3. The other k − ``n_path`` directions cover the rest of the sphere evenly: they minimise the
   Coulomb energy among themselves and against the fixed path directions, starting from the
   k-point minimal-energy code with the points nearest the path removed.
"""

import numpy as np

from ._design import ProbeDesign
from ._spherical_code import minimal_energy_code
from ._validate import validate_design


def _along_arc(points: np.ndarray, n: int, closed: bool) -> np.ndarray:
    """``n`` points at equal arc-length spacing along the polyline ``points`` (m, 3)."""
    if closed:
        points = np.concatenate([points, points[:1]])
    seg = np.arccos(np.clip(np.sum(points[1:] * points[:-1], axis=-1), -1.0, 1.0))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    targets = (np.arange(n) + 0.5) / n * s[-1]
    out = np.stack([np.interp(targets, s, points[:, j]) for j in range(3)], axis=-1)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def outdoor_preset(
    latitude: float,
    longitude: float,
    date: str,
    *,
    hours: tuple[float, float] | None = None,
    tz: str = "UTC",
    k: int = 14,
    n_path: int = 9,
) -> ProbeDesign:
    """The ``14d-outdoor`` design for ``date`` ('YYYY-MM-DD') at ``latitude``, ``longitude``
    (degrees, north and east positive).

    ``hours`` = (H0, H1) limits the arc to those clock hours in the IANA zone ``tz``; without
    it the whole daylight of the local solar day is used. See the module docstring for the
    construction. The design records its sun-path prior, so plots can draw the path.
    """
    from ..solar import local_sun_path

    if not 4 <= k or not 1 <= n_path < k:
        raise ValueError(f"need k >= 4 and 1 <= n_path < k, got k = {k}, n_path = {n_path}")
    path = local_sun_path(latitude, longitude, date, hours=hours, tz=tz, step_minutes=2.0)
    span = f"on {date}" if hours is None else f"on {date} between {hours[0]:g}-{hours[1]:g} h {tz}"
    if not path.has_daylight:
        raise ValueError(
            f"no daylight at latitude {latitude:g}, longitude {longitude:g} {span}: "
            "a sun-path design needs the sun above the horizon"
        )
    sun = np.asarray(path.directions)[np.asarray(path.weights) > 0]
    polar_day = bool(np.asarray(path.daylight_hours) > 23.99) and hours is None
    on_path = _along_arc(sun, n_path, closed=polar_day)
    # Start the free points from the uniform code, less those nearest the path directions.
    uniform = minimal_energy_code(k)
    taken = set()
    for p in on_path:
        order = np.argsort(-(uniform @ p))
        taken.add(int(next(i for i in order if int(i) not in taken)))
    start_free = uniform[[i for i in range(k) if i not in taken]]
    free = minimal_energy_code(k - n_path, fixed=on_path, start=start_free, restarts=1)
    prior = {
        "kind": "sunpath",
        "latitude": float(latitude),
        "longitude": float(longitude),
        "dates": [str(date)],
        "hours": None if hours is None else [float(hours[0]), float(hours[1])],
        "tz": tz,
    }
    design = ProbeDesign(
        np.concatenate([on_path, free]),
        name="14d-outdoor" if k == 14 else f"{k}d-outdoor",
        prior=prior,
        provenance={"preset": "14d-outdoor", "n_path": n_path, "built_by": "probeopt"},
    )
    return validate_design(design)
