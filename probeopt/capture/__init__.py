"""probeopt.capture: from photos of the printed probe to lighting coefficients (paper §3.2).

A user films the printed probe standing on its ChArUco board. Per frame, `capture` detects the
board (OpenCV `aruco`), solves the camera pose (solvePnP) from the board and the intrinsics
(given, or `calibrate_camera` from ChArUco views), projects every patch, decides visibility by
casting rays from the camera centre against the exported meshes, and reduces each fully
visible, unsaturated, non-grazing patch footprint to a trimmed linear mean (untrimmed for the
patches in the sun's penumbra, `penumbra_patches`, when the sun is known). Over frames the
values are averaged with weights cos θ, and turned into coefficients with the tables'
conversion L_i = π (Q S)_i / (ρ C_i). Unseen patches stay missing (NaN, null in JSON).

The readings (S_i, `probeopt.readings/1`, `Readings`) become lighting through a
reconstruction of `probeopt.model` (`reconstruct_readings`, with the sun in the probe frame
from `probe_sun`), written as `probeopt.lighting/1` with its sky map (`save_lighting`).

Where the probe stands on its board (`Placement`: the foot's offset from its printed
footprint and the yaw about it) is estimated from the patches' images before they are read,
and a probe further off than capture corrects is refused (`PlacementError`).

`SyntheticProbe` renders the exported probe under known lighting for the closed loop.
"""

from ._accumulate import Observation as Observation
from ._board import Detection as Detection
from ._board import Pose as Pose
from ._board import charuco_board as charuco_board
from ._board import detect_board as detect_board
from ._board import estimate_pose as estimate_pose
from ._capture import CaptureSettings as CaptureSettings
from ._capture import capture as capture
from ._errors import CaptureError as CaptureError
from ._errors import PlacementError as PlacementError
from ._exif import exif_time as exif_time
from ._exif import photos_time as photos_time
from ._frames import VIDEO_SUFFIXES as VIDEO_SUFFIXES
from ._frames import read_frames as read_frames
from ._intrinsics import Intrinsics as Intrinsics
from ._intrinsics import calibrate_camera as calibrate_camera
from ._intrinsics import load_intrinsics as load_intrinsics
from ._intrinsics import pinhole as pinhole
from ._intrinsics import save_intrinsics as save_intrinsics
from ._lighting_file import LIGHTING_SCHEMA as LIGHTING_SCHEMA
from ._lighting_file import LUMINOUS_EFFICACY as LUMINOUS_EFFICACY
from ._lighting_file import SKY_MAP_HEIGHT as SKY_MAP_HEIGHT
from ._lighting_file import engine_lighting as engine_lighting
from ._lighting_file import lighting_document as lighting_document
from ._lighting_file import lighting_summary as lighting_summary
from ._lighting_file import save_lighting as save_lighting
from ._lighting_file import sky_envmap as sky_envmap
from ._lighting_file import sky_map_name as sky_map_name
from ._lighting_file import sky_sh9 as sky_sh9
from ._overlay import draw_overlay as draw_overlay
from ._patches import PENUMBRA_SLACK_DEG as PENUMBRA_SLACK_DEG
from ._patches import PatchView as PatchView
from ._patches import penumbra_patches as penumbra_patches
from ._patches import project_centres as project_centres
from ._patches import view_patches as view_patches
from ._placement import Placement as Placement
from ._placement import PlacementEstimate as PlacementEstimate
from ._probe import ProbeFiles as ProbeFiles
from ._probe import load_probe as load_probe
from ._readings import READINGS_SCHEMA as READINGS_SCHEMA
from ._readings import Readings as Readings
from ._readings import load_readings as load_readings
from ._readings import save_readings as save_readings
from ._reconstruct import fit_probe_estimator as fit_probe_estimator
from ._reconstruct import load_probe_design as load_probe_design
from ._reconstruct import readings_reconstruction as readings_reconstruction
from ._reconstruct import reconstruct_readings as reconstruct_readings
from ._result import COEFFICIENTS_SCHEMA as COEFFICIENTS_SCHEMA
from ._result import CaptureResult as CaptureResult
from ._sampling import robust_sample as robust_sample
from ._sun import ProbeSun as ProbeSun
from ._sun import given_sun as given_sun
from ._sun import probe_sun as probe_sun
from ._synthetic import SyntheticProbe as SyntheticProbe
from ._synthetic import camera_pose as camera_pose
from ._synthetic import orbit_cameras as orbit_cameras
from ._transfer import Transfer as Transfer
from ._transfer import transfer_from as transfer_from
