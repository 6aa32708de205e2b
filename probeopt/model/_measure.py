"""What a physical probe measures, and the piecewise-constant environment it reconstructs."""

from typing import Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..design import ProbeDesign
from ..lighting import EnvironmentBatch
from ..partition import nearest_cell
from ..sphere import SphereGrid
from ._assign import default_temperature
from ._discrete import cell_basis, safe_divide
from ._rows import as_rows, unrow


def check_inputs(design: ProbeDesign, envs: EnvironmentBatch, grid: SphereGrid) -> None:
    """Static checks shared by the model's entry points."""
    if not isinstance(design, ProbeDesign):
        raise ValueError(f"`design` must be a ProbeDesign, got {type(design).__name__}")
    if not isinstance(envs, EnvironmentBatch):
        raise ValueError(f"`envs` must be an EnvironmentBatch, got {type(envs).__name__}")
    if not isinstance(grid, SphereGrid):
        raise ValueError(f"`grid` must be a SphereGrid, got {type(grid).__name__}")
    if envs.radiance.shape[1] != grid.size:
        raise ValueError(
            f"`envs` was sampled on {envs.radiance.shape[1]} directions but `grid` has "
            f"{grid.size}: sample the environments on this grid"
        )


@eqx.filter_jit
def _measure(directions, normals, envs, grid, albedo):
    # The design's arrays only: its name and metadata are static fields, and would compile a
    # new program for every design name or provenance.
    basis = cell_basis(directions, normals, grid, default_temperature(grid.size))
    s = basis.measurement(as_rows(envs, "rgb"))
    return albedo / jnp.pi * unrow(s, envs.size, "rgb"), basis.cosine_integrals


def measure(
    design: ProbeDesign,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    albedo: float | Float[Array, ""] = 1.0,
) -> Float[Array, "b k 3"]:
    """The patch readings of the probe under each environment:

        S_i = ρ/π ( ∫_{P_i} L(ω) (n_i·ω)⁺ dω + E_sun (n_i·s)⁺ [s ∈ P_i] ),

    the sky integral by `grid` quadrature over the exact Voronoi cells P_i of the grid nodes,
    the sun (direction s, normal irradiance E_sun) exactly. Differentiable in the design through
    the straight-through cell assignment (value: the exact cells; gradient: a soft surrogate).

    **Arguments:**

    - `design`: the probe (k directions and patch normals, ENU).
    - `envs`: b environments sampled on `grid` (radiance (b, n, 3) in W·sr⁻¹·m⁻², sun apart).
    - `grid`: the quadrature grid (n nodes, weights in sr).
    - `albedo`: the patches' diffuse albedo ρ (dimensionless).

    **Returns:** (b, k, 3) patch radiance S_i in W·sr⁻¹·m⁻² per RGB channel.
    """
    check_inputs(design, envs, grid)
    return _measure(design.directions, design.normals, envs, grid, albedo)[0]


def probe_coefficients(
    design: ProbeDesign,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    cosine_integrals: Literal["quadrature", "exact"] = "quadrature",
) -> Float[Array, "b k 3"]:
    """The coefficients L_i = S_i / (ρ/π C_i), C_i = ∫_{P_i} (n_i·ω)⁺ dω: the mean radiance
    each patch infers for its cell (the albedo cancels).

    `cosine_integrals="quadrature"` (the default, and what the losses use) takes C_i with the
    same grid rule as S_i, so a constant environment gives L_i = L exactly and the estimate's
    discretisation error cancels in the ratio; it needs no topology, so it stays valid while an
    optimiser moves the cells. `"exact"` takes the closed form of `probeopt.partition` (what a
    printed probe is calibrated with; computes the topology eagerly, not under jit).

    **Returns:** (b, k, 3) in W·sr⁻¹·m⁻²; 0 for a cell that holds no grid node.
    """
    check_inputs(design, envs, grid)
    if cosine_integrals not in ("quadrature", "exact"):
        raise ValueError(
            f"`cosine_integrals` must be 'quadrature' or 'exact', got {cosine_integrals!r}"
        )
    s, c = _measure(design.directions, design.normals, envs, grid, jnp.pi)
    if cosine_integrals == "exact":
        from ..partition import cell_cosine_integrals, voronoi_topology

        topology = voronoi_topology(np.asarray(design.directions))
        c = cell_cosine_integrals(design.directions, design.normals, topology)
    return safe_divide(s, c[None, :, None])


@eqx.filter_jit
def _reconstruct(generators, coefficients, directions):
    return coefficients[:, nearest_cell(directions, generators), :]


def reconstruct(
    design: ProbeDesign, coefficients: Float[Array, "b k c"], directions: Float[Array, "p 3"]
) -> Float[Array, "b p c"]:
    """The probe's reconstruction L̂(ω) = L_{i(ω)}, piecewise constant on the cells: for each
    unit direction (p, 3), ENU, the coefficient (b, k, c) of its Voronoi cell. Returns (b, p, c)."""
    if coefficients.ndim != 3 or coefficients.shape[1] != design.k:
        raise ValueError(
            f"`coefficients` must have shape (b, {design.k}, c), got {tuple(coefficients.shape)}"
        )
    return _reconstruct(design.directions, coefficients, directions)


def basis_coefficients(
    design: ProbeDesign, coefficients: Float[Array, "b k c"]
) -> Float[Array, "b k c"]:
    """Coefficients in the orthonormal piecewise-constant basis b_i = [ω ∈ P_i] / √|P_i|:
    L_i √|P_i|, with the exact solid angles |P_i| (sr). ∫ L̂² = Σ_i (L_i √|P_i|)². Eager."""
    from ..partition import cell_solid_angles, voronoi_topology

    topology = voronoi_topology(np.asarray(design.directions))
    omega = cell_solid_angles(design.directions, topology)
    return coefficients * jnp.sqrt(omega)[None, :, None]
