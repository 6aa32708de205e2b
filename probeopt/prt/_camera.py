"""From a captured patch value to a basis coefficient: camera transfer, exposure, albedo.

    v (code value) → u = EOTF(v / v_max) → S = k · u → L_i = π (Q S)_i / (ρ C_i)

- EOTF: sRGB, u = v/12.92 for v <= 0.04045 else ((v + 0.055)/1.055)^2.4 (IEC 61966-2-1), or a
  pure gamma, u = v^γ; ``encoding="linear"`` skips it (u = v, e.g. from a RAW/EXR capture).
- k: the exposure / white-balance scale from linear camera units to patch radiance
  (W·sr⁻¹·m⁻²), a scalar or one per RGB channel; user-supplied, or `exposure_from_reference`.
- Q: the calibration matrix (identity without one, see `probeopt.fabricate.simulate_response`).
- ρ: the patches' diffuse albedo; C_i = ∫_{P_i}(n_i·ω)⁺ dω (sr).
"""

from typing import Literal

import numpy as np

Encoding = Literal["uint8", "uint16", "linear"]
_MAX = {"uint8": 255.0, "uint16": 65535.0}


def check_transfer(transfer) -> "str | float":
    """``"srgb"`` or a gamma > 0 (float), else ValueError."""
    if isinstance(transfer, str):
        if transfer != "srgb":
            raise ValueError(f"`camera_transfer` must be 'srgb' or a gamma > 0, got {transfer!r}")
        return transfer
    if isinstance(transfer, bool) or not isinstance(transfer, int | float) or not transfer > 0:
        raise ValueError(f"`camera_transfer` must be 'srgb' or a gamma > 0, got {transfer!r}")
    return float(transfer)


def eotf(normalised: np.ndarray, transfer: "str | float") -> np.ndarray:
    """Linear u from a normalised code value v ∈ [0, 1] (sRGB EOTF or u = v^γ)."""
    v = np.clip(np.asarray(normalised, dtype=np.float64), 0.0, 1.0)
    transfer = check_transfer(transfer)
    if transfer == "srgb":
        return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    return v**transfer


def linearise(values, transfer: "str | float", encoding: Encoding = "uint8") -> np.ndarray:
    """u = EOTF(v / v_max) for ``encoding`` "uint8" (v_max 255) or "uint16" (65535); u = v for
    "linear"."""
    v = np.asarray(values, dtype=np.float64)
    if encoding == "linear":
        return v
    if encoding not in _MAX:
        raise ValueError(f"`encoding` must be 'uint8', 'uint16' or 'linear', got {encoding!r}")
    return eotf(v / _MAX[encoding], transfer)


def exposure_from_reference(
    value, radiance, *, transfer: "str | float" = "srgb", encoding: Encoding = "uint8"
) -> np.ndarray:
    """k = S_ref / EOTF(v_ref / v_max): the exposure that maps a reference's captured value
    ``value`` (scalar or RGB) to its known radiance ``radiance`` (W·sr⁻¹·m⁻², e.g. a white card
    of albedo ρ_ref under illuminance E has ρ_ref E / π). Per channel it also white-balances."""
    u = linearise(value, transfer, encoding)
    if np.any(u <= 0):
        raise ValueError(f"the reference value {value!r} is black: no exposure can be inferred")
    return np.asarray(radiance, dtype=np.float64) / u


def patch_coefficients(
    values,
    cosine_integrals,
    *,
    albedo: float,
    transfer: "str | float" = "srgb",
    encoding: Encoding = "uint8",
    exposure=1.0,
    calibration=None,
) -> np.ndarray:
    """The basis coefficients L_i = π (Q S)_i / (ρ C_i) with S = k · EOTF(v / v_max).

    **Arguments:** `values` (…, k) or (…, k, 3) captured patch values; `cosine_integrals` (k,)
    C_i in sr; `albedo` ρ; `transfer`, `encoding` as `linearise`; `exposure` k (scalar or
    (3,)); `calibration` Q (k, k) or None. **Returns:** L_i in the radiance units of k.
    """
    c = np.asarray(cosine_integrals, dtype=np.float64)
    k = c.shape[0]
    s = linearise(values, transfer, encoding)
    rgb = s.ndim >= 2 and s.shape[-1] == 3 and s.shape[-2] == k
    if not rgb and s.shape[-1:] != (k,):
        raise ValueError(f"`values` must have shape (..., {k}) or (..., {k}, 3), got {s.shape}")
    s = s * np.asarray(exposure, dtype=np.float64)
    if calibration is not None:
        q = np.asarray(calibration, dtype=np.float64)
        s = np.einsum("ij,...jc->...ic", q, s) if rgb else np.einsum("ij,...j->...i", q, s)
    if not albedo > 0:
        raise ValueError(f"`albedo` must be > 0, got {albedo!r}")
    scale = np.where(c > 0, np.pi / (albedo * np.where(c > 0, c, 1.0)), 0.0)
    return s * (scale[:, None] if rgb else scale)
