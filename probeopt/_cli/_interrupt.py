"""Ctrl-C for the command line: one line, exit code 130, no half-written output, no crash.

Python turns SIGINT into `KeyboardInterrupt` only when the main thread runs Python code, so a
long XLA computation would hold it back, and an interpreter that shuts down while XLA's threads
still call back into Python (the optimizer's progress) can crash. So the signal also wakes a
watcher thread (through `signal.set_wakeup_fd`): it gives the main thread a moment to unwind
(removing its staging files), and otherwise removes them itself and ends the process at once.
A `KeyboardInterrupt` that lands where Python cannot raise it (a garbage-collection callback,
a `__del__`) would be printed as "Exception ignored in ..." and lost; the watcher's
`sys.unraisablehook` ends the process with the one line instead.
"""

import os
import signal
import sys
import threading

EXIT_INTERRUPTED = 130
#: Seconds the main thread has to unwind after Ctrl-C before the process is ended for it.
GRACE_S = 2.0

_said = threading.Lock()


def interrupted() -> None:
    """Say "probeopt: interrupted" (once) and end the process with code 130, skipping the
    interpreter's shutdown (XLA threads may still be running)."""
    from probeopt._atomic import remove_staging

    remove_staging()
    if _said.acquire(blocking=False):
        sys.stderr.write("probeopt: interrupted\n")
        sys.stderr.flush()
    sys.stdout.flush()
    os._exit(EXIT_INTERRUPTED)


def watch_interrupts(done: threading.Event) -> None:
    """Start the watcher (main thread only): on SIGINT, wait `GRACE_S` for `done`, else end the
    process with `interrupted()`."""
    if threading.current_thread() is not threading.main_thread():
        return
    read, write = os.pipe()
    os.set_blocking(write, False)
    try:
        signal.set_wakeup_fd(write, warn_on_full_buffer=False)
    except ValueError:
        os.close(read)
        os.close(write)
        return

    def watch() -> None:
        while signal.SIGINT not in os.read(read, 64):
            pass
        if not done.wait(GRACE_S):
            interrupted()

    threading.Thread(target=watch, name="probeopt-interrupt", daemon=True).start()
    sys.unraisablehook = _unraisable


def _unraisable(unraisable: "sys.UnraisableHookArgs") -> None:
    """Ctrl-C caught where it cannot propagate (XLA's gc callback, a finalizer) still ends the
    run cleanly; anything else goes to Python's own hook."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        interrupted()
    sys.__unraisablehook__(unraisable)
