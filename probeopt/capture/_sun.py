"""The sun in the probe's frame: from the capture's instant and site, and the probe's heading.

The probe frame is the design's ENU frame as printed: x towards the probe's East, y towards its
*north mark*, z Up. A probe set down with its north mark pointing `heading_deg` h east of true
North (clockwise seen from above) sees a world azimuth A at A − h: the sun at true azimuth A_s
(`probeopt.solar.sun_position`, apparent elevation e) is at

    s = (sin(A_s − h) cos e, cos(A_s − h) cos e, sin e)

in the probe frame. With h = 0 the probe frame is the site's ENU frame.
"""

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class ProbeSun:
    """The sun as a probe saw it.

    - `direction`: (3,) unit vector towards the sun, probe frame (ENU of the probe).
    - `azimuth_deg`, `elevation_deg`: its azimuth (from the north mark through East) and its
      apparent elevation in the probe frame, degrees.
    - `source`: how it was found: {"from": "spa", "time", "latitude", "longitude",
      "heading_deg", "true_azimuth_deg"} or {"from": "given"} (azimuth and elevation given in
      the probe frame).
    """

    direction: np.ndarray
    azimuth_deg: float
    elevation_deg: float
    source: dict

    @property
    def above_horizon(self) -> bool:
        return self.elevation_deg > 0.0

    def describe(self) -> dict:
        return {
            "direction": [float(v) for v in self.direction],
            "azimuth_deg": self.azimuth_deg,
            "elevation_deg": self.elevation_deg,
            **self.source,
        }


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])


def _wrap(azimuth_deg: float) -> float:
    return float((azimuth_deg + 180.0) % 360.0 - 180.0)


def given_sun(azimuth_deg: float, elevation_deg: float) -> ProbeSun:
    """The sun at `azimuth_deg` (from the north mark through East) and `elevation_deg` above
    the horizon, both already in the probe frame."""
    for name, value in (("azimuth_deg", azimuth_deg), ("elevation_deg", elevation_deg)):
        if not math.isfinite(value):
            raise ValueError(f"`{name}` must be finite, got {value!r}")
    if not -90.0 <= elevation_deg <= 90.0:
        raise ValueError(f"`elevation_deg` must lie in [-90, 90], got {elevation_deg!r}")
    az = _wrap(azimuth_deg)
    return ProbeSun(_direction(az, elevation_deg), az, float(elevation_deg), {"from": "given"})


def probe_sun(
    time: np.datetime64, latitude: float, longitude: float, *, heading_deg: float
) -> ProbeSun:
    """The sun at the UTC instant `time` (`probeopt.solar.parse_time`) seen from the site
    (`latitude` degrees north, `longitude` degrees east) by a probe whose north mark points
    `heading_deg` east of true North (see the module docstring): the SPA's azimuth A_s and
    apparent elevation, the azimuth turned to A_s − h."""
    from ..solar import sun_position

    if not math.isfinite(heading_deg):
        raise ValueError(f"`heading_deg` must be finite, got {heading_deg!r}")
    pos = sun_position(np.asarray([time], "datetime64[us]"), latitude, longitude)
    true_az = float(np.asarray(pos.azimuth)[0])
    elevation = float(np.asarray(pos.apparent_elevation)[0])
    az = _wrap(true_az - heading_deg)
    stamp = str(np.datetime_as_string(np.datetime64(time, "s"), unit="s")) + "Z"
    source = {
        "from": "spa",
        "time": stamp,
        "latitude": float(latitude),
        "longitude": float(longitude),
        "heading_deg": float(heading_deg),
        "true_azimuth_deg": _wrap(true_az),
    }
    return ProbeSun(_direction(az, elevation), az, elevation, source)
