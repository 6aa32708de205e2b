"""Lighting bases: m functions B_m(ω) on the sphere, L(ω) ≈ Σ_m c_m B_m(ω) (ENU directions).

One hierarchy for the whole library: the losses score a basis discretised on a quadrature grid
(`_discrete.py`), and `probeopt.prt` precomputes its transport on meshes. A basis is only the
functions: how a device infers the coefficients c_m from what it reads is not part of it.

Every basis knows its exact unshadowed transport t_m(n) = (1/π) ∫ (n·ω)⁺ B_m(ω) dω (a closed
form), the same basis physically rotated (B_m(Rᵀω)), and which visibility rays it wants for PRT
(`sample`) and how to estimate the shadowed transport from them (`estimate`): per-cell
stratified rays or cosine-weighted ones for the cells, cosine-weighted ones for SH.
"""

import abc
import math
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ..design import ProbeDesign
from ..partition import (
    CellLayout,
    Topology,
    cell_cosine_integrals,
    cell_layout,
    nearest_cell,
    voronoi_topology,
)
from ..sphere import cosine_fibonacci, sh_basis, sh_count
from ._assign import assign_cells

#: The default τ (radians) of `CellBasis`'s straight-through surrogate when it is not built on a
#: grid (PRT, tables): it shapes only gradients in the directions, never values.
CELL_TEMPERATURE = 0.05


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
        normals (v, 3); dimensionless for the cells, sr^½ for SH."""

    @abc.abstractmethod
    def rotated(self, rotation: Float[Array, "3 3"]) -> "AbstractBasis":
        """The basis physically rotated by R: B'_m(ω) = B_m(Rᵀω)."""

    @abc.abstractmethod
    def n_samples(self, normals: Float[np.ndarray, "v 3"], count: int) -> int:
        """The number of sample directions s (the row width) `sample` returns for these unit
        ENU `normals` (v, 3) and a budget of about `count` rays over a hemisphere."""

    @abc.abstractmethod
    def sample(
        self, normals: Float[np.ndarray, "v 3"], count: int, shifts: Float[np.ndarray, "v 2"]
    ) -> Float[np.ndarray, "v s 3"]:
        """Visibility sample directions (v, s, 3), s = `n_samples(count)`, about unit ENU
        `normals` (v, 3), randomised by the per-point uniform `shifts` (v, 2) in [0, 1).
        Samples with (n·ω) <= 0 (such as zero padding) are not cast: they count as blocked."""

    @abc.abstractmethod
    def estimate(
        self,
        normals: Float[np.ndarray, "v 3"],
        directions: Float[np.ndarray, "v s 3"],
        visible: Bool[np.ndarray, "v s"],
        unshadowed: Float[np.ndarray, "v m"],
        count: int,
    ) -> Float[np.ndarray, "v m"]:
        """The shadowed transport t_m = (1/π) ∫ V (n·ω)⁺ B_m dω from the samples `sample` made
        for `count` with their visibility V, given the exact `unshadowed` transport."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """The basis as JSON (stored with transport files)."""


def _cosine_samples(normals, count, shifts):
    return cosine_fibonacci(normals, count, shifts[:, 0], 2.0 * np.pi * shifts[:, 1])


class CellBasis(AbstractBasis):
    """The probe's cells: B_i(ω) = [ω ∈ P_i], the indicator of the Voronoi cell of
    ``directions[i]``; its coefficients are the cell radiances L_i (W·sr⁻¹·m⁻²).

    **Arguments:**

    - `directions`: a `ProbeDesign` (only its directions matter: the cells are the basis; the
      cell topology is computed here, eagerly) or unit generators d_i (k, 3), ENU (traceable;
      the topology is then computed by `unshadowed` when needed).
    - `temperature`: τ (radians) of the straight-through assignment behind `evaluate`
      (`probeopt.model._assign`): the values are the exact indicators whatever τ, and the
      gradient in the directions is that of a soft surrogate of width τ.
    - `sampling` (PRT): how the shadowed transport is sampled.

      - ``"cosine"`` (default): one cosine-weighted Fibonacci set shared by all cells;
        `cell_exact` then picks the estimator. Measured on the `poles` scene (110d, 48² pixels,
        against 8192 rays) this is the lower-noise choice for suns above ~20°: 512 rays give
        0.7–2.6 % image noise against 1.6–3.2 % for ``"cells"``.
      - ``"cells"``: every cell gets its own stratified samples, uniform in solid
        angle inside P_i (about `count`/2π per sr, at least one per fan triangle), and the
        estimate t_i = (1/π)[C_i(n) − Σ_j w_j (1 − V_j)(n·ω_j)⁺] uses the exact
        C_i(n) = ∫_{P_i}(n·ω)⁺dω as a control variate: unbiased, exact for an unoccluded cell,
        and every cell gets the same density whatever its angle to n (see
        `probeopt.partition.cell_layout`): better for light near the horizon of the surface (a
        12.6° sun: 3.3 % noise against 4.2 %), worse elsewhere, since it gives up the cosine's
        importance sampling.

    - `cell_exact` (``"cosine"`` only): t_i = C_i(n)/π · (visible fraction of the samples that
      fall in P_i), exact for a fully visible or fully occluded cell (a cell that receives no
      sample takes the point's overall visible fraction); with ``False`` the plain estimate
      t_i = (1/s) Σ_j V_j [ω_j ∈ P_i], unbiased.
    """

    directions: Float[Array, "k 3"]
    topology: Topology | None
    temperature: float = eqx.field(static=True)
    name: str = eqx.field(static=True)
    sampling: Literal["cells", "cosine"] = eqx.field(static=True)
    cell_exact: bool = eqx.field(static=True)

    def __init__(
        self,
        directions: ProbeDesign | Float[ArrayLike, "k 3"],
        *,
        temperature: float = CELL_TEMPERATURE,
        sampling: Literal["cells", "cosine"] = "cosine",
        cell_exact: bool = True,
        topology: Topology | None = None,
        name: str = "",
    ):
        if sampling not in ("cells", "cosine"):
            raise ValueError(f"`sampling` must be 'cells' or 'cosine', got {sampling!r}")
        if isinstance(directions, ProbeDesign):
            name = directions.name
            directions = directions.directions
            if topology is None:
                topology = voronoi_topology(np.asarray(directions, dtype=np.float64))
        directions = jnp.asarray(directions)
        if directions.ndim != 2 or directions.shape[1] != 3:
            raise ValueError(
                f"`directions` must be a ProbeDesign or have shape (k, 3), "
                f"got {tuple(directions.shape)}"
            )
        self.directions = directions
        self.topology = topology
        self.temperature = float(temperature)  # static: a traced τ would raise here
        self.name = name
        self.sampling = sampling
        self.cell_exact = bool(cell_exact)

    @property
    def size(self) -> int:
        return self.directions.shape[0]

    def cells(self, directions: Float[Array, "n 3"]) -> Array:
        """The cell index argmax_i ω·d_i of each direction (n,) (`partition.nearest_cell`)."""
        return nearest_cell(jnp.asarray(directions), self.directions)

    def evaluate(self, directions: Float[Array, "n 3"]) -> Float[Array, "n m"]:
        return assign_cells(self.directions, jnp.asarray(directions), self.temperature).dense()

    def unshadowed(self, normals: Float[Array, "v 3"]) -> Float[Array, "v m"]:
        topology = self.topology
        if topology is None:
            topology = voronoi_topology(np.asarray(self.directions, dtype=np.float64))
        return _cells_unshadowed(self.directions, jnp.asarray(normals), topology)

    def rotated(self, rotation: Float[Array, "3 3"]) -> "CellBasis":
        # A rotation keeps the Voronoi combinatorics: the topology carries over.
        return CellBasis(
            self.directions @ rotation.T,
            temperature=self.temperature,
            sampling=self.sampling,
            cell_exact=self.cell_exact,
            topology=self.topology,
            name=self.name,
        )

    def layout(self, count: int) -> CellLayout:
        """The per-cell sample layout for a budget of `count` rays per hemisphere."""
        return cell_layout(np.asarray(self.directions, dtype=np.float64), count)

    def n_samples(self, normals, count):
        return self.layout(count).size if self.sampling == "cells" else count

    def sample(self, normals, count, shifts):
        if self.sampling == "cells":
            return self.layout(count).directions(shifts)
        return _cosine_samples(normals, count, shifts)

    def estimate(self, normals, directions, visible, unshadowed, count):
        if self.sampling == "cells":
            return self.layout(count).estimate(normals, directions, visible, unshadowed)
        v, s = visible.shape
        # A stacked (3-D) matmul: numpy's own loop, much faster than BLAS for inner size 3.
        index = nearest_cell(directions, np.asarray(self.directions))
        k = self.size
        flat = (np.arange(v)[:, None] * k + index).ravel()
        count_in = np.bincount(flat, minlength=v * k).reshape(v, k)
        seen = np.bincount(flat, weights=visible.ravel(), minlength=v * k).reshape(v, k)
        if not self.cell_exact:
            return seen / s
        overall = visible.mean(axis=1, keepdims=True)
        fraction = np.where(count_in > 0, seen / np.maximum(count_in, 1), overall)
        return unshadowed * fraction

    def describe(self) -> dict:
        return {
            "kind": "probe",
            "design": self.name,
            "k": self.size,
            "directions": np.asarray(self.directions).tolist(),
            "coefficients": "cell radiances L_i (W sr^-1 m^-2)",
            "sampling": self.sampling,
        }


@eqx.filter_jit
def _cells_unshadowed(directions, normals, topology):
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
    """Real orthonormal SH up to degree `lmax` (docs/conventions.md: l-major, ENU), optionally
    carried by a device rotated by R: B_lm(ω) = Y_lm(Rᵀω) (R = I when `rotation` is None), with
    coefficients c_lm = ∫ L B_lm dω (W·sr⁻½·m⁻²).

    The unshadowed transport is the Funk–Hecke closed form t_lm(n) = (Â_l/π) B_lm(n)
    (`cosine_lobe_sh`); the shadowed one is the plain estimate t_lm = (1/s) Σ_j V_j B_lm(ω_j)
    over s cosine-weighted Fibonacci directions.
    """

    lmax: int = eqx.field(static=True)
    rotation: Float[Array, "3 3"] | None

    def __init__(self, lmax: int = 4, *, rotation: Float[ArrayLike, "3 3"] | None = None):
        if not isinstance(lmax, int) or isinstance(lmax, bool) or lmax < 0:
            raise ValueError(f"`lmax` must be an integer >= 0, got {lmax!r}")
        if rotation is not None:
            rotation = jnp.asarray(rotation)
            if rotation.shape != (3, 3):
                raise ValueError(f"`rotation` must have shape (3, 3), got {tuple(rotation.shape)}")
        self.lmax = lmax
        self.rotation = rotation

    @property
    def size(self) -> int:
        return sh_count(self.lmax)

    def evaluate(self, directions: Float[Array, "n 3"]) -> Float[Array, "n m"]:
        d = jnp.asarray(directions)
        if self.rotation is not None:
            d = d @ self.rotation  # rows: (Rᵀω)ᵀ = ωᵀR
        return sh_basis(d, self.lmax)

    def unshadowed(self, normals: Float[Array, "v 3"]) -> Float[Array, "v m"]:
        a = cosine_lobe_sh(self.lmax)
        per = np.concatenate([np.full(2 * deg + 1, a[deg]) for deg in range(self.lmax + 1)])
        n = jnp.asarray(normals)
        return self.evaluate(n) * jnp.asarray(per[None, :] / np.pi, dtype=n.dtype)

    def rotated(self, rotation: Float[Array, "3 3"]) -> "SHBasis":
        # B'(ω) = B(R₂ᵀω) = Y(R₁ᵀR₂ᵀω) = Y((R₂R₁)ᵀω).
        total = rotation if self.rotation is None else rotation @ self.rotation
        return SHBasis(self.lmax, rotation=total)

    def n_samples(self, normals, count):
        return count

    def sample(self, normals, count, shifts):
        return _cosine_samples(normals, count, shifts)

    def estimate(self, normals, directions, visible, unshadowed, count):
        v, s = visible.shape
        y = np.asarray(self.evaluate(jnp.asarray(directions.reshape(-1, 3)))).reshape(v, s, -1)
        return np.einsum("vs,vsm->vm", visible.astype(y.dtype), y) / s

    def describe(self) -> dict:
        out = {
            "kind": "sh",
            "lmax": self.lmax,
            "convention": "real orthonormal SH, l-major, ENU (docs/conventions.md)",
            "coefficients": "c_lm = integral of L Y_lm (W sr^-1/2 m^-2)",
        }
        if self.rotation is not None:
            out["rotation"] = np.asarray(self.rotation).tolist()
        return out
