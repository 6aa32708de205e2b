"""Quadrature grids on the unit sphere: directions with solid-angle weights."""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._checks import check_positive_int


class SphereGrid(eqx.Module):
    """A quadrature rule on the unit sphere: ∫ f(ω) dω ≈ Σ_j w_j f(ω_j).

    **Fields:**

    - `directions`: unit directions ω_j, shape `(n, 3)`, ENU frame.
    - `weights`: quadrature weights w_j in steradians, shape `(n,)`; they sum to 4π.
    """

    directions: Float[Array, "n 3"]
    weights: Float[Array, " n"]

    def __check_init__(self):
        shape = self.directions.shape
        if len(shape) != 2 or shape[1] != 3:
            raise ValueError(f"`directions` must have shape (n, 3), got {tuple(shape)}")
        if self.weights.shape != (shape[0],):
            raise ValueError(
                f"`weights` must have shape ({shape[0]},) to match `directions`, "
                f"got {tuple(self.weights.shape)}"
            )

    @property
    def size(self) -> int:
        """Number of quadrature nodes n."""
        return self.directions.shape[0]

    def integrate(self, values: Float[Array, " n *rest"]) -> Float[Array, "*rest"]:
        """Σ_j w_j f_j: the quadrature of `values` (shape `(n, *rest)`, sampled at `directions`).

        The result has the units of `values` times steradians, shape `(*rest)`.
        """
        if values.ndim < 1 or values.shape[0] != self.size:
            raise ValueError(
                f"`values` must have shape ({self.size}, ...) to match the grid, "
                f"got {tuple(values.shape)}"
            )
        return jnp.tensordot(self.weights, values, axes=1)


def fibonacci_grid(n: int) -> SphereGrid:
    """The spherical Fibonacci grid of `n` points with equal weights 4π/n.

    Point i ∈ {0, …, n−1} has z_i = 1 − (2i + 1)/n (the midpoints of n equal-area bands) and
    longitude φ_i = 2π · frac(i/Φ) with Φ the golden ratio, so the points are nearly equal-area
    and evenly spread (Swinbank & Purser 2006; González 2010). Deterministic.

    **Arguments:**

    - `n`: number of points, an integer >= 1.

    **Returns:** a `SphereGrid` with `directions` of shape `(n, 3)` (ENU) and `weights` in sr.
    """
    n = check_positive_int("n", n)
    i = np.arange(n, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / n
    # frac(i / Φ) first: i · 2π/Φ would lose the low bits of the angle for large i.
    phi = 2.0 * np.pi * np.mod(i * (2.0 / (1.0 + math.sqrt(5.0))), 1.0)
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    directions = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=-1)
    weights = np.full(n, 4.0 * np.pi / n)
    return SphereGrid(jnp.asarray(directions), jnp.asarray(weights))


def gauss_legendre_grid(n: int) -> SphereGrid:
    """A product Gauss–Legendre rule: n Gauss–Legendre nodes in z = cos θ times 2n equally
    spaced longitudes, 2n² nodes in all.

    It integrates every polynomial in (x, y, z) of total degree <= 2n − 1 exactly (to rounding),
    so products Y_lm Y_l'm' with l + l' <= 2n − 1; use n >= lmax + 1 for exact SH projection
    of band-limited functions up to `lmax`.

    **Arguments:**

    - `n`: number of latitude nodes, an integer >= 1.

    **Returns:** a `SphereGrid` with `directions` of shape `(2n², 3)`, weights in sr summing to
    4π. Node j = i · 2n + k has the i-th z node (descending from the North pole) and longitude
    φ_k = 2π(k + 0.5)/(2n) counter-clockwise from East.
    """
    n = check_positive_int("n", n)
    z, wz = np.polynomial.legendre.leggauss(n)
    z, wz = z[::-1], wz[::-1]
    phi = 2.0 * np.pi * (np.arange(2 * n) + 0.5) / (2 * n)
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))[:, None]
    directions = np.stack(
        np.broadcast_arrays(rho * np.cos(phi)[None, :], rho * np.sin(phi)[None, :], z[:, None]),
        axis=-1,
    ).reshape(-1, 3)
    weights = np.broadcast_to(wz[:, None] * (np.pi / n), (n, 2 * n)).reshape(-1)
    return SphereGrid(jnp.asarray(directions), jnp.asarray(weights))
