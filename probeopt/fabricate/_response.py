"""The simulated response of the printed probe: rays cast through the real meshes.

For patch i, S sample points p_s of its disk (equal area) and grid directions ω_j (weights w_j,
a Fibonacci grid of `probeopt.sphere`):

    M_ij = w_j (n_i·ω_j)⁺ · (1/S) Σ_s vis(p_s, ω_j),

so that the simulated measurement is S_i = ρ/π Σ_j M_ij L(ω_j). The ideal response is
B_ij = w_j (n_i·ω_j)⁺ [ω_j ∈ P_i]. Per patch:

- leakage_i = Σ_j M_ij [ω_j ∉ P_i] / Σ_j M_ij, the fraction of the response from outside P_i;
- loss_i = 1 − Σ_j M_ij [ω_j ∈ P_i] / Σ_j B_ij, the ideal response the patch does not see;
- margin_deg_i, the largest angle outside P_i of a direction that a point of the patch sees:
  the largest over the grid rays, and over rays from 24 points of the disk's rim towards points
  just outside each edge of P_i at offsets of ``margin_steps`` fractions of the analytic bound
  (reported as the largest escaping offset plus one step, an upper estimate).

The trade-off: the margin is about asin(2a / (R − r)), so a smaller patch or a thicker shell
sees less outside its cell, but a smaller patch covers fewer camera pixels.

Calibration: Q = argmin_Q ∫ |Q m(ω) − b(ω)|² dω, the k × k matrix that maps the real measurement
to the ideal one best over white-noise radiance (every environment equally likely at every
direction): with the grid, Q = (B W⁻¹ Mᵀ)(M W⁻¹ Mᵀ)⁻¹, W = diag(w). Calibrated coefficients are
L_i = (Q S)_i / (ρ/π · C_i).
"""

import dataclasses
import math
import time

import numpy as np

from ..partition import nearest_cell
from ._cells import Cells, distance_outside_cell
from ._checks import patch_sample_points, rim_points
from ._rays import fibonacci_directions, ray_intersector


@dataclasses.dataclass(frozen=True)
class Response:
    """The simulated response of a probe (see the module docstring for the equations).

    - `matrix`: (k, n) M; `ideal`: (k, n) B; `directions`: (n, 3) ω_j; `weights`: (n,) w_j sr.
    - `leakage`, `loss`: (k,) fractions; `margin_deg`: (k,); `calibration`: (k, k) Q.
    - `cosine_integrals`: (k,) C_i (exact, from the partition), `rays`: rays cast; `seconds`.
    """

    matrix: np.ndarray
    ideal: np.ndarray
    directions: np.ndarray
    weights: np.ndarray
    leakage: np.ndarray
    loss: np.ndarray
    margin_deg: np.ndarray
    calibration: np.ndarray
    cosine_integrals: np.ndarray
    rays: int
    seconds: float

    def calibration_for(self, seen: np.ndarray | None = None) -> np.ndarray:
        """Q for the patches `seen` (k,) bool: the export's `calibration` when every patch is
        seen (or `seen` is None), else Q_s = argmin ∫|Q m_s(ω) − b_s(ω)|² dω refitted on the
        seen rows of M and B (s × s, in the order of the seen patches): Q mixes patches, and a
        patch that was not read has no value to mix."""
        if seen is None or np.all(seen):
            return np.asarray(self.calibration, np.float64)
        index = np.flatnonzero(seen)
        return calibration_matrix(
            np.asarray(self.matrix)[index], np.asarray(self.ideal)[index], self.weights
        )

    def sun_signature(self, direction, *, seen: np.ndarray | None = None) -> np.ndarray:
        """v (k,), sr⁻¹: the calibrated coefficients a unit normal irradiance (1 W·m⁻²) from
        the ENU unit `direction` adds to the printed probe's,

            v = Q m_s / C,   m_s = M[:, j*] / w_{j*},

        j* the response grid node nearest the sun (its irradiance spread over that node's
        solid angle, as `probeopt.render.probe_readings` renders it), Q the calibration
        (`calibration_for(seen)`: refitted on the `seen` patches, zero at the others) and C
        the cosine integrals. The reading is S = ρ/π E m_s and the coefficient π (Q S)/(ρ C):
        the factor ρ/π cancels. For an ideal probe (M = B, Q = I) v_i = (n_i·ω_{j*})⁺
        [ω_{j*} ∈ P_i] / C_i, `probeopt.model.ideal_sun_signature` at the node."""
        s = np.asarray(direction, np.float64).reshape(3)
        directions = np.asarray(self.directions, np.float64)
        j = int(nearest_cell(s / np.linalg.norm(s), directions))
        m = np.asarray(self.matrix, np.float64)[:, j] / float(np.asarray(self.weights)[j])
        c = np.asarray(self.cosine_integrals, np.float64)
        k = m.shape[0]
        seen = np.ones(k, bool) if seen is None else np.asarray(seen, bool)
        index = np.flatnonzero(seen)
        v = np.zeros(k)
        if len(index):
            v[index] = self.calibration_for(seen) @ m[index] / c[index]
        return v


def calibration_matrix(matrix, ideal, weights, *, ridge=1e-10):
    """Q = (B W⁻¹ Mᵀ)(M W⁻¹ Mᵀ + λ I)⁻¹ with λ = ridge · trace / k (for cells that see
    nothing: a zero row of M makes the normal matrix singular)."""
    mw = matrix / weights
    gram = mw @ matrix.T
    gram += ridge * np.trace(gram) / len(gram) * np.eye(len(gram))
    return np.linalg.solve(gram, mw @ ideal.T).T


def simulate_response(
    cells: Cells,
    solids,
    meshes: dict,
    parameters,
    margin_bound_deg: float,
    *,
    n_grid: int = 6000,
    patch_points: int = 8,
    margin_steps: int = 10,
) -> Response:
    """Cast the rays (Embree) and assemble M, B, leakage, loss, margins and Q."""
    start = time.perf_counter()
    engine = ray_intersector([meshes["shell_top"], meshes["shell_bottom"]])
    omega = fibonacci_directions(n_grid)
    weights = np.full(n_grid, 4 * np.pi / n_grid)
    owner = nearest_cell(omega, np.asarray(cells.directions))
    k, a = cells.k, parameters.patch_radius_mm
    matrix = np.zeros((k, n_grid))
    ideal = np.zeros((k, n_grid))
    margin = np.zeros(k)
    rays = 0
    for i in range(k):
        n = cells.normals[i]
        cos = omega @ n
        front = np.flatnonzero(cos > 0)
        ideal[i, front] = weights[front] * cos[front] * (owner[front] == i)
        points = patch_sample_points(
            solids.patch_centres[i], solids.patch_frames[i], a, patch_points
        )
        points = points + 1e-3 * n
        o = np.repeat(points, len(front), axis=0)
        d = np.tile(omega[front], (len(points), 1))
        seen = ~engine.intersects_any(o, d).reshape(len(points), len(front))
        rays += o.shape[0]
        matrix[i, front] = weights[front] * cos[front] * seen.mean(axis=0)
        others = np.delete(cells.directions, i, axis=0)
        outside = front[seen.any(axis=0) & (owner[front] != i)]
        if len(outside):
            dist = distance_outside_cell(
                omega[outside], cells.polygons[i], cells.directions[i], others
            )
            margin[i] = math.degrees(dist.max())
        band, count = _margin_band(engine, cells, solids, i, a, margin_bound_deg, margin_steps)
        margin[i] = max(margin[i], band)
        rays += count
    total = matrix.sum(axis=1)
    inside = (matrix * (owner[None, :] == np.arange(k)[:, None])).sum(axis=1)
    leakage = np.where(total > 0, 1.0 - inside / np.where(total > 0, total, 1.0), 0.0)
    loss = 1.0 - inside / ideal.sum(axis=1)
    return Response(
        matrix=matrix,
        ideal=ideal,
        directions=omega,
        weights=weights,
        leakage=leakage,
        loss=loss,
        margin_deg=margin,
        calibration=calibration_matrix(matrix, ideal, weights),
        cosine_integrals=cells.cosine_integrals,
        rays=rays,
        seconds=time.perf_counter() - start,
    )


def _margin_band(engine, cells, solids, i, a, bound_deg, steps):
    """Rays from the rim towards directions θ outside each edge of P_i (θ up to 1.5 × the
    bound), at about 1° spacing along the edges: the largest escaping θ plus one step."""
    n = cells.normals[i]
    polygon = cells.polygons[i]
    step = math.radians(1.5 * bound_deg) / steps
    thetas = step * np.arange(1, steps + 1)
    boundary = []
    for u, v in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        g = np.cross(u, v)
        length = np.linalg.norm(g)
        if length < 1e-9:
            continue
        g /= length
        count = max(2, int(math.degrees(math.acos(np.clip(u @ v, -1, 1)))) + 1)
        t = (np.arange(count) + 0.5)[:, None] / count
        b = (1 - t) * u + t * v
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        # outward (−g) by θ: the offset point is exactly θ from the convex cell
        out = np.cos(thetas)[None, :, None] * b[:, None, :] - np.sin(thetas)[None, :, None] * g
        boundary.append((out.reshape(-1, 3), np.tile(thetas, count)))
    if not boundary:
        return 0.0, 0
    dirs = np.concatenate([x for x, _ in boundary])
    theta = np.concatenate([t for _, t in boundary])
    front = dirs @ n > 0
    dirs, theta = dirs[front], theta[front]
    points = rim_points(solids.patch_centres[i], solids.patch_frames[i], a, 24) + 1e-3 * n
    o = np.repeat(points, len(dirs), axis=0)
    d = np.tile(dirs, (len(points), 1))
    escaped = ~engine.intersects_any(o, d)
    if not escaped.any():
        return 0.0, len(o)
    # One step above the largest escaping offset, but within the analytic bound when the rays
    # agree with it (the bound is rigorous; the step only covers the sampling).
    largest = math.degrees(np.tile(theta, len(points))[escaped].max())
    upper = largest + math.degrees(step)
    return (min(upper, bound_deg) if largest <= bound_deg else upper), len(o)
