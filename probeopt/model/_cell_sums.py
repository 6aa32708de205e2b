"""Cell sums of a node table through a straight-through assignment, with no dense (n, k) matrix.

The losses need S_ri = Σ_j T_jr u_j [ω_j ∈ P_i] for tables T of n nodes by r rows (sky
radiance, transport functions) and per-node weights u (w_j, w_j (n_i·ω_j)⁺). With the
straight-through assignment (`_assign.py`) the per-candidate weights u_jc = f_jc a_jc are zero
in value off each node's nearest cell, so

    S_ri = Σ_j T_jr u_j0 [index_j0 = i]                   (the value: one segment sum, O(n r)),
    dS_ri = Σ_j Σ_c T_jr du_jc [index_jc = i]             (the tangent: c segment sums),

and the reverse pass, the transpose of the tangent, is the sampled product
Σ_r T_jr Ḡ_{index_jc, r} (O(n r c)) rather than the dense Tᵀ Ḡ (O(n r k)). Both run over blocks
of `BLOCK` nodes in a scan, so that the gathered rows of Ḡ stay in cache. The value and the
gradient share the caller's nearest-cell search (the `index`); the cost does not grow with k.

The table is node-major, (n, r): a block of nodes is then contiguous, and the layout is made
once per solve by `Rows.node_major` / `PreparedShading`, not per evaluation.
"""

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, Float, Int

#: Nodes per block: a block's gathered rows (BLOCK · c · r floats) stay in the CPU's cache.
BLOCK = 512


def _blocks(x: Array, size: int) -> Array:
    """x (n, ...) padded with zeros to a multiple of `size` and split into (n/size, size, ...)."""
    pad = (-x.shape[0]) % size
    if pad:
        x = jnp.concatenate([x, jnp.zeros((pad, *x.shape[1:]), x.dtype)])
    return x.reshape(-1, size, *x.shape[1:])


def _sums(table: Array, index: Array, node: Array, k: int) -> Array:
    """Σ_j Σ_c table_j node_jc e_{index_jc}: (k, r), in blocks of nodes."""
    size = min(BLOCK, table.shape[0])

    dtype = jnp.result_type(table, node)

    def body(acc, block):
        t, i, u = block
        # An outer product (a dot_general): its transpose, the reverse pass, is a contraction
        # over r of the gathered rows, not an elementwise product and a reduction.
        terms = jnp.einsum("br,bc->bcr", t, u, preferred_element_type=dtype)
        flat = terms.reshape(-1, t.shape[1])
        return acc + jax.ops.segment_sum(flat, i.reshape(-1), num_segments=k), None

    blocks = (_blocks(table, size), _blocks(index, size), _blocks(node, size))
    acc0 = jnp.zeros((k, table.shape[1]), dtype)
    return jax.lax.scan(body, acc0, blocks)[0]


@functools.partial(jax.custom_jvp, nondiff_argnums=(3,))
def cell_sums(
    table: Float[Array, "n r"], index: Int[Array, "n c"], node: Float[Array, "n c"], k: int
) -> Float[Array, "k r"]:
    """S_ir = Σ_j table_jr node_j0 [index_j0 = i] over the `k` cells, for per-candidate weights
    `node` (n, c) that are zero in value off the nearest candidate (column 0) — a
    straight-through weight's, `CellAssignment.weight` times anything — and whose tangents on
    every candidate enter the derivative (module docstring). `index` (n, c) are the candidate
    cells, nearest first."""
    return _sums(table, index[:, :1], node[:, :1], k)


def _cell_sums_jvp(k, primals, tangents):
    table, index, node = primals
    d_table, _, d_node = tangents
    out = cell_sums(table, index, node, k)
    parts = []
    if not isinstance(d_node, SymbolicZero):
        parts.append(_sums(table, index, d_node, k))
    if not isinstance(d_table, SymbolicZero):
        parts.append(_sums(d_table, index[:, :1], node[:, :1], k))
    return out, sum(parts[1:], parts[0]) if parts else jnp.zeros_like(out)


cell_sums.defjvp(_cell_sums_jvp, symbolic_zeros=True)
