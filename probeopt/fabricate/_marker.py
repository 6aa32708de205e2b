"""The printed registration board: a ChArUco board (OpenCV `aruco`) with the probe's footprint.

Board frame (OpenCV's): origin at the board's top-left outer corner, x to the right, y down the
page, z into the page (x × y). The probe stands at the page centre with its North (+y) towards
the top of the page and Up (+z) out of the page, so probe → board is

    x_board = diag(1, −1, −1) · x_probe + t,   t = c − diag(1, −1, −1) · f,

with c the board centre and f the foot point (the centre of the stem's flat bottom) in the
probe frame; both in mm.
"""

import dataclasses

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


def marker_board(foot: np.ndarray) -> MarkerBoard:
    """The board and the pose of a probe whose foot point is ``foot`` (3,) mm, probe frame."""
    flip = np.diag([1.0, -1.0, -1.0])
    centre = np.array([SQUARES[0] * SQUARE_MM / 2, SQUARES[1] * SQUARE_MM / 2, 0.0])
    pose = np.eye(4)
    pose[:3, :3] = flip
    pose[:3, 3] = centre - flip @ np.asarray(foot, dtype=np.float64)
    origin = ((PAGE_MM[0] - SQUARES[0] * SQUARE_MM) / 2, (PAGE_MM[1] - SQUARES[1] * SQUARE_MM) / 2)
    return MarkerBoard(SQUARES, SQUARE_MM, MARKER_MM, DICTIONARY, PAGE_MM, origin, pose)


def marker_image(board: MarkerBoard, foot_radius_mm: float) -> np.ndarray:
    """The page as a (H, W) uint8 image at 10 px/mm: the board centred, a thin grey circle of
    the foot's size at the board centre and an arrow towards North (the top of the page)."""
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
    cx, cy = x0 + bw // 2, y0 + bh // 2
    cv2.circle(page, (cx, cy), int(foot_radius_mm * px), 128, 3, lineType=cv2.LINE_AA)
    top = y0 - 4 * px
    cv2.arrowedLine(page, (cx, top), (cx, top - 10 * px), 0, 4, tipLength=0.3)
    cv2.putText(page, "N", (cx + 2 * px, top - 4 * px), cv2.FONT_HERSHEY_SIMPLEX, 2.0, 0, 4)
    _scale_bar(page, board.page_mm[0])
    return page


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
