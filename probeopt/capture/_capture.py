"""`capture`: from frames of the printed probe to its lighting coefficients (paper §3.2)."""

import dataclasses
import os
from collections.abc import Callable, Iterable
from typing import Literal

import numpy as np
from jaxtyping import Float

from ..fabricate import KERNEL_ALBEDO, ProbeExport
from ._accumulate import OK, Accumulator, Observation
from ._board import Detection, Pose, charuco_board, detect_board, estimate_pose
from ._errors import CaptureError, PlacementError
from ._intrinsics import Intrinsics, calibrate_camera, load_intrinsics
from ._locate import View, locate
from ._patches import PatchView, penumbra_patches, view_patches
from ._placement import Placement, PlacementEstimate
from ._probe import ProbeFiles, load_probe
from ._result import CaptureResult, FrameRecord, coefficients_from_values
from ._sampling import polygon_pixels, ring_pixels, robust_sample
from ._transfer import Transfer, transfer_from
from ._virtual import VirtualProbe


@dataclasses.dataclass(frozen=True)
class CaptureSettings:
    """The capture's thresholds.

    - `max_view_deg`: views of a patch further than this from its normal are refused.
    - `trim`: the fraction dropped at each end of the trimmed mean.
    - `saturation`: code value from which a pixel counts as clipped; `max_saturated`: the
      fraction of clipped footprint pixels beyond which the frame's patch is refused.
    - `contrast`: a patch is found when its value exceeds `contrast` × the median of the
      black annulus around it (a wrong design puts its footprints on the black shell).
    - `margin_px`: pixels kept clear of the disk's edge; `min_pixels`: the fewest pixels.
    - `wrong_design_fraction`: below this fraction of found patches the frames are taken
      to show another probe.
    - `max_offset_mm`, `max_yaw_deg`: the largest placement error (the foot's distance from
      its printed footprint, the yaw about it) that capture corrects; beyond, it refuses
      (`PlacementError`). `search_mm`: the first pass's search radius at each patch, mm
      (covers the offset and the yaw's sweep, with room to name an offset past the limits);
      `min_ncc`: the least normalised correlation of a matched patch (`probeopt.capture`'s
      `_locate` module).
    """

    max_view_deg: float = 65.0
    trim: float = 0.2
    saturation: float = 250.0
    max_saturated: float = 0.25
    contrast: float = 2.0
    margin_px: float = 1.0
    min_pixels: int = 4
    wrong_design_fraction: float = 0.5
    max_offset_mm: float = 3.0
    max_yaw_deg: float = 5.0
    search_mm: float = 6.0
    min_ncc: float = 0.6


def _observe(frame, image, view: PatchView, transfer, settings, k_lin, trim) -> Observation:
    codes = polygon_pixels(image, view.footprint)
    if len(codes) < settings.min_pixels:
        return Observation(frame, view.cell, "too small", pixels=len(codes))
    sample = robust_sample(codes, transfer, trim=trim, saturation=settings.saturation)
    around = ring_pixels(image, *view.ring)
    ring = float(np.median(transfer.linear(around).mean(axis=1))) if len(around) else 0.0
    if sample.saturated_fraction > settings.max_saturated or sample.value is None:
        return Observation(frame, view.cell, "saturated", pixels=sample.pixels)
    level = float(np.mean(sample.value))
    if not level > settings.contrast * ring + k_lin:
        return Observation(frame, view.cell, "not found", pixels=sample.pixels)
    return Observation(
        frame,
        view.cell,
        OK,
        value=sample.value,
        weight=view.cos_view,
        pixels=sample.pixels,
        spread=sample.spread,
    )


def capture(
    design: "str | os.PathLike[str] | ProbeExport | ProbeFiles",
    frames: Iterable[tuple[str, np.ndarray]],
    *,
    intrinsics: "Intrinsics | str | os.PathLike[str] | None" = None,
    transfer: "Transfer | str | float | None" = None,
    exposure=1.0,
    albedo: float | None = None,
    calibrated: bool = True,
    placement: "Placement | Literal['estimate']" = "estimate",
    settings: CaptureSettings = CaptureSettings(),
    sun: Float[np.ndarray, "3"] | None = None,
    progress: Callable[[int], None] | None = None,
) -> CaptureResult:
    """Turn photos of the printed probe into its coefficients L_i = π (Q S)_i / (ρ C_i).

    Per frame: detect the ChArUco board, solve the board pose (solvePnP). Over the registered
    frames, estimate where the probe stands on its board (`Placement`: the patches' images
    aligned with their ray-cast predictions; `probeopt.capture`'s `_locate` module). Per
    frame again: compose the board pose with the placed probe → board pose T' = P T, project
    each patch, keep the patches whose sample disk is fully visible (rays to the camera
    centre against the exported shell) within `max_view_deg`, and reduce each footprint to a
    trimmed linear mean S_i^f. Over frames, S_i = Σ w_f S_i^f / Σ w_f with w_f = cos θ_f.
    Then S → L with exposure k, albedo ρ, C_i and, when `calibrated` and the export has
    response.npz, the calibration Q (refitted to the seen patches when some are missing:
    Q_s = argmin ∫|Q m_s(ω) − b_s(ω)|² dω).

    **Arguments:**

    - `design`: the exported folder (`probeopt export`), its `probeopt.fabricate.ProbeExport`
      or its `load_probe`.
    - `frames`: (label, image) pairs, RGB uint8 (H, W, 3), e.g. `read_frames(paths)`.
    - `intrinsics`: `Intrinsics`, a file (`load_intrinsics`), or None to calibrate from the
      frames themselves (`calibrate_camera`, needs >= 3 frames showing the board).
    - `transfer`: "srgb", a gamma, a response curve (`transfer_from`); default the tables'.
    - `exposure`: k, scalar or RGB, linear camera units → radiance (1: relative radiance).
    - `albedo`: ρ of the white patches; default the tables' conversion albedo (the export's
      `kernel_albedo`), else `probeopt.fabricate.KERNEL_ALBEDO`.
    - `placement`: "estimate" (default) finds the placement from the frames; a `Placement`
      is used as given (``Placement()``: exactly on the printed footprint, as `export` says).
    - `settings`: `CaptureSettings`; `progress`: called with each frame's index.
    - `sun`: the unit direction (3,) toward the sun in the probe frame at the capture
      (`ProbeSun.direction`), when known. The patches whose read disk the sun's penumbra
      crosses (`penumbra_patches`) are reduced to the untrimmed mean, and the messages name
      them; None trims every patch.

    **Returns:** a `CaptureResult` (coefficients with NaN for unseen patches, counts, SH,
    messages, the `placement` used; `write(out_dir)`). Holds every frame in memory: the
    patches are read once the placement is known. **Raises:** `CaptureError` when no frame
    shows the board or the frames show another probe than ``design``; `PlacementError` (a
    `CaptureError`) when the estimated placement exceeds `max_offset_mm` or `max_yaw_deg`.
    """
    probe = load_probe(design)
    transfer = transfer_from(
        transfer if transfer is not None else (probe.camera_transfer or "srgb")
    )
    rho = float(albedo if albedo is not None else (probe.albedo or KERNEL_ALBEDO))
    if not 0.0 < rho <= 1.0:
        raise CaptureError(f"`albedo` must lie in (0, 1], got {rho!r}")
    k_exposure = np.broadcast_to(np.asarray(exposure, dtype=np.float64), (3,))
    if not np.all(np.isfinite(k_exposure) & (k_exposure > 0)):
        raise CaptureError(f"`exposure` must be positive, got {exposure!r}")
    board = charuco_board(probe.marker)
    frames = list(frames)
    if intrinsics is None:
        if len(frames) < 3:
            # Self-calibration solves for the lens from several views; with fewer, say what
            # the user can do rather than what the calibration needs.
            raise CaptureError(
                f"{len(frames)} photo(s) and no `intrinsics`: give the camera's intrinsics "
                "(--intrinsics FILE, from `calibrate_camera` or a pinhole model), or at least "
                "3 photos showing the board, from which capture calibrates the camera itself"
            )
        intrinsics = calibrate_camera([image for _, image in frames], probe.marker)
    elif not isinstance(intrinsics, Intrinsics):
        intrinsics = load_intrinsics(intrinsics)
    virtual = VirtualProbe(probe)
    registered: list = []
    for index, (label, image) in enumerate(frames):
        if progress is not None:
            progress(index)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise CaptureError(f"frame {label!r}: expected RGB uint8 (H, W, 3), got {image.shape}")
        h, w = image.shape[:2]
        cam = intrinsics.scaled_to(w, h)
        detection: Detection = detect_board(image, board, intrinsics=cam)
        pose: Pose | None = estimate_pose(detection, cam)
        registered.append((label, image, cam, detection, pose))
    views = [View(lab, im, pose, cam) for lab, im, cam, _, pose in registered if pose is not None]
    if not views:
        detail = ", ".join(f"{lab}: {det.markers} markers" for lab, _, _, det, _ in registered[:5])
        raise CaptureError(
            f"no registration board found in any of the {len(registered)} frames ({detail}); "
            f"each frame must show enough of the printed ChArUco board "
            f"({probe.marker.get('dictionary')}, {probe.marker.get('squares')} squares)"
        )
    penumbra = (
        np.zeros(probe.k, bool) if sun is None else penumbra_patches(probe, sun, virtual=virtual)
    )
    placed, placement_note = _placement(probe, virtual, views, transfer, placement, settings)
    to_board = placed.placement.probe_to_board(probe.probe_to_board, probe.foot_on_board)
    acc = Accumulator(probe.k)
    records: list[FrameRecord] = []
    best = None
    # A patch must beat the shell by more than a quantisation step at black.
    floor = transfer.linear(np.array(3.0))
    for index, (label, image, cam, detection, pose) in enumerate(registered):
        if pose is None:
            records.append(FrameRecord(label, len(detection.ids), detection.markers, None))
            continue
        rotation, translation = pose.compose(to_board)
        patch_views = view_patches(
            probe,
            virtual,
            rotation,
            translation,
            cam,
            max_view_deg=settings.max_view_deg,
            margin_px=settings.margin_px,
        )
        observations = []
        for view in patch_views:
            if view.status == "visible":
                trim = 0.0 if penumbra[view.cell] else settings.trim
                obs = _observe(index, image, view, transfer, settings, floor, trim)
            else:
                obs = Observation(index, view.cell, view.status)
            acc.add(obs)
            observations.append(obs)
        record = FrameRecord(
            label,
            len(detection.ids),
            detection.markers,
            pose,
            rotation=rotation,
            translation=translation,
            centres_px=np.stack([v.centre_px for v in patch_views]),
            statuses=tuple(o.status for o in observations),
        )
        records.append(record)
        accepted = sum(o.status == OK for o in observations)
        if best is None or accepted > best[0]:
            best = (accepted, len(records) - 1, image, patch_views, detection)
    with_board = [r for r in records if r.pose is not None]
    _check_design(probe, with_board, settings, placed.estimated or isinstance(placement, Placement))
    values = acc.values()
    seen = acc.seen > 0
    coefficients, q_note = coefficients_from_values(
        probe, values, seen, exposure=k_exposure, albedo=rho, calibrated=calibrated
    )
    messages = []
    if placement_note:
        messages.append(placement_note)
    skipped = [r.label for r in records if r.pose is None]
    if skipped:
        messages.append(
            f"{len(skipped)} of {len(records)} frames show no registration board and were "
            f"skipped: {', '.join(skipped[:8])}{' ...' if len(skipped) > 8 else ''}"
        )
    if penumbra.any() and settings.trim > 0:
        messages.append(
            "patches in the sun's penumbra, read with the untrimmed mean: "
            + ", ".join(str(i) for i in np.flatnonzero(penumbra))
        )
    reasons = [acc.reason(i, len(with_board)) for i in range(probe.k)]
    for i, why in enumerate(reasons):
        if why is not None:
            messages.append(f"patch {i}: missing, {why}")
        elif acc.statuses[i].get("saturated"):
            messages.append(
                f"patch {i}: saturated in {acc.statuses[i]['saturated']} frames, which were "
                f"left out ({acc.seen[i]} frames used)"
            )
    return CaptureResult(
        probe=probe,
        coefficients=coefficients,
        values=values,
        seen_frames=acc.seen.copy(),
        statuses=tuple(dict(c) for c in acc.statuses),
        reasons=tuple(reasons),
        frame_spread=acc.relative_spread(),
        frames=tuple(records),
        messages=tuple(messages),
        conversion={
            "albedo": rho,
            "camera_transfer": transfer.describe(),
            "exposure": [float(v) for v in k_exposure],
            "calibrated": q_note,
        },
        intrinsics=intrinsics,
        overlay_frame=None if best is None else best[1:],
        placement=placed,
        placement_limits=(settings.max_offset_mm, settings.max_yaw_deg),
    )


def _placement(probe, virtual, views, transfer, placement, settings):
    """(`PlacementEstimate`, a message or None) for ``placement`` "estimate" or given."""
    if isinstance(placement, Placement):
        return PlacementEstimate(placement), None
    if placement != "estimate":
        raise CaptureError(f"`placement` must be 'estimate' or a Placement, got {placement!r}")
    found = locate(
        probe,
        virtual,
        views,
        transfer,
        search_mm=settings.search_mm,
        min_ncc=settings.min_ncc,
    )
    if found.joint is None or found.matched < 3 or found.matched < 0.5 * found.tried:
        # Too little to go on (a wrong design, dark or hidden patches): read at the printed
        # footprint and let the patch checks speak.
        note = (
            f"placement not estimated: {found.matched} of {found.tried} patch views matched "
            "their predicted images; the patches were read with the probe exactly on its "
            "printed footprint"
        )
        return PlacementEstimate(Placement()), note
    estimate = PlacementEstimate(
        Placement.from_vector(found.joint),
        estimated=True,
        per_frame=tuple(None if p is None else Placement.from_vector(p) for p in found.per_frame),
        labels=tuple(v.label for v in views),
        matches=found.frame_matches,
        yaw_free=found.yaw_free,
        rms_px=found.rms_px,
    )
    p = estimate.placement
    if p.distance_mm > settings.max_offset_mm or abs(p.yaw_deg) > settings.max_yaw_deg:
        raise PlacementError(
            f"the probe stands {p.describe()} off its printed footprint, more than the "
            f"{settings.max_offset_mm:g} mm and {settings.max_yaw_deg:g}° that capture "
            "corrects: stand its foot in the printed outline, turned to the alignment ticks, "
            "and photograph it again",
            estimate,
        )
    return estimate, None


def _check_design(
    probe: ProbeFiles, records, settings: CaptureSettings, located: bool = True
) -> None:
    counts = {"ok": 0, "saturated": 0, "not found": 0}
    for r in records:
        for status in r.statuses:
            if status in counts:
                counts[status] += 1
    predicted = sum(counts.values())
    found = counts["ok"] + counts["saturated"]
    if predicted >= 3 and found < settings.wrong_design_fraction * predicted:
        raise CaptureError(
            f"the probe in the frames does not match design {probe.name!r} "
            f"({probe.k} patches, from {str(probe.folder)!r}): only {found} of {predicted} "
            "patch views found a white patch where the design puts one; give the design "
            "folder of the probe that was filmed"
            + (
                ""
                if located
                else f", or stand the probe on its printed footprint (capture finds it "
                f"within {settings.search_mm:g} mm of it)"
            )
        )
