"""Where the probe stands on its board: an offset and a yaw from the printed footprint.

Board frame (OpenCV's, `probeopt.capture.Pose`): x right, y down the page, z into the page, mm.
The export places the probe's foot at f (`ProbeFiles.foot_on_board`, the centre of the
printed footprint) with probe → board transform T (tables.json `probe_to_marker`). A probe
put down by hand stands at

    T' = P T,   P(X) = R_z(ψ) (X − f) + f + (Δx, Δy, 0),

the foot moved by the offset (Δx, Δy) and the probe turned by the yaw ψ about the vertical
through its foot. R_z(ψ) turns the board's x towards its y; seen from above (against z) that
is clockwise: a positive yaw turns the probe's North towards East.
"""

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class Placement:
    """The probe's placement on its board (module docstring): `offset_mm` (Δx, Δy), board
    frame (x right, y down the page), mm; `yaw_deg` ψ, degrees, clockwise seen from above.
    ``Placement()`` is the printed footprint exactly."""

    offset_mm: tuple[float, float] = (0.0, 0.0)
    yaw_deg: float = 0.0

    @classmethod
    def from_vector(cls, p: np.ndarray) -> "Placement":
        """From (Δx mm, Δy mm, ψ degrees)."""
        return cls((float(p[0]), float(p[1])), float(p[2]))

    def vector(self) -> np.ndarray:
        """(3,) (Δx mm, Δy mm, ψ degrees)."""
        return np.array([*self.offset_mm, self.yaw_deg], dtype=np.float64)

    @property
    def distance_mm(self) -> float:
        """|(Δx, Δy)|, mm."""
        return float(math.hypot(*self.offset_mm))

    def transform(self, pivot: np.ndarray) -> np.ndarray:
        """(4, 4) P, board → board, mm, for the foot at ``pivot`` (2,) mm (board frame)."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        out = np.eye(4)
        out[:2, :2] = [[c, -s], [s, c]]
        f = np.asarray(pivot, dtype=np.float64)
        out[:2, 3] = f - out[:2, :2] @ f + np.asarray(self.offset_mm, dtype=np.float64)
        return out

    def probe_to_board(self, nominal: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """(4, 4) T' = P T for the export's ``nominal`` probe → board T (4, 4), mm."""
        return self.transform(pivot) @ np.asarray(nominal, dtype=np.float64)

    def describe(self) -> str:
        """'1.2 mm (x +1.0, y −0.7 mm) and +2.1° of yaw'."""
        # round(−0.04, 1) is −0.0; adding 0.0 makes it 0.0, printed "+0.0".
        dx, dy, yaw = (round(float(v), 1) + 0.0 for v in (*self.offset_mm, self.yaw_deg))
        return (
            f"{self.distance_mm:.1f} mm (x {dx:+.1f}, y {dy:+.1f} mm on the board) and "
            f"{yaw:+.1f}° of yaw"
        )


@dataclasses.dataclass(frozen=True)
class PlacementEstimate:
    """The placement `capture` read the patches at, and how it was found.

    - `placement`: the joint estimate over all frames (or the one given).
    - `estimated`: False when the placement was given (`capture(placement=...)`).
    - `per_frame`: one `Placement` per registered frame (`labels`), None where the frame
      matched no patch; `yaw_free`: whether the frame fixed its yaw itself (two or more
      patches matched), else its yaw is the joint one and only its offset is its own.
    - `matches`: the patches matched in each registered frame's final pass.
    - `rms_px`: RMS of the joint fit's patch residuals, px.
    """

    placement: Placement
    estimated: bool = False
    per_frame: tuple = ()
    labels: tuple = ()
    matches: tuple = ()
    yaw_free: tuple = ()
    rms_px: float | None = None

    def spread(self) -> tuple[float | None, float | None]:
        """(offset mm, yaw °): the per-frame estimates' standard deviations (offset: the root
        of the summed variances of Δx and Δy; yaw: over the frames that fixed their own);
        None below two such frames."""
        rows = np.array([p.vector() for p in self.per_frame if p is not None]).reshape(-1, 3)
        yaws = [p.yaw_deg for p, f in zip(self.per_frame, self.yaw_free, strict=True) if f and p]
        offset = None
        if len(rows) >= 2:
            sd = rows.std(axis=0, ddof=1)
            offset = float(math.hypot(sd[0], sd[1]))
        return offset, float(np.std(yaws, ddof=1)) if len(yaws) >= 2 else None

    def to_json(self, *, max_offset_mm: float, max_yaw_deg: float) -> dict:
        p = self.placement
        spread = self.spread()
        frames = []
        for label, one, n, free in zip(
            self.labels, self.per_frame, self.matches, self.yaw_free, strict=True
        ):
            frames.append(
                {
                    "label": label,
                    "patches_matched": int(n),
                    "offset_mm": None if one is None else [float(v) for v in one.offset_mm],
                    "yaw_deg": None if one is None else float(one.yaw_deg),
                    "yaw_from": None if one is None else ("frame" if free else "joint"),
                }
            )
        return {
            "estimated": self.estimated,
            "offset_mm": [float(v) for v in p.offset_mm],
            "distance_mm": p.distance_mm,
            "yaw_deg": float(p.yaw_deg),
            "frame": (
                "board: x right, y down the page, mm; the foot's offset from the centre of its "
                "printed footprint, and the yaw about the vertical through the foot, degrees, "
                "clockwise seen from above"
            ),
            "spread_mm": spread[0],
            "spread_yaw_deg": spread[1],
            "fit_rms_px": self.rms_px,
            "limits": {"max_offset_mm": max_offset_mm, "max_yaw_deg": max_yaw_deg},
            "frames": frames,
        }
