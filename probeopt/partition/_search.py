"""The c nearest generators of many directions, in O(p·L) rather than O(p·k) for large k.

For k generators and p points (a quadrature grid), the dense search forms all p·k dot products.
For large k we bin the points instead: the cube map splits the sphere into 6 s² bins (a bin's
points are found from their coordinates alone), each bin keeps the L generators nearest its
centre b, and a point searches only its bin's list.

Each point certifies its answer. A generator g off b's list is at least β_b from b (β_b the
angle to the list's last), so by the triangle inequality ∠(g, ω) ≥ β_b − ∠(ω, b). If the c-th
nearest generator found on the list is nearer than that (with a rounding margin), nothing off
the list can displace it, and the c found are ω's c nearest. If any point fails (generators
bunched in one place), the search is dense instead: the result is exact either way, ties to the
lowest index as `nearest_cell`.
"""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

#: Up to this many generators the dense search is cheaper than building the bins' lists.
DENSE_MAX = 64
#: Generators each bin keeps (L): a short list, which XLA's argmax scans fast.
BIN_CANDIDATES = 16
#: Bins along a cube face's side per √k: s = ⌈0.7 √k⌉, 6 s² ≈ 3 k bins (measured: fewer bins
#: fail the certificate on random designs, more make the bins' lists cost more than they save).
_SIDE_PER_ROOT_K = 0.7
#: Slack on the completeness test, radians: covers the float32 dot products of the bins' lists.
_MARGIN_RAD = 1e-3


def nearest_generators(
    generators: Float[Array, "k 3"], points: Float[Array, "p 3"], c: int
) -> Int[Array, "p c"]:
    """The c nearest generators of each point, nearest first (argmax of ω·d_i, then the next;
    ties to the lowest index). Unit vectors, ENU. Not differentiable (integer output)."""
    k = generators.shape[0]
    c = min(c, k)
    dtype = jnp.promote_types(jnp.asarray(generators).dtype, jnp.asarray(points).dtype)
    generators = jax.lax.stop_gradient(jnp.asarray(generators, dtype))
    points = jax.lax.stop_gradient(jnp.asarray(points, dtype))
    side = math.ceil(_SIDE_PER_ROOT_K * math.sqrt(k))
    if k <= DENSE_MAX or points.shape[0] < 4 * 6 * side**2:
        return _dense(generators, points, c)
    return _binned(generators, points, c, side)


def _top(dots: Float[Array, "p m"], c: int) -> Int[Array, "p c"]:
    """The c largest entries' columns per row, largest first, ties to the lower column.

    c rounds of argmax-and-mask: for c = 3 this is 5-10x faster than `lax.top_k` (a sort) on
    CPU, and as fast on GPU."""
    columns = jnp.arange(dots.shape[1])
    out = []
    for _ in range(c):
        i = jnp.argmax(dots, axis=1)
        out.append(i)
        dots = jnp.where(columns[None, :] == i[:, None], -jnp.inf, dots)
    return jnp.stack(out, axis=1)


def _dense(generators, points, c):
    return _top(points @ generators.T, c)


@functools.cache
def _centres(side: int) -> np.ndarray:
    """The cube map's 6 s² bin centres, unit vectors numbered as `_bin_of` numbers the bins."""
    mid = np.linspace(-1.0, 1.0, 2 * side + 1)[1::2]
    return np.asarray(
        [
            _face_point(face // 2, -1.0 if face % 2 else 1.0, u, v)
            for face in range(6)
            for u in mid
            for v in mid
        ]
    )


def _face_point(axis: int, sign: float, u: float, v: float) -> np.ndarray:
    x = np.zeros(3)
    x[axis], x[(axis + 1) % 3], x[(axis + 2) % 3] = sign, u, v
    return x / np.linalg.norm(x)


def _bin_of(points: Float[Array, "p 3"], side: int) -> Int[Array, " p"]:
    """Each point's cube-map bin: its face (largest |coordinate|, and its sign) and the cell
    of its gnomonic coordinates (u, v) ∈ [−1, 1]² on that face."""
    axis = jnp.argmax(jnp.abs(points), axis=1)
    major = jnp.take_along_axis(points, axis[:, None], axis=1)[:, 0]
    u = jnp.take_along_axis(points, ((axis + 1) % 3)[:, None], axis=1)[:, 0] / jnp.abs(major)
    v = jnp.take_along_axis(points, ((axis + 2) % 3)[:, None], axis=1)[:, 0] / jnp.abs(major)
    face = 2 * axis + (major < 0).astype(axis.dtype)

    def cell(t):
        return jnp.clip(jnp.floor((t + 1.0) * 0.5 * side).astype(int), 0, side - 1)

    return (face * side + cell(u)) * side + cell(v)


def _binned(generators, points, c, side):
    k = generators.shape[0]
    length = min(BIN_CANDIDATES, k)
    centres = jnp.asarray(_centres(side), points.dtype)
    g32 = generators.astype(jnp.float32)
    dots, lists = jax.lax.top_k(centres.astype(jnp.float32) @ g32.T, length)  # (B, L)
    bins = _bin_of(points, side)
    # By generator index, so that argmax's first is the lowest; the dense search's int dtype.
    own = jnp.sort(lists, axis=1).astype(jnp.argmax(dots[:1], axis=1).dtype)[bins]  # (p, L)
    near = sum(generators[own, x] * points[:, None, x] for x in range(3))  # (p, L)
    top = _top(near, c)
    found = jnp.take_along_axis(own, top, axis=1)
    # Certified when the c-th found is nearer than anything off the list (module docstring).
    theta_c = _angle(jnp.take_along_axis(near, top[:, c - 1 :], axis=1)[:, 0])
    beyond = _angle(dots[bins, -1]).astype(points.dtype) - _angle(
        jnp.sum(points * centres[bins], axis=1)
    )
    certified = jnp.all(theta_c < beyond - _MARGIN_RAD) | (length == k)
    return jax.lax.cond(certified, lambda: found, lambda: _dense(generators, points, c))


def _angle(cosine: Array) -> Array:
    return jnp.arccos(jnp.clip(cosine, -1.0, 1.0))
