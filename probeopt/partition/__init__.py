"""probeopt.partition: exact spherical-Voronoi cell geometry.

k unit directions d_i (ENU) split the sphere into the Voronoi cells P_i = {ω : ω·d_i ≥ ω·d_j ∀j}.
`voronoi_topology` finds the combinatorics once (numpy, Qhull); every other function is a closed
form in JAX, differentiable in the directions and the patch normals n_i for that fixed topology:
Voronoi vertices, solid angles |P_i|, vector irradiance ∫_{P_i} ω dω, cosine integrals
C_i = ∫_{P_i} (n_i·ω)⁺ dω and the largest angle from n_i to its cell. Nothing is sampled.
`nearest_cell` (argmax_i ω·d_i, NumPy or JAX) is the library's one answer to "which cell holds ω";
`nearest_generators` finds a grid's c nearest generators each, binned for large k.
"""

from ._assignment import hard_assignment as hard_assignment
from ._assignment import nearest_cell as nearest_cell
from ._assignment import soft_assignment as soft_assignment
from ._cells import cell_solid_angles as cell_solid_angles
from ._cells import cell_vector_irradiance as cell_vector_irradiance
from ._cells import mean_directions as mean_directions
from ._cosine import cell_cosine_integrals as cell_cosine_integrals
from ._geometry import PartitionGeometry as PartitionGeometry
from ._geometry import partition_geometry as partition_geometry
from ._max_angle import max_angle_to_normal as max_angle_to_normal
from ._search import nearest_generators as nearest_generators
from ._stratified import CellLayout as CellLayout
from ._stratified import cell_layout as cell_layout
from ._stratified import cell_polygons as cell_polygons
from ._topology import INDEX_WIDTH_STEP as INDEX_WIDTH_STEP
from ._topology import CellIndex as CellIndex
from ._topology import Topology as Topology
from ._topology import voronoi_topology as voronoi_topology
from ._vertices import topology_margin as topology_margin
from ._vertices import voronoi_vertices as voronoi_vertices
