"""probeopt.render: the reference renderer for comparing lighting representations.

Diffuse scenes (a mesh on a ground plane, `Scene`) seen through a pinhole `Camera` (Embree
primary rays), lit by distant light (`Lighting`: a sky map without the sun disk plus an
analytic sun), shaded three ways:

- Monte Carlo ground truth: next-event estimation towards the sun's disk and cosine-weighted
  sky sampling with shadow rays, optional diffuse interreflection paths (`render_ground_truth`);
- PRT with a probe design's measured cell radiances L_i (`probeopt.model.CellBasis`), ideal or
  through the printed probe's simulated response and calibration;
- PRT with SH-25 (`probeopt.model.SHBasis(4)`);
- PRT with what a `probeopt.model` reconstruction makes of a probe's readings
  (`reconstructions=`): the sky's cell coefficients ĉ through the same transport, plus a
  sun-aware reconstruction's directional sun Ê with one shadow ray per pixel (hard shadows).

`render_vertex_prt` shades a view as an engine does with per-vertex transport (the glTF
export's attributes interpolated over each triangle), the reference for checking an engine's
shader and tables (`probeopt view`'s page).

`render_comparison` does all three for a list of designs and returns the images, the
environment as each method sees it, and the errors (relative RMSE, shadow error, shadow-edge
sharpness; see `probeopt.render._metrics` for the definitions); its `write(out_dir)` saves
linear EXR + tone-mapped PNG per method, the comparison figure and the metrics.
"""

from ._camera import Camera as Camera
from ._coefficients import measured_probe_coefficients as measured_probe_coefficients
from ._coefficients import measured_sh_coefficients as measured_sh_coefficients
from ._coefficients import probe_readings as probe_readings
from ._comparison import ComparisonResult as ComparisonResult
from ._comparison import render_comparison as render_comparison
from ._environment import Lighting as Lighting
from ._environment import as_lighting as as_lighting
from ._gbuffer import GBuffer as GBuffer
from ._gbuffer import sun_facing_and_visible as sun_facing_and_visible
from ._images import exposure_scale as exposure_scale
from ._images import tonemap as tonemap
from ._metrics import edge_sharpness as edge_sharpness
from ._metrics import relative_rmse as relative_rmse
from ._metrics import shadow_boundary as shadow_boundary
from ._metrics import shadow_mask as shadow_mask
from ._montecarlo import monte_carlo_radiance as monte_carlo_radiance
from ._raycast import Tracer as Tracer
from ._reconstructed import reconstructed_probe_lighting as reconstructed_probe_lighting
from ._scene import SCENE_NAMES as SCENE_NAMES
from ._scene import Scene as Scene
from ._scene import blob_scene as blob_scene
from ._scene import builtin_scene as builtin_scene
from ._scene import poles_scene as poles_scene
from ._scene import scene_from_mesh as scene_from_mesh
from ._transport import PixelTransport as PixelTransport
from ._transport import pixel_transport as pixel_transport
from ._vertex import render_vertex_prt as render_vertex_prt
from ._view import View as View
from ._view import as_scene as as_scene
from ._view import make_view as make_view
from ._view import render_ground_truth as render_ground_truth
