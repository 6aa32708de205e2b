"""Linear reconstructions L̂ = Σ_i c_i B_i(ω) on a quadrature grid: probe cells and SH.

Both losses need only linear functionals of the basis: the weighted basis on the grid
w_j B_i(ω_j) (so ∫ f B_i ≈ Σ_j f_j w_j B_i(ω_j)), B_i at the sun, the Gram matrix ∫ B_i B_l,
and the coefficients c_i of each environment row. The probe's basis is the cell indicators
B_i = [ω ∈ P_i] with coefficients L_i = S_i / (ρ/π C_i); the SH baseline's is Y_lm with
coefficients ∫ L Y_lm (windowed).
"""

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..partition._spherical import safe_normalize
from ..sphere import SphereGrid, sh_basis
from ._assign import CellAssignment, assign_cells
from ._rows import Rows


def wider(*dtypes) -> jnp.dtype:
    """The float dtype with the most bits: what standard promotion gives, stated explicitly
    (the tests run with strict promotion, where float32 and float64 do not mix)."""
    return max((jnp.dtype(d) for d in dtypes), key=lambda d: jnp.finfo(d).bits)


def safe_divide(num: Array, den: Array) -> Array:
    """num / den, and 0 (with a zero gradient) where den <= 0 (double where)."""
    ok = den > 0
    wide = wider(num.dtype, den.dtype)
    return jnp.where(ok, num.astype(wide) / jnp.where(ok, den, 1.0).astype(wide), 0.0)


class AbstractBasis(eqx.Module):
    """A reconstruction basis B_i, i < k, discretised on a grid of n nodes."""

    #: (n, k) w_j B_i(ω_j), in sr.
    weights: eqx.AbstractVar[Float[Array, "n k"]]

    @abc.abstractmethod
    def at(self, points: Float[Array, "p 3"]) -> Float[Array, "p k"]:
        """B_i at unit directions (p, 3)."""

    @abc.abstractmethod
    def coefficients(self, rows: Rows, *, sun: bool = True) -> Float[Array, "r k"]:
        """c_i of each row, from its sky and (when `sun`) its analytic sun."""

    @abc.abstractmethod
    def quadratic(self, c: Float[Array, "r k"]) -> Float[Array, " r"]:
        """∫ L̂² = cᵀ G c with the Gram matrix G_il = ∫ B_i B_l (grid quadrature)."""


class CellBasis(AbstractBasis):
    """The probe: cell indicators of the Voronoi partition of `directions`, patch `normals`.

    - `weights`: (n, k) w_j a_ji, the straight-through cell assignment times the grid weight.
    - `cosine`: (n, k) w_j a_ji (n_i·ω_j)⁺.
    - `cells`: the sparse assignment (each node's 3 candidate cells) behind both.
    """

    directions: Float[Array, "k 3"]
    normals: Float[Array, "k 3"]
    weights: Float[Array, "n k"]
    cosine: Float[Array, "n k"]
    cells: CellAssignment
    temperature: float = eqx.field(static=True)

    @property
    def solid_angles(self) -> Float[Array, " k"]:
        """|P_i| = Σ_j w_j a_ji (quadrature), sr."""
        return jnp.sum(self.weights, axis=0)

    @property
    def cosine_integrals(self) -> Float[Array, " k"]:
        """C_i = Σ_j w_j a_ji (n_i·ω_j)⁺ (quadrature), sr."""
        return jnp.sum(self.cosine, axis=0)

    def at(self, points: Float[Array, "p 3"]) -> Float[Array, "p k"]:
        return assign_cells(self.directions, points, self.temperature).dense()

    def sun_measurement(self, rows: Rows) -> Float[Array, "r k"]:
        """E (n_i·s)⁺ [s ∈ P_i]: the sun's exact term of S_i / (ρ/π)."""
        cells = assign_cells(self.directions, rows.sun_direction, self.temperature)
        cos = jnp.einsum("rcx,rx->rc", cells.gather(self.normals), rows.sun_direction)
        return rows.sun_irradiance[:, None] * cells.densify(cells.weight * jnp.maximum(cos, 0.0))

    def measurement(self, rows: Rows, *, sun: bool = True) -> Float[Array, "r k"]:
        """S_i / (ρ/π) = Σ_j w_j L_j (n_i·ω_j)⁺ [ω_j ∈ P_i] + E (n_i·s)⁺ [s ∈ P_i]."""
        # The big product runs in the rows' dtype (float32 rows halve the memory traffic).
        s = rows.values @ self.cosine.astype(rows.values.dtype)
        if not sun:
            return s
        sun_s = self.sun_measurement(rows)
        wide = wider(s.dtype, sun_s.dtype)
        return s.astype(wide) + sun_s.astype(wide)

    def coefficients(self, rows: Rows, *, sun: bool = True) -> Float[Array, "r k"]:
        """L_i = S_i / (ρ/π C_i), with the quadrature C_i of the same rule as S_i (so a
        constant L gives L_i = L exactly); 0 for a cell with no grid node."""
        return safe_divide(self.measurement(rows, sun=sun), self.cosine_integrals[None, :])

    def quadratic(self, c: Float[Array, "r k"]) -> Float[Array, " r"]:
        return (c * c) @ self.solid_angles


def cell_basis(
    directions: Float[Array, "k 3"],
    normals: Float[Array, "k 3"] | None,
    grid: SphereGrid,
    temperature: float,
) -> CellBasis:
    """Discretise a probe on `grid`. `normals=None` uses the cells' quadrature mean directions
    normalize(Σ_j w_j a_ji ω_j), differentiable through the assignment."""
    temperature = float(temperature)  # static: a traced τ would raise here, not silently
    cells = assign_cells(directions, grid.directions, temperature)
    # Per-candidate (n, 3) work, densified once: a node has weight in at most 3 cells.
    w = grid.weights[:, None] * cells.weight
    weights = cells.densify(w)
    if normals is None:
        normals = safe_normalize(weights.T @ grid.directions)
    cos = jnp.einsum("ncx,nx->nc", cells.gather(normals), grid.directions)
    cosine = cells.densify(w * jnp.maximum(cos, 0.0))
    return CellBasis(directions, normals, weights, cosine, cells, temperature)


class SHBasis(AbstractBasis):
    """Real SH Y_lm, l <= lmax (l-major, docs/conventions.md), with per-band window factors.

    - `weights`: (n, n_sh) w_j Y_lm(ω_j).
    - `values`: (n, n_sh) Y_lm(ω_j).
    - `window`: (n_sh,) σ_l per coefficient (1 for none).
    """

    weights: Float[Array, "n s"]
    values: Float[Array, "n s"]
    window: Float[Array, " s"]
    lmax: int = eqx.field(static=True)

    def at(self, points: Float[Array, "p 3"]) -> Float[Array, "p s"]:
        return sh_basis(points, self.lmax)

    def coefficients(self, rows: Rows, *, sun: bool = True) -> Float[Array, "r s"]:
        """c_lm = σ_l (Σ_j w_j L_j Y_lm(ω_j) + E Y_lm(s)): the sun projected as a delta."""
        return sh_measure(self, rows, sun=sun)

    def quadratic(self, c: Float[Array, "r s"]) -> Float[Array, " r"]:
        gram = self.weights.T @ self.values
        return jnp.einsum("ri,il,rl->r", c, gram, c)


def sh_measure(basis, rows: Rows, *, sun: bool) -> Float[Array, "r s"]:
    """c = σ ⊙ (L W + E · basis.at(s)) for an SH-like `basis` with `weights` W (n, s),
    `window` σ (s,) and `at` (its functions at points; a rotated device rotates them)."""
    c = rows.values @ basis.weights.astype(rows.values.dtype)
    if sun:
        c = c + rows.sun_irradiance[:, None] * basis.at(rows.sun_direction)
    return c * basis.window[None, :]


def sh_grid_basis(grid: SphereGrid, lmax: int, window: Float[Array, " s"]) -> SHBasis:
    y = sh_basis(grid.directions, lmax)
    return SHBasis(grid.weights[:, None] * y, y, jnp.asarray(window, y.dtype), lmax)
