"""Where the command line keeps JAX's persistent compilation cache.

The design programs take most of a short run to compile (tens of seconds on two cores, the
same for every run at the same sizes); with the cache a second ``probeopt optimize`` loads them
instead. The library never turns the cache on itself: the command line does
(`probeopt._cli._common._configure_jax`), and a script may call
``jax.config.update("jax_compilation_cache_dir", str(compilation_cache_dir()))``.
"""

import os
import pathlib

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
