"""The mount: the printed base the probe's foot seats in, checked against its geometry (the
seated probe clears it by the stated clearance and no more, its keys fix the yaw) and the
page's marks for it."""

import dataclasses
import math

import numpy as np
import pytest

from probeopt.design import ProbeDesign, preset
from probeopt.fabricate import ProbeParameters, build_probe

TOL_MOUNT = {
    # Steps around the stated clearance and play: 10 % of c = 0.02 mm, ~100 manifold3d
    # precision units (1e-12 × a 60 mm box is far below), and wide enough that the overlap
    # past it (a face strip 0.02 mm deep, ≥ 0.01 mm³) is far above manifold3d's noise.
    "step": 0.10,
    # "No overlap": manifold3d's booleans of a few-hundred-triangle part leave < 1e-9 mm³.
    "overlap_mm3": 1e-6,
    # "Overlap": the least of the overlaps measured 10 % past contact (0.002 mm³ for a yaw
    # about a pin, where only the other pin's rim touches) is above this.
    "hit_mm3": 1e-4,
}
# A coarse shell: the base only meets the foot, which the sphere's segments do not touch.
PARAMS = ProbeParameters(sphere_segments=48)


@pytest.fixture(scope="module")
def tilted():
    """14d: the stem leans 16° from straight down."""
    return build_probe(preset("14d"), PARAMS)


@pytest.fixture(scope="module")
def upright():
    """6d turned so that a cube corner (a Voronoi vertex) points straight down: a vertical stem
    with a round foot, so that only the keys can fix the yaw."""
    d = np.asarray(preset("6d").directions)
    a, z = np.ones(3) / math.sqrt(3.0), np.array([0.0, 0.0, 1.0])
    axis = np.cross(a, z)
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = math.acos(float(a @ z))
    rot = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k
    dirs = d @ rot.T
    probe = build_probe(ProbeDesign(dirs, dirs, name="6d-corner-down"), PARAMS)
    np.testing.assert_allclose(probe.solids.stem_direction, [0, 0, -1], atol=1e-9)
    return probe


def _foot(probe):
    """The shell's bottom part below 3 mm above the plate: all of the probe the base can
    meet (the base lies within t of the page), after any move of under 1 mm."""
    s = probe.solids
    top = s.foot[2] + s.mount.thickness_mm + 3.0
    return s.shell_bottom.trim_by_plane((0.0, 0.0, -1.0), -top)


def _overlap(probe, *, shift=(0.0, 0.0, 0.0), yaw_deg=0.0, about=None):
    """The volume (mm³) the base shares with the foot moved by ``shift`` (mm) after a turn
    of ``yaw_deg`` about the vertical through ``about`` (x, y; default the foot point)."""
    s = probe.solids
    a = math.radians(yaw_deg)
    rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    centre = np.array([*(s.foot[:2] if about is None else about), 0.0])
    m = np.zeros((3, 4))
    m[:, :3] = rot
    m[:, 3] = centre - rot @ centre + np.asarray(shift)
    return (s.base ^ _foot(probe).transform(m)).volume()


def _stem_face_normals(probe):
    """The outward normals of the stem's N-gon faces (⊥ v), from `_cylinder`'s construction:
    vertices at angles 2π(i + ½)/N in `in_plane_frame(v)`, so faces at 2πi/N."""
    from probeopt.fabricate._solids import in_plane_frame

    n = probe.parameters.circle_segments
    e1, e2 = in_plane_frame(probe.solids.stem_direction)
    t = 2 * np.pi * np.arange(n) / n
    return np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2


def test_base_is_one_printable_plate(tilted):
    """A single watertight manifold volume, a plate of thickness t on the page with the
    flange's area less the socket and notches (plus at most its pins)."""
    from probeopt.fabricate._mount import KEY_RADII_MM, NOTCH_DEPTH_MM, NOTCH_WIDTHS_MM

    s, p = tilted.solids, tilted.parameters
    check = tilted.checks["parts"]["base"]
    assert check["manifold_status"] == "NoError" and check["components"] == 1
    assert check["watertight"] and check["is_volume"]
    mesh = tilted.meshes["base"]
    assert mesh.is_watertight and mesh.volume > 0
    t, rho = s.mount.thickness_mm, s.mount.radius_mm
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(s.foot[2], abs=1e-9)
    assert hi[2] == pytest.approx(s.foot[2] + t, abs=1e-9)
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, s.foot[:2], atol=1.0)
    # The plate: a 180-gon of radius ρ, less the notches and the socket (the stem's N-gon of
    # apothem r_s cos(π/N) + c cut by a plane at the tilt θ: its area / cos θ).
    n, c, cos_tilt = p.circle_segments, p.clearance_mm, abs(s.stem_direction[2])
    disk = 0.5 * 180 * rho**2 * math.sin(2 * math.pi / 180)
    notches = NOTCH_DEPTH_MM * sum(NOTCH_WIDTHS_MM)
    apothem = p.stem_radius_mm * math.cos(math.pi / n) + c
    hole = n * apothem**2 * math.tan(math.pi / n) / cos_tilt
    plate = t * (disk - notches - hole)
    pins = t * math.pi * sum(r**2 for r in KEY_RADII_MM) / cos_tilt
    assert plate < mesh.volume < plate + pins


@pytest.mark.parametrize("probe", ["tilted", "upright"])
def test_seated_probe_clears_the_base_by_the_clearance(probe, request):
    """Seated, the probe and its base share nothing; moved along a stem face's normal, the
    foot meets the socket after exactly the clearance c: free at (1 − ε)c, overlapping at
    (1 + ε)c."""
    probe = request.getfixturevalue(probe)
    assert probe.checks["base_overlap_mm3"] <= TOL_MOUNT["overlap_mm3"]
    assert _overlap(probe) <= TOL_MOUNT["overlap_mm3"]
    c, eps = probe.parameters.clearance_mm, TOL_MOUNT["step"]
    normals = _stem_face_normals(probe)
    for k in range(0, len(normals), 5):
        assert _overlap(probe, shift=(1 - eps) * c * normals[k]) <= TOL_MOUNT["overlap_mm3"], k
        assert _overlap(probe, shift=(1 + eps) * c * normals[k]) > TOL_MOUNT["hit_mm3"], k


def test_socket_alone_clears_the_stem_by_the_clearance(tilted):
    """Away from the keys (beyond 3 mm across the lean, where only the socket's wall faces the
    stem), moved along the face normal nearest the across direction, the stem meets the
    socket's wall after exactly c."""
    s, c, eps = tilted.solids, tilted.parameters.clearance_mm, TOL_MOUNT["step"]
    v = s.stem_direction
    lean = v[:2] / np.linalg.norm(v[:2])
    normals = _stem_face_normals(tilted)
    for sign in (1.0, -1.0):
        across = sign * np.array([-lean[1], lean[0], 0.0])
        offset = float(across @ s.foot) + 3.0
        wall = s.base.trim_by_plane(tuple(across), offset)
        n = normals[int(np.argmax(normals @ across))]
        for f, hit in ((1 - eps, False), (1 + eps, True)):
            foot = _foot(tilted).translate(tuple(f * c * n)).trim_by_plane(tuple(across), offset)
            overlap = (wall ^ foot).volume()
            assert (
                (overlap > TOL_MOUNT["hit_mm3"]) if hit else (overlap <= TOL_MOUNT["overlap_mm3"])
            ), (sign, f)


def test_horizontal_play_is_the_stated_offset(tilted):
    """On the page, the foot moves freely by (1 − ε)c across the stem's lean and (1 − ε)c/cos θ
    along it, and in no direction beyond the stated `max_offset_mm` (1 + ε)."""
    s, c, eps = tilted.solids, tilted.parameters.clearance_mm, TOL_MOUNT["step"]
    v = s.stem_direction
    lean = v[:2] / np.linalg.norm(v[:2])
    across = np.array([-lean[1], lean[0]])
    for d in (across, -across):
        assert _overlap(tilted, shift=(*((1 - eps) * c * d), 0.0)) <= TOL_MOUNT["overlap_mm3"]
    for d in (lean, -lean):
        free = (1 - eps) * c / abs(v[2])
        assert _overlap(tilted, shift=(*(free * d), 0.0)) <= TOL_MOUNT["overlap_mm3"]
    bound = (1 + eps) * s.mount.max_offset_mm
    assert s.mount.max_offset_mm == pytest.approx(
        c / (abs(v[2]) * math.cos(math.pi / tilted.parameters.circle_segments))
    )
    for a in np.linspace(0.0, 2 * np.pi, 12, endpoint=False):
        shift = (bound * math.cos(a), bound * math.sin(a), 0.0)
        assert _overlap(tilted, shift=shift) > TOL_MOUNT["hit_mm3"], a


def test_keys_fix_the_yaw_of_an_upright_stem(upright):
    """With a round, vertical foot only the keys hold the yaw: the probe turned 180° or 90°
    does not fit; it turns freely while no point of a pin moves by the clearance
    (ψ (ρ + r_pin) < c), and not beyond the stated `max_yaw_deg` (1 + ε), about the foot or
    about either key."""
    from probeopt.fabricate._mount import KEY_RADII_MM

    m, c, eps = upright.solids.mount, upright.parameters.clearance_mm, TOL_MOUNT["step"]
    for yaw in (180.0, 90.0, -90.0, 45.0):
        assert _overlap(upright, yaw_deg=yaw) > TOL_MOUNT["hit_mm3"], yaw
    rho = float(np.linalg.norm(m.keys - upright.solids.foot[:2], axis=1).max())
    free = math.degrees((1 - eps) * c / (rho + max(KEY_RADII_MM)))
    for sign in (1.0, -1.0):
        assert _overlap(upright, yaw_deg=sign * free) <= TOL_MOUNT["overlap_mm3"]
        beyond = sign * (1 + eps) * m.max_yaw_deg
        assert _overlap(upright, yaw_deg=beyond) > TOL_MOUNT["hit_mm3"]
        for key in m.keys:
            assert _overlap(upright, yaw_deg=beyond, about=key) > TOL_MOUNT["hit_mm3"]
    # The bound: the two keys, D apart, each free by c/cos(π/M) across the line joining them.
    spacing = float(np.linalg.norm(m.keys[0] - m.keys[1]))
    assert spacing == pytest.approx(2 * upright.parameters.stem_radius_mm * math.cos(math.pi / 24))


def test_keys_reject_a_turned_tilted_probe(tilted):
    for yaw in (180.0, 90.0, -90.0, 10.0):
        assert _overlap(tilted, yaw_deg=yaw) > TOL_MOUNT["hit_mm3"], yaw


def test_page_marks_the_base_on_black_squares(tilted):
    """The page carries the base's outline and a tick through each notch, on the diagonal
    through the two black squares beside the foot: grey pixels on the tick beyond the rim,
    black beside it; and the board stays whole."""
    from probeopt.fabricate._marker import (
        PX_PER_MM,
        SQUARE_MM,
        SQUARES,
        corner_count,
        detect_board,
        footprint,
        marker_board,
        marker_image,
    )

    s, p = tilted.solids, tilted.parameters
    board = marker_board(s.foot)
    foot = footprint(
        board, s.foot, s.stem_direction, p.stem_radius_mm, p.shell_radius_mm, mount=s.mount
    )
    page = marker_image(board, foot)
    origin = np.asarray(board.board_origin_on_page_mm)
    centre = np.array(SQUARES) * SQUARE_MM / 2  # the foot, a corner of four squares

    def pixel(xy):
        col, row = np.round((np.asarray(xy) + origin) * PX_PER_MM - 0.5).astype(int)
        return int(page[row, col])

    # The black squares beside the centre: up-right and down-left on the page (board y down).
    diagonal = np.array([1.0, -1.0]) / math.sqrt(2.0)
    assert pixel(centre + 10 * diagonal) == 0 and pixel(centre - 10 * diagonal) == 0
    rho = s.mount.radius_mm
    for sign in (1.0, -1.0):
        for r in (rho + 1.0, rho + 2.5, rho + 4.0):  # the tick beyond the rim
            assert 40 < pixel(centre + sign * r * diagonal) < 215, (sign, r)
        side = centre + sign * (rho + 2.5) * diagonal + 1.5 * np.array([1.0, 1.0]) / math.sqrt(2)
        assert pixel(side) == 0
        # The base's outline at the rim on the black square, away from the notch.
        turn = math.radians(20.0)
        rim = np.array(
            [
                diagonal[0] * math.cos(turn) - diagonal[1] * math.sin(turn),
                diagonal[0] * math.sin(turn) + diagonal[1] * math.cos(turn),
            ]
        )
        assert 40 < pixel(centre + sign * rho * rim) < 215
    assert detect_board(page) == corner_count()
    ends = foot.base_ticks[:, 1] - centre
    np.testing.assert_allclose(np.linalg.norm(ends, axis=1), rho + 5.0, atol=1e-9)


def test_flange_keeps_clear_of_a_low_shell():
    """Under a stem leaning 60° (the steepest allowed) and 15 mm long, the shell's ball comes
    down beside the foot to the page: the flange gives way to it, 1 mm clear, and stays one
    plate whose drawn outline is its bottom's outer contour, bitten where the ball meets the
    page (radius √((R + 1)² − z0²) about the centre)."""
    import manifold3d

    from probeopt.fabricate._marker import dark_diagonal
    from probeopt.fabricate._mount import build_mount
    from probeopt.fabricate._solids import _cylinder

    p = ProbeParameters(kernel_radius_mm=8.0, patch_radius_mm=1.0, stem_length_mm=15.0)
    v = np.array([math.sqrt(3) / 2 / math.sqrt(2), -math.sqrt(3) / 2 / math.sqrt(2), -0.5])
    foot = (p.shell_radius_mm + p.stem_length_mm) * v
    m = build_mount(foot, v, p, dark_diagonal())
    # The bite is a 96-gon ball: its faces sag up to 0.02 mm inside R + 1. The pins stand in
    # the foot's grooves (within r_s + 2 mm of its axis), clear of the shell by c, not 1 mm.
    ball = manifold3d.Manifold.sphere(p.shell_radius_mm + 0.95, 96)
    near = _cylinder(foot - 60 * v, foot + 60 * v, p.stem_radius_mm + 2.0, 24)
    assert ((m.base - near) ^ ball).volume() <= TOL_MOUNT["overlap_mm3"]
    assert m.base.status().name == "NoError" and len(m.base.decompose()) == 1
    whole = build_mount(foot, v, dataclasses.replace(p, shell_radius_mm=9.0), dark_diagonal())
    assert whole.base.volume() - m.base.volume() > 10.0  # mm³: it gave way
    r = np.linalg.norm(m.outline - foot[:2], axis=1)
    assert r.max() <= m.radius_mm + 1e-6
    bite = math.sqrt((p.shell_radius_mm + 1.0) ** 2 - foot[2] ** 2)
    assert bite > np.linalg.norm(foot[:2]) - m.radius_mm + 5.0  # the ball reaches 5 mm in
    assert np.linalg.norm(m.outline, axis=1).min() >= bite - 0.05  # the 96-gon's sag
