"""A basis on a quadrature grid, with the coefficients its device infers: what the losses score.

Both losses need only linear functionals of the basis B (`_basis.py`): the integrals
∫ f B_i ≈ Σ_j f_j w_j B_i(ω_j) of functions sampled on the grid (`integrate`), B_i at the sun
(`evaluate`), the Gram matrix ∫ B_i B_l (`quadratic`), and the coefficients c_i of each
environment row (`coefficients`). The cells integrate by segment sums over the nodes, O(n)
per function whatever k (`CellAssignment.integrate`); SH, whose basis is dense, by a product.
The probe (`DiscreteCells`) infers c_i = L_i = S_i / (ρ/π C_i) from its patch readings; the SH
baseline (`DiscreteSH`) projects, c_lm = σ_l ∫ L Y_lm (windowed).
"""

import abc
from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ..sphere import SphereGrid, safe_normalize, wider_float
from ._assign import CellAssignment, assign_cells
from ._basis import AbstractBasis, CellBasis, SHBasis
from ._estimator import LinearEstimator
from ._reconstruction import MIN_SIGNATURE, AbstractReconstruction, SunSight
from ._rows import Rows

#: A function that fits the prior estimate for a discretised probe (the loss provides it).
Fit = Callable[["DiscreteCells"], LinearEstimator]


def safe_divide(num: Array, den: Array) -> Array:
    """num / den, and 0 (with a zero gradient) where den <= 0 (double where)."""
    ok = den > 0
    wide = wider_float(num.dtype, den.dtype)
    return jnp.where(ok, num.astype(wide) / jnp.where(ok, den, 1.0).astype(wide), 0.0)


def add_sun(sky: Array, sun: Array) -> Array:
    """A sky's part and the sun's summed, in the wider of their dtypes (float32 training rows,
    a float64 sun)."""
    wide = wider_float(sky.dtype, sun.dtype)
    return sky.astype(wide) + sun.astype(wide)


class AbstractDiscrete(eqx.Module):
    """A basis B_i, i < k, discretised on a grid of n nodes, with its coefficients."""

    #: The functions B_i.
    basis: eqx.AbstractVar[AbstractBasis]

    @property
    def size(self) -> int:
        """k, the number of functions B_i."""
        return self.basis.size

    @abc.abstractmethod
    def integrate(self, nodes: Float[Array, "n r"]) -> Float[Array, "r k"]:
        """Σ_j f_j w_j B_i(ω_j) ≈ ∫ f B_i dω (sr times f's unit) of r functions f sampled on
        the grid's n nodes, given node-major (n, r), in f's dtype."""

    def evaluate(self, points: Float[Array, "p 3"]) -> Float[Array, "p k"]:
        """B_i at unit directions (p, 3)."""
        return self.basis.evaluate(points)

    @abc.abstractmethod
    def coefficient_parts(self, rows: Rows) -> tuple[Float[Array, "r k"], Float[Array, "r k"]]:
        """The coefficients of each row in two parts, its sky's and its analytic sun's (the
        coefficients are linear in the lighting): one pass over the rows for both."""

    def coefficients(self, rows: Rows, *, sun: bool = True) -> Float[Array, "r k"]:
        """c_i of each row, from its sky and (when `sun`) its analytic sun."""
        sky, sun_part = self.coefficient_parts(rows)
        return add_sun(sky, sun_part) if sun else sky

    @abc.abstractmethod
    def quadratic(self, c: Float[Array, "r k"]) -> Float[Array, " r"]:
        """∫ L̂² = cᵀ G c with the Gram matrix G_il = ∫ B_i B_l (grid quadrature)."""

    @abc.abstractmethod
    def estimate_from(
        self,
        c: Float[Array, "r k"],
        reconstruction: AbstractReconstruction,
        *,
        sun_direction: Float[Array, "r 3"],
        seen: Bool[Array, " k"],
        fit: Fit,
    ) -> tuple[Float[Array, "r k"], Float[Array, " r"]]:
        """The coefficients ĉ and the sun's irradiance Ê (0 without a sun term) that
        `reconstruction` makes of the device's coefficients `c` (a probe's; SH has its own
        projection and returns c), with the sun assumed at `sun_direction`, the patches `seen`
        and the prior estimate from `fit`."""

    @abc.abstractmethod
    def rotated(self, rotation: Float[Array, "3 3"], grid: SphereGrid) -> "AbstractDiscrete":
        """The device physically rotated by R, discretised on `grid` (its basis B_i(Rᵀω))."""


class DiscreteCells(AbstractDiscrete):
    """The probe: the cell basis of the Voronoi partition of `directions`, patch `normals`.

    - `cells`: the straight-through assignment of the n grid nodes (each node's 3 candidate
      cells, one-hot in value).
    - `quadrature`: (n,) the grid weights w_j, sr.
    - `facing`: (n, c) (n_i·ω_j)⁺ for each node's candidate cells i.
    """

    basis: CellBasis
    normals: Float[Array, "k 3"]
    cells: CellAssignment
    quadrature: Float[Array, " n"]
    facing: Float[Array, "n c"]

    @property
    def directions(self) -> Float[Array, "k 3"]:
        """The generators d_i (k, 3), ENU."""
        return self.basis.directions

    @property
    def temperature(self) -> float:
        """τ of the straight-through assignment, radians."""
        return self.basis.temperature

    @property
    def solid_angles(self) -> Float[Array, " k"]:
        """|P_i| = Σ_j w_j a_ji (quadrature), sr."""
        return self.cells.sums(self.quadrature[:, None] * self.cells.weight)

    @property
    def cosine_integrals(self) -> Float[Array, " k"]:
        """C_i = Σ_j w_j a_ji (n_i·ω_j)⁺ (quadrature), sr."""
        return self.cells.sums(self.quadrature[:, None] * self.cells.weight * self.facing)

    def integrate(self, nodes: Float[Array, "n r"]) -> Float[Array, "r k"]:
        """∫_{P_i} f dω ≈ Σ_j w_j a_ji f_j: one segment sum over the nodes."""
        return self.cells.integrate(
            nodes, jnp.broadcast_to(self.quadrature[:, None], self.facing.shape)
        )

    def sun_response(self, directions: Float[Array, "r 3"]) -> tuple[Float[Array, "r k"], Array]:
        """(n_i·s)⁺ [s ∈ P_i] for unit sun directions s (r, 3) (straight-through), and the cell
        that holds each (r,)."""
        cells = assign_cells(self.directions, directions, self.temperature)
        cos = jnp.einsum("rcx,rx->rc", cells.gather(self.normals), directions)
        return cells.densify(cells.weight * jnp.maximum(cos, 0.0)), cells.index[:, 0]

    def sun_measurement(self, rows: Rows) -> Float[Array, "r k"]:
        """E (n_i·s)⁺ [s ∈ P_i]: the sun's exact term of S_i / (ρ/π)."""
        return rows.sun_irradiance[:, None] * self.sun_response(rows.sun_direction)[0]

    def sun_sight(self, directions: Float[Array, "r 3"]) -> SunSight:
        """The ideal probe's view of a sun at `directions` (r, 3): signature
        v_i = (n_i·s)⁺ [s ∈ P_i] / C_i; usable above the horizon with the cell's patch facing
        the sun by at least `MIN_SIGNATURE`."""
        response, cell = self.sun_response(directions)
        signature = safe_divide(response, self.cosine_integrals[None, :])
        facing = jnp.take_along_axis(response, cell[:, None], axis=1)[:, 0]
        usable = (directions[:, 2] > 0) & (facing >= MIN_SIGNATURE)
        return SunSight(directions, cell, signature, usable)

    def estimate_from(self, c, reconstruction, *, sun_direction, seen, fit):
        sight = self.sun_sight(sun_direction) if reconstruction.uses_sun else None
        estimator = fit(self) if reconstruction.prior is not None else None
        out = reconstruction.estimate(
            c, seen, sun=sight, estimator=estimator, directions=self.directions
        )
        return out.coefficients, out.sun_irradiance

    def measurement(self, rows: Rows, *, sun: bool = True) -> Float[Array, "r k"]:
        """S_i / (ρ/π) = Σ_j w_j L_j (n_i·ω_j)⁺ [ω_j ∈ P_i] + E (n_i·s)⁺ [s ∈ P_i]."""
        # The segment sum runs in the rows' dtype (float32 rows halve the memory traffic).
        s = self.cells.integrate(rows.nodes, self.quadrature[:, None] * self.facing)
        if not sun:
            return s
        return add_sun(s, self.sun_measurement(rows))

    def coefficient_parts(self, rows: Rows) -> tuple[Float[Array, "r k"], Float[Array, "r k"]]:
        """L_i = S_i / (ρ/π C_i) of the sky and of the sun, with the quadrature C_i of the same
        rule as S_i (so a constant L gives L_i = L exactly); 0 for a cell with no grid node."""
        c = self.cosine_integrals[None, :]
        return (
            safe_divide(self.measurement(rows, sun=False), c),
            safe_divide(self.sun_measurement(rows), c),
        )

    def quadratic(self, c: Float[Array, "r k"]) -> Float[Array, " r"]:
        return (c * c) @ self.solid_angles

    def rotated(self, rotation: Float[Array, "3 3"], grid: SphereGrid) -> "DiscreteCells":
        """The cells of R d_i with the normals R n_i: the measurement is
        S_i = ∫_{R P_i} L (R n_i·ω)⁺ dω + sun, and the coefficients S_i / C_i take the
        quadrature C_i of the rotated cells (equal to the nominal C_i in the continuum; on the
        grid this keeps a constant environment exact)."""
        return cell_basis(
            self.directions @ rotation.T, self.normals @ rotation.T, grid, self.temperature
        )


def cell_basis(
    directions: Float[Array, "k 3"],
    normals: Float[Array, "k 3"] | None,
    grid: SphereGrid,
    temperature: float,
) -> DiscreteCells:
    """Discretise a probe on `grid`. `normals=None` uses the cells' quadrature mean directions
    normalize(Σ_j w_j a_ji ω_j), differentiable through the assignment."""
    basis = CellBasis(directions, temperature=temperature)
    cells = assign_cells(basis.directions, grid.directions, basis.temperature)
    # Per-candidate (n, c) work only: a node has weight in at most c = 3 cells.
    if normals is None:
        w = grid.weights[:, None] * cells.weight
        normals = safe_normalize(cells.sums(w[..., None] * grid.directions[:, None, :]))
    cos = jnp.einsum("ncx,nx->nc", cells.gather(normals), grid.directions)
    return DiscreteCells(basis, normals, cells, grid.weights, jnp.maximum(cos, 0.0))


class DiscreteSH(AbstractDiscrete):
    """SH B_lm, l <= lmax (`SHBasis`, possibly rotated), with per-band window factors.

    - `weights`: (n, n_sh) w_j B_lm(ω_j).
    - `values`: (n, n_sh) B_lm(ω_j).
    - `window`: (n_sh,) σ_l per coefficient (1 for none).
    """

    basis: SHBasis
    weights: Float[Array, "n s"]
    values: Float[Array, "n s"]
    window: Float[Array, " s"]

    def integrate(self, nodes: Float[Array, "n r"]) -> Float[Array, "r s"]:
        return jnp.einsum("nr,ns->rs", nodes, self.weights.astype(nodes.dtype))

    def coefficient_parts(self, rows: Rows) -> tuple[Float[Array, "r s"], Float[Array, "r s"]]:
        """c_lm = σ_l (Σ_j w_j L_j B_lm(ω_j) + E B_lm(s)): the sky's, and the sun's projected as
        a delta."""
        sun = rows.sun_irradiance[:, None] * self.evaluate(rows.sun_direction)
        return self.integrate(rows.nodes) * self.window[None, :], sun * self.window[None, :]

    def estimate_from(self, c, reconstruction, *, sun_direction, seen, fit):
        del reconstruction, sun_direction, seen, fit
        return c, jnp.zeros(c.shape[0], c.dtype)

    def quadratic(self, c: Float[Array, "r s"]) -> Float[Array, " r"]:
        gram = self.weights.T @ self.values
        return jnp.einsum("ri,il,rl->r", c, gram, c)

    def rotated(self, rotation: Float[Array, "3 3"], grid: SphereGrid) -> "DiscreteSH":
        """c_lm(R) = σ_l ∫ L(ω) Y_lm(Rᵀω) dω (+ the sun's E Y_lm(Rᵀs))."""
        return discretise_sh(self.basis.rotated(rotation), grid, self.window)


def discretise_sh(basis: SHBasis, grid: SphereGrid, window: Float[Array, " s"]) -> DiscreteSH:
    """`basis` on `grid` with window factors σ (s,)."""
    y = basis.evaluate(grid.directions)
    return DiscreteSH(basis, grid.weights[:, None] * y, y, jnp.asarray(window, y.dtype))


def sh_grid_basis(grid: SphereGrid, lmax: int, window: Float[Array, " s"]) -> DiscreteSH:
    """Real SH of degree <= `lmax` (unrotated) on `grid` with window factors σ (s,)."""
    return discretise_sh(SHBasis(lmax), grid, window)
