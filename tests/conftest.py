"""Test set-up: float64, strict promotion, warnings as errors (see pyproject)."""

import json
import os
import pathlib
import time

import jax
import jaxtyping
import pytest

jax.config.update("jax_enable_x64", True)
# Compilation dominates the suite's time; a persistent cache lets xdist workers and later runs
# share compiled programs (it never changes results).
# `.jax_cache` beside the tests, or $JAX_COMPILATION_CACHE_DIR (an empty folder: a cold run).
jax.config.update(
    "jax_compilation_cache_dir",
    os.environ.get("JAX_COMPILATION_CACHE_DIR")
    or str(pathlib.Path(__file__).resolve().parent.parent / ".jax_cache"),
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
# sharded subprocess run, end-to-end jobs, edge-case sweeps such as degenerate designs or the
# refraction switch, and jit-against-eager checks), as CI does. The fast tier keeps a test of
# each behaviour. Tests with a size run at their quick sizes unless `--full`.


def pytest_addoption(parser):
    parser.addoption(
        "--runslow", action="store_true", help="also run the slow tier (tests marked slow)"
    )
    parser.addoption(
        "--full", action="store_true", help="run sized tests at their full sizes, not quick ones"
    )
    parser.addoption(
        "--compile-report",
        metavar="FILE",
        help="write each test's wall, XLA compile and tracing seconds and program count to FILE "
        "(JSON lines; FILE.gw0, FILE.gw1 ... under xdist)",
    )


def pytest_configure(config):
    global QUICK
    QUICK = not config.getoption("--full")
    if config.getoption("--compile-report"):
        config.pluginmanager.register(_CompileReport(config.getoption("--compile-report")))


class _CompileReport:
    """Where a test's time goes (`--compile-report FILE`): JAX's compilations per test
    (`probeopt._jax_cache.CompileTally`): XLA's, and the tracing plus lowering to MLIR that the
    persistent cache does not save."""

    def __init__(self, path: str):
        from probeopt._jax_cache import CompileTally

        worker = os.environ.get("PYTEST_XDIST_WORKER")
        self.path = pathlib.Path(f"{path}.{worker}" if worker else path)
        self.tally = CompileTally()
        self.rows: list[dict] = []

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        before, start = self.tally.snapshot(), time.perf_counter()
        yield
        split = self.tally.since(before)
        self.rows.append(
            {
                "test": item.nodeid,
                "wall_s": time.perf_counter() - start,
                "compiles": split.programs,
                "compile_s": split.xla_s,
                "trace_s": split.trace_s,
            }
        )

    def pytest_sessionfinish(self, session):
        if not self.rows:  # xdist's controller runs no test
            return
        self.path.write_text("".join(json.dumps(r) + "\n" for r in self.rows), encoding="utf-8")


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
