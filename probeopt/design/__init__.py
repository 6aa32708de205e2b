"""Probe designs: the `ProbeDesign` pytree, its JSON file format and the paper's presets."""

from ._design import ProbeDesign as ProbeDesign
from ._file import SCHEMA as SCHEMA
from ._file import DesignFileError as DesignFileError
from ._file import design_from_json as design_from_json
from ._file import design_to_json as design_to_json
from ._file import load_design as load_design
from ._file import save_design as save_design
from ._metadata import Metadata as Metadata
from ._observability import CAMERA_ELEVATION_DEG as CAMERA_ELEVATION_DEG
from ._observability import MAX_VIEW_DEG as MAX_VIEW_DEG
from ._observability import OBSERVABLE_MIN_SR as OBSERVABLE_MIN_SR
from ._observability import check_camera_elevation as check_camera_elevation
from ._observability import observability_report as observability_report
from ._observability import observability_summary as observability_summary
from ._observability import observable_solid_angles as observable_solid_angles
from ._observability import view_mask as view_mask
from ._outdoor import outdoor_preset as outdoor_preset
from ._presets import PRESET_NAMES as PRESET_NAMES
from ._presets import PresetName as PresetName
from ._presets import preset as preset
from ._spherical_code import coulomb_energy as coulomb_energy
from ._spherical_code import minimal_energy_code as minimal_energy_code
from ._summary import cell_summary as cell_summary
from ._validate import UnmeasuredCellWarning as UnmeasuredCellWarning
from ._validate import validate_design as validate_design
