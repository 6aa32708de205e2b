"""The function the solver minimises: loss + fabrication penalty over unconstrained vectors.

The iterate is y = {"p": (k, 3)} (and "q": (k, 3) when the normals are optimised too), with
d_i = p_i/|p_i| and n_i = q_i/|q_i|, so directions stay on the sphere without constraints. The
loss is the hard objective on the training grid with the straight-through gradient. Cell
integrals (solid angles, cosine integrals, mean directions) are quadratures over the exact
cells of the grid nodes, which need no topology: the Voronoi topology may change freely within
a solve. The closed forms of `probeopt.partition` (which need a fixed topology) are used only
after the solve, to set the normals and to check the constraints exactly.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PyTree

from ..design import MAX_VIEW_DEG, check_camera_elevation
from ..model import AbstractPrepared, DiscreteCells, cell_basis
from ..sphere import SphereGrid, safe_normalize

#: Penalty weight μ: the losses are O(0.01–1), so a violation of a few per cent dominates.
PENALTY_WEIGHT = 30.0
# cos 88°: the covering limit that keeps the generators out of any single hemisphere.
_COVER_COS = math.cos(math.radians(88.0))
#: How far above the lowest camera elevation each cell's top must reach, and by how much its
#: normal must beat `MAX_VIEW_DEG` there, degrees (beyond the grid margin).
_REACH_DEG = 3.0
#: β of the softmax over a cell's node heights that defines its top (1/β = 2.3° of height).
_TOP_SHARPNESS = 25.0


class Constraints(eqx.Module):
    """Fabrication limits, as a penalty μ (Σ_i relu(1 − |P_i|/Ω_min)² + Σ_i A_i / Ω̄) where
    A_i = Σ_j w_j a_ji relu(cos θ' − n_i·ω_j) is the cell's area beyond the allowed cone,
    weighted by depth, Ω̄ = 4π/k and θ' = θ_max − margin (the margin absorbs the grid's
    resolution, so that the exact check after the solve passes); plus the same depth term for
    directions farther than 88° from every generator, which keeps the generators out of any
    one hemisphere (else the cells are not a valid partition: `voronoi_topology`).

    With `camera_elevation_deg` (lo, hi), every patch must also be observable from that range
    (`probeopt.design.observable_solid_angles`): each cell's top, t_i = the softmax-weighted
    (β = `_TOP_SHARPNESS`) mean of the heights z_j of its nodes, must rise `_REACH_DEG` above
    sin lo, and its normal must face the top's mean direction u_i within `MAX_VIEW_DEG` −
    `_REACH_DEG`: Σ_i [relu(sin(lo + reach) − t_i) + relu(cos θ_v' − n_i·u_i)]² / (reach)².
    The top gets gradient from its boundary nodes, which the straight-through weights move,
    so even a cell wholly below the range is pulled up."""

    min_solid_angle_sr: float = eqx.field(static=True)
    max_angle_rad: float = eqx.field(static=True)
    margin_rad: float = eqx.field(static=True)
    camera_elevation_deg: tuple[float, float] | None = eqx.field(static=True)

    def __init__(
        self,
        min_solid_angle_sr: float,
        max_angle_rad: float,
        margin_rad: float,
        camera_elevation_deg: tuple[float, float] | None = None,
    ):
        # Python floats: static fields must hash, and numpy scalars would warn as arrays.
        self.min_solid_angle_sr = float(min_solid_angle_sr)
        self.max_angle_rad = float(max_angle_rad)
        self.margin_rad = float(margin_rad)
        self.camera_elevation_deg = (
            None if camera_elevation_deg is None else check_camera_elevation(camera_elevation_deg)
        )

    def unobserved(self, basis: DiscreteCells, grid: SphereGrid) -> Float[Array, ""]:
        """The observability term of the module docstring (0 when no range is required)."""
        if self.camera_elevation_deg is None:
            return jnp.zeros(())
        lo = math.radians(self.camera_elevation_deg[0])
        reach = math.radians(_REACH_DEG) + self.margin_rad
        cells = basis.cells
        z = grid.directions[:, 2]
        # exp(β (z − 1)) <= 1: no overflow, and >= e^{-2β} (no underflow at β = 25).
        heat = cells.weight * jnp.exp(_TOP_SHARPNESS * (z - 1.0))[:, None]  # (p, c)
        top = cells.sums(heat * z[:, None]) / cells.sums(heat)
        mean = safe_normalize(cells.sums(heat[..., None] * grid.directions[:, None, :]))
        low = jnp.maximum(math.sin(min(lo + reach, 0.5 * math.pi)) - top, 0.0)
        facing = jnp.sum(basis.normals * mean, axis=-1)
        away = jnp.maximum(math.cos(math.radians(MAX_VIEW_DEG) - reach) - facing, 0.0)
        return jnp.sum((low + away) ** 2) / reach**2

    def penalty(self, basis: DiscreteCells, grid: SphereGrid) -> Float[Array, ""]:
        k = basis.directions.shape[0]
        omega = basis.solid_angles
        small = jnp.sum(jnp.maximum(1.0 - omega / self.min_solid_angle_sr, 0.0) ** 2)
        # Over each node's candidate cells only: the weights vanish elsewhere.
        cells = basis.cells
        cos_limit = math.cos(max(self.max_angle_rad - self.margin_rad, 0.0))
        cos = jnp.einsum("ncx,nx->nc", cells.gather(basis.normals), grid.directions)
        depth = jnp.maximum(cos_limit - cos, 0.0)
        wide = jnp.sum(grid.weights[:, None] * cells.weight * depth)
        # A valid partition needs generators on every side (not all in one hemisphere): every
        # direction within 88° of its nearest generator.
        uncovered = grid.weights @ jnp.maximum(_COVER_COS - cells.nearest_dot, 0.0)
        cover = 10.0 * (wide + uncovered) / (4 * math.pi / k)
        return PENALTY_WEIGHT * (small + cover + self.unobserved(basis, grid))


def anchor_term(
    directions: Float[Array, "k 3"], anchor: Float[Array, "k 3"], weight: float
) -> Float[Array, ""]:
    """The pull toward a start: λ (k/4π) mean_i |d_i − a_i|², the squared chordal distance
    |d − a|² = 2 (1 − d·a) of each unit direction d_i from its anchor a_i (the start it was
    solved from) in units of the mean cell spacing squared, s² = 4π/k sr. λ = `weight` is in
    loss units: a design whose every direction moved one mean spacing pays λ; moving by a
    small angle θ costs λ θ² k/4π. Smooth everywhere, and zero with zero gradient at d = a."""
    k = directions.shape[0]
    chord2 = jnp.sum((directions - anchor) ** 2, axis=-1)
    return weight * (k / (4 * math.pi)) * jnp.mean(chord2)


def directions_and_normals(y: PyTree) -> tuple[Float[Array, "k 3"], Float[Array, "k 3"] | None]:
    d = safe_normalize(y["p"])
    n = safe_normalize(y["q"]) if "q" in y else None
    return d, n


class Objective(eqx.Module):
    """fn(y, args) -> (loss + penalty, (loss, penalty)) for `optx.minimise`, with
    args = (prepared loss, grid, anchor directions (k, 3) or None). The
    penalty is the fabrication penalty (`Constraints`) plus, with `anchor` λ > 0, the pull of
    the directions toward the anchor (`anchor_term`); at λ = 0 the anchor is not read and the
    objective is exactly the loss + fabrication penalty. With `promotion` ("standard" or
    "strict") it is traced under that dtype promotion whatever the solver around it runs
    under."""

    constraints: Constraints
    temperature: float = eqx.field(static=True)
    promotion: str | None = eqx.field(static=True, default=None)
    anchor: float = eqx.field(static=True, default=0.0)

    def basis(self, y: PyTree, grid: SphereGrid) -> DiscreteCells:
        d, n = directions_and_normals(y)
        return cell_basis(d, n, grid, self.temperature)

    def __call__(
        self,
        y: PyTree,
        args: tuple[AbstractPrepared, SphereGrid, Float[Array, "k 3"] | None],
    ):
        if self.promotion is None:
            return self._value(y, args)
        with jax.numpy_dtype_promotion(self.promotion):
            return self._value(y, args)

    def _value(self, y, args):
        prepared, grid, anchor = args
        basis = self.basis(y, grid)
        value = prepared(basis)
        penalty = self.constraints.penalty(basis, grid)
        # A Python-level branch: λ = 0 traces the same program as before the term existed.
        if self.anchor != 0.0:
            penalty = penalty + anchor_term(basis.directions, anchor, self.anchor)
        return value + penalty, (value, penalty)
