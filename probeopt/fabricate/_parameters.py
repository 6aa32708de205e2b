"""Printing parameters of a probe, in millimetres."""

import dataclasses
import math

import equinox as eqx

from ._errors import FabricationError
from ._page import PAGE_ALBEDO

#: The diffuse albedo ρ of the printed white kernel: matte white PLA reflects about 80 % of
#: visible light diffusely (docs/scale.md). `ProbeParameters.kernel_albedo` defaults to it, the
#: export records it in tables.json `conversion.albedo`, and capture divides by it.
KERNEL_ALBEDO = 0.8
#: The camera the probe is photographed with, as the pixels across the probe's outer diameter 2R
#: in a photo: a 12 MP phone (4032 px wide) at about 25 cm from a 60 mm probe. It bounds the
#: patch from below when `build_export` chooses the geometry (`probeopt.fabricate._choice`).
CAMERA_PIXELS = 1000.0
#: The share of a patch's radius that a photo reads: capture averages the pixels of the
#: concentric disk of radius READ_FRACTION · a (`probeopt.capture`, clear of the rim that the
#: lens blurs into the black shell), and the printed sun's response averages the same disk
#: (`PrintedSun`): in the tunnel's penumbra the lit share of the read disk is not the whole
#: disk's (experiments/physical_response.py, part C).
READ_FRACTION = 0.8


class ProbeParameters(eqx.Module):
    """The sizes of a printed probe. Lengths in mm, in the probe frame (origin at the centre).

    **Fields:**

    - `shell_radius_mm`: R, the outer radius of the black shell (a 60 mm probe by default).
    - `kernel_radius_mm`: r, the inradius of the white kernel ∩_i {x : n_i·x ≤ r}; None sizes it
      automatically (`size_probe`).
    - `patch_radius_mm`: a, the radius of the disk patch centred at r·n_i on face i; None sizes it
      automatically: the largest patch whose analytic margin bound stays within
      `target_margin_deg` and whose tunnels keep walls of `min_wall_mm`.
    - `min_wall_mm`: the thinnest shell wall allowed (between two tunnels, and between the kernel
      cavity and the outer surface). 1.2 mm is three perimeters of a 0.4 mm nozzle.
    - `clearance_mm`: c, the printer's tolerance for a sliding fit: the gap between the kernel
      and its cavity in the shell, and between the foot and the base's socket and keys (the
      seated probe's play in its base follows from it: `probeopt.fabricate.Mount`).
    - `target_margin_deg`: the margin (how far outside P_i a patch may see) that automatic
      sizing aims at. Smaller → smaller patches (less light on the camera) or a thicker shell.
    - `stem_length_mm`: length of the mount stem from the shell's outer surface to the foot.
    - `stem_radius_mm`: radius of the stem's cylinder before the tunnels are cut out of it.
    - `kernel_albedo`: ρ, the diffuse albedo of the kernel's material, in (0, 1] (default
      `KERNEL_ALBEDO`, 0.8 for matte white PLA; measure your filament for better absolute
      readings). Recorded in tables.json `conversion.albedo`; capture divides by it.
    - `camera_pixels`: N, the pixels across the probe's diameter 2R in the photos capture will
      read (default `CAMERA_PIXELS`, 1000). A patch is resolved when its image is at least
      `MIN_PATCH_PIXELS` (3 px) in radius, so the geometry search keeps a ≥ 3 · 2R / N.
    - `page_albedo`: ρ_b of the page the probe stands on, in [0, 1] (default `PAGE_ALBEDO`,
      0.85 for white office paper): the simulated response models its reflection into the
      patches that look below the horizon (`probeopt.fabricate.Response.on_page`). None: no
      page (a probe held above the scene on a thin stand, seeing the environment below).
    - `circle_segments`: polygon sides of each patch disk (the polygon circumscribes the disk).
    - `sphere_segments`: segments around the shell's geodesic sphere.
    - `auto_shell_radius`: when the design does not fit in `shell_radius_mm` with automatic r
      and a, use the smallest whole-mm R that fits (up to `MAX_SUGGESTED_RADIUS_MM`) instead of
      refusing; the export says so. The command line sets it when `--radius-mm` is not given.

    **Raises:** `FabricationError` for a non-positive size, negative clearance, R ≤ r, or too
    few segments.
    """

    shell_radius_mm: float = 30.0
    kernel_radius_mm: float | None = None
    patch_radius_mm: float | None = None
    min_wall_mm: float = 1.2
    clearance_mm: float = 0.2
    target_margin_deg: float = 4.5
    stem_length_mm: float = 20.0
    stem_radius_mm: float = 6.0
    kernel_albedo: float = KERNEL_ALBEDO
    camera_pixels: float = CAMERA_PIXELS
    page_albedo: float | None = PAGE_ALBEDO
    circle_segments: int = 24
    sphere_segments: int = 128
    auto_shell_radius: bool = False

    def __check_init__(self):
        positive = {
            "shell_radius_mm": self.shell_radius_mm,
            "min_wall_mm": self.min_wall_mm,
            "target_margin_deg": self.target_margin_deg,
            "stem_length_mm": self.stem_length_mm,
            "stem_radius_mm": self.stem_radius_mm,
        }
        if self.kernel_radius_mm is not None:
            positive["kernel_radius_mm"] = self.kernel_radius_mm
        if self.patch_radius_mm is not None:
            positive["patch_radius_mm"] = self.patch_radius_mm
        for name, value in positive.items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise FabricationError(f"`{name}` must be a positive number of mm, got {value!r}")
        albedo = self.kernel_albedo
        if isinstance(albedo, bool) or not isinstance(albedo, int | float) or not 0 < albedo <= 1:
            raise FabricationError(f"`kernel_albedo` must be in (0, 1], got {albedo!r}")
        pixels = self.camera_pixels
        if (
            isinstance(pixels, bool)
            or not isinstance(pixels, int | float)
            or not (math.isfinite(pixels) and pixels >= 10)
        ):
            raise FabricationError(f"`camera_pixels` must be a number >= 10, got {pixels!r}")
        page = self.page_albedo
        if page is not None and (
            isinstance(page, bool) or not isinstance(page, int | float) or not 0 <= page <= 1
        ):
            raise FabricationError(f"`page_albedo` must be in [0, 1] or None, got {page!r}")
        if not (math.isfinite(self.clearance_mm) and self.clearance_mm >= 0):
            raise FabricationError(f"`clearance_mm` must be >= 0, got {self.clearance_mm!r}")
        if self.target_margin_deg >= 45:
            raise FabricationError(
                f"`target_margin_deg` must be below 45°, got {self.target_margin_deg!r}"
            )
        if self.kernel_radius_mm is not None and self.kernel_radius_mm >= self.shell_radius_mm:
            raise FabricationError(
                f"`shell_radius_mm` R={self.shell_radius_mm} must exceed `kernel_radius_mm` "
                f"r={self.kernel_radius_mm}; try R >= {2.5 * self.kernel_radius_mm:g}"
            )
        if not (isinstance(self.circle_segments, int) and self.circle_segments >= 8):
            raise FabricationError(
                f"`circle_segments` must be an int >= 8, got {self.circle_segments!r}"
            )
        if not isinstance(self.auto_shell_radius, bool):
            raise FabricationError(
                f"`auto_shell_radius` must be a bool, got {self.auto_shell_radius!r}"
            )
        if not (isinstance(self.sphere_segments, int) and self.sphere_segments >= 16):
            raise FabricationError(
                f"`sphere_segments` must be an int >= 16, got {self.sphere_segments!r}"
            )

    def as_dict(self) -> dict:
        """The parameters as a JSON object (the `parameters` entry of tables.json)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
