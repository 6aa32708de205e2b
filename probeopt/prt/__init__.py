"""probeopt.prt: precomputed radiance transport with the probe's basis, and the tables an app
needs to use a photographed probe.

- Transport of `probeopt.model`'s bases (`CellBasis`: cell indicators, coefficients L_i;
  `SHBasis`: real SH),
  t_m(x) = (1/π) ∫ V (n·ω)⁺ B_m dω on meshes (Embree visibility, Sloan–Kautz–Snyder
  interreflections), stored as NPZ, glTF vertex attributes or per-texel maps.
- `basis_tables` / `write_tables`: cell geometry, the patch-value → coefficient conversion,
  lookup maps (equirect, OpenGL cubemap), the exact SH projection, converters to ARCore,
  ARKit, three.js and Filament SH, and GLSL/HLSL shading snippets. See docs/formats.md.
- `with_tables` adds them to a `probeopt.fabricate.ProbeExport`; `export_with_tables` is the
  complete export of a design (fabrication and tables, one atomic folder).
"""

from ._camera import eotf as eotf
from ._camera import exposure_from_reference as exposure_from_reference
from ._camera import linearise as linearise
from ._camera import patch_coefficients as patch_coefficients
from ._cellpreview import cell_colours as cell_colours
from ._cellpreview import cell_preview as cell_preview
from ._engines import ENGINES as ENGINES
from ._engines import engine_matrix as engine_matrix
from ._engines import sh_rotation_matrix as sh_rotation_matrix
from ._engines import sh_to_engine as sh_to_engine
from ._lookup import cubemap_directions as cubemap_directions
from ._lookup import direction_to_cubemap as direction_to_cubemap
from ._lookup import enu_to_gl as enu_to_gl
from ._mesh import check_manifold as check_manifold
from ._mesh import load_mesh as load_mesh
from ._projection import sh_projection_matrix as sh_projection_matrix
from ._shaders import attribute_names as attribute_names
from ._shaders import glsl_snippet as glsl_snippet
from ._shaders import hlsl_snippet as hlsl_snippet
from ._storage import GLTF_FRAMES as GLTF_FRAMES
from ._storage import load_transport_npz as load_transport_npz
from ._storage import packed_transport as packed_transport
from ._storage import save_transport_gltf as save_transport_gltf
from ._storage import save_transport_npz as save_transport_npz
from ._tables import Tables as Tables
from ._tables import basis_tables as basis_tables
from ._tables import calibration_from_response as calibration_from_response
from ._texel import TexelTransport as TexelTransport
from ._texel import save_texel_npz as save_texel_npz
from ._texel import texel_transport as texel_transport
from ._transport import Transport as Transport
from ._transport import precompute_transport as precompute_transport
from ._write import export_with_tables as export_with_tables
from ._write import with_tables as with_tables
from ._write import write_tables as write_tables
