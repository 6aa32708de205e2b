"""probeopt.fabricate: printable probe geometry, export and simulated response.

A design's k cells become three printed parts (all mm, probe frame = the design's ENU frame,
origin at the probe centre):

- the **kernel** (white): the polyhedron ∩_i {x : n_i·x ≤ r}; patch i is the disk of radius a at
  r·n_i on face i;
- the **tunnels**: T_i = D_i ⊕ cone(P_i), every ray from the patch through its cell, built as the
  convex hull of the patch polygon and its translates along the cell's vertex directions;
- the **shell** (black): the ball of radius R with a stem through the lowest Voronoi vertex, minus
  the tunnels and the kernel cavity, split at a horizontal plane into two halves.

`build_probe` sizes, builds and checks; `build_export` makes every file of the export in memory,
a `ProbeExport` (the one owner of the exported folder: its files, schemas, `save` and `load`);
`export_probe` writes it; `simulate_response` casts rays through the meshes (see its docstring
for M, leakage, loss, margin and calibration).
`Response` also models the page under the probe (`Page`, albedo `PAGE_ALBEDO`) and the exact
response to the sun (`PrintedSun`); `Response.fitted_on` fits Q on a prior's samples, and
`prior_calibration` is the export's fit on the design's prior (`calibration_priors`).
The probe stands in a printed base on its page (`Mount`, `Probe.solids.mount`: base.stl, a
socket and two keys in grooves of the foot, notches that line up with the page's marks).
`ray_intersector` is the one Embree ray engine, shared with `probeopt.prt` and `probeopt.render`;
`in_plane_frame` the one frame of a patch plane, shared with `probeopt.capture`.
"""

from ._calibrate import CALIBRATION_SAMPLES as CALIBRATION_SAMPLES
from ._calibrate import calibration_priors as calibration_priors
from ._calibrate import calibration_samples as calibration_samples
from ._calibrate import prior_calibration as prior_calibration
from ._check import EnvironmentSet as EnvironmentSet
from ._check import ShadingCheck as ShadingCheck
from ._check import default_check as default_check
from ._check import shading_check as shading_check
from ._choice import MIN_PATCH_PIXELS as MIN_PATCH_PIXELS
from ._choice import SEARCH_LEAKAGE as SEARCH_LEAKAGE
from ._choice import TARGET_RATIO as TARGET_RATIO
from ._choice import GeometryChoice as GeometryChoice
from ._choice import choose_geometry as choose_geometry
from ._errors import FabricationError as FabricationError
from ._export import ExportResult as ExportResult
from ._export import build_export as build_export
from ._export import export_probe as export_probe
from ._folder import RESPONSE_SCHEMA as RESPONSE_SCHEMA
from ._folder import TABLES_SCHEMA as TABLES_SCHEMA
from ._folder import ProbeExport as ProbeExport
from ._folder import load_calibration as load_calibration
from ._folder import load_response as load_response
from ._folder import load_tables as load_tables
from ._folder import save_tables as save_tables
from ._mount import Mount as Mount
from ._page import PAGE_ALBEDO as PAGE_ALBEDO
from ._page import Page as Page
from ._parameters import CAMERA_PIXELS as CAMERA_PIXELS
from ._parameters import KERNEL_ALBEDO as KERNEL_ALBEDO
from ._parameters import READ_FRACTION as READ_FRACTION
from ._parameters import ProbeParameters as ProbeParameters
from ._probe import Probe as Probe
from ._probe import build_probe as build_probe
from ._rays import ray_intersector as ray_intersector
from ._response import CALIBRATION_SHRINK as CALIBRATION_SHRINK
from ._response import Response as Response
from ._response import calibration_matrix as calibration_matrix
from ._response import simulate_response as simulate_response
from ._solids import in_plane_frame as in_plane_frame
from ._sunlight import PrintedSun as PrintedSun
from ._threemf import read_3mf_materials as read_3mf_materials
