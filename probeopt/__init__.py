"""probeopt: design, optimize and export 3D-printable shading probes.

The packages follow the data flow, one way (a package imports only those to its left or
above it; `tests/test_architecture.py` checks every import against this map):

    sphere ─► partition ─► design ─► model ─► optimize
      │          │                     ▲         │
      └► solar ──┴──────► lighting ────┘         ▼
                                        fabricate ─► prt ─► render ─► capture ─► view

- `sphere`: unit directions in the ENU frame, quadrature grids, equirect images, real SH, and
  the NaN-safe vector helpers (`safe_normalize`, `angle_between`) everyone shares.
- `solar`: the NREL SPA in JAX (float64), sun paths over days and seasons.
- `partition`: exact spherical-Voronoi cell geometry, and "which cell holds ω" (`nearest_cell`).
- `design`: `ProbeDesign` (a pytree), its versioned JSON file, the paper's presets.
- `lighting`: in layers, `images` (EnvMap, HDR/EXR I/O, orientation) ← `outdoor` (sky, sun,
  clouds, ground) ← `rooms` (room, radiosity) ← `priors` (indoor, sun path, HDRI folder).
- `model`: what a probe measures, the lighting bases (`CellBasis`, `SHBasis`), the losses and
  the evaluation of a design on environments.
- `optimize`: `design(prior, k, key=...)`, the one entry point, with the library's defaults, and
  the comparison of designs.
- `fabricate`: printable kernel, shell and marker, the simulated response, and `ProbeExport`,
  the one owner of the exported probe folder.
- `prt`: transport of the bases on meshes, and the tables an app needs (added to the export).
- `render`: the reference renderer (Monte Carlo ground truth against PRT).
- `capture`: photos of the printed probe → readings → lighting coefficients.
- `view`: a static web page (three.js, vendored) that shows the probe lighting a mesh through
  PRT beside three.js's SH-9 and the reference renderer.
- `plot` draws what the layers make (the only home of matplotlib); `_cli` is the thin command
  line over all of it. `_atomic` (atomic writes), `_progress` (progress bars) and `_jax_cache`
  (where the command line keeps JAX's compilation cache) serve every layer.

Subpackages are imported by the user (``import probeopt.partition``); importing ``probeopt``
itself is cheap. See docs/architecture.md.
"""

import importlib.metadata

__version__ = importlib.metadata.version("probeopt")
