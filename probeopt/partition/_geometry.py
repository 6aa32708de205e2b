"""All cell quantities of a partition in one traceable call."""

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..sphere import safe_normalize
from ._cells import cell_edges, solid_angles_impl, vector_irradiance_impl
from ._checks import as_directions
from ._cosine import cosine_integrals_impl
from ._max_angle import max_angle_impl
from ._topology import CellIndex, Topology, compiled_per_shape, voronoi_topology
from ._vertices import vertices_impl


class PartitionGeometry(eqx.Module):
    """The exact geometry of a spherical Voronoi partition with patch normals (ENU frame).

    **Fields** (a leading batch axis under `jax.vmap`):

    - `vertices`: (F, 3) Voronoi vertices, row t for `topology.triangles[t]`.
    - `normals`: (k, 3) the patch normals n_i used (the mean directions when defaulted).
    - `solid_angles`: (k,) |P_i| in sr.
    - `vector_irradiance`: (k, 3) Φ_i = ∫_{P_i} ω dω in sr.
    - `cosine_integrals`: (k,) C_i = ∫_{P_i} (n_i·ω)⁺ dω in sr.
    - `max_angle_to_normal`: (k,) max_{ω ∈ P_i} ∠(n_i, ω) in radians.
    """

    vertices: Float[Array, "*batch f 3"]
    normals: Float[Array, "*batch k 3"]
    solid_angles: Float[Array, "*batch k"]
    vector_irradiance: Float[Array, "*batch k 3"]
    cosine_integrals: Float[Array, "*batch k"]
    max_angle_to_normal: Float[Array, "*batch k"]


@compiled_per_shape
def _geometry(
    directions: Float[ArrayLike, "k 3"],
    normals: Float[ArrayLike, "k 3"] | None,
    topology: Topology | CellIndex,
) -> PartitionGeometry:
    d = as_directions("directions", directions, topology)
    # The vertices and edges once, shared by every quantity (a smaller program to compile).
    vertices = vertices_impl(d, topology)
    a, b = cell_edges(vertices, topology)
    phi = vector_irradiance_impl(a, b)
    n = safe_normalize(phi) if normals is None else as_directions("normals", normals, topology)
    return PartitionGeometry(
        vertices=vertices,
        normals=n,
        solid_angles=solid_angles_impl(d, a, b),
        vector_irradiance=phi,
        cosine_integrals=cosine_integrals_impl(a, b, n),
        max_angle_to_normal=max_angle_impl(a, b, n),
    )


def partition_geometry(
    directions: Float[ArrayLike, "k 3"],
    normals: Float[ArrayLike, "k 3"] | None = None,
    *,
    topology: Topology | None = None,
) -> PartitionGeometry:
    """Vertices, solid angles, vector irradiance, cosine integrals and maximum angles of the cells.

    See `voronoi_vertices`, `cell_solid_angles`, `cell_vector_irradiance`,
    `cell_cosine_integrals` and `max_angle_to_normal` for the closed forms. Compiled once per
    topology (it is a static argument) and traceable in directions and normals, so
    `jax.vmap(lambda d: partition_geometry(d, topology=topo))(batch)` evaluates many designs
    that share one topology; check that they do with `topology_margin`.

    **Arguments:**

    - `directions`: (k, 3) unit generator directions d_i, ENU frame.
    - `normals`: (k, 3) patch normals n_i, ENU frame; default the mean directions Φ_i / |Φ_i|.
    - `topology`: default `voronoi_topology(directions)`, which needs concrete directions: pass
      it explicitly under jit, vmap or grad.

    **Returns:** a `PartitionGeometry`.
    """
    if topology is None:
        try:
            concrete = np.asarray(directions)
        except jax.errors.TracerArrayConversionError:
            raise ValueError(
                "`topology` must be given when `directions` is traced (under jit/vmap/grad): "
                "compute it once with `voronoi_topology` on concrete directions"
            ) from None
        topology = voronoi_topology(concrete)
    return _geometry(directions, normals, topology)
