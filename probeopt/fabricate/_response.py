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

The page (`probeopt.fabricate._page`): on its marker page the patch rays below the horizon see
the page, not the environment, so the probe as photographed reads S = ρ/π M_b L with

    M_b,ij = M_ij [ω_j,z ≥ 0] + page_ij,

page_ij the page's reflection of node j's light (its albedo ρ_b and the probe's shadow on it).
The page hides the ground below the horizon, which the ideal probe sees: Q aims at B_g
(`Response.target`), B with the ground below the horizon taken as Lambertian of albedo a_g
(`GROUND_ALBEDO`) lit by the sky, and the sun's own share (through the tunnels, off the page,
off that ground) is removed exactly by `SunAware` through `Response.sun_signature`.
White noise: Q = (B_g W⁻¹ M_bᵀ)(M_b W⁻¹ M_bᵀ)⁻¹. On a prior's own environments L_n (radiance
on the grid without the sun), `Response.fitted_on`:

    Q = X G⁻¹,  G = Σ_n (M_b L_n)(M_b L_n)ᵀ + μ M_b W⁻¹ M_bᵀ,
                X = Σ_n (B_g L_n)(M_b L_n)ᵀ + μ B_g W⁻¹ M_bᵀ,

the white-noise fit (μ alone) with the samples' statistics added; μ = `CALIBRATION_SHRINK` ×
tr(Σ_n ...)/tr(M_b W⁻¹ M_bᵀ). G and X are kept (`normal_matrix`, `cross_matrix`) so that a
subset s of seen patches refits as Q_s = X_ss G_ss⁻¹.
"""

import dataclasses
import math
import time
from typing import Literal

import numpy as np

from ..partition import nearest_cell
from ._cells import Cells, distance_outside_cell
from ._checks import patch_sample_points, rim_points
from ._page import PAGE_ALBEDO, Page, page_response
from ._rays import fibonacci_directions, ray_intersector
from ._sunlight import PrintedSun

#: μ of the prior-sample calibration relative to the samples' scale (module docstring): small,
#: so the samples decide where they have information, and the white-noise fit keeps Q defined
#: along directions the samples never excite.
CALIBRATION_SHRINK = 0.01
#: a_g of the ground that the page hides from the printed probe (`Response.target`): the
#: middle of the sun-path prior's grey ground albedo range (0.1–0.3) and `outdoor_environment`'s
#: default. The ideal probe's cells below the horizon see that ground; the printed one sees
#: the page, so its readings there say nothing of the real ground: set it for your scene.
GROUND_ALBEDO = 0.2


@dataclasses.dataclass(frozen=True)
class Response:
    """The simulated response of a probe (see the module docstring for the equations).

    - `matrix`: (k, n) M; `ideal`: (k, n) B; `directions`: (n, 3) ω_j; `weights`: (n,) w_j sr.
    - `leakage`, `loss`: (k,) fractions; `margin_deg`: (k,); `calibration`: (k, k) Q.
    - `cosine_integrals`: (k,) C_i (exact, from the partition), `rays`: rays cast; `seconds`.
    - `page`: (k, n) the page's share of M_b, sr (None: no page modelled, an old file; then
      M_b = M); `page_albedo`: its ρ_b; `ground_albedo`: a_g of the ground the page hides,
      for the calibration's target B_g (None: `GROUND_ALBEDO`).
    - `normal_matrix`, `cross_matrix`: (k, k) G and X of the fit (None: the white-noise fit
      of M_b, recomputed); `calibration_fit`: "white" or "prior" (fitted on samples);
      `calibration_priors`: what the export's prior fit used (`prior_calibration`), or None.
    - `sunlight`: the exact directional response (`PrintedSun`, from the meshes), or None
      (then the sun's response is the nearest grid node's column of M_b).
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
    page: np.ndarray | None = None
    page_albedo: float | None = None
    ground_albedo: float | None = None
    normal_matrix: np.ndarray | None = None
    cross_matrix: np.ndarray | None = None
    calibration_fit: str = "white"
    calibration_priors: dict | None = None
    sunlight: PrintedSun | None = None

    @property
    def on_page(self) -> np.ndarray:
        """M_b (k, n), sr: the response of the probe standing on its page (M without a page)."""
        m = np.asarray(self.matrix, np.float64)
        if self.page is None:
            return m
        up = np.asarray(self.directions)[:, 2] >= 0
        return np.where(up[None, :], m, 0.0) + np.asarray(self.page, np.float64)

    @property
    def target(self) -> np.ndarray:
        """B_g (k, n), sr: the ideal response the calibration aims at. Without a page, B. On
        the page, the ground the page hides is the Lambertian ground of albedo a_g
        (`ground_albedo`) lit by the sky, L_g = a_g/π Σ_j h_j L_j, h_j = w_j (ω_j,z)⁺:

            B_g,ij = B_ij [ω_j,z ≥ 0] + a_g/π G_i h_j,   G_i = Σ_{j: ω_j,z < 0} B_ij,

        (the ground's sunlit part is the sun's, `sun_signature`)."""
        b = np.asarray(self.ideal, np.float64)
        if self.page is None:
            return b
        z = np.asarray(self.directions, np.float64)[:, 2]
        below = b[:, z < 0].sum(axis=1)
        h = np.asarray(self.weights) * np.maximum(z, 0.0)
        return np.where(z[None, :] >= 0, b, 0.0) + (self._ground / math.pi) * np.outer(below, h)

    @property
    def _ground(self) -> float:
        return GROUND_ALBEDO if self.ground_albedo is None else float(self.ground_albedo)

    def ground_sun(self, direction) -> np.ndarray:
        """g (k,): the ideal coefficients a unit normal irradiance from the ENU unit
        `direction` adds through the ground the page hides, a_g/π (s_z)⁺ G_i / C_i (zero
        without a page)."""
        k = len(self.cosine_integrals)
        if self.page is None:
            return np.zeros(k)
        s = np.asarray(direction, np.float64).reshape(3)
        s = s / np.linalg.norm(s)
        b = np.asarray(self.ideal, np.float64)
        below = b[:, np.asarray(self.directions)[:, 2] < 0].sum(axis=1)
        c = np.asarray(self.cosine_integrals, np.float64)
        return self._ground / math.pi * max(s[2], 0.0) * below / c

    def with_ground(self, albedo: float) -> "Response":
        """This response for a scene whose ground (below the horizon) has albedo a_g =
        ``albedo``: `ground_albedo` set and Q the white-noise fit onto the new target (a fit on
        samples would need them again: refit with `fitted_on`). Outdoors the ground is dark
        (0.1–0.3); in a room, floor and walls below the horizon are about as bright as the
        room above it, an effective a_g near 1."""
        if not 0 <= albedo <= 1:
            raise ValueError(f"`albedo` must be in [0, 1], got {albedo!r}")
        out = dataclasses.replace(
            self,
            ground_albedo=float(albedo),
            normal_matrix=None,
            cross_matrix=None,
            calibration_fit="white",
            calibration_priors=None,
        )
        return dataclasses.replace(
            out, calibration=calibration_matrix(out.on_page, out.target, self.weights)
        )

    def fitted_on(
        self,
        radiance: np.ndarray,
        *,
        shrink: float = CALIBRATION_SHRINK,
        aim: Literal["ground", "samples"] = "ground",
    ):
        """This response with Q fitted on a prior's environments (module docstring):
        ``radiance`` (b, n) on the response grid (one channel, e.g. luminance), without the
        sun, which `SunAware` removes exactly (`sun_signature`): Q = argmin Σ_n |Q M_b L_n −
        T L_n|² + μ (the white-noise fit), T = B_g (``aim="ground"``: below the horizon the
        ground model, whose sunlit share the sun signature carries) or B (``"samples"``: the
        samples' own view below the horizon, learnt from the rest, for priors without a sun
        such as rooms, where floor and walls are not a sky-lit ground)."""
        m = self.on_page
        b = self.target if aim == "ground" else np.asarray(self.ideal, np.float64)
        y = np.asarray(radiance, np.float64)
        if y.ndim != 2 or y.shape[1] != m.shape[1]:
            raise ValueError(f"`radiance` must have shape (b, {m.shape[1]}), got {y.shape}")
        read, want = y @ m.T, y @ b.T
        mw = m / self.weights
        g0, x0 = mw @ m.T, mw @ b.T
        mu = shrink * np.trace(read.T @ read) / np.trace(g0)
        g = read.T @ read + mu * g0
        x = (want.T @ read) + mu * x0.T
        return dataclasses.replace(
            self,
            normal_matrix=g,
            cross_matrix=x,
            calibration=_solve(g, x),
            calibration_fit="prior",
            calibration_priors=None,
        )

    def calibration_for(self, seen: np.ndarray | None = None) -> np.ndarray:
        """Q for the patches `seen` (k,) bool: the export's `calibration` when every patch is
        seen (or `seen` is None), else Q_s = argmin ∫|Q m_s(ω) − b_s(ω)|² dω refitted on the
        seen rows of M and B (s × s, in the order of the seen patches): Q mixes patches, and a
        patch that was not read has no value to mix."""
        if seen is None or np.all(seen):
            return np.asarray(self.calibration, np.float64)
        index = np.flatnonzero(seen)
        if self.normal_matrix is not None:
            g = np.asarray(self.normal_matrix)[np.ix_(index, index)]
            return _solve(g, np.asarray(self.cross_matrix)[np.ix_(index, index)])
        return calibration_matrix(self.on_page[index], self.target[index], self.weights)

    def sun_response(
        self, direction, *, part: Literal["all", "direct", "page"] = "all"
    ) -> np.ndarray:
        """m_s (k,): the readings (over ρ/π) of a unit normal irradiance from the ENU unit
        `direction`, on the page: exact (`sunlight`, ray cast) when the export's meshes are at
        hand, else from the grid node j* nearest the sun (direct M[:, j*] / w_{j*} above the
        horizon, page page[:, j*] / w_{j*}). `part`: both terms, the sun seen through the
        tunnels ("direct") or its reflection by the page ("page")."""
        s = np.asarray(direction, np.float64).reshape(3)
        s = s / np.linalg.norm(s)
        if self.sunlight is not None:
            direct, page = self.sunlight.response(s)
        else:
            directions = np.asarray(self.directions, np.float64)
            j = int(nearest_cell(s, directions))
            w = float(np.asarray(self.weights)[j])
            direct = np.asarray(self.matrix, np.float64)[:, j] / w
            page = np.zeros_like(direct)
            if self.page is not None:
                direct = direct * (directions[j, 2] >= 0)
                page = np.asarray(self.page, np.float64)[:, j] / w
        return {"all": direct + page, "direct": direct, "page": page}[part]

    def sun_signature(self, direction, *, seen: np.ndarray | None = None) -> np.ndarray:
        """v (k,), sr⁻¹: the calibrated coefficients a unit normal irradiance (1 W·m⁻²) from
        the ENU unit `direction` adds to the printed probe's,

            v = Q m_s / C − g,   m_s = `sun_response(direction)`,  g = `ground_sun(direction)`

        (m_s exact by ray casting when `sunlight` is set, else the nearest grid node's): the
        sun seen through the tunnels and reflected by the page, which `SunAware` removes from
        every patch, less the ideal ground's sunlit share, which the ideal probe sees (zero
        without a page). Q the calibration
        (`calibration_for(seen)`: refitted on the `seen` patches, zero at the others) and C
        the cosine integrals. The reading is S = ρ/π E m_s and the coefficient π (Q S)/(ρ C):
        the factor ρ/π cancels. For an ideal probe (M = B, Q = I, no page) v_i = (n_i·s)⁺
        [s ∈ P_i] / C_i, `probeopt.model.ideal_sun_signature`."""
        m = self.sun_response(direction)
        c = np.asarray(self.cosine_integrals, np.float64)
        k = m.shape[0]
        seen = np.ones(k, bool) if seen is None else np.asarray(seen, bool)
        index = np.flatnonzero(seen)
        v = np.zeros(k)
        if len(index):
            v[index] = self.calibration_for(seen) @ m[index] / c[index]
        return v - self.ground_sun(direction) * seen


def calibration_matrix(matrix, ideal, weights, *, ridge=1e-10):
    """Q = (B W⁻¹ Mᵀ)(M W⁻¹ Mᵀ + λ I)⁻¹ with λ = ridge · trace / k (for cells that see
    nothing: a zero row of M makes the normal matrix singular)."""
    mw = matrix / weights
    return _solve(mw @ matrix.T, (mw @ ideal.T).T, ridge=ridge)


def _solve(gram, cross, *, ridge=1e-10):
    """Q = X (G + λ I)⁻¹, λ = ridge · tr(G)/k (G symmetric)."""
    gram = gram + ridge * np.trace(gram) / len(gram) * np.eye(len(gram))
    return np.linalg.solve(gram, np.asarray(cross).T).T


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
    page_albedo: float | None = PAGE_ALBEDO,
) -> Response:
    """Cast the rays (Embree) and assemble M, B, leakage, loss, margins, the page's share
    (on the foot plane, albedo ``page_albedo``; None: no page) and Q (white noise, on M_b)."""
    start = time.perf_counter()
    engine = ray_intersector([meshes["shell_top"], meshes["shell_bottom"]])
    omega = fibonacci_directions(n_grid)
    weights = np.full(n_grid, 4 * np.pi / n_grid)
    page = None
    if page_albedo is not None:
        every = ray_intersector([meshes[p] for p in ("kernel", "shell_top", "shell_bottom")])
        page = Page.build(
            every,
            float(solids.foot[2]),
            solids.foot[:2],
            parameters.shell_radius_mm,
            omega,
            weights,
            albedo=page_albedo,
        )
    page_rows = np.zeros((cells.k, n_grid))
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
        if page is not None:
            free = seen.ravel()
            w = np.tile(weights[front] * cos[front], len(points)) / len(points)
            page_rows[i] = page_response(page, o[free], d[free], w[free])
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
    rays += 0 if page is None else page.irradiance.shape[0] * int((omega[:, 2] > 0).sum())
    total = matrix.sum(axis=1)
    inside = (matrix * (owner[None, :] == np.arange(k)[:, None])).sum(axis=1)
    leakage = np.where(total > 0, 1.0 - inside / np.where(total > 0, total, 1.0), 0.0)
    loss = 1.0 - inside / ideal.sum(axis=1)
    sunlight = PrintedSun(
        meshes,
        cells.normals,
        solids.patch_centres,
        a,
        None if page is None else page.height,
        page_albedo,
        omega,
        weights,
    )
    out = Response(
        matrix=matrix,
        ideal=ideal,
        directions=omega,
        weights=weights,
        leakage=leakage,
        loss=loss,
        margin_deg=margin,
        calibration=np.eye(cells.k),
        cosine_integrals=cells.cosine_integrals,
        rays=rays,
        seconds=time.perf_counter() - start,
        page=None if page is None else page_rows,
        page_albedo=page_albedo,
        ground_albedo=None if page is None else GROUND_ALBEDO,
        sunlight=sunlight,
    )
    return dataclasses.replace(
        out, calibration=calibration_matrix(out.on_page, out.target, weights)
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
