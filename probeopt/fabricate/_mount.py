"""The mount: a printed base that registers the probe on its page mechanically.

The base is a flat plate of thickness t (`BASE_THICKNESS_MM`) lying on the page, a disk of
radius ρ_f (`BASE_RADIUS_MM`) about the foot with two notches in its rim, less what lies
within 1 mm of the shell's ball (only under a steeply leaning stem). The foot passes
through a socket in it and still stands on the page, so the base changes neither the probe's
height above the page nor its pose (`probe_to_marker`). All lengths in mm, probe frame.

- **Socket**: the stem's cylinder (radius r_s along the unit v, an N-gon of apothem
  r_s cos(π/N)) offset by the clearance c (`ProbeParameters.clearance_mm`): the same N-gon
  with its faces c further out, cut by the plate. The foot goes in along its own axis v.
- **Keys**: two pins parallel to v, centred on two opposite faces of the stem (the faces whose
  normals lie nearest the vertical plane of the lean), of radii `KEY_RADII_MM` (1 mm and
  1.5 mm), standing in the socket; the stem carries two grooves, each its pin offset by c and
  ending c above the plate. The different radii key the yaw: turned 180° the large pin meets
  the small groove, and any other turn puts a pin into the stem.
- **Play** of the seated probe in the base: a horizontal shift δ along the unit d closes the
  gap of a stem face n_k (⊥ v) at δ = c / (d·n_k); the part of d across v is at least cos θ
  long (θ the stem's tilt) and some n_k lies within π/N of it, so δ ≤ c / (cos θ cos(π/N))
  (c across the lean). A yaw ψ moves the two pins, D apart on the page, by ψD relative to each
  other across the line joining them, which their gaps allow up to ψ ≤ 2c / (D cos(π/M)) (M
  the pins' sides). The check after the build (`_checks.verify`) finds no shared volume.
- **Notches**: the rim carries two notches, `NOTCH_WIDTHS_MM` wide (one narrow, one wide, so
  the base goes down one way only) and `NOTCH_DEPTH_MM` deep, on the diagonal through the
  board's two black squares beside the foot (`_marker.dark_diagonal`), where the page's
  ticks are drawn (`_marker._draw_footprint`). A tick centred in a notch by eye (to about
  `ALIGN_ERROR_MM`) puts the base within that offset and ALIGN_ERROR_MM / ρ_f of yaw.

The base is printed in the kernel's white filament (probe.3mf material `kernel`): the patches
that look down see its top in place of the page, white (ρ ≈ 0.8 against the paper's 0.85)
and t = 2 mm higher (docs/capture.md, "Seating the probe").
"""

import dataclasses
import math

import numpy as np

#: t: the plate's thickness. Two mm is ten 0.2 mm layers: stiff enough to stay flat, and
#: low beside the foot, whose straight part (the stem, `stem_length_mm` = 20 mm) it grips.
BASE_THICKNESS_MM = 2.0
#: ρ_f: the flange's radius about the foot. Its notches' ticks turn ALIGN_ERROR_MM into a
#: yaw of ALIGN_ERROR_MM / ρ_f; 25 mm keeps it clear of the board's ChArUco corners, the
#: nearest 30 mm from the foot (it does hide the two markers beside the foot).
BASE_RADIUS_MM = 25.0
#: The pins' radii: different, so that the probe fits one way only.
KEY_RADII_MM = (1.0, 1.5)
#: The sides of each pin's polygon.
KEY_SEGMENTS = 16
#: The notches in the rim: widths (the narrow one first, on the dark diagonal's + side) and
#: depth.
NOTCH_WIDTHS_MM = (1.5, 3.0)
NOTCH_DEPTH_MM = 3.0
#: How far off its notch's centre a tick is left when set by eye: a 0.3 mm line in a 1.5 mm
#: notch is seen centred to about 0.25 mm.
ALIGN_ERROR_MM = 0.25


@dataclasses.dataclass(frozen=True)
class Mount:
    """The base and what it asks of the stem (module docstring), probe frame, mm.

    - `base`: the printed base (manifold3d.Manifold); `grooves`: the solid cut from the stem.
    - `thickness_mm` t, `radius_mm` ρ_f, `clearance_mm` c.
    - `keys`: (2, 2) where the pins' axes meet the page (x, y); `key_radii_mm`.
    - `notches`: (2, 2) the notches' centres on the rim (x, y); `notch_directions`: (2, 2) unit,
      outwards; `notch_widths_mm`.
    - `outline`: (m, 2) the base's outline on the page (x, y), counter-clockwise.
    - `max_offset_mm`, `max_yaw_deg`: the play of the seated probe (module docstring).
    """

    base: object
    grooves: object
    thickness_mm: float
    radius_mm: float
    clearance_mm: float
    keys: np.ndarray
    key_radii_mm: tuple
    notches: np.ndarray
    notch_directions: np.ndarray
    notch_widths_mm: tuple
    outline: np.ndarray
    max_offset_mm: float
    max_yaw_deg: float

    def as_dict(self) -> dict:
        """The tables.json `assembly.base` entry."""
        return {
            "file": "base.stl",
            "material": "kernel",
            "thickness_mm": self.thickness_mm,
            "radius_mm": self.radius_mm,
            "clearance_mm": self.clearance_mm,
            "key_centres_mm": self.keys.tolist(),
            "key_radii_mm": list(self.key_radii_mm),
            "notch_centres_mm": self.notches.tolist(),
            "notch_widths_mm": list(self.notch_widths_mm),
            "notch_depth_mm": NOTCH_DEPTH_MM,
            "max_offset_mm": self.max_offset_mm,
            "max_yaw_deg": self.max_yaw_deg,
            "align_error_mm": ALIGN_ERROR_MM,
            "align_yaw_deg": math.degrees(ALIGN_ERROR_MM / self.radius_mm),
            "note": (
                "lay the base on its outline on the page with the ticks centred in its two "
                "notches (the narrow one on the narrow mark), then lower the probe along its "
                "stem into the socket, pins in grooves, until the foot stands on the page"
            ),
        }


def _face_normals(v: np.ndarray, segments: int) -> np.ndarray:
    """(segments, 3) the outward face normals of `_cylinder`'s polygon about the axis v."""
    from ._solids import in_plane_frame

    frame = in_plane_frame(v)
    t = 2 * np.pi * np.arange(1, segments + 1) / segments
    return np.cos(t)[:, None] * frame[0] + np.sin(t)[:, None] * frame[1]


def _slab(solid, bottom: float, top: float):
    return solid.trim_by_plane((0.0, 0.0, 1.0), bottom).trim_by_plane((0.0, 0.0, -1.0), -top)


def _outline(centre, direction, radius: float):
    """The flange's cross-section (manifold3d.CrossSection): the disk with its two notches."""
    import manifold3d

    disk = manifold3d.CrossSection.circle(radius, 180)
    angle = math.degrees(math.atan2(direction[1], direction[0]))
    for sign, width in zip((1.0, -1.0), NOTCH_WIDTHS_MM, strict=True):
        # A rectangle from the notch's bottom to 1 mm beyond the rim, along +x, then turned.
        notch = manifold3d.CrossSection.square((NOTCH_DEPTH_MM + 1.0, width), center=True)
        notch = notch.translate((sign * (radius - NOTCH_DEPTH_MM / 2 + 0.5), 0.0))
        disk = disk - notch.rotate(angle)
    return disk.translate(tuple(float(x) for x in centre))


def _area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(x @ np.roll(y, -1) - y @ np.roll(x, -1))


def build_mount(foot, stem_direction, parameters, dark_diagonal) -> Mount:
    """The `Mount` of a stem of radius ``parameters.stem_radius_mm`` along the unit
    ``stem_direction`` v (3,) whose flat bottom is centred at ``foot`` (3,) (probe frame, mm),
    with clearance ``parameters.clearance_mm`` and its notches along ``dark_diagonal`` (2,)
    (module docstring)."""
    import manifold3d

    from ._solids import _cylinder

    v = np.asarray(stem_direction, dtype=np.float64)
    f = np.asarray(foot, dtype=np.float64)
    rs, c, n = parameters.stem_radius_mm, parameters.clearance_mm, parameters.circle_segments
    t, rho = BASE_THICKNESS_MM, BASE_RADIUS_MM
    z0 = float(f[2])
    # Long enough along v that both ends lie beyond the plate (and the grooves' top).
    half = 3.0 * (t + rs + 2.0) / abs(v[2])
    hole = _cylinder(f - half * v, f + half * v, rs + c / math.cos(math.pi / n), n)

    lean = v[:2] / np.linalg.norm(v[:2]) if np.linalg.norm(v[:2]) > 1e-9 else np.array([0, 1.0])
    up = np.array([lean[0], lean[1], 0.0])
    up -= (up @ v) * v
    normals = _face_normals(v, n)
    k0 = int(np.argmax(normals @ up))
    k1 = int(np.argmax(-(normals @ normals[k0])))
    apothem = rs * math.cos(math.pi / n)
    pins, grooves, keys = [], [], []
    for k, radius in zip((k0, k1), KEY_RADII_MM, strict=True):
        axis = f + apothem * normals[k]
        pin = _cylinder(axis - half * v, axis + half * v, radius, KEY_SEGMENTS)
        pins.append(_slab(pin, z0, z0 + t))
        groove = _cylinder(
            axis - half * v,
            axis + half * v,
            radius + c / math.cos(math.pi / KEY_SEGMENTS),
            KEY_SEGMENTS,
        )
        grooves.append(_slab(groove, z0 - 1.0, z0 + t + c))
        keys.append((axis - (axis[2] - z0) / v[2] * v)[:2])
    keys = np.array(keys)

    d = np.asarray(dark_diagonal, dtype=np.float64)
    d = d / np.linalg.norm(d)
    section = _outline(f[:2], d, rho)
    flange = manifold3d.Manifold.extrude(section, t).translate((0.0, 0.0, z0))
    # A steeply leaning stem brings the shell down beside the foot: the flange keeps 1 mm
    # clear of the shell's ball there (the ball's 96-gon lies within 0.02 mm of its radius).
    flange = flange - manifold3d.Manifold.sphere(parameters.shell_radius_mm + 1.0, 96)
    base = manifold3d.Manifold.batch_boolean([flange - hole, *pins], manifold3d.OpType.Add)
    # The outline on the page: the outer contour of the base's bottom.
    contours = [np.asarray(q) for q in base.slice(z0 + 1e-3 * t).to_polygons()]
    outline = max(contours, key=lambda q: abs(_area(q)))

    cos_tilt = abs(float(v[2]))
    spacing = float(np.linalg.norm(keys[0] - keys[1]))
    return Mount(
        base=base,
        grooves=manifold3d.Manifold.batch_boolean(grooves, manifold3d.OpType.Add),
        thickness_mm=t,
        radius_mm=rho,
        clearance_mm=float(c),
        keys=keys,
        key_radii_mm=KEY_RADII_MM,
        notches=np.stack([f[:2] + rho * d, f[:2] - rho * d]),
        notch_directions=np.stack([d, -d]),
        notch_widths_mm=NOTCH_WIDTHS_MM,
        outline=outline,
        max_offset_mm=c / (cos_tilt * math.cos(math.pi / n)),
        max_yaw_deg=math.degrees(2.0 * c / (spacing * math.cos(math.pi / KEY_SEGMENTS))),
    )
