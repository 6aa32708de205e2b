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

Cell integrals by segment sums. A node's hard weight is one-hot, so the cell integrals of r
functions sampled on n nodes, Σ_j f_jr w_j a_ji, are one segment sum over the nodes: O(n·r),
whatever k (a dense (n, k) assignment matrix would cost O(n·r·k)). Their gradient in the c
candidate weights is Σ_r f_jr ḡ_{i(j,c) r}: for many cells c gathers of the cotangent's rows,
for few (`DENSE_TANGENT_MAX`) the product f ḡᵀ, (n, r)·(r, k), read at the c candidates, which
XLA's CPU backend runs faster than its gathers (`integrate`). Both read the functions
node-major, (n, r), so that a node's values are contiguous.
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ..partition import nearest_generators

# Candidate cells per point: enough for Voronoi vertices (3 cells meet) and sigmoid tails.
CANDIDATES = 3
#: Up to this many cells the gradient's candidate sums run as one dense product (n, r)·(r, k):
#: O(n·r·k) multiply-adds at the matrix unit's speed, against c gathered passes over the
#: nodes, each of which XLA's CPU backend writes out before reducing. Measured on 2 CPU cores
#: (N = 2^14, r = 256 float32 rows, both forms in one process): the candidate sums alone 0.9 ms
#: against 2.1 ms at k = 14 and 3.5 ms against 2.3 ms at k = 110; ShadingLoss's value and
#: gradient 6.4 ms against 7.9 ms at k = 14, equal at k = 30 to 48. The value stays a segment
#: sum at every k (as a dense product it took 8.7 ms at k = 14). `experiments/benchmarks/
#: bench_loss.py` times the whole loss.
DENSE_TANGENT_MAX = 32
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
    """The cells of p points: candidate cells and straight-through weights.

    - `index`: (p, c) candidate cells, nearest first (ties to the lower index, as
      `probeopt.partition.hard_assignment`).
    - `weight`: (p, c) weights whose value is the one-hot hard assignment (1 on the nearest) and
      whose gradient is the soft surrogate's.
    - `nearest_dot`: (p,) d_{i(ω)}·ω for the nearest generator (differentiable).
    - `k`: the number of cells.
    """

    index: Int[Array, "p c"]
    weight: Float[Array, "p c"]
    nearest_dot: Float[Array, " p"]
    k: int = eqx.field(static=True)

    def gather(self, table: Float[Array, "k d"]) -> Float[Array, "p c d"]:
        """table[index]: each candidate's row of a per-cell table."""
        return table[self.index]

    def densify(self, values: Float[Array, "p c"]) -> Float[Array, "p k"]:
        """Scatter per-candidate `values` into a (p, k) matrix."""
        return _spread(self.index, values, self.k)

    def dense(self) -> Float[Array, "p k"]:
        """The (p, k) assignment matrix a_ji."""
        return self.densify(self.weight)

    def sums(self, values: Float[Array, "p c ..."]) -> Float[Array, "k ..."]:
        """Σ over the points' candidate slots that name cell i: per-cell sums of per-candidate
        `values` (few per point: a scatter of p·c entries, differentiable)."""
        flat = values.reshape(self.index.size, *values.shape[2:])
        return jax.ops.segment_sum(flat, self.index.reshape(-1), self.k)

    def integrate(
        self, nodes: Float[Array, "p r"], factor: Float[Array, "p c"]
    ) -> Float[Array, "r k"]:
        """Σ_j Σ_c a_jc φ_jc f_jr [cell(j, c) = i]: the cell integrals of r functions f given
        node-major (p, r) (with φ = w_j, the quadrature ∫_{P_i} f dω), straight-through in
        the weights a and differentiable in the factor φ. In value only the nearest cell
        counts (a_jc = 0 for c > 0): one segment sum over the points (module docstring)."""
        return _straight_through_sums(nodes, self.index, self.weight, factor, self.k).T


def assign_cells(
    directions: Float[Array, "k 3"], points: Float[Array, "p 3"], temperature: float
) -> CellAssignment:
    """The straight-through assignment of `points` (p, 3) to the Voronoi cells of
    `directions` (k, 3), with surrogate width `temperature` τ in radians (module docstring)."""
    k = directions.shape[0]
    c = min(CANDIDATES, k)
    index = nearest_generators(directions, points, c)
    d = directions[index]  # (p, c, 3)
    g = jnp.einsum("pcx,px->pc", d, points)  # d_a·ω
    # σ_a ∝ Π_{b≠a} s_ab with s_ab = sigmoid(x_ab/τ) and s_ba = 1 − s_ab: one sigmoid per
    # pair a < b and no logarithms (the nearest cell's product is >= 1/4, so no underflow).
    # The chord's sum over 3 coordinates and the normalisation's over the c candidates are
    # written out: XLA's CPU backend runs a reduction over so short an axis, and the gradient
    # fused around it, far slower than the same arithmetic as elementwise adds.
    factors = [[None] * c for _ in range(c)]
    for a in range(c):
        for b in range(a + 1, c):
            diff = d[:, a] - d[:, b]
            chord = jnp.sqrt(
                diff[:, 0] ** 2 + diff[:, 1] ** 2 + diff[:, 2] ** 2 + _COINCIDENT_CHORD**2
            )
            s_ab = jax.nn.sigmoid((g[:, a] - g[:, b]) / chord / temperature)
            factors[a][b], factors[b][a] = s_ab, 1.0 - s_ab
    products = []
    for a in range(c):
        p = jnp.ones_like(g[:, 0])
        for b in range(c):
            if b != a:
                p = p * factors[a][b]
        products.append(p)
    total = functools.reduce(jnp.add, products)
    soft = jnp.stack([p / total for p in products], axis=-1)
    hard = jnp.zeros_like(soft).at[:, 0].set(1.0)
    weight = hard + (soft - jax.lax.stop_gradient(soft))
    return CellAssignment(index, weight, g[:, 0], k)


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def _straight_through_sums(nodes, index, weight, factor, k):
    """(k, r) Σ_{j,c} a_jc φ_jc f_jr [index_jc = i] for straight-through weights a (value
    one-hot in the first candidate), in f's dtype (float32 rows halve the memory traffic)."""
    phi = (weight[:, 0] * factor[:, 0]).astype(nodes.dtype)
    return jax.ops.segment_sum(nodes * phi[:, None], index[:, 0], k)


def _zero(tangent) -> bool:
    return isinstance(tangent, jax.custom_derivatives.SymbolicZero)


def _sums_jvp(k, primals, tangents):
    nodes, index, weight, factor = primals
    d_nodes, _, d_weight, d_factor = tangents
    out = _straight_through_sums(nodes, index, weight, factor, k)
    d_out = jnp.zeros_like(out)
    if not (_zero(d_weight) and _zero(d_factor)):
        # The tangent of every candidate's weight a_jc φ_jc; its transpose (the gradient) is
        # Σ_r f_jr ḡ_{index_jc r} (`_candidate_sums`).
        d_phi = jnp.zeros_like(weight * factor)
        if not _zero(d_weight):
            d_phi = d_phi + d_weight * factor
        if not _zero(d_factor):
            d_phi = d_phi + weight * d_factor

        d_cand = _candidate_sums(nodes, index, d_phi.astype(nodes.dtype), k)
        d_out = d_out + d_cand.astype(out.dtype)
    if not _zero(d_nodes):
        d_out = d_out + _straight_through_sums(d_nodes, index, weight, factor, k)
    return out, d_out


_straight_through_sums.defjvp(_sums_jvp, symbolic_zeros=True)


def _candidate_sums(nodes, index, d_phi, k):
    """(k, r) Σ_{j,c} d_jc f_jr [index_jc = i]: linear in d, and written so that its transpose
    (the gradient, Σ_r f_jr ḡ_{index_jc r}) is fast. Up to `DENSE_TANGENT_MAX` cells, one dense
    product with the (n, k) matrix of the d_jc, whose transpose is (n, r)·(r, k) and a gather
    of c entries per node; above, one segment sum per candidate in a scan (not c side by side:
    XLA fuses their transposes into one slow loop)."""
    if k <= DENSE_TANGENT_MAX:
        return _spread(index, d_phi, k).T @ nodes

    def candidate(total, slot):
        cells, d = slot
        return total + jax.ops.segment_sum(nodes * d[:, None], cells, k), None

    zero = jnp.zeros((k, nodes.shape[1]), nodes.dtype)
    total, _ = jax.lax.scan(candidate, zero, (index.T, d_phi.T))
    return total


def _spread(index: Int[Array, "p c"], values: Float[Array, "p c"], k: int) -> Float[Array, "p k"]:
    """Per-candidate `values` scattered into a (p, k) matrix (its transpose: a gather of the c
    candidates' entries per row)."""
    rows = jnp.arange(index.shape[0])[:, None]
    return jnp.zeros((index.shape[0], k), values.dtype).at[rows, index].add(values)
