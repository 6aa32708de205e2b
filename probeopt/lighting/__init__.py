"""probeopt.lighting: distant lighting environments L(ω), from pictures to priors.

Radiance is linear Rec.709 RGB in W·sr⁻¹·m⁻² per channel and directions are unit vectors in the
ENU frame (docs/conventions.md). The package is four layers; each imports only the layers
before it (and `probeopt.sphere` / `probeopt.solar`), never a later one:

```
images    EnvMap (equirect radiance), HDR/EXR/.npy I/O, engine orientations, tone maps
  ↑
outdoor   Preetham sky, analytic sun, clouds, ground: OutdoorEnvironment; the sky at a site
  ↑
rooms     box rooms with panels, lamps and windows, solved by radiosity: Room
  ↑
priors    AbstractPrior → EnvironmentBatch: IndoorPrior, SunPathPrior, HDRIPrior
```

Import a layer's names from its face, e.g. `from probeopt.lighting.outdoor import
outdoor_environment`. The few names most users need are also here: `EnvMap`, `load_envmap`,
`save_envmap`, the priors and the `EnvironmentBatch` they draw.
"""

from .images import EnvMap as EnvMap
from .images import load_envmap as load_envmap
from .images import save_envmap as save_envmap
from .priors import AbstractPrior as AbstractPrior
from .priors import EnvironmentBatch as EnvironmentBatch
from .priors import HDRIPrior as HDRIPrior
from .priors import IndoorPrior as IndoorPrior
from .priors import SunPathPrior as SunPathPrior
