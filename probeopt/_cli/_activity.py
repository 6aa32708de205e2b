"""What a command shows on stderr while it works.

Each stage is one line "probeopt: ..." (none under --quiet or --json); on a terminal the stage
also keeps a spinner with its elapsed time until the next one, and the optimizer's starts get
bars with an ETA from their measured step times. A pipe or a log file gets the lines only.
"""

import argparse
import sys


class Activity:
    """The command's display; use as a context manager around the command's work."""

    def __init__(self, args: argparse.Namespace):
        self.quiet = bool(getattr(args, "quiet", False) or getattr(args, "json", False))
        #: Estimated seconds of the optimizer's stages, by their first word ("sampling", ...):
        #: their spinners show an ETA (`probeopt._cli._estimate.stage_seconds`).
        self.estimates: dict[str, float] = {}
        self._progress = None
        self._display = None
        if not self.quiet:
            from probeopt._progress import StepDisplay, terminal_progress

            self._progress = terminal_progress()
            if self._progress is not None:
                self._display = StepDisplay(self._progress)

    def __enter__(self) -> "Activity":
        if self._progress is not None:
            self._progress.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._display.close()
            self._progress.stop()

    def note(self, message: str) -> None:
        """One line, e.g. what the command understood."""
        if self.quiet:
            return
        if self._progress is None:
            sys.stderr.write(f"probeopt: {message}\n")
        else:
            self._progress.console.print(
                f"probeopt: {message}", markup=False, highlight=False, soft_wrap=True
            )

    def say(self, message: str, *, expected_s: float | None = None) -> None:
        """A stage begins: its line, and on a terminal a spinner until the next stage (with
        an ETA from `expected_s`, the stage's estimated duration, when given)."""
        self.note(message)
        if self._display is not None:
            self._display({"stage": message, "expected_s": expected_s})

    @property
    def steps(self):
        """`progress` for `probeopt.optimize.design`: its stages become lines (and spinners),
        its steps bars on a terminal; False under --quiet."""
        return False if self.quiet else self._event

    def _event(self, event: dict) -> None:
        if "stage" in event:
            self.say(event["stage"], expected_s=self.estimates.get(event["stage"].split()[0]))
        elif self._display is not None:
            self._display(event)

    def counter(self, description: str, total: int | None):
        """A context manager yielding ``advance(n)``: a bar with an ETA for `total` items
        (a spinner when None) on a terminal, nothing otherwise."""
        from probeopt._progress import progress_bar

        return progress_bar(self._progress, total, description)

    @property
    def bars(self):
        """`progress` for library functions that take a `rich.progress.Progress` (or None)."""
        return self._progress
