"""Why the stem leans: its tilt, the foot's offset and the sentence that explains them.

`build_solids` runs the stem from the centre through the lowest Voronoi vertex v of the design
(the lowest point where three cells meet). A Voronoi vertex is as far from the nearby cell
directions as the sphere allows, so the stem leaves the shell between the tunnels of three
cells and hides the corner of their views instead of the middle of one cell's view (cells are
looked through along their directions d_i); the lowest vertex keeps the probe upright over its
foot. Straight down would do only when a vertex lies at the nadir, so the stem usually leans and
the foot, where the probe stands on the marker board, is beside the centre rather than under it.
"""

import math

import numpy as np


def stem_geometry(stem_direction: np.ndarray, foot: np.ndarray) -> dict:
    """The stem's tilt from straight down (degrees), the azimuth it leans towards (degrees,
    clockwise from North) and the foot's horizontal offset from the probe centre (mm), from its
    unit direction (3,) and the foot point (3,) mm in the probe frame (x East, y North, z Up)."""
    v = np.asarray(stem_direction, dtype=np.float64)
    f = np.asarray(foot, dtype=np.float64)
    tilt = math.degrees(math.acos(float(np.clip(-v[2], -1.0, 1.0))))
    azimuth = math.degrees(math.atan2(v[0], v[1])) % 360.0
    return {
        "stem_tilt_deg": tilt,
        "stem_azimuth_deg": azimuth,
        "foot_offset_mm": float(math.hypot(f[0], f[1])),
    }


def _compass(azimuth_deg: float) -> str:
    names = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
    return names[round(azimuth_deg / 45.0) % 8]


def stem_note(stem_direction: np.ndarray, foot: np.ndarray) -> str:
    """One sentence for people: how far the stem leans, where the foot is and why."""
    g = stem_geometry(stem_direction, foot)
    return (
        f"The stem leans {g['stem_tilt_deg']:.0f}° from straight down towards "
        f"{_compass(g['stem_azimuth_deg'])} (azimuth {g['stem_azimuth_deg']:.0f}°), so the foot "
        f"stands {g['foot_offset_mm']:.0f} mm to the side of the probe centre: the stem runs "
        "through the design's lowest Voronoi vertex, where three cells meet, so it leaves the "
        "shell between their tunnels and hides only the corner of three cells' views, not the "
        "middle of one; the marker board puts its centre under the foot, not under the probe "
        "centre."
    )
