"""Test set-up: float64, strict promotion, warnings as errors (see pyproject)."""

import os
import pathlib

import jax
import jaxtyping
import pytest

jax.config.update("jax_enable_x64", True)
# Compilation dominates the suite's time; a persistent cache lets xdist workers and later runs
# share compiled programs (it never changes results).
jax.config.update(
    "jax_compilation_cache_dir", str(pathlib.Path(__file__).resolve().parent.parent / ".jax_cache")
)
# Every program, even a fast one: the two xdist workers and the subprocess tests compile many
# of the same small programs, and a cache hit costs less than a recompile.
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
# The command line's own cache (probeopt._jax_cache) in subprocess tests: the same folder, not
# the user's ~/.cache.
os.environ.setdefault("PROBEOPT_JAX_CACHE", jax.config.jax_compilation_cache_dir)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")

#: CI sets PROBEOPT_QUICK=1: tests marked ``slow`` run at their quick sizes.
QUICK = os.environ.get("PROBEOPT_QUICK", "0") == "1"


@pytest.fixture
def quick() -> bool:
    return QUICK


@pytest.fixture
def getkey():
    """A fresh PRNG key on every call, deterministic per test."""
    keys = iter(jax.random.split(jax.random.key(0), 10_000))
    return lambda: next(keys)


@pytest.fixture
def no_runtime_typecheck():
    """Switch jaxtyping's runtime checks off, so that our own ValueErrors are what a user sees
    (with checks on, jaxtyping rejects a wrong shape first with a TypeCheckError)."""
    jaxtyping.config.update("jaxtyping_disable", True)
    try:
        yield
    finally:
        jaxtyping.config.update("jaxtyping_disable", False)
