"""Solid angle, vector irradiance and mean direction of each Voronoi cell (closed forms)."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..sphere import dot, safe_normalize
from ._checks import as_directions
from ._spherical import arc_moment
from ._topology import CellIndex, Topology, compiled_per_shape
from ._vertices import vertices_impl


def cell_edges(
    vertices: Float[Array, "f 3"], topology: Topology | CellIndex
) -> tuple[Float[Array, "k m 3"], Float[Array, "k m 3"]]:
    """Each cell's edges as (start, end) vertex pairs, counter-clockwise, padded with
    zero-length edges (the padding repeats the last vertex)."""
    poly = vertices[jnp.asarray(topology.cell_vertices)]
    return poly, jnp.roll(poly, -1, axis=1)


def edges_of(d: Float[Array, "k 3"], topology: Topology | CellIndex) -> tuple[Array, Array]:
    return cell_edges(vertices_impl(d, topology), topology)


def solid_angles_impl(
    d: Float[Array, "k 3"], a: Float[Array, "k m 3"], b: Float[Array, "k m 3"]
) -> Float[Array, " k"]:
    g = d[:, None, :]
    # Van Oosterom & Strackee (1983): tan(Ω/2) = g·(a × b) / (1 + g·a + a·b + b·g) for the
    # spherical triangle (g, a, b). The cell is star-shaped about its generator, so the fan of
    # these signed triangles tiles it exactly.
    numer = dot(g, jnp.cross(a, b))
    denom = 1.0 + dot(g, a) + dot(a, b) + dot(b, g)
    return jnp.sum(2.0 * jnp.arctan2(numer, denom), axis=1)


def vector_irradiance_impl(
    a: Float[Array, "k m 3"], b: Float[Array, "k m 3"]
) -> Float[Array, "k 3"]:
    return jnp.sum(arc_moment(a, b), axis=1)


@compiled_per_shape
def cell_solid_angles(
    directions: Float[ArrayLike, "k 3"], topology: Topology | CellIndex
) -> Float[Array, " k"]:
    """The solid angle |P_i| = ∫_{P_i} dω of each Voronoi cell, in steradians.

    Exact: the fan of spherical triangles (d_i, v_j, v_{j+1}) over the cell's edges, each by the
    Van Oosterom–Strackee formula Ω = 2 atan2(d·(v_j × v_{j+1}), 1 + d·v_j + v_j·v_{j+1} +
    v_{j+1}·d), which is stable for thin and for large triangles. Σ_i |P_i| = 4π.

    **Arguments:**

    - `directions`: (k, 3) unit generator directions d_i, ENU frame.
    - `topology`: their `Topology`.

    **Returns:** (k,) solid angles in sr.
    """
    d = as_directions("directions", directions, topology)
    return solid_angles_impl(d, *edges_of(d, topology))


@compiled_per_shape
def cell_vector_irradiance(
    directions: Float[ArrayLike, "k 3"], topology: Topology | CellIndex
) -> Float[Array, "k 3"]:
    """The vector irradiance Φ_i = ∫_{P_i} ω dω of each Voronoi cell (ENU frame, in sr).

    Exact, by Lambert's formula (Arvo 1995): Φ_i = ½ Σ_e θ_e m̂_e over the cell's edges e from
    v_j to v_{j+1} (counter-clockwise seen from outside), θ_e = ∠(v_j, v_{j+1}) and
    m̂_e = v_j × v_{j+1} / |v_j × v_{j+1}|. (The flux of a constant field through the cell equals
    minus its flux through the cone's flat sides, each of area θ_e / 2.) For example the upper
    hemisphere gives Φ = π ẑ.

    **Arguments:** as `cell_solid_angles`. **Returns:** (k, 3).
    """
    d = as_directions("directions", directions, topology)
    return vector_irradiance_impl(*edges_of(d, topology))


@compiled_per_shape
def mean_directions(
    directions: Float[ArrayLike, "k 3"], topology: Topology | CellIndex
) -> Float[Array, "k 3"]:
    """The mean direction of each cell, Φ_i / |Φ_i| with Φ_i = ∫_{P_i} ω dω (ENU unit vectors).

    The default patch normals: n · Φ_i, which is C_i = ∫_{P_i} (n·ω)⁺ dω whenever the whole cell is
    above n's horizon, is largest over unit n at n = Φ_i / |Φ_i|. Φ_i ≠ 0 because every cell lies
    in the open hemisphere around its generator (Φ_i · d_i > 0).

    **Arguments:** as `cell_solid_angles`. **Returns:** (k, 3).
    """
    d = as_directions("directions", directions, topology)
    return safe_normalize(vector_irradiance_impl(*edges_of(d, topology)))
