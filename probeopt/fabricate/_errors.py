"""The error raised for a probe that cannot be built."""

from typing import Any


class FabricationError(ValueError):
    """A design or a set of `ProbeParameters` that cannot be built into a printable probe.

    The message is one line: what fails, by how much, and the nearest parameters that would work.
    `nearest` holds those parameters (a `ProbeParameters`) when they are known, else None.
    """

    def __init__(self, message: str, *, nearest: Any = None):
        super().__init__(message)
        self.nearest = nearest
