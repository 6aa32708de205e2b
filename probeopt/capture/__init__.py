"""probeopt.capture: from photos of the printed probe to lighting coefficients (paper §3.2).

A user films the printed probe standing on its ChArUco board. Per frame, `capture` detects the
board (OpenCV `aruco`), solves the camera pose (solvePnP) from the board and the intrinsics
(given, or `calibrate_camera` from ChArUco views), projects every patch, decides visibility by
casting rays from the camera centre against the exported meshes, and reduces each fully
visible, unsaturated, non-grazing patch footprint to a trimmed linear mean. Over frames the
values are averaged with weights cos θ, and turned into coefficients with the tables'
conversion L_i = π (Q S)_i / (ρ C_i). Unseen patches stay missing (NaN, null in JSON).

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
from ._frames import read_frames as read_frames
from ._intrinsics import Intrinsics as Intrinsics
from ._intrinsics import calibrate_camera as calibrate_camera
from ._intrinsics import load_intrinsics as load_intrinsics
from ._intrinsics import pinhole as pinhole
from ._intrinsics import save_intrinsics as save_intrinsics
from ._overlay import draw_overlay as draw_overlay
from ._patches import PatchView as PatchView
from ._patches import project_centres as project_centres
from ._patches import view_patches as view_patches
from ._probe import ProbeFiles as ProbeFiles
from ._probe import load_probe as load_probe
from ._result import COEFFICIENTS_SCHEMA as COEFFICIENTS_SCHEMA
from ._result import CaptureResult as CaptureResult
from ._sampling import robust_sample as robust_sample
from ._synthetic import SyntheticProbe as SyntheticProbe
from ._synthetic import camera_pose as camera_pose
from ._synthetic import orbit_cameras as orbit_cameras
from ._transfer import Transfer as Transfer
from ._transfer import transfer_from as transfer_from
