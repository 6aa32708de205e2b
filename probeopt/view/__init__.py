"""probeopt.view: a static web page that shows a probe lighting a 3D object (three.js).

`write_viewer` writes the page's folder: the page and the vendored three.js
(`THREE_VERSION`, fetched from npm by ``python -m probeopt.view.vendor``), the probe's
``tables.json`` and GLSL, the mesh's transport glTF (y-up) and the ``probeopt.lighting/1``
file, as the other commands export them, plus the reference renderer's images for the same
camera. The page shades the mesh with PRT (L_o = ρ Σ_m T_m c_m, and the sun as a three.js
`DirectionalLight` with its shadow map), beside three.js's `LightProbe` SH-9, and draws the
partition with its coefficients and, for sun-path designs, a time slider. `viewer_server`
serves a folder on localhost (``probeopt view --serve``). See docs/viewer.md.
"""

from ._assets import THREE_VERSION as THREE_VERSION
from ._lighting import environment_reconstruction as environment_reconstruction
from ._lighting import lighting_coefficients as lighting_coefficients
from ._lighting import lighting_sun as lighting_sun
from ._lighting import load_lighting_document as load_lighting_document
from ._serve import HOST as HOST
from ._serve import serve_in_thread as serve_in_thread
from ._serve import viewer_server as viewer_server
from ._write import SUN_PATH_STEPS as SUN_PATH_STEPS
from ._write import VIEWER_RAYS as VIEWER_RAYS
from ._write import VIEWER_SCHEMA as VIEWER_SCHEMA
from ._write import ViewerResult as ViewerResult
from ._write import sun_path_steps as sun_path_steps
from ._write import write_viewer as write_viewer
