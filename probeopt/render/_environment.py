"""The lighting a render sees: a sky map without the sun disk plus an analytic sun."""

import os

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..lighting import EnvironmentBatch, EnvMap
from ..lighting.outdoor import AnalyticSun, OutdoorEnvironment
from ..lighting.rooms import Room
from ..partition import nearest_cell
from ..sphere import SphereGrid, equirect_directions, equirect_grid


class Lighting(eqx.Module):
    """Distant lighting for rendering: L(ω) = L_sky(ω) + E_sun δ_disk(ω − s).

    **Fields:**

    - `sky`: an `EnvMap` (H, 2H, 3) of linear RGB radiance without the sun disk, W·sr⁻¹·m⁻²,
      looked up bilinearly.
    - `sun`: an `AnalyticSun` (direction s, ENU; normal irradiance E_sun, W/m² per channel;
      zero irradiance when there is no sun).
    """

    sky: EnvMap
    sun: AnalyticSun

    @property
    def has_sun(self) -> bool:
        return bool(np.any(np.asarray(self.sun.irradiance) > 0))

    def radiance(self, directions: np.ndarray) -> np.ndarray:
        """L_sky at unit ENU directions (n, 3) → (n, 3) float64: the bilinear lookup of
        `probeopt.sphere.equirect_lookup` (wrap in azimuth, clamp at the poles), in NumPy so
        that the ray batches of every size reuse no compiled program."""
        return bilinear_lookup(np.asarray(self.sky.radiance, dtype=np.float64), directions)

    def background(self, directions: np.ndarray, *, sun_disk: bool = False) -> np.ndarray:
        """What a camera sees along `directions` (n, 3): the sky, and with `sun_disk` the sun
        painted as a uniform disk of radiance E_sun / Ω_sun."""
        out = self.radiance(directions)
        if sun_disk and self.has_sun:
            s = np.asarray(self.sun.direction, dtype=np.float64)
            cos_r = np.cos(np.deg2rad(0.5 * self.sun.angular_diameter_deg))
            inside = directions @ s >= cos_r
            out[inside] += np.asarray(self.sun.irradiance) / self.sun.solid_angle
        return out

    def batch(self) -> tuple[EnvironmentBatch, SphereGrid]:
        """This lighting as a one-member `EnvironmentBatch` on the sky map's own pixel grid
        (`equirect_grid`, exact pixel solid angles), for measuring coefficients."""
        grid = equirect_grid(self.sky.height)
        radiance = jnp.asarray(self.sky.radiance, jnp.float64).reshape(1, -1, 3)
        s = jnp.asarray(self.sun.direction, jnp.float64)[None]
        e = jnp.asarray(self.sun.irradiance, jnp.float64)[None]
        return EnvironmentBatch(radiance, s, e), grid


def _no_sun() -> AnalyticSun:
    return AnalyticSun(jnp.asarray([0.0, 0.0, 1.0]), jnp.zeros(3))


def as_lighting(
    environment,
    *,
    grid: SphereGrid | None = None,
    index: int = 0,
    height: int = 128,
    extract_sun: bool = True,
) -> Lighting:
    """Turn what a user has into a `Lighting`.

    - a `Lighting`: returned as it is;
    - a path: read with `probeopt.lighting.load_envmap` (an `HDRFileError`, a `ValueError`, for
      a bad file, e.g. one whose width is not twice its height), then as an `EnvMap`;
    - an `EnvMap` (a sun painted in its pixels is split off as an analytic sun by the HDRI
      prior's `extract_sun` when `extract_sun`, so Monte Carlo samples it explicitly);
    - an `EnvironmentBatch` with its `grid`: member `index`, the sky taken to an equirect map of
      `height` rows by nearest grid node, the sun kept analytic;
    - an `OutdoorEnvironment` or a `Room`: the sky
      sampled at the pixel centres of a `height`-row map, the sun kept analytic.

    **Raises:** `ValueError` for anything else, or a batch without its grid.
    """
    if isinstance(environment, Lighting):
        return environment
    if isinstance(environment, str | os.PathLike):
        from ..lighting import load_envmap

        environment = load_envmap(environment)
    if isinstance(environment, EnvMap):
        if extract_sun:
            from ..lighting.priors import extract_sun as split_sun

            found = split_sun(np.asarray(environment.radiance))
            if found is not None:
                image, direction, irradiance = found
                image = np.maximum(image, 0.0).astype(np.float32)
                sun = AnalyticSun(jnp.asarray(direction), jnp.asarray(irradiance))
                return Lighting(EnvMap(image), sun)
        return Lighting(environment, _no_sun())
    if isinstance(environment, EnvironmentBatch):
        if not isinstance(grid, SphereGrid) or grid.size != environment.radiance.shape[1]:
            raise ValueError(
                "an `EnvironmentBatch` needs the `grid` it was sampled on "
                f"({environment.radiance.shape[1]} directions)"
            )
        if not 0 <= index < environment.size:
            raise ValueError(f"`index` must lie in [0, {environment.size}), got {index}")
        d = np.asarray(equirect_directions(height)).reshape(-1, 3)
        nodes = np.asarray(grid.directions)
        nearest = np.concatenate(
            [nearest_cell(d[i : i + 4096], nodes) for i in range(0, len(d), 4096)]
        )
        sky = np.asarray(environment.radiance[index])[nearest].reshape(height, 2 * height, 3)
        sun = AnalyticSun(
            jnp.asarray(environment.sun_direction[index]),
            jnp.asarray(environment.sun_irradiance[index]),
        )
        return Lighting(EnvMap(np.maximum(sky, 0.0)), sun)
    if isinstance(environment, OutdoorEnvironment | Room):
        sky = np.asarray(environment.radiance(equirect_directions(height)))
        return Lighting(EnvMap(np.maximum(sky, 0.0)), environment.sun)
    raise ValueError(
        "`environment` must be an EnvMap, an EnvironmentBatch (with its grid), an "
        f"OutdoorEnvironment, a Room or a Lighting, got {type(environment).__name__}"
    )


def bilinear_lookup(image: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """NumPy twin of `probeopt.sphere.equirect_lookup` for an (H, 2H, c) image and (n, 3)
    directions: row = H (1/2 − el/π), col = W (1/2 + az/2π), bilinear between pixel centres."""
    height, width = image.shape[:2]
    x, y, z = directions[:, 0], directions[:, 1], directions[:, 2]
    az = np.arctan2(x, y)
    el = np.arctan2(z, np.hypot(x, y))
    row = height * (0.5 - el / np.pi)
    col = width * (0.5 + az / (2.0 * np.pi))
    u = col - 0.5
    v = np.clip(row - 0.5, 0.0, height - 1.0)
    c0f, r0f = np.floor(u), np.floor(v)
    fu, fv = (u - c0f)[:, None], (v - r0f)[:, None]
    c0 = np.mod(c0f.astype(np.int64), width)
    c1 = np.mod(c0 + 1, width)
    r0 = np.clip(r0f.astype(np.int64), 0, height - 1)
    r1 = np.minimum(r0 + 1, height - 1)
    top = (1 - fu) * image[r0, c0] + fu * image[r0, c1]
    bottom = (1 - fu) * image[r1, c0] + fu * image[r1, c1]
    return (1 - fv) * top + fv * bottom
