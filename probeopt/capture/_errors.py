"""The error a capture raises for input it cannot use."""


class CaptureError(ValueError):
    """Input that gives no coefficients: no registration board in any frame, a design folder
    that is not an export, a probe in the frames that is not the design's, unreadable files.
    The message names the file or value and what was expected."""
