"""Lighting bases for PRT: L(ω) ≈ Σ_m c_m B_m(ω), the probe's cells and real SH.

Each basis knows its exact unshadowed transport t_m(n) = (1/π) ∫ (n·ω)⁺ B_m(ω) dω (a closed
form) and how to estimate the shadowed transport from cosine-weighted direction samples.
"""

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ..design import ProbeDesign
from ..partition import Topology, cell_cosine_integrals, voronoi_topology
from ..sphere import sh_basis, sh_count


class AbstractBasis(eqx.Module):
    """m functions B_m(ω) on the sphere whose coefficients describe the lighting,
    L(ω) ≈ Σ_m c_m B_m(ω) (ENU directions)."""

    @property
    @abc.abstractmethod
    def size(self) -> int:
        """The number of basis functions m."""

    @abc.abstractmethod
    def evaluate(self, directions: Float[Array, "n 3"]) -> Float[Array, "n m"]:
        """B_m at unit ENU directions (n, 3); returns (n, m)."""

    @abc.abstractmethod
    def unshadowed(self, normals: Float[Array, "v 3"]) -> Float[Array, "v m"]:
        """The exact unshadowed transport t_m(n) = (1/π) ∫ (n·ω)⁺ B_m(ω) dω for unit ENU
        normals (v, 3); dimensionless for the probe, sr^½ for SH."""

    @abc.abstractmethod
    def estimate(
        self,
        directions: Float[np.ndarray, "v s 3"],
        visible: Bool[np.ndarray, "v s"],
        unshadowed: Float[np.ndarray, "v m"],
    ) -> Float[np.ndarray, "v m"]:
        """The shadowed transport t_m = (1/π) ∫ V (n·ω)⁺ B_m dω from s cosine-weighted samples
        ω (pdf (n·ω)/π) per point with visibility V, given the exact `unshadowed` transport."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """The basis as JSON (stored with transport files)."""


class ProbeBasis(AbstractBasis):
    """The probe's basis: B_i(ω) = [ω ∈ P_i], the indicator of the Voronoi cell of
    ``design.directions[i]``; its coefficients are the cell radiances L_i (W·sr⁻¹·m⁻²).

    **Arguments:**

    - `design`: a `ProbeDesign` (only its directions matter here: the cells are the basis).
    - `cell_exact`: estimate the shadowed transport as t_i = C_i(n)/π · (visible fraction of
      the samples that fall in P_i), with C_i(n) = ∫_{P_i}(n·ω)⁺dω exact; it is exact for a
      fully visible or fully occluded cell, and its variance is that of the visible fraction
      only (a cell that receives no sample takes the point's overall visible fraction). With
      ``False``: the plain estimate t_i = (1/s) Σ_j V_j [ω_j ∈ P_i], unbiased.
    """

    directions: Float[Array, "k 3"]
    topology: Topology
    name: str = eqx.field(static=True)
    cell_exact: bool = eqx.field(static=True)

    def __init__(self, design: ProbeDesign, *, cell_exact: bool = True):
        if not isinstance(design, ProbeDesign):
            raise ValueError(f"`design` must be a ProbeDesign, got {type(design).__name__}")
        self.directions = jnp.asarray(design.directions)
        self.topology = voronoi_topology(np.asarray(design.directions, dtype=np.float64))
        self.name = design.name
        self.cell_exact = bool(cell_exact)

    @property
    def size(self) -> int:
        return self.directions.shape[0]

    def cells(self, directions: Float[Array, "n 3"]) -> Array:
        """The cell index argmax_i ω·d_i of each direction (n,)."""
        return jnp.argmax(jnp.asarray(directions) @ self.directions.T, axis=-1)

    def evaluate(self, directions: Float[Array, "n 3"]) -> Float[Array, "n m"]:
        index = self.cells(directions)
        return jax.nn.one_hot(index, self.size, dtype=self.directions.dtype)

    def unshadowed(self, normals: Float[Array, "v 3"]) -> Float[Array, "v m"]:
        return _probe_unshadowed(self.directions, jnp.asarray(normals), self.topology)

    def estimate(self, directions, visible, unshadowed):
        v, s = visible.shape
        d = np.asarray(self.directions)
        # A stacked (3-D) matmul: numpy's own loop, much faster than BLAS for inner size 3.
        index = np.argmax(np.matmul(directions, d.T), axis=-1)
        k = self.size
        flat = (np.arange(v)[:, None] * k + index).ravel()
        count = np.bincount(flat, minlength=v * k).reshape(v, k)
        seen = np.bincount(flat, weights=visible.ravel(), minlength=v * k).reshape(v, k)
        if not self.cell_exact:
            return seen / s
        overall = visible.mean(axis=1, keepdims=True)
        fraction = np.where(count > 0, seen / np.maximum(count, 1), overall)
        return unshadowed * fraction

    def describe(self) -> dict:
        return {
            "kind": "probe",
            "design": self.name,
            "k": self.size,
            "directions": np.asarray(self.directions).tolist(),
            "coefficients": "cell radiances L_i (W sr^-1 m^-2)",
        }


@eqx.filter_jit
def _probe_unshadowed(directions, normals, topology):
    def one(n):
        tiled = jnp.broadcast_to(n, directions.shape)
        return cell_cosine_integrals(directions, tiled, topology)

    return jax.lax.map(one, normals, batch_size=256) / jnp.pi


def cosine_lobe_sh(lmax: int) -> np.ndarray:
    """Â_l = 2π ∫_0^1 P_l(z) z dz, the SH (zonal) coefficients of the clamped cosine divided by
    √(4π/(2l+1)) (Ramamoorthi & Hanrahan 2001): Â_0 = π, Â_1 = 2π/3, Â_l = 0 for odd l > 1 and
    Â_l = 2π (−1)^{l/2−1} / ((l+2)(l−1)) · l! / (2^l ((l/2)!)²) for even l >= 2.
    Returns (lmax + 1,) float64."""
    out = np.zeros(lmax + 1)
    for l in range(lmax + 1):  # noqa: E741
        if l == 0:
            out[l] = math.pi
        elif l == 1:
            out[l] = 2.0 * math.pi / 3.0
        elif l % 2 == 0:
            half = l // 2
            out[l] = (
                2.0
                * math.pi
                * (-1.0) ** (half - 1)
                / ((l + 2) * (l - 1))
                * math.factorial(l)
                / (2.0**l * math.factorial(half) ** 2)
            )
    return out


class SHBasis(AbstractBasis):
    """Real orthonormal SH up to degree `lmax` (docs/conventions.md: l-major, ENU):
    B_lm = Y_lm, with coefficients c_lm = ∫ L Y_lm dω (W·sr⁻½·m⁻²).

    The unshadowed transport is the Funk–Hecke closed form t_lm(n) = (Â_l/π) Y_lm(n)
    (`cosine_lobe_sh`); the shadowed one is the plain estimate t_lm = (1/s) Σ_j V_j Y_lm(ω_j).
    """

    lmax: int = eqx.field(static=True)

    def __init__(self, lmax: int = 4):
        if not isinstance(lmax, int) or isinstance(lmax, bool) or lmax < 0:
            raise ValueError(f"`lmax` must be an integer >= 0, got {lmax!r}")
        self.lmax = lmax

    @property
    def size(self) -> int:
        return sh_count(self.lmax)

    def evaluate(self, directions: Float[Array, "n 3"]) -> Float[Array, "n m"]:
        return sh_basis(jnp.asarray(directions), self.lmax)

    def unshadowed(self, normals: Float[Array, "v 3"]) -> Float[Array, "v m"]:
        a = cosine_lobe_sh(self.lmax)
        per = np.concatenate([np.full(2 * deg + 1, a[deg]) for deg in range(self.lmax + 1)])
        n = jnp.asarray(normals)
        return sh_basis(n, self.lmax) * jnp.asarray(per[None, :] / np.pi, dtype=n.dtype)

    def estimate(self, directions, visible, unshadowed):
        v, s = visible.shape
        y = np.asarray(self.evaluate(jnp.asarray(directions.reshape(-1, 3)))).reshape(v, s, -1)
        return np.einsum("vs,vsm->vm", visible.astype(y.dtype), y) / s

    def describe(self) -> dict:
        return {
            "kind": "sh",
            "lmax": self.lmax,
            "convention": "real orthonormal SH, l-major, ENU (docs/conventions.md)",
            "coefficients": "c_lm = integral of L Y_lm (W sr^-1/2 m^-2)",
        }
