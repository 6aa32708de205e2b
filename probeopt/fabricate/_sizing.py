"""Sizing r (kernel) and a (patch) from the cells, and the analytic limits that refuse a probe.

Three closed-form limits bound the patch's polygon radius a_p = a / cos(π/N) (the N-gon that
circumscribes the disk, so the tunnel contains every ray of the true disk):

- **Face fit**: a_p ≤ 0.95 · r · ρ_i, with ρ_i the unit kernel's face inradius about n_i.
- **Walls**: the tunnel T_i = D_i ⊕ cone(P_i) lies in {u·x ≥ δ_ij} with u = (d_i − d_j)/|d_i − d_j|
  and δ_ij = r·u·n_i − a_p·|u − (u·n_i)n_i| (the patch's nearest point to the bisector plane,
  since every ω ∈ P_i has u·ω ≥ 0), and T_j in {u·x ≤ −δ_ji}. So the wall between them is at
  least δ_ij + δ_ji, which must reach `min_wall_mm` for every pair.
- **Margin**: an escaping ray from p ∈ D_i leaves the ball of inradius R_in at a point q ∈ T_i,
  q = p' + t·ω' with ω' ∈ P_i and t ≥ R_in − √(r² + a_p²); q − p differs from t·ω' by at most
  |p' − p| ≤ 2a_p, so the ray's direction is within asin(2a_p / (R_in − √(r² + a_p²))) of P_i.
  Automatic sizing keeps this bound at `target_margin_deg`.

Plus the shell: R_in − (r + c)·|v|_max ≥ `min_wall_mm` (the kernel's farthest vertex, enlarged by
the clearance c, must stay a wall inside the outer surface).
"""

import dataclasses
import math

import numpy as np

from ._cells import Cells
from ._errors import FabricationError
from ._kernel import UnitKernel
from ._parameters import ProbeParameters

# Smallest patch worth printing (a camera must resolve it), mm.
PATCH_FLOOR_MM = 0.3
_FIT = 0.95
# The largest shell radius a failed sizing searches for one that fits, mm (a 200 mm probe).
MAX_SUGGESTED_RADIUS_MM = 100


@dataclasses.dataclass(frozen=True)
class Limits:
    """The closed-form constraints of one design, as functions of r (mm)."""

    cells: Cells
    kernel: UnitKernel
    parameters: ProbeParameters
    pair_alpha: np.ndarray  # (P,) α_ij + α_ji
    pair_beta: np.ndarray  # (P,) β_ij + β_ji
    pairs: np.ndarray  # (P, 2)

    @property
    def polygon_factor(self) -> float:
        return 1.0 / math.cos(math.pi / self.parameters.circle_segments)

    @property
    def inner_shell_radius(self) -> float:
        p = self.parameters
        return p.shell_radius_mm * math.cos(2 * math.pi / p.sphere_segments)

    def a_fit(self, r: float) -> float:
        return _FIT * r * float(self.kernel.inradius.min()) / self.polygon_factor

    def a_wall(self, r: float) -> float:
        t = self.parameters.min_wall_mm
        ok = self.pair_beta > 1e-12
        bound = (r * self.pair_alpha[ok] - t) / self.pair_beta[ok]
        return float(bound.min()) / self.polygon_factor if ok.any() else math.inf

    def a_margin(self, r: float) -> float:
        s = math.sin(math.radians(self.parameters.target_margin_deg))
        lo, hi = 0.0, self.inner_shell_radius
        for _ in range(60):  # 2 a_p + s √(r² + a_p²) ≤ s R_in, monotone in a_p
            mid = 0.5 * (lo + hi)
            lo, hi = (
                (mid, hi)
                if 2 * mid + s * math.hypot(r, mid) <= s * self.inner_shell_radius
                else (lo, mid)
            )
        return lo / self.polygon_factor

    def shell_wall(self, r: float) -> float:
        return (
            self.inner_shell_radius - (r + self.parameters.clearance_mm) * self.kernel.circumradius
        )

    def wall_between_tunnels(self, r: float, a: float) -> float:
        return float((r * self.pair_alpha - a * self.polygon_factor * self.pair_beta).min())

    def margin_bound_deg(self, r: float, a: float) -> float:
        a_p = a * self.polygon_factor
        reach = self.inner_shell_radius - math.hypot(r, a_p)
        if reach <= 2 * a_p:
            return 90.0
        return math.degrees(math.asin(2 * a_p / reach))


def limits(cells: Cells, kernel: UnitKernel, parameters: ProbeParameters) -> Limits:
    """Precompute the pairwise wall coefficients of every pair of cells."""
    i, j = np.triu_indices(cells.k, 1)
    d, n = cells.directions, cells.normals
    u = d[i] - d[j]
    u /= np.linalg.norm(u, axis=1, keepdims=True)

    def alpha_beta(u, n):
        along = np.einsum("pc,pc->p", u, n)
        return along, np.linalg.norm(u - along[:, None] * n, axis=1)

    ai, bi = alpha_beta(u, n[i])
    aj, bj = alpha_beta(-u, n[j])
    return Limits(cells, kernel, parameters, ai + aj, bi + bj, np.stack([i, j], axis=1))


def _a_max(lim: Limits, r: float, *, margin: bool) -> float:
    a = min(lim.a_fit(r), lim.a_wall(r))
    return min(a, lim.a_margin(r)) if margin else a


def size_parameters(lim: Limits) -> ProbeParameters:
    """Fill in r and a (when None) and check everything; raise `FabricationError` otherwise.
    With `auto_shell_radius`, a design that does not fit in R gets the smallest R that does."""
    if lim.parameters.auto_shell_radius and not _kernel_fits(lim):
        grown = _smallest_radius(lim)
        if grown is not None:
            lim = _with(lim, shell_radius_mm=grown)
    p = lim.parameters
    R, t = p.shell_radius_mm, p.min_wall_mm
    r_max = (lim.inner_shell_radius - t) / lim.kernel.circumradius - p.clearance_mm
    if r_max <= 0:
        raise FabricationError(
            f"`shell_radius_mm` R={R} leaves no room for a kernel and a {t} mm wall; "
            f"try R >= {2 * (t + p.clearance_mm) * lim.kernel.circumradius + 2 * t:.3g}"
        )
    r, a = p.kernel_radius_mm, p.patch_radius_mm
    if r is None:
        candidates = np.linspace(0.1 * R, min(0.45 * R, r_max), 71)
        need = PATCH_FLOOR_MM if a is None else a
        ok = [c for c in candidates if _a_max(lim, c, margin=a is None) >= need]
        if not ok:
            best = max(candidates, key=lambda c: _a_max(lim, c, margin=a is None))
            raise FabricationError(
                f"no kernel radius fits a patch of {need:.3g} mm for this design in a shell of "
                f"R={R} mm (best: a={_a_max(lim, best, margin=a is None):.3g} mm at "
                f"r={best:.3g} mm); {_what_fits(lim)}",
                nearest=_nearest_fit(lim),
            )
        r = float(min(ok, key=lambda c: abs(c - 0.3 * R)))
    elif r > r_max:
        raise FabricationError(
            f"`kernel_radius_mm` r={r} leaves the shell wall "
            f"{lim.shell_wall(r):.3g} mm < `min_wall_mm` {t} at the kernel's corners; "
            f"try r <= {r_max:.3g}",
            nearest=_replace(p, kernel_radius_mm=round(0.99 * r_max, 3)),
        )
    if a is None:
        a = 0.99 * _a_max(lim, r, margin=True)
        if a < PATCH_FLOOR_MM:
            raise FabricationError(
                f"at r={r:.3g} mm the largest patch is {a:.3g} mm < {PATCH_FLOOR_MM} mm; leave "
                "`kernel_radius_mm` unset or raise `shell_radius_mm`"
            )
    else:
        fit, wall = lim.a_fit(r), lim.a_wall(r)
        if a > fit:
            face = int(np.argmin(lim.kernel.inradius))
            raise FabricationError(
                f"`patch_radius_mm` a={a} does not fit face {face} of the kernel at r={r:.3g} mm "
                f"(largest fitting patch {fit:.3g} mm); try a <= {min(fit, wall):.3g}",
                nearest=_replace(
                    p, kernel_radius_mm=r, patch_radius_mm=round(0.99 * min(fit, wall), 3)
                ),
            )
        if a > wall:
            pair = lim.pairs[
                int(np.argmin(r * lim.pair_alpha - a * lim.polygon_factor * lim.pair_beta))
            ]
            raise FabricationError(
                f"`patch_radius_mm` a={a} leaves the wall between the tunnels of cells "
                f"{pair[0]} and {pair[1]} at {lim.wall_between_tunnels(r, a):.3g} mm < "
                f"`min_wall_mm` {t}; try a <= {wall:.3g}",
                nearest=_replace(p, kernel_radius_mm=r, patch_radius_mm=round(0.99 * wall, 3)),
            )
    return _replace(p, kernel_radius_mm=float(r), patch_radius_mm=float(a))


def _kernel_fits(lim: Limits) -> bool:
    """Whether automatic sizing of r finds a kernel radius for ``lim``'s parameters."""
    p = lim.parameters
    R = p.shell_radius_mm
    r_max = (lim.inner_shell_radius - p.min_wall_mm) / lim.kernel.circumradius - p.clearance_mm
    if r_max <= 0.1 * R:
        return False
    need = PATCH_FLOOR_MM if p.patch_radius_mm is None else p.patch_radius_mm
    margin = p.patch_radius_mm is None
    return any(
        _a_max(lim, c, margin=margin) >= need
        for c in np.linspace(0.1 * R, min(0.45 * R, r_max), 71)
    )


def _with(lim: Limits, **changes) -> Limits:
    return dataclasses.replace(lim, parameters=_replace(lim.parameters, **changes))


def _smallest_radius(lim: Limits) -> float | None:
    """The smallest whole-mm shell radius R (up to `MAX_SUGGESTED_RADIUS_MM`) that fits."""
    start = math.floor(lim.parameters.shell_radius_mm) + 1
    for R in range(start, MAX_SUGGESTED_RADIUS_MM + 1):
        if _kernel_fits(_with(lim, shell_radius_mm=float(R))):
            return float(R)
    return None


def _smallest_margin(lim: Limits) -> float | None:
    """The smallest target margin (in 0.5° steps, below 45°) that fits at the given R."""
    if lim.parameters.patch_radius_mm is not None:
        return None  # the margin only steers the automatic patch size
    start = math.floor(2 * lim.parameters.target_margin_deg) / 2 + 0.5
    for margin in np.arange(start, 45.0, 0.5):
        if _kernel_fits(_with(lim, target_margin_deg=float(margin))):
            return float(margin)
    return None


def _what_fits(lim: Limits) -> str:
    """The advice of a probe that does not fit: the parameter values that do, by name."""
    R, margin = _smallest_radius(lim), _smallest_margin(lim)
    options = []
    if R is not None:
        options.append(f"`shell_radius_mm` {R:g} (a {2 * R:g} mm probe)")
    if margin is not None:
        options.append(
            f"`target_margin_deg` {margin:g} at R={lim.parameters.shell_radius_mm:g} mm "
            "(patches that see further outside their cells)"
        )
    if not options:
        return "raise `shell_radius_mm` or `target_margin_deg`, or lower `min_wall_mm`"
    return "it fits with " + " or with ".join(options)


def _nearest_fit(lim: Limits) -> ProbeParameters | None:
    R = _smallest_radius(lim)
    return None if R is None else _replace(lim.parameters, shell_radius_mm=R)


def _replace(p: ProbeParameters, **changes) -> ProbeParameters:
    return dataclasses.replace(p, **changes)
