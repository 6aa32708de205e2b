"""The ground below the horizon: a Lambertian plane lit by the sun and the sky, and the
upper-hemisphere quadrature that gives its irradiance."""

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ...sphere import SphereGrid, check_directions


def upper_hemisphere_grid(n_elevation: int = 32, n_azimuth: int = 64) -> SphereGrid:
    """A product quadrature of the upper hemisphere (z > 0) for ∫ f(ω) dω.

    Gauss–Legendre in μ = cos θ on (0, 1) with `n_elevation` nodes times the midpoint rule in
    azimuth with `n_azimuth` nodes; weight w = w_μ · 2π / n_azimuth (steradians, Σ w = 2π).
    Spectrally accurate in μ and exact in azimuth for |m| < n_azimuth, so the smooth Perez sky
    integrates to < 1e-4 relative error at the default size.

    **Arguments:**

    - `n_elevation`, `n_azimuth`: node counts, integers >= 1.

    **Returns:** a `SphereGrid` of `n_elevation · n_azimuth` directions (ENU), all with z > 0.
    """
    if int(n_elevation) < 1 or int(n_azimuth) < 1:
        raise ValueError(
            f"`n_elevation` and `n_azimuth` must be >= 1, got {n_elevation}, {n_azimuth}"
        )
    x, w = np.polynomial.legendre.leggauss(int(n_elevation))
    mu, w_mu = 0.5 * (x + 1.0), 0.5 * w
    phi = 2.0 * np.pi * (np.arange(int(n_azimuth)) + 0.5) / int(n_azimuth)
    mm, pp = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - mm * mm)
    directions = np.stack([s * np.cos(pp), s * np.sin(pp), mm], axis=-1).reshape(-1, 3)
    weights = np.broadcast_to(w_mu[:, None] * (2.0 * np.pi / int(n_azimuth)), mm.shape)
    return SphereGrid(jnp.asarray(directions), jnp.asarray(weights.reshape(-1)))


def horizontal_irradiance(sky_radiance: Float[Array, "n 3"], grid: SphereGrid) -> Float[Array, "3"]:
    """Sky irradiance on a horizontal plane, E_h = ∫_{z>0} L(ω) cos θ dω ≈ Σ w_j L_j z_j.

    **Arguments:**

    - `sky_radiance`: L at the grid's directions, shape `(n, 3)`, W·sr⁻¹·m⁻².
    - `grid`: an upper-hemisphere `SphereGrid` (e.g. `upper_hemisphere_grid()`).

    **Returns:** E_h, shape `(3,)`, W/m² per channel.
    """
    cos = jnp.maximum(grid.directions[:, 2], 0.0)
    return grid.integrate(sky_radiance * cos[:, None])


def ground_radiance(
    directions: Float[Array, "*b 3"],
    albedo: Float[Array, "3"],
    e_horizontal: Float[Array, "3"],
) -> Float[Array, "*b 3"]:
    """Radiance of an infinite Lambertian ground, L_g = a / π · E_h, seen below the horizon.

    E_h is the total (sun + sky) irradiance on the horizontal plane; the ground's own light
    reflected back by the sky is neglected. Directions with z >= 0 get 0.

    **Arguments:**

    - `directions`: unit directions, shape `(*b, 3)`, ENU frame.
    - `albedo`: ground albedo a per channel, shape `(3,)`, in [0, 1].
    - `e_horizontal`: E_h, shape `(3,)`, W/m².

    **Returns:** radiance, shape `(*b, 3)`, W·sr⁻¹·m⁻².
    """
    check_directions("directions", directions)
    below = (directions[..., 2] < 0)[..., None]
    value = (albedo * e_horizontal / jnp.pi).reshape((1,) * (below.ndim - 1) + (3,))
    return jnp.where(below, value, 0.0)
