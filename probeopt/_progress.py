"""Progress bars for long library work: rich bars that the caller switches on or supplies."""

import contextlib
from collections.abc import Callable, Iterator
from typing import Any


def terminal_progress(*, transient: bool = True):
    """A `rich.progress.Progress` with `progress_columns` on stderr when stderr is a terminal,
    else None: stdout carries only results (a table, `--json`), and a log file or a pipe gets
    no bar, not even its closing newline."""
    from rich.console import Console
    from rich.progress import Progress

    console = Console(stderr=True)
    if not console.is_terminal:
        return None
    return Progress(
        *progress_columns(),
        console=console,
        transient=transient,
        redirect_stdout=False,
        redirect_stderr=False,
    )


@contextlib.contextmanager
def progress_bar(progress, total: int, description: str) -> Iterator[Callable[[int], None]]:
    """A `rich.progress` bar (``progress=True``, or a caller's `rich.progress.Progress`), or
    nothing (None/False). Yields ``advance(n)``."""
    if progress is None or progress is False:
        yield lambda n: None
        return
    from rich.progress import Progress

    if progress is True:
        bar = terminal_progress()
        if bar is None:
            yield lambda n: None
            return
        with bar:
            task = bar.add_task(description, total=total)
            yield lambda n: bar.advance(task, n)
    elif isinstance(progress, Progress):
        task = progress.add_task(description, total=total)
        yield lambda n: progress.advance(task, n)
    else:
        raise ValueError(f"`progress` must be None, a bool or a rich Progress, got {progress!r}")


def progress_columns() -> tuple:
    """The columns of every probeopt display: a spinner, the description, a bar, a detail
    field (e.g. the loss), the elapsed time and, once steps have been timed, an ETA."""
    from rich.progress import BarColumn, ProgressColumn, SpinnerColumn, TextColumn
    from rich.text import Text

    class Detail(ProgressColumn):
        def render(self, task) -> Text:
            detail = task.fields.get("detail", "")
            count = "" if task.total is None else f"{task.completed:.0f}/{task.total:.0f} "
            return Text(f"{count}{detail}".strip())

    class Times(ProgressColumn):
        # Elapsed time always; the ETA from measured steps (rich estimates the speed from the
        # recent updates, so compilation before the first step does not count), or for a stage
        # without steps from its estimated duration ("expected_s", marked "~" as a guess).
        def render(self, task) -> Text:
            elapsed = _clock(task.finished_time if task.finished else task.elapsed)
            expected = task.fields.get("expected_s")
            if task.total is None and expected is not None and not task.finished:
                left = expected - (task.elapsed or 0.0)
                return Text(f"{elapsed}, ETA ~{_clock(left)}" if left > 0 else elapsed)
            remaining = task.time_remaining
            if task.total is None or task.finished or remaining is None:
                return Text(elapsed)
            return Text(f"{elapsed}, ETA {_clock(remaining)}")

    return (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), Detail(), Times())


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "0:00"
    s = int(seconds)
    return (
        f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )


class StepDisplay:
    """Draws progress events on a `rich.progress.Progress`: a spinner with the elapsed time for
    each stage (``{"stage": text}``, with ``"expected_s"`` an estimated ETA) until the next
    event, and a bar for each start of the
    optimizer (``{"start", "name", "step", "steps", "loss", "penalty"}``, `probeopt.optimize`'s
    events) with its loss, elapsed time and an ETA from the measured step times."""

    def __init__(self, progress):
        self._progress = progress
        self._stage = None
        self._starts: dict[int, Any] = {}

    def __call__(self, event: dict) -> None:
        if "stage" in event:
            self._end_stage()
            for task in self._starts.values():  # the steps are over: the next stage replaces them
                self._progress.remove_task(task)
            self._starts.clear()
            expected = event.get("expected_s")
            self._stage = self._progress.add_task(event["stage"], total=None, expected_s=expected)
            return
        self._end_stage()
        task = self._starts.get(event["start"])
        if task is None:
            name = f"start {event['start']} ({event['name']})"
            task = self._progress.add_task(name, total=event["steps"])
            self._starts[event["start"]] = task
        loss = event["loss"] + event["penalty"]
        self._progress.update(task, completed=event["step"], detail=f"loss {loss:.4g}")

    def close(self) -> None:
        self._end_stage()

    def _end_stage(self) -> None:
        if self._stage is not None:
            self._progress.remove_task(self._stage)
            self._stage = None
