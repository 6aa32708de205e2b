"""`choose_geometry`: the printed sizes (R, r, a) chosen by the simulated response.

A patch of radius a sees directions up to the margin θ ≈ asin(2a / (R − r)) outside its cell, so
the fraction of its response from outside the cell (the leakage) grows like θ / ρ_c with ρ_c the
cell's angular radius: the automatic sizing's 4.5° margin is small beside a 14d cell (ρ_c ≈ 30°)
but not beside a 110d cell (ρ_c ≈ 11°), and calibration (Q) removes only part of it. Leakage
falls with a smaller patch and a longer tunnel (a smaller kernel in a larger shell); the camera
bounds the patch from below: its image must be at least `MIN_PATCH_PIXELS` in radius, i.e.

    a ≥ a_cam = MIN_PATCH_PIXELS · 2R / N,

N the camera's pixels across the probe's diameter 2R (`ProbeParameters.camera_pixels`).

The search: for shell radii R (the given one, and 1.5, 2 and 3 times it up to
`MAX_SUGGESTED_RADIUS_MM` when `auto_shell_radius`), the smallest printable patch
a = max(`PATCH_FLOOR_MM`, a_cam) (and twice it) on the smallest kernel r that the closed-form
limits allow (face fit and walls, `probeopt.fabricate._sizing`); each candidate is built,
checked, simulated (`simulate_response`) and scored by a `ShadingCheck` (the calibrated error
against the ideal, on each of its priors). It stops at the first R where a candidate meets
`TARGET_RATIO` (the largest such patch), else keeps the smallest probe within 5 % of the lowest
worst ratio and says why the target is out of reach.
"""

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ._errors import FabricationError
from ._parameters import ProbeParameters
from ._sizing import MAX_SUGGESTED_RADIUS_MM, PATCH_FLOOR_MM, Limits

#: The smallest patch image capture reads: radius in pixels (its sample disk keeps 1 px clear
#: of the edge and needs >= 4 pixels, `probeopt.capture.CaptureSettings`).
MIN_PATCH_PIXELS = 3.0
#: The target of the printed, calibrated probe: its check error within this factor of the
#: ideal basis's, on every prior of the check.
TARGET_RATIO = 1.25
#: The mean leakage above which `build_export` searches the geometry (the automatic sizing's
#: 14d leaks 10 % and meets the target; its 110d leaks 31 % and does not).
SEARCH_LEAKAGE = 0.15
#: Shell radii tried, as multiples of the given R (with `auto_shell_radius`).
_RADIUS_STEPS = (1.0, 1.5, 2.0, 3.0)
#: Patch radii tried, as multiples of the smallest printable one.
_PATCH_STEPS = (1.0, 2.0)
#: Without a candidate on target, the smallest probe within this fraction of the best is kept.
_NEAR_BEST = 0.05
#: Slack on the smallest kernel radius, so the built probe passes the closed-form checks.
_KERNEL_SLACK = 1.02


def camera_patch_floor_mm(parameters: ProbeParameters) -> float:
    """a_cam = `MIN_PATCH_PIXELS` · 2R / N, mm: the smallest patch the camera resolves."""
    return MIN_PATCH_PIXELS * 2 * parameters.shell_radius_mm / parameters.camera_pixels


def patch_pixels(parameters: ProbeParameters) -> float:
    """The patch's image radius in pixels, a · N / 2R (seen head-on)."""
    return parameters.patch_radius_mm * parameters.camera_pixels / (2 * parameters.shell_radius_mm)


def smallest_kernel_mm(lim: Limits, a: float) -> float | None:
    """The smallest r whose face fit and tunnel walls admit a patch of radius ``a`` mm, or
    None when it leaves the shell wall too thin:

        r ≥ a_p / (0.95 ρ_min),   r ≥ (t + a_p β_ij) / α_ij for every pair,

    with a_p = a / cos(π/N) and t = `min_wall_mm` (`probeopt.fabricate._sizing`)."""
    p = lim.parameters
    a_p = a * lim.polygon_factor
    fit = a_p / (0.95 * float(lim.kernel.inradius.min()))
    ok = lim.pair_alpha > 1e-12
    wall = float(np.max((p.min_wall_mm + a_p * lim.pair_beta[ok]) / lim.pair_alpha[ok]))
    r = _KERNEL_SLACK * max(fit, wall)
    r_max = (lim.inner_shell_radius - p.min_wall_mm) / lim.kernel.circumradius - p.clearance_mm
    return r if r <= r_max else None


@dataclasses.dataclass(frozen=True)
class GeometryChoice:
    """What `choose_geometry` chose.

    - `probe`, `response`: the chosen `Probe` and its `Response`.
    - `candidates`: one dict per geometry tried (sizes, patch pixels, margin bound, leakage,
      errors per prior, ratio, or the reason it could not be built), the first the given one.
    - `chosen`: the index of the chosen candidate; `target_met`: whether its calibrated error is
      within `TARGET_RATIO` of the ideal on every prior; `reason`: why not (None when met).
    """

    probe: object
    response: object
    candidates: list
    chosen: int
    target_met: bool
    reason: str | None

    def report(self) -> dict:
        """The `geometry` entry of tables.json."""
        return {
            "searched": len(self.candidates) > 1,
            "target_ratio": TARGET_RATIO,
            "target_met": self.target_met,
            "reason": self.reason,
            "chosen": self.chosen,
            "candidates": self.candidates,
        }


def choose_geometry(
    design,
    parameters: ProbeParameters,
    check,
    *,
    start=None,
    n_grid: int | None = None,
    progress: Callable[[str], None] | None = None,
    keep: list | None = None,
    calibrate: Callable | None = None,
) -> GeometryChoice:
    """Search the printable (R, r, a) of ``design`` (a `ProbeDesign`) for the lowest simulated
    calibrated error on ``check`` (a `ShadingCheck`), as the module docstring describes.

    ``parameters`` give the shell radius, walls, clearance, camera and segments; their r and a
    are replaced. ``start``: the (probe, response) of the automatic sizing, scored as the first
    candidate (built here when None). ``n_grid``: the response grid (default: the check's).
    ``keep``: a list that receives the (probe, response) of every built candidate, in order.
    ``calibrate``: ``calibrate(response, cells) -> Response``, the response with the
    calibration each candidate is scored with and carries (default: the response's own, the
    white-noise `calibration_matrix`; the export's: `prior_calibration`).
    """
    from ._probe import build_probe
    from ._response import simulate_response

    say = progress if progress is not None else (lambda message: None)
    n_grid = len(check.directions) if n_grid is None else n_grid

    def simulate(probe):
        response = simulate_response(
            probe.cells, probe.solids, probe.meshes, probe.parameters, probe.margin_bound_deg,
            n_grid=n_grid, page_albedo=probe.parameters.page_albedo,
        )  # fmt: skip
        return calibrated(probe, response)

    def calibrated(probe, response):
        if calibrate is None:
            return response
        return calibrate(response, probe.cells)

    if start is None:
        probe = build_probe(design, parameters)
        start = (probe, simulate(probe))
    elif len(start[1].directions) != n_grid:
        start = (start[0], simulate(start[0]))
    else:
        start = (start[0], calibrated(*start))
    tried = [start]
    candidates = [_score(*start, check)]
    base = dataclasses.replace(
        start[0].parameters, kernel_radius_mm=None, patch_radius_mm=None, auto_shell_radius=False
    )
    radii = [parameters.shell_radius_mm]
    if parameters.auto_shell_radius:
        radii = sorted(
            {
                min(float(MAX_SUGGESTED_RADIUS_MM), round(base.shell_radius_mm * f, 1))
                for f in _RADIUS_STEPS
            }
        )
    lim0 = start[0].limits
    if candidates[0]["worst_ratio"] <= TARGET_RATIO:
        radii = []  # the automatic sizing already meets the target
    for R in radii:
        at_r = dataclasses.replace(base, shell_radius_mm=R)
        lim = dataclasses.replace(lim0, parameters=at_r)
        floor = max(PATCH_FLOOR_MM, camera_patch_floor_mm(at_r))
        for step in _PATCH_STEPS:
            a = floor * step
            r = smallest_kernel_mm(lim, a)
            if r is None:
                candidates.append(
                    {"shell_radius_mm": R, "patch_radius_mm": a, "built": False,
                     "why": "no kernel fits this patch with a wall of min_wall_mm"}
                )  # fmt: skip
                break
            sized = dataclasses.replace(at_r, kernel_radius_mm=round(r, 3), patch_radius_mm=a)
            say(f"trying R = {R:g} mm, r = {r:.2f} mm, a = {a:.2f} mm")
            try:
                probe = build_probe(design, sized)
            except FabricationError as e:
                candidates.append({**_sizes(sized), "built": False, "why": str(e).split(";")[0]})
                break
            pair = (probe, simulate(probe))
            scored = _score(*pair, check)
            tried.append(pair)
            candidates.append(scored)
            if scored["worst_ratio"] > TARGET_RATIO:
                break  # a larger patch leaks more
        if any(c.get("worst_ratio", math.inf) <= TARGET_RATIO for c in candidates[1:]):
            break
    if keep is not None:
        keep.extend(tried)
    built = [i for i, c in enumerate(candidates) if c.get("built", True)]
    meeting = [i for i in built if candidates[i]["worst_ratio"] <= TARGET_RATIO]
    if meeting:
        chosen = meeting[0] if meeting[0] == 0 else max(
            meeting, key=lambda i: candidates[i]["patch_radius_mm"]
        )  # fmt: skip
    else:
        # The smallest probe within `_NEAR_BEST` of the lowest worst ratio: past it, a larger
        # shell gains little (the camera floor a_cam grows with R, so the margin stops falling).
        best = min(candidates[i]["worst_ratio"] for i in built)
        near = [i for i in built if candidates[i]["worst_ratio"] <= (1 + _NEAR_BEST) * best]
        chosen = min(
            near, key=lambda i: (candidates[i]["shell_radius_mm"], candidates[i]["worst_ratio"])
        )
    index = sum(1 for i in built if i <= chosen) - 1
    probe, response = tried[index]
    met = bool(meeting)
    reason = None
    if not met:
        reason = _why(candidates[chosen], probe, parameters, radii or [0.0])
        page = _page_note(candidates, built, response)
        reason = reason if page is None else f"{reason}; {page}"

    return GeometryChoice(probe, response, candidates, chosen, met, reason)


def _sizes(p: ProbeParameters) -> dict:
    return {
        "shell_radius_mm": p.shell_radius_mm,
        "kernel_radius_mm": p.kernel_radius_mm,
        "patch_radius_mm": p.patch_radius_mm,
        "patch_pixels": patch_pixels(p),
    }


def _score(probe, response, check) -> dict:
    errors = check.errors(response, probe.cells)
    ratio = {name: e["calibrated"] / e["ideal"] for name, e in errors.items()}
    return {
        **_sizes(probe.parameters),
        "built": True,
        "margin_bound_deg": probe.margin_bound_deg,
        "leakage": float(np.mean(response.leakage)),
        "errors": errors,
        "ratio": ratio,
        "worst_ratio": max(ratio.values()),
    }


def cell_radius_deg(cells) -> float:
    """The mean cell's angular radius: the cap of the mean solid angle Ω, acos(1 − Ω / 2π)."""
    omega = float(np.mean(cells.solid_angles))
    return math.degrees(math.acos(1 - omega / (2 * math.pi)))


def _why(best: dict, probe, parameters: ProbeParameters, radii) -> str:
    worst = max(best["ratio"], key=best["ratio"].get)
    e = best["errors"][worst]
    floor = max(PATCH_FLOOR_MM, camera_patch_floor_mm(probe.parameters))
    return (
        f"no printable geometry brings the calibrated error within {TARGET_RATIO:g}x of the "
        f"ideal: the chosen (R = {best['shell_radius_mm']:g} mm, r = "
        f"{best['kernel_radius_mm']:.3g} mm, a = {best['patch_radius_mm']:.3g} mm) reaches "
        f"{best['ratio'][worst]:.2f}x on the {worst} prior ({100 * e['calibrated']:.2f} % "
        f"against {100 * e['ideal']:.2f} %): its patches still take {100 * best['leakage']:.1f} "
        f"% of their response from outside their cells (a margin of "
        f"{best['margin_bound_deg']:.2f}° beside cells of {cell_radius_deg(probe.cells):.1f}° "
        f"radius); a smaller margin needs a patch below {floor:.2f} mm (the printing floor "
        f"{PATCH_FLOOR_MM} mm, or {MIN_PATCH_PIXELS:g} px at `camera_pixels` "
        f"{parameters.camera_pixels:g}) or a shell beyond R = {max(radii):g} mm"
    )


def _page_note(candidates, built, response) -> str | None:
    """Why the page, not the leakage, may be the limit: the probe on its page sees the page
    below the horizon, where the ideal probe sees the scene (a room's floor and walls), and
    no geometry gives that back. Said when the built candidates' leakage differs by more than
    half but their worst ratio by under 10 %."""
    if response.page is None or len(built) < 2:
        return None
    leak = [candidates[i]["leakage"] for i in built]
    worst = [candidates[i]["worst_ratio"] for i in built]
    if max(leak) < 1.5 * min(leak) or max(worst) > 1.1 * min(worst):
        return None
    return (
        f"the candidates leak {100 * min(leak):.0f}–{100 * max(leak):.0f} % yet all reach "
        f"{min(worst):.2f}–{max(worst):.2f}x: the limit is the page under the probe "
        f"(`page_albedo` {response.page_albedo:g}), which hides the scene below the horizon "
        "from the patches that look down; a probe held above the scene (ProbeParameters "
        "page_albedo=None) sees it"
    )


def needs_search(probe, response, parameters: ProbeParameters | None) -> bool:
    """Whether `build_export` searches the geometry: r and a sized automatically, and the
    automatic sizing's mean leakage above `SEARCH_LEAKAGE` or its patch image below
    `MIN_PATCH_PIXELS`."""
    p = ProbeParameters() if parameters is None else parameters
    if p.kernel_radius_mm is not None or p.patch_radius_mm is not None:
        return False
    return (
        float(np.mean(response.leakage)) > SEARCH_LEAKAGE
        or patch_pixels(probe.parameters) < MIN_PATCH_PIXELS
    )


def kept_geometry(probe, response, parameters: ProbeParameters | None) -> dict:
    """The `geometry` entry of tables.json when nothing was searched: the sizes kept and why."""
    p = ProbeParameters() if parameters is None else parameters
    entry = {**_sizes(probe.parameters), "built": True, "margin_bound_deg": probe.margin_bound_deg}
    if response is None:
        why = "no response simulated"
    elif p.kernel_radius_mm is not None or p.patch_radius_mm is not None:
        why = "kernel_radius_mm or patch_radius_mm given"
        entry["leakage"] = float(np.mean(response.leakage))
    else:
        entry["leakage"] = float(np.mean(response.leakage))
        why = (
            f"the automatic sizing leaks {100 * entry['leakage']:.1f} % <= "
            f"{100 * SEARCH_LEAKAGE:g} % and its patch image is {entry['patch_pixels']:.1f} px >= "
            f"{MIN_PATCH_PIXELS:g} px"
        )
    return {
        "searched": False,
        "target_ratio": TARGET_RATIO,
        "target_met": None,
        "reason": f"kept: {why}",
        "chosen": 0,
        "candidates": [entry],
    }
