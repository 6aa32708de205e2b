"""Progress bars for long library work: rich bars that the caller switches on or supplies."""

import contextlib
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def progress_bar(progress, total: int, description: str) -> Iterator[Callable[[int], None]]:
    """A `rich.progress` bar (``progress=True``, or a caller's `rich.progress.Progress`), or
    nothing (None/False). Yields ``advance(n)``."""
    if progress is None or progress is False:
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import Progress

    if progress is True:
        # On stderr, so that stdout carries only results (`--json`), and only on a terminal
        # (a log file or a pipe gets no bar, not even its closing newline).
        console = Console(stderr=True)
        if not console.is_terminal:
            yield lambda n: None
            return
        with Progress(transient=True, console=console) as bar:
            task = bar.add_task(description, total=total)
            yield lambda n: bar.advance(task, n)
    elif isinstance(progress, Progress):
        task = progress.add_task(description, total=total)
        yield lambda n: progress.advance(task, n)
    else:
        raise ValueError(f"`progress` must be None, a bool or a rich Progress, got {progress!r}")
