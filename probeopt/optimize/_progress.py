"""Reporting a design run's progress: a rich progress bar, a user callable, or nothing."""

from collections.abc import Callable
from typing import Any


class Reporter:
    """Collects each start's loss history and forwards steps to the display.

    `progress` is True (a rich progress bar on stderr, created here only), False (nothing is
    displayed) or a callable that receives a dict {"start", "name", "step", "steps", "loss",
    "penalty"} after every step.
    """

    def __init__(self, progress: bool | Callable[[dict[str, Any]], None], steps: int):
        if not (isinstance(progress, bool) or callable(progress)):
            raise ValueError(f"`progress` must be True, False or a callable, got {progress!r}")
        self._user = progress if callable(progress) and progress is not True else None
        self._steps = steps
        self._bar = None
        if progress is True:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self._bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("loss {task.fields[loss]:.4g}"),
                TimeElapsedColumn(),
                console=Console(stderr=True),
            )
            self._bar.start()

    def start(self, index: int, name: str, history: list[float]) -> Callable[[float, float], None]:
        """A recorder for start `index` that appends each step's loss to `history`."""
        task = None
        if self._bar is not None:
            task = self._bar.add_task(f"start {index} ({name})", total=self._steps, loss=0.0)

        def record(loss: float, penalty: float) -> None:
            history.append(loss)
            if self._bar is not None:
                self._bar.update(task, advance=1, loss=loss + penalty)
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
            self._bar.stop()
