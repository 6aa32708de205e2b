"""probeopt.lighting.images: lighting as pictures, the bottom layer of `probeopt.lighting`.

`EnvMap` holds distant lighting L(ω) as an equirect image of linear Rec.709 radiance in the
project layout (ENU frame, row 0 at the zenith, centre column North; docs/conventions.md), with
exact pixel solid angles, so that ∫ f(ω) L(ω) dω is Σ_p ΔΩ_p f(ω_p) L_p. Around it: HDR file
I/O (Radiance `.hdr`, OpenEXR `.exr`, `.npy`; `HDRFileError` for every bad file, small
negative values of lossy files clamped with a `ClampedNegativesWarning`), the
converters between probeopt's layout and other engines' lat-long layouts (OpenEXR, Mitsuba,
three.js, Blender), and the tone maps that turn radiance into display values.

It imports nothing from the other lighting layers.
"""

from ._envmap import EnvMap as EnvMap
from ._io import NEGATIVE_TOLERANCE as NEGATIVE_TOLERANCE
from ._io import ClampedNegativesWarning as ClampedNegativesWarning
from ._io import HDRFileError as HDRFileError
from ._io import check_format_available as check_format_available
from ._io import load_envmap as load_envmap
from ._io import read_hdr_image as read_hdr_image
from ._io import save_envmap as save_envmap
from ._io import write_hdr_image as write_hdr_image
from ._io import write_png as write_png
from ._luminance import LUMA as LUMA
from ._orientation import CONVENTIONS as CONVENTIONS
from ._orientation import Convention as Convention
from ._orientation import check_convention as check_convention
from ._orientation import engine_to_enu as engine_to_enu
from ._orientation import from_probeopt as from_probeopt
from ._orientation import to_probeopt as to_probeopt
from ._tonemap import aces_fitted as aces_fitted
from ._tonemap import reinhard as reinhard
from ._tonemap import srgb_oetf as srgb_oetf
