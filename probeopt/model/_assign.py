"""Which Voronoi cell a direction falls in, with a useful gradient: the straight-through assignment.

On a quadrature grid the hard assignment [ω_j ∈ P_i] is piecewise constant in the generators, so
every objective built from it has zero gradient almost everywhere. We keep its *value* and take
the *gradient* of a soft surrogate (Bengio et al. 2013's straight-through estimator):

    a_ji = h_ji + (σ_ji − stop_gradient(σ_ji)),

which equals the one-hot h_ji exactly in floating point (x − x = 0) and has ∂a/∂d = ∂σ/∂d.

The surrogate σ. For generators a, b let x_ab(ω) = (d_a − d_b)·ω / |d_a − d_b|, the sine of the
angular distance from ω to their bisecting great circle (positive on a's side). Then

    σ_a(ω) ∝ Π_{b ≠ a} sigmoid(x_ab(ω) / τ),

normalised over the c nearest generators of ω. Away from Voronoi vertices this is a sigmoid of
the geodesic distance to the cell boundary, with the same width τ (radians) on every edge whatever
the neighbour spacing (a softmax of d·ω/τ has width τ / |d_a − d_b|, which varies by pair). As
τ → 0, d/dθ Σ_j w_j f_j σ_ij tends to the boundary integral ∮ f (∂ boundary/∂θ) dl of the exact
cell integral ∫_{P_i} f dω, the gradient the hard objective has in the continuum limit. τ must
span a few grid spacings for the grid to resolve the sigmoid (`default_temperature`). Only the
c = 3 nearest generators enter: the others' weights are below sigmoid(−gap/τ) ≈ 0.

Objectives that are smooth functions of cell integrals ∫_{P_i} f dω get the correct continuum
gradient from this, since ∂J/∂a is then evaluated at the exact (hard) integrals. Objectives that
are pointwise nonlinear in a (such as ∫ (L̂ − L)² written pointwise) would not, which is why the
radiance loss is written through cell integrals (see `_loss.py`).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

# Candidate cells per point: enough for Voronoi vertices (3 cells meet) and sigmoid tails.
CANDIDATES = 3
#: τ in units of the grid's mean spacing √(4π/n): 1.5 spacings resolve the sigmoid's slope
#: (tests/test_model.py::test_gradient_matches_fine_finite_differences measures it).
TEMPERATURE_SPACINGS = 1.5
# Chord below which two generators count as coincident in x_ab: keeps x_ab finite (|x| <= 1)
# and its gradient bounded at degenerate designs.
_COINCIDENT_CHORD = 1e-4


def default_temperature(n: int) -> float:
    """τ = 1.5 √(4π/n) radians: 1.5 mean spacings of an n-point grid."""
    return TEMPERATURE_SPACINGS * math.sqrt(4.0 * math.pi / n)


class CellAssignment(eqx.Module):
    """The cells of p points: candidate indices and straight-through weights.

    - `index`: (p, c) candidate cells, nearest first (ties to the lower index, as
      `probeopt.partition.hard_assignment`).
    - `weight`: (p, c) weights whose value is the one-hot hard assignment (1 on the nearest) and
      whose gradient is the soft surrogate's.
    - `k`: the number of cells.
    """

    index: Int[Array, "p c"]
    weight: Float[Array, "p c"]
    k: int = eqx.field(static=True)

    def dense(self) -> Float[Array, "p k"]:
        """The (p, k) assignment matrix a_ji."""
        p = self.index.shape[0]
        rows = jnp.arange(p)[:, None]
        return jnp.zeros((p, self.k), self.weight.dtype).at[rows, self.index].add(self.weight)


def _nearest(dots: Float[Array, "p k"], c: int) -> Int[Array, "p c"]:
    """The c largest entries' indices per row, largest first, ties to the lower index.

    c rounds of argmax-and-mask: for c = 3 this is 5-10x faster than `lax.top_k` (a sort) on
    CPU, and as fast on GPU."""
    cells = jnp.arange(dots.shape[1])
    out = []
    for _ in range(c):
        i = jnp.argmax(dots, axis=1)
        out.append(i)
        dots = jnp.where(cells[None, :] == i[:, None], -jnp.inf, dots)
    return jnp.stack(out, axis=1)


def assign_cells(
    directions: Float[Array, "k 3"], points: Float[Array, "p 3"], temperature: float
) -> CellAssignment:
    """The straight-through assignment of `points` (p, 3) to the Voronoi cells of
    `directions` (k, 3), with surrogate width `temperature` τ in radians (module docstring)."""
    k = directions.shape[0]
    c = min(CANDIDATES, k)
    index = _nearest(jax.lax.stop_gradient(points @ directions.T), c)
    d = directions[index]  # (p, c, 3)
    diff = d[:, :, None, :] - d[:, None, :, :]  # (p, c, c, 3): d_a − d_b
    num = jnp.einsum("pabx,px->pab", diff, points)
    den = jnp.sqrt(jnp.sum(diff * diff, axis=-1) + _COINCIDENT_CHORD**2)
    # The diagonal a = b has x = 0 for every a: a constant shift, which the softmax ignores.
    logits = jnp.sum(jax.nn.log_sigmoid(num / den / temperature), axis=-1)
    soft = jax.nn.softmax(logits, axis=-1)
    hard = jnp.zeros_like(soft).at[:, 0].set(1.0)
    return CellAssignment(index, hard + (soft - jax.lax.stop_gradient(soft)), k)


def hard_cells(directions: Float[Array, "k 3"], points: Float[Array, "p 3"]) -> Int[Array, " p"]:
    """The Voronoi cell of each point, argmax_i d_i·ω (ties to the lower index)."""
    return jnp.argmax(points @ directions.T, axis=-1)
