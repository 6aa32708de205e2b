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

# Two tiers (README "Tests"): `pytest -n 2` runs the fast tier, every test not marked `slow`;
# `pytest -n 2 --runslow` adds the slow tier (the experiments' --quick runs, the notebooks, the
# sharded subprocess run), as CI does. Tests with a size run at their quick sizes unless `--full`.


def pytest_addoption(parser):
    parser.addoption(
        "--runslow", action="store_true", help="also run the slow tier (tests marked slow)"
    )
    parser.addoption(
        "--full", action="store_true", help="run sized tests at their full sizes, not quick ones"
    )


def pytest_configure(config):
    global QUICK
    QUICK = not config.getoption("--full")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow tier: run it with `pytest --runslow`")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


#: Sized tests run at their quick sizes unless pytest runs with --full.
QUICK = True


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
