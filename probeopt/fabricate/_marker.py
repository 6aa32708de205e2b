"""The printed registration board: a ChArUco board (OpenCV `aruco`) with the probe's footprint.

Board frame (OpenCV's): origin at the board's top-left outer corner, x to the right, y down the
page, z into the page (x × y). The probe stands at the page centre with its North (+y) towards
the top of the page and Up (+z) out of the page, so probe → board is

    x_board = diag(1, −1, −1) · x_probe + t,   t = c − diag(1, −1, −1) · f,

with c the board centre and f the foot point (the centre of the stem's flat bottom) in the
probe frame; both in mm.

The page shows where the probe goes (`Footprint`): the outline of the foot (the tilted stem
cut by the board plane, an ellipse of semi-axes r/|v_z| along the stem's lean and r across,
for a stem of radius r along the unit v) with four ticks on its axes, a cross at the point
under the probe centre joined to the foot by a line along the lean, and the shell's outline
seen from above with four ticks outside it; and the outline of the printed base the foot
seats in (`probeopt.fabricate._mount`) with a tick through each of its two notches, on the
diagonal through the two black squares beside the foot (`dark_diagonal`). The foot on its
outline fixes the offset; the shell's outline, centred |f_xy| (14 mm for the presets) beside
the foot, fixes the yaw: 3° moves it by |f_xy| · 3π/180 = 0.7 mm. The base does better: its
notches, 25 mm from the foot, turn a tick set by eye to 0.25 mm into 0.6° of yaw, and its keys
hold the probe to it. The marks are left out on the ArUco markers (a line across a marker
unmakes it). Capture corrects what remains (`probeopt.capture.Placement`).
"""

import dataclasses
import math

import numpy as np

# A4 portrait, and the board: 6 × 8 squares of 30 mm, markers 21 mm, dictionary 5×5_100.
PAGE_MM = (210.0, 297.0)
SQUARES = (6, 8)
SQUARE_MM = 30.0
MARKER_MM = 21.0
DICTIONARY = "DICT_5X5_100"
PX_PER_MM = 10
# The printed scale bar under the board: its length and the height of its left end on the page
# (mm from the top), and the note that tells the user how to print and check the page.
SCALE_BAR_MM = 100.0
SCALE_BAR_Y_MM = 276.0
PRINT_NOTE = "Print at 100 % (actual size, no 'fit to page'); check the bar with a ruler"


@dataclasses.dataclass(frozen=True)
class MarkerBoard:
    """The board's geometry (mm) and the probe-to-board pose (4×4, mm)."""

    squares: tuple
    square_mm: float
    marker_mm: float
    dictionary: str
    page_mm: tuple
    board_origin_on_page_mm: tuple
    probe_to_board: np.ndarray

    def as_dict(self) -> dict:
        return {
            "type": "charuco",
            "dictionary": self.dictionary,
            "squares": list(self.squares),
            "square_mm": self.square_mm,
            "marker_mm": self.marker_mm,
            "page_mm": list(self.page_mm),
            "board_origin_on_page_mm": list(self.board_origin_on_page_mm),
            "frame": (
                "OpenCV board frame: origin at the board's top-left corner, x right, y down "
                "the page, z into the page"
            ),
            "probe_to_board": self.probe_to_board.tolist(),
            "scale_bar_mm": dict(
                zip(("left", "right", "top"), scale_bar_mm(self.page_mm[0]), strict=True),
                length=SCALE_BAR_MM,
            ),
        }


def _board():
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    return cv2.aruco.CharucoBoard(SQUARES, SQUARE_MM, MARKER_MM, dictionary)


def dark_diagonal() -> np.ndarray:
    """(2,) the unit direction, probe frame (x East, y North), from the board centre (where the
    foot stands, a corner of four squares) along the diagonal through its two black squares:
    the base's notches lie on it (`probeopt.fabricate._mount`), so their ticks are drawn on
    black, never on a marker. Probe → board flips y (module docstring)."""
    i, j = SQUARES[0] // 2, SQUARES[1] // 2
    # The square up and to the right of the centre on the page is (i, j − 1); OpenCV's
    # ChArUco squares (i, j) with i + j even are black.
    board = np.array([1.0, -1.0]) if (i + j - 1) % 2 == 0 else np.array([1.0, 1.0])
    return np.array([board[0], -board[1]]) / math.sqrt(2.0)


def marker_board(foot: np.ndarray) -> MarkerBoard:
    """The board and the pose of a probe whose foot point is ``foot`` (3,) mm, probe frame."""
    flip = np.diag([1.0, -1.0, -1.0])
    centre = np.array([SQUARES[0] * SQUARE_MM / 2, SQUARES[1] * SQUARE_MM / 2, 0.0])
    pose = np.eye(4)
    pose[:3, :3] = flip
    pose[:3, 3] = centre - flip @ np.asarray(foot, dtype=np.float64)
    origin = ((PAGE_MM[0] - SQUARES[0] * SQUARE_MM) / 2, (PAGE_MM[1] - SQUARES[1] * SQUARE_MM) / 2)
    return MarkerBoard(SQUARES, SQUARE_MM, MARKER_MM, DICTIONARY, PAGE_MM, origin, pose)


#: The ticks through the base's notches: from this far inside the notch's bottom to this far
#: outside the rim (mm), so that a tick shows in its notch and beyond it.
BASE_TICK_MM = (1.0, 5.0)


@dataclasses.dataclass(frozen=True)
class Footprint:
    """Where the probe stands, board frame (mm): `outline` (n, 2) the foot's printed outline,
    `centre` (2,) the foot point, `under_centre` (2,) the point under the probe centre,
    `shell_radius_mm` R, the radius of the shell's outline seen from above; with a base
    (`probeopt.fabricate._mount`), `base_outline` (m, 2) its outline and `base_ticks`
    (2, 2, 2) the two ticks through its notches (narrow notch first), each from its inner end
    to its outer end."""

    outline: np.ndarray
    centre: np.ndarray
    under_centre: np.ndarray
    shell_radius_mm: float
    base_outline: np.ndarray | None = None
    base_ticks: np.ndarray | None = None

    def as_dict(self) -> dict:
        out = {
            "foot_centre_mm": [float(v) for v in self.centre],
            "under_probe_centre_mm": [float(v) for v in self.under_centre],
            "shell_radius_mm": self.shell_radius_mm,
            "drawn": (
                "grey 0.3 mm lines, left out on the ArUco markers: the foot's outline (the "
                "stem's cut by the board plane) with 4 ticks on its axes; the shell's outline "
                "seen from above (radius shell_radius_mm about under_probe_centre_mm) with 4 "
                "ticks outside it, along the stem's lean and across; a cross under the centre"
                + (
                    ""
                    if self.base_ticks is None
                    else "; the base's outline with its two notches, and a tick through each "
                    "notch (base_ticks_mm: inner and outer ends, the narrow notch first)"
                )
            ),
        }
        if self.base_ticks is not None:
            out["base_ticks_mm"] = self.base_ticks.tolist()
        return out


def footprint(
    board: MarkerBoard,
    foot: np.ndarray,
    stem_direction: np.ndarray,
    stem_radius_mm: float,
    shell_radius_mm: float,
    *,
    mount=None,
) -> Footprint:
    """The `Footprint` of a stem of radius ``stem_radius_mm`` along the unit
    ``stem_direction`` (3,) ending at ``foot`` (3,), probe frame, mm (module docstring),
    under a shell of radius ``shell_radius_mm``, with the base of ``mount`` (a `Mount`) when
    given."""
    v = np.asarray(stem_direction, dtype=np.float64)
    f = np.asarray(foot, dtype=np.float64)
    lean = v[:2] / np.linalg.norm(v[:2]) if np.linalg.norm(v[:2]) > 1e-9 else np.array([0, 1.0])
    across = np.array([-lean[1], lean[0]])
    t = 2.0 * np.pi * np.arange(96) / 96
    ring = (
        f[:2]
        + np.cos(t)[:, None] * (stem_radius_mm / abs(v[2])) * lean
        + np.sin(t)[:, None] * stem_radius_mm * across
    )

    def to_board(xy):
        xyz = np.column_stack([xy, np.full(len(xy), f[2])])
        return xyz @ board.probe_to_board[:3, :3].T + board.probe_to_board[:3, 3]

    outline = to_board(ring)[:, :2]
    centre, under = to_board(np.array([f[:2], [0.0, 0.0]]))[:, :2]
    if mount is None:
        return Footprint(outline, centre, under, float(shell_radius_mm))
    from ._mount import NOTCH_DEPTH_MM

    inner = mount.radius_mm - NOTCH_DEPTH_MM - BASE_TICK_MM[0]
    outer = mount.radius_mm + BASE_TICK_MM[1]
    ends = [
        to_board(np.stack([f[:2] + inner * d, f[:2] + outer * d]))[:, :2]
        for d in mount.notch_directions
    ]
    base = to_board(np.asarray(mount.outline, np.float64))[:, :2]
    return Footprint(outline, centre, under, float(shell_radius_mm), base, np.stack(ends))


def marker_image(board: MarkerBoard, foot: Footprint) -> np.ndarray:
    """The page as a (H, W) uint8 image at 10 px/mm: the board centred, the probe's
    `Footprint` in grey (module docstring) and an arrow towards North (the top of the page)."""
    import cv2

    px = PX_PER_MM
    size = (int(board.page_mm[0] * px), int(board.page_mm[1] * px))
    page = np.full((size[1], size[0]), 255, np.uint8)
    bw, bh = int(SQUARES[0] * SQUARE_MM * px), int(SQUARES[1] * SQUARE_MM * px)
    image = _board().generateImage((bw, bh), marginSize=0, borderBits=1)
    x0, y0 = (
        round(board.board_origin_on_page_mm[0] * px),
        round(board.board_origin_on_page_mm[1] * px),
    )
    page[y0 : y0 + bh, x0 : x0 + bw] = image
    cx = x0 + bw // 2
    _draw_footprint(page, foot, np.asarray(board.board_origin_on_page_mm, dtype=np.float64))
    top = y0 - 4 * px
    cv2.arrowedLine(page, (cx, top), (cx, top - 10 * px), 0, 4, tipLength=0.3)
    cv2.putText(page, "N", (cx + 2 * px, top - 4 * px), cv2.FONT_HERSHEY_SIMPLEX, 2.0, 0, 4)
    _scale_bar(page, board.page_mm[0])
    return page


def _draw_footprint(page: np.ndarray, foot: Footprint, origin: np.ndarray) -> None:
    """Draw the outline, its four ticks (2.5 mm, from 1 mm outside it), the lean line and
    the centre cross (4 mm arms), the base's outline and the ticks through its notches, grey
    0.3 mm lines, sub-pixel (cv2 shift 4), everywhere but on the ArUco markers: a line across
    a marker's bits would unmake it."""
    import cv2

    shift = 4
    drawn = page.copy()

    def px(points):
        return np.round((np.asarray(points) + origin) * PX_PER_MM * (1 << shift)).astype(np.int32)

    def line(a, b):
        cv2.line(drawn, tuple(px(a)), tuple(px(b)), 128, 3, cv2.LINE_AA, shift)

    cv2.polylines(drawn, [px(foot.outline).reshape(-1, 1, 2)], True, 128, 3, cv2.LINE_AA, shift)
    c, under = foot.centre, foot.under_centre
    lean = under - c
    lean = lean / np.linalg.norm(lean) if np.linalg.norm(lean) > 1e-9 else np.array([0.0, -1.0])
    across = np.array([-lean[1], lean[0]])
    for axis in (lean, -lean, across, -across):
        reach = float(np.max(foot.outline @ axis - c @ axis))
        line(c + (reach + 1.0) * axis, c + (reach + 3.5) * axis)
    reach = float(np.max(foot.outline @ lean - c @ lean))
    if np.linalg.norm(under - c) > reach + 4.0:
        line(c + (reach + 4.0) * lean, under)
    for axis in (lean, across):
        line(under - 4.0 * axis, under + 4.0 * axis)
    r = foot.shell_radius_mm
    t = 2.0 * np.pi * np.arange(180) / 180
    shell = under + r * np.stack([np.cos(t), np.sin(t)], axis=1)
    cv2.polylines(drawn, [px(shell).reshape(-1, 1, 2)], True, 128, 3, cv2.LINE_AA, shift)
    for axis in (lean, -lean, across, -across):
        line(under + (r + 1.0) * axis, under + (r + 6.0) * axis)
    if foot.base_outline is not None:
        outline = px(foot.base_outline).reshape(-1, 1, 2)
        cv2.polylines(drawn, [outline], True, 128, 3, cv2.LINE_AA, shift)
        for a, b in foot.base_ticks:
            line(a, b)
    keep = np.zeros(page.shape, bool)
    # OpenCV's ChArUco puts a marker in every square (i, j) with i + j odd (the top-left
    # square is black), centred, MARKER_MM wide; 0.5 mm more keeps its black border whole.
    half = MARKER_MM / 2 + 0.5
    for j in range(SQUARES[1]):
        for i in range(SQUARES[0]):
            if (i + j) % 2 == 1:
                centre = origin + SQUARE_MM * np.array([i + 0.5, j + 0.5])
                (x0, y0), (x1, y1) = (
                    np.round((centre - half) * PX_PER_MM).astype(int),
                    np.round((centre + half) * PX_PER_MM).astype(int),
                )
                keep[y0:y1, x0:x1] = True
    page[~keep] = drawn[~keep]


def scale_bar_mm(page_width_mm: float) -> tuple[float, float, float]:
    """The scale bar's (left, right, top) edges in page mm (x right, y down): `SCALE_BAR_MM`
    long, centred under the board."""
    left = (page_width_mm - SCALE_BAR_MM) / 2
    return left, left + SCALE_BAR_MM, SCALE_BAR_Y_MM


def _scale_bar(page: np.ndarray, page_width_mm: float) -> None:
    """Draw the scale bar (a 2 mm strip of alternating 10 mm black and white blocks in a black
    frame, whose outer ends are exactly `SCALE_BAR_MM` apart), its tick labels in mm and the
    printing note, in the margin below the board. Pixel edges fall on whole 0.1 mm, so the bar
    is exact at 10 px/mm."""
    import cv2

    px = PX_PER_MM
    left, right, top = (round(v * px) for v in scale_bar_mm(page_width_mm))
    bottom = top + 2 * px
    line = 3  # the frame, 0.3 mm
    page[top:bottom, left:right] = 0
    page[top + line : bottom - line, left + line : right - line] = 255
    for block in range(0, int(SCALE_BAR_MM), 20):  # fill every other 10 mm block
        page[top:bottom, left + block * px : left + (block + 10) * px] = 0
    font = cv2.FONT_HERSHEY_SIMPLEX
    for mm in range(0, int(SCALE_BAR_MM) + 1, 10):
        x = left + mm * px - (line if mm == SCALE_BAR_MM else 0)
        page[bottom : bottom + 2 * px, x : x + line] = 0
        if mm % 50 == 0:
            (w, _), _ = cv2.getTextSize(str(mm), font, 0.9, 2)  # the number centred on its tick
            start = x - w // 2 if mm else x
            text = f"{mm} mm" if mm == SCALE_BAR_MM else str(mm)
            cv2.putText(page, text, (start, bottom + 6 * px), font, 0.9, 0, 2, cv2.LINE_AA)
    (w, _), _ = cv2.getTextSize(PRINT_NOTE, font, 0.9, 2)
    cv2.putText(
        page, PRINT_NOTE, ((page.shape[1] - w) // 2, top - 2 * px), font, 0.9, 0, 2, cv2.LINE_AA
    )


def detect_board(image: np.ndarray) -> int:
    """The number of ChArUco corners OpenCV finds in ``image`` (the board's self-test)."""
    import cv2

    _corners, ids, _, _ = cv2.aruco.CharucoDetector(_board()).detectBoard(image)
    return 0 if ids is None else len(ids)


def corner_count() -> int:
    return (SQUARES[0] - 1) * (SQUARES[1] - 1)
