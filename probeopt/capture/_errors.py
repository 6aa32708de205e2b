"""The errors a capture raises for input it cannot use."""


class CaptureError(ValueError):
    """Input that gives no coefficients: no registration board in any frame, a design folder
    that is not an export, a probe in the frames that is not the design's, unreadable files.
    The message names the file or value and what was expected."""


class PlacementError(CaptureError):
    """The probe stands further off its printed footprint than capture corrects
    (`CaptureSettings.max_offset_mm`, `max_yaw_deg`). The message names the estimated offset
    (board frame, mm) and yaw (degrees); the `placement` attribute holds the
    `PlacementEstimate`."""

    def __init__(self, message: str, placement=None):
        super().__init__(message)
        self.placement = placement
