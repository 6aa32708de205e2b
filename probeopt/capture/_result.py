"""The capture's result: coefficients (missing where unseen), counts, SH, coefficients.json."""

import dataclasses
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ..model import ReconstructedLighting
from ._placement import PlacementEstimate
from ._probe import ProbeFiles
from ._readings import Readings
from ._sun import ProbeSun

COEFFICIENTS_SCHEMA = "probeopt.coefficients/1"


@dataclasses.dataclass(frozen=True)
class FrameRecord:
    """One frame: `label`, board `corners` and `markers` found, the board `pose` (None when
    the frame was skipped), the probe → camera `rotation`/`translation`, the projected patch
    `centres_px` (k, 2) and each patch's observation `statuses`."""

    label: str
    corners: int
    markers: int
    pose: object
    rotation: np.ndarray | None = None
    translation: np.ndarray | None = None
    centres_px: np.ndarray | None = None
    statuses: tuple = ()


def coefficients_from_values(
    probe: ProbeFiles, values, seen, *, exposure, albedo: float, calibrated: bool
) -> tuple[np.ndarray, str | bool]:
    """L_i = π (Q S)_i / (ρ C_i) for the seen patches (NaN elsewhere), with S = k · values.

    Q is the export's calibration when every patch is seen; with missing patches it is refit
    on the seen ones (`probeopt.fabricate.calibration_matrix` of their rows of M and B), since
    Q mixes patches and a missing S_j has no value to mix. Returns (L (k, 3), how Q was
    obtained: False, "full" or "refit on the seen patches")."""
    from ..prt import patch_coefficients

    k = probe.k
    out = np.full((k, 3), np.nan)
    index = np.flatnonzero(seen)
    if len(index) == 0:
        return out, False
    q, note = None, False
    response = probe.response
    if calibrated and response is not None:
        q = response.calibration_for(seen)
        note = "full" if len(index) == k else "refit on the seen patches"
    out[index] = patch_coefficients(
        values[index],
        probe.cosine_integrals[index],
        albedo=albedo,
        encoding="linear",
        exposure=exposure,
        calibration=q,
    )
    return out, note


def _rows(array) -> list:
    return [None if np.any(np.isnan(row)) else [float(v) for v in row] for row in array]


@dataclasses.dataclass(frozen=True)
class CaptureResult:
    """What `capture` measured.

    - `coefficients`: (k, 3) L_i, NaN for missing patches; `values`: (k, 3) linear S_i.
    - `seen_frames`: (k,) frames that contributed; `statuses`: per patch {status: frames};
      `reasons`: per patch why it is missing (None when seen); `frame_spread`: (k,) relative
      standard deviation of S_i^f across frames.
    - `frames`: a `FrameRecord` each; `messages`: what went wrong, one line each.
    - `conversion`: albedo, transfer, exposure and how the calibration was applied.
    - `intrinsics`: the camera used; `overlay_frame`: (record index, image, views, detection)
      of the frame with the most accepted patches.
    - `placement`: the `PlacementEstimate` the patches were read at; `placement_limits`:
      (max offset mm, max yaw °) of the settings, recorded with it.
    """

    probe: ProbeFiles
    coefficients: np.ndarray
    values: np.ndarray
    seen_frames: np.ndarray
    statuses: tuple
    reasons: tuple
    frame_spread: np.ndarray
    frames: tuple
    messages: tuple
    conversion: dict
    intrinsics: object
    overlay_frame: tuple | None
    placement: PlacementEstimate
    placement_limits: tuple

    @property
    def seen(self) -> np.ndarray:
        return self.seen_frames > 0

    def sh(self, lmax: int = 4) -> np.ndarray | None:
        """SH coefficients (of lmax ≤ 4) c = P L of the piecewise-constant probe lighting,
        (lmax+1)² × 3; None unless every patch was seen."""
        if not self.seen.all():
            return None
        return self.probe.projection[: (lmax + 1) ** 2] @ self.coefficients

    def partial_sh(self, lmax: int = 4) -> np.ndarray:
        """Σ_{i seen} P_{lm,i} L_i: the SH of the seen cells only (the missing cells add
        nothing), for inspection when some patches are missing."""
        p = self.probe.projection[: (lmax + 1) ** 2][:, self.seen]
        return p @ self.coefficients[self.seen]

    def to_json(self) -> dict:
        probe = self.probe
        missing = [int(i) for i in np.flatnonzero(~self.seen)]
        cells = []
        for i in range(probe.k):
            cells.append(
                {
                    "cell": i,
                    "direction": [float(v) for v in probe.directions[i]],
                    "coefficient": _rows(self.coefficients[i : i + 1])[0],
                    "value": _rows(self.values[i : i + 1])[0],
                    "seen_frames": int(self.seen_frames[i]),
                    "observations": {k: int(v) for k, v in self.statuses[i].items()},
                    "missing": bool(not self.seen[i]),
                    "reason": self.reasons[i],
                    "frame_spread": None
                    if np.isnan(self.frame_spread[i])
                    else float(self.frame_spread[i]),
                }
            )
        sh25, sh9 = self.sh(4), self.sh(2)
        k = self.intrinsics
        return {
            "schema": COEFFICIENTS_SCHEMA,
            "tables_schema": "probeopt.tables/1",
            "design": {"name": probe.name, "k": probe.k, "folder": str(probe.folder)},
            "frame": "ENU: x East, y North, z Up (the probe's axes, as tables.json)",
            "units": (
                "cell radiances L_i, W sr^-1 m^-2 times the unknown scale of the exposure "
                "(relative radiance when exposure is 1)"
            ),
            "conversion": {
                **self.conversion,
                "formula": "L_i = pi (Q S)_i / (albedo C_i), S = exposure * EOTF(v / 255)",
            },
            "coefficients": _rows(self.coefficients),
            "missing": missing,
            "cells": cells,
            "sh25": None if sh25 is None else [[float(v) for v in r] for r in sh25],
            "sh9": None if sh9 is None else [[float(v) for v in r] for r in sh9],
            "sh_note": (
                "c = P L, P from tables (real orthonormal SH, l-major, ENU); null while "
                f"patches {missing} are missing (see sh25_seen_cells)"
                if missing
                else "c = P L, P from tables (real orthonormal SH, l-major, ENU)"
            ),
            "sh25_seen_cells": [[float(v) for v in r] for r in self.partial_sh(4)],
            "intrinsics": k.as_dict(),
            "placement": self.placement.to_json(
                max_offset_mm=self.placement_limits[0], max_yaw_deg=self.placement_limits[1]
            ),
            "frames": [
                {
                    "label": r.label,
                    "board_corners": r.corners,
                    "markers": r.markers,
                    "used": r.pose is not None,
                    "reprojection_rms_px": None if r.pose is None else r.pose.rms_px,
                    "patches_accepted": sum(s == "ok" for s in r.statuses),
                }
                for r in self.frames
            ],
            "messages": list(self.messages),
        }

    def readings(self) -> Readings:
        """The patches' readings S_i = exposure · value (`probeopt.readings/1`; NaN where
        unseen), with the albedo of the conversion: what `probeopt reconstruct` takes."""
        exposure = np.asarray(self.conversion["exposure"], np.float64)
        s = np.where(self.seen[:, None], self.values * exposure, np.nan)
        return Readings(float(self.conversion["albedo"]), s)

    def overlay(self) -> np.ndarray | None:
        """The overlay (H, W, 3) RGB uint8 of the best frame (`probeopt.capture.draw_overlay`)."""
        if self.overlay_frame is None:
            return None
        from ._overlay import draw_overlay

        index, image, views, detection = self.overlay_frame
        record = self.frames[index]
        return draw_overlay(image, views, record.statuses, detection, self.probe.k)

    def write(
        self,
        out_dir: "str | os.PathLike[str]",
        *,
        force: bool = False,
        lighting: ReconstructedLighting | None = None,
        sun: ProbeSun | None = None,
        extra: Mapping[str, Callable[[Path], None]] | None = None,
    ) -> dict:
        """Write coefficients.json, readings.json (`readings`) and overlay.png into
        ``out_dir`` (one atomic folder), and with `lighting` (`reconstruct_readings` of the
        readings, the `sun` it used) lighting.json and its sky map lighting.sky.exr
        (`save_lighting`); `extra`: {file name: a function that writes it to the path it is
        given}, for further files of the folder (such as a trained estimator)."""
        import cv2

        from .._atomic import atomic_folder
        from ._lighting_file import save_lighting, sky_map_name
        from ._readings import save_readings

        out = Path(out_dir)
        with atomic_folder(out, force=force) as staging:
            (staging / "coefficients.json").write_text(json.dumps(self.to_json(), indent=1))
            save_readings(staging / "readings.json", self.readings())
            files = {"readings.json": out / "readings.json"}
            if lighting is not None:
                about = {"readings": "readings.json"}
                trained = [n for n in extra or {} if n.endswith(".estimator.json")]
                if trained:
                    about["estimator"] = trained[0]
                design = self.probe.export.design
                save_lighting(staging / "lighting.json", design, lighting, sun=sun, extra=about)
                files["lighting.json"] = out / "lighting.json"
                files[sky_map_name("lighting.json")] = out / sky_map_name("lighting.json")
            for name, write in (extra or {}).items():
                write(staging / name)
                files[name] = out / name
            overlay = self.overlay()
            files["coefficients.json"] = out / "coefficients.json"
            if overlay is not None:
                if not cv2.imwrite(
                    str(staging / "overlay.png"), cv2.cvtColor(overlay, cv2.COLOR_RGB2BGR)
                ):
                    raise OSError(f"could not write {str(out / 'overlay.png')!r}")
                files["overlay.png"] = out / "overlay.png"
        return files
