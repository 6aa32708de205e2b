"""One entry point for the geometry: size, build and check a probe (no files)."""

import dataclasses
import time

from ..design import ProbeDesign
from ._cells import Cells, design_cells
from ._kernel import UnitKernel, unit_kernel
from ._parameters import ProbeParameters
from ._sizing import Limits, limits, size_parameters
from ._solids import Solids, build_solids


@dataclasses.dataclass(frozen=True)
class Probe:
    """A built and checked probe.

    - `parameters`: the `ProbeParameters` used, with r and a filled in.
    - `cells`, `kernel`, `limits`: the design's cell geometry, unit kernel and analytic limits.
    - `solids`: the manifold3d solids; `meshes`: {"kernel", "shell_top", "shell_bottom",
      "base"} as trimesh.Trimesh (mm, probe frame; the base is the mount's plate,
      `solids.mount`).
    - `checks`: the report of every check (all passed), `seconds`: build + check time.
    """

    name: str
    parameters: ProbeParameters
    cells: Cells
    kernel: UnitKernel
    limits: Limits
    solids: Solids
    meshes: dict
    checks: dict
    seconds: float

    @property
    def margin_bound_deg(self) -> float:
        """The analytic bound asin(2a_p / (R_in − √(r² + a_p²))) on every patch's margin."""
        p = self.parameters
        return self.limits.margin_bound_deg(p.kernel_radius_mm, p.patch_radius_mm)


def build_probe(design: ProbeDesign, parameters: ProbeParameters | None = None) -> Probe:
    """Size, build and check the printable probe of ``design`` (a `ProbeDesign`).

    The kernel is ∩_i {x : n_i·x ≤ r}; tunnel T_i = D_i ⊕ cone(P_i ∩ {n_i·ω ≥ 0}) with D_i the
    patch disk of radius a at r·n_i; the shell is the ball of radius R plus a stem through the
    lowest Voronoi vertex, minus the tunnels, split at a horizontal plane, each half minus the
    kernel cavity (offset by the clearance) swept vertically so it slides on; the base is a
    plate on the page with a socket and two keys for the foot, which carries their grooves
    (`Mount`, `solids.mount`). All lengths in mm, probe frame = the design's ENU frame, origin
    at the centre.

    **Raises:** `FabricationError` (a `ValueError`) when the design cannot be built within
    ``parameters`` or a check fails, with the reason and, where known, the nearest parameters
    that would work (`FabricationError.nearest`).
    """
    from ._checks import verify

    start = time.perf_counter()
    parameters = ProbeParameters() if parameters is None else parameters
    cells = design_cells(design)
    kernel = unit_kernel(cells.normals)
    lim = limits(cells, kernel, parameters)
    sized = size_parameters(lim)
    lim = dataclasses.replace(lim, parameters=sized)
    solids = build_solids(cells, kernel, sized)
    meshes: dict = {}
    checks = verify(cells, lim, solids, sized, meshes)
    return Probe(
        name=design.name,
        parameters=sized,
        cells=cells,
        kernel=kernel,
        limits=lim,
        solids=solids,
        meshes=meshes,
        checks=checks,
        seconds=time.perf_counter() - start,
    )
