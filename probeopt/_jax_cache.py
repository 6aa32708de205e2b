"""Where the command line keeps JAX's persistent compilation cache.

The design programs take most of a short run to compile (tens of seconds on two cores, the
same for every run at the same sizes); with the cache a second ``probeopt optimize`` loads them
instead. The library never turns the cache on itself: the command line does
(`probeopt._cli._common._configure_jax`), and a script may call
``jax.config.update("jax_compilation_cache_dir", str(compilation_cache_dir()))``.
"""

import os
import pathlib
from typing import NamedTuple

#: Environment variable naming the cache folder; "0", "off", "none" or "" turn the cache off.
CACHE_ENV = "PROBEOPT_JAX_CACHE"
#: Programs that compile faster than this (s) are not cached: the design programs take seconds,
#: the many small ones milliseconds (caching those would cost more disk reads than it saves).
MIN_COMPILE_SECONDS = 0.2
_OFF = ("", "0", "off", "none", "false", "no")


def compilation_cache_dir() -> pathlib.Path | None:
    """The cache folder: ``$PROBEOPT_JAX_CACHE`` when set (None when it says off), else
    ``$XDG_CACHE_HOME/probeopt/jax``, else ``~/.cache/probeopt/jax``."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in _OFF else pathlib.Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "probeopt" / "jax"


class CompileSplit(NamedTuple):
    """JAX's compilation work (totals, or the difference of two `CompileTally.snapshot`s):
    programs XLA compiled, their XLA seconds, the seconds of tracing and lowering to MLIR (which
    the persistent cache does not save) and the persistent-cache hits."""

    programs: int
    xla_s: float
    trace_s: float
    hits: int

    @property
    def compile_s(self) -> float:
        """Trace + lower + XLA: all of a compilation."""
        return self.xla_s + self.trace_s


class CompileTally:
    """Counts JAX's compilations from its creation on, through `jax.monitoring` (the split that
    `experiments/benchmarks/bench_design.py` and `pytest --compile-report` print)."""

    _XLA = "/jax/core/compile/backend_compile_duration"
    _TRACE = (
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
    )
    _HIT = "/jax/compilation_cache/cache_hits"

    def __init__(self):
        import jax.monitoring

        self._totals = CompileSplit(0, 0.0, 0.0, 0)
        jax.monitoring.register_event_duration_secs_listener(self._on_duration)
        jax.monitoring.register_event_listener(self._on_event)

    def _on_duration(self, event: str, duration: float, **kwargs) -> None:
        t = self._totals
        if event == self._XLA:
            self._totals = t._replace(programs=t.programs + 1, xla_s=t.xla_s + duration)
        elif event in self._TRACE:
            self._totals = t._replace(trace_s=t.trace_s + duration)

    def _on_event(self, event: str, **kwargs) -> None:
        if event == self._HIT:
            self._totals = self._totals._replace(hits=self._totals.hits + 1)

    def snapshot(self) -> CompileSplit:
        """The totals so far."""
        return self._totals

    def since(self, before: CompileSplit) -> CompileSplit:
        """The work since `before` (a `snapshot`)."""
        return CompileSplit(*(now - then for now, then in zip(self._totals, before, strict=True)))
