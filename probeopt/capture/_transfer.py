"""The camera transfer: code values ↔ linear camera units (the tables' EOTF, or a user curve).

u = EOTF(v / v_max) with v_max = 255 (8-bit) or 65535 (16-bit); EOTF is sRGB (IEC 61966-2-1),
a pure gamma u = (v/v_max)^γ (`probeopt.prt.eotf`), or a measured response curve given as a
table u(v) at the code values 0..v_max (e.g. from Debevec–Malik), interpolated linearly.
"""

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from ._errors import CaptureError


@dataclasses.dataclass(frozen=True)
class Transfer:
    """One of: ``kind="srgb"``, ``kind="gamma"`` with `gamma` γ, or ``kind="curve"`` with
    `curve` (n,) linear values at the code values 0..n−1 (non-decreasing, n = 256 or 65536)."""

    kind: str
    gamma: float = 1.0
    curve: np.ndarray | None = None

    def describe(self) -> "str | dict":
        """The tables.json form: "srgb", {"gamma": γ} or {"curve": n}."""
        if self.kind == "srgb":
            return "srgb"
        if self.kind == "gamma":
            return {"gamma": self.gamma}
        return {"curve": len(self.curve)}

    def linear(self, codes: np.ndarray, maximum: float = 255.0) -> np.ndarray:
        """u ∈ [0, 1] from code values (any shape) with full scale ``maximum``."""
        v = np.asarray(codes, dtype=np.float64)
        if self.kind == "curve":
            return np.interp(v * ((len(self.curve) - 1) / maximum), self._codes, self.curve)
        from ..prt import eotf

        return eotf(np.asarray(v / maximum), "srgb" if self.kind == "srgb" else self.gamma)

    def encode(self, linear: np.ndarray, maximum: float = 255.0) -> np.ndarray:
        """The inverse: float code values in [0, maximum] from linear u (clipped to [0, 1]);
        float32 in, float32 out (whole images), else float64."""
        u = np.asarray(linear)
        u = np.clip(u if u.dtype == np.float32 else u.astype(np.float64), 0.0, 1.0)
        if self.kind == "srgb":
            v = np.where(u <= 0.0031308, 12.92 * u, 1.055 * u ** (1 / 2.4) - 0.055)
        elif self.kind == "gamma":
            v = u ** (1.0 / self.gamma)
        else:
            v = np.interp(u, self.curve, self._codes) / (len(self.curve) - 1)
        return v * maximum

    @property
    def _codes(self) -> np.ndarray:
        return np.arange(len(self.curve), dtype=np.float64)


def transfer_from(value) -> Transfer:
    """A `Transfer` from "srgb", a gamma (number or numeric string such as "2.2"), a
    `Transfer`, or a response-curve file (.json list, or .txt/.csv with one linear value per
    code value, or two columns code, linear).

    **Raises:** `CaptureError` for anything else, naming it.
    """
    if isinstance(value, Transfer):
        return value
    if isinstance(value, str | os.PathLike) and not isinstance(value, str):
        return _curve_file(Path(value))
    if isinstance(value, str):
        if value.lower() == "srgb":
            return Transfer("srgb")
        try:
            value = float(value)
        except ValueError:
            if Path(value).is_file():
                return _curve_file(Path(value))
            raise CaptureError(
                f"camera transfer must be 'srgb', a gamma such as 2.2, or a response-curve "
                f"file, got {value!r}"
            ) from None
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.2 <= value <= 5:
        raise CaptureError(f"gamma must be a number in [0.2, 5], got {value!r}")
    return Transfer("gamma", gamma=float(value))


def _curve_file(path: Path) -> Transfer:
    try:
        if path.suffix.lower() == ".json":
            data = np.asarray(json.loads(path.read_text(encoding="utf-8")), dtype=np.float64)
        else:
            data = np.loadtxt(path, delimiter="," if path.suffix.lower() == ".csv" else None)
    except (OSError, ValueError) as e:
        raise CaptureError(f"cannot read response curve {str(path)!r}: {e}") from None
    if data.ndim == 2 and data.shape[1] == 2:
        order = np.argsort(data[:, 0])
        codes = np.arange(round(float(data[order, 0].max())) + 1, dtype=np.float64)
        data = np.interp(codes, data[order, 0], data[order, 1])
    if data.ndim != 1 or len(data) not in (256, 65536) or not np.all(np.isfinite(data)):
        raise CaptureError(
            f"response curve {str(path)!r} must give 256 or 65536 linear values (one per "
            f"code value), got shape {data.shape}"
        )
    if np.any(np.diff(data) < 0) or data[-1] <= data[0]:
        raise CaptureError(f"response curve {str(path)!r} must be non-decreasing and not flat")
    curve = (data - data[0]) / (data[-1] - data[0])
    return Transfer("curve", curve=curve)
