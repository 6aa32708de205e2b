"""Reporting a design run's progress: a rich progress bar, a user callable, or nothing."""

from collections.abc import Callable
from typing import Any


class Reporter:
    """Collects each start's loss history and forwards progress events to the display.

    `progress` is True (a rich display on stderr, created here only, and only on a terminal),
    False (nothing is displayed) or a callable that receives a dict {"start", "name", "step",
    "steps", "loss", "penalty"} after every step, and a dict {"stage": text} as each stage
    without steps begins (sampling the environments, compiling the optimizer, validation).
    """

    def __init__(self, progress: bool | Callable[[dict[str, Any]], None], steps: int):
        if not (isinstance(progress, bool) or callable(progress)):
            raise ValueError(f"`progress` must be True, False or a callable, got {progress!r}")
        self._user = progress if callable(progress) and progress is not True else None
        self._steps = steps
        self._bar = None
        if progress is True:
            from .._progress import StepDisplay, terminal_progress

            self._bar = terminal_progress(transient=False)
            if self._bar is not None:
                self._bar.start()
                self._user = StepDisplay(self._bar)

    def stage(self, text: str) -> None:
        """Announce a stage without steps (shown until the next event)."""
        if self._user is not None:
            self._user({"stage": text})

    def start(self, index: int, name: str, history: list[float]) -> Callable[[float, float], None]:
        """A recorder for start `index` that appends each step's loss to `history`."""

        def record(loss: float, penalty: float) -> None:
            history.append(loss)
            if self._user is not None:
                self._user(
                    {
                        "start": index,
                        "name": name,
                        "step": len(history),
                        "steps": self._steps,
                        "loss": loss,
                        "penalty": penalty,
                    }
                )

        return record

    def close(self) -> None:
        if self._bar is not None:
            self._user.close()
            self._bar.stop()
            self._bar = None
