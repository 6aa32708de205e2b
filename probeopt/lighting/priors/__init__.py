"""probeopt.lighting.priors: distributions of lighting environments, the top lighting layer.

A prior (`AbstractPrior`) draws b environments onto a sphere grid of n directions as an
`EnvironmentBatch`: radiance `(b, n, 3)` without the sun disk, plus the sun carried
analytically as a direction and a normal irradiance, so that the model and the renderer
integrate it exactly. Draws are deterministic in a PRNG key, with disjoint "train" and "test"
streams (`split_key`). The concrete priors are `IndoorPrior` (random rooms of
`probeopt.lighting.rooms`), `SunPathPrior` (skies of `probeopt.lighting.outdoor` with the sun
along its path at one site) and `HDRIPrior` (a folder of HDR images, with `extract_sun`
splitting each one's sun into an analytic one). `prior_from_json` rebuilds a prior from its
`describe()`, and `sample_envmap` / `prior_envmaps` turn samples into `EnvMap`s for pictures.

It may import every lower lighting layer; no other layer imports it.
"""

from ._augment import DEFAULT_EXPOSURE_SIGMA as DEFAULT_EXPOSURE_SIGMA
from ._augment import DEFAULT_TILT_DEG as DEFAULT_TILT_DEG
from ._augment import DEFAULT_WHITE_BALANCE_SIGMA as DEFAULT_WHITE_BALANCE_SIGMA
from ._augment import Augmentation as Augmentation
from ._augment import tilt_matrix as tilt_matrix
from ._hdri import HDRI_UNITS as HDRI_UNITS
from ._hdri import HDRIFold as HDRIFold
from ._hdri import HDRIPrior as HDRIPrior
from ._hdri import HDRIUnits as HDRIUnits
from ._hdri import extract_sun as extract_sun
from ._hdri import file_folds as file_folds
from ._hdri import find_hdr_files as find_hdr_files
from ._hdri import regrid_equirect as regrid_equirect
from ._hdri import split_files as split_files
from ._indoor import IndoorPrior as IndoorPrior
from ._json import prior_from_json as prior_from_json
from ._prior import AbstractPrior as AbstractPrior
from ._prior import EnvironmentBatch as EnvironmentBatch
from ._prior import Split as Split
from ._prior import split_key as split_key
from ._render import prior_envmaps as prior_envmaps
from ._render import sample_envmap as sample_envmap
from ._sunpath import SunPathPrior as SunPathPrior
