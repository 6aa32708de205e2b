"""The held-out shading error of a simulated response: ideal, printed and calibrated.

On the response grid (ω_j, w_j), an environment (luminance sky y_j, sun s with irradiance E) is
measured three ways, each giving L_i = S_i / C_i:

- ideal: S_i = Σ_j B_ij y_j + E (n_i·s)⁺ [s ∈ P_i];
- printed: S_i = Σ_j M_b,ij y_j + E M_b,ij*/w_j* (the sun at its nearest node j*), M_b the
  response of the probe on its page (`Response.on_page`: M above the horizon plus the page's
  reflection; M for a response without a page);
- calibrated: Q S of the printed S (Q the response's `calibration`).

The error is `probeopt.model.ShadingLoss`'s for the piecewise-constant reconstruction: with M_t
random occluded cosines T_m (`RandomOccluders`),

    e_m = Σ_i L_i Σ_{j∈P_i} w_j T_m(ω_j) − (Σ_j w_j T_m(ω_j) y_j + E T_m(s)),
    ε = √(mean_m e_m²) / mean_m(∫ (n_m·ω)⁺ L dω),

averaged over the environments of each set. `default_check` holds the two priors of the
physical-response experiment (the Zürich sun path of 21 June and the indoor prior), held out.
"""

import dataclasses
import functools

import numpy as np

from ..partition import nearest_cell

#: The check's priors: the Zürich sun path on 21 June (latitude, longitude, date) and rooms.
CHECK_SITE = (47.3769, 8.5417, "2026-06-21")
#: Held-out environments per prior and random occluded cosines of the default check.
CHECK_ENVIRONMENTS = 16
CHECK_TRANSPORT = 64


@dataclasses.dataclass(frozen=True)
class EnvironmentSet:
    """Environments on the check's grid: `sky` (b, n) luminance radiance, `sun` (b, 3) ENU unit
    directions, `irradiance` (b,) the sun's luminance normal irradiance, and the transport at
    the suns: `sun_transport`, `sun_unshadowed` (b, M)."""

    sky: np.ndarray
    sun: np.ndarray
    irradiance: np.ndarray
    sun_transport: np.ndarray
    sun_unshadowed: np.ndarray


@dataclasses.dataclass(frozen=True)
class ShadingCheck:
    """Environment sets on a Fibonacci grid of `directions` (n, 3), `weights` (n,) sr (the
    response's own grid: `simulate_response(n_grid=n)`), and M random occluded cosines
    `transport`, `unshadowed` (M, n) on it. `sets`: {name: `EnvironmentSet`}."""

    directions: np.ndarray
    weights: np.ndarray
    transport: np.ndarray
    unshadowed: np.ndarray
    sets: dict

    def errors(self, response, cells) -> dict:
        """{set: {"ideal", "printed", "calibrated": mean ε}} of a `Response` of ``cells``."""
        directions = np.asarray(response.directions)
        if directions.shape != self.directions.shape or not np.allclose(
            directions, self.directions
        ):
            raise ValueError(
                f"the response's grid ({len(directions)} directions) is not the check's "
                f"({len(self.directions)}): simulate it with n_grid={len(self.directions)}"
            )
        k = cells.k
        m, b = response.on_page, np.asarray(response.ideal)
        q, c = np.asarray(response.calibration), np.asarray(response.cosine_integrals)
        w = self.weights
        owner = np.asarray(nearest_cell(self.directions, np.asarray(cells.directions)))
        onehot = np.zeros((len(owner), k))
        onehot[np.arange(len(owner)), owner] = 1.0
        cell_t = self.transport @ (w[:, None] * onehot)  # (M, k)
        out = {}
        for name, env in self.sets.items():
            y, sun, e = env.sky, env.sun, env.irradiance
            owner_sun = np.argmax(sun @ np.asarray(cells.directions).T, axis=1)
            cos_sun = np.maximum(np.einsum("bx,bx->b", cells.normals[owner_sun], sun), 0.0)
            s_ideal = y @ b.T
            s_ideal[np.arange(len(y)), owner_sun] += e * cos_sun
            node = np.argmax(sun @ self.directions.T, axis=1)
            s_print = y @ m.T + e[:, None] * (m[:, node] / w[node]).T
            truth = (y * w) @ self.transport.T + e[:, None] * env.sun_transport
            lit = (y * w) @ self.unshadowed.T + e[:, None] * env.sun_unshadowed
            out[name] = {}
            for method, s in (
                ("ideal", s_ideal),
                ("printed", s_print),
                ("calibrated", s_print @ q.T),
            ):
                err = (s / c) @ cell_t.T - truth
                eps = np.sqrt(np.mean(err**2, axis=1)) / np.mean(lit, axis=1)
                out[name][method] = float(np.mean(eps))
        return out


def shading_check(grid_size: int, sets: dict, *, key, transport: int = CHECK_TRANSPORT):
    """A `ShadingCheck` on `fibonacci_grid(grid_size)` for ``sets`` {name: (sky (b, n)
    luminance, sun (b, 3), irradiance (b,))}, with ``transport`` `RandomOccluders` drawn from
    ``key`` (a typed PRNG key)."""
    import jax.numpy as jnp

    from ..model import RandomOccluders
    from ..sphere import fibonacci_grid

    grid = fibonacci_grid(grid_size)
    batch = RandomOccluders().sample(key, transport)

    def at(points):
        points = jnp.asarray(points)
        return tuple(np.asarray(a, np.float64) for a in (batch(points), batch.unshadowed(points)))

    directions = np.asarray(grid.directions, np.float64)
    t, u = at(directions)
    built = {}
    for name, (sky, sun, irradiance) in sets.items():
        sun = np.asarray(sun, np.float64)
        t_sun, u_sun = at(sun)
        built[name] = EnvironmentSet(
            np.asarray(sky, np.float64), sun, np.asarray(irradiance, np.float64), t_sun.T, u_sun.T
        )
    return ShadingCheck(directions, np.asarray(grid.weights, np.float64), t, u, built)


@functools.cache
def default_check(grid_size: int = 6000) -> ShadingCheck:
    """The check of the physical-response experiment at small size: `CHECK_ENVIRONMENTS`
    held-out samples of `SunPathPrior` (`CHECK_SITE`) and of `IndoorPrior`, seed 0 (about
    30 s the first time in a process, cached after)."""
    import jax

    from ..lighting import IndoorPrior, SunPathPrior
    from ..lighting.images import LUMA
    from ..sphere import fibonacci_grid

    key = jax.random.key(0)
    grid = fibonacci_grid(grid_size)
    luma = np.asarray(LUMA, np.float64)
    lat, lon, date = CHECK_SITE
    priors = {"sunpath": SunPathPrior(lat, lon, dates=[date]), "indoor": IndoorPrior()}
    sets = {}
    for j, (name, prior) in enumerate(priors.items()):
        envs = prior.sample(jax.random.fold_in(key, 2 + j), CHECK_ENVIRONMENTS, grid, split="test")
        sets[name] = (
            np.asarray(envs.radiance, np.float64) @ luma,
            np.asarray(envs.sun_direction, np.float64),
            np.asarray(envs.sun_irradiance, np.float64) @ luma,
        )
    return shading_check(grid_size, sets, key=jax.random.fold_in(key, 1))
