"""Every notebook in notebooks/ executes top to bottom (quick sizes, non-interactive plots).

Each jupytext percent-format source (`notebooks/*.py`, the source of truth) is converted to a
notebook in memory and run by nbclient in a kernel of *this* interpreter: the kernel spec is
written into a temporary folder on `JUPYTER_PATH`, so the test needs no user-installed kernel
(CI's fresh `.venv` has none) and cannot pick up another Python's `python3` spec. The kernel runs
with PROBEOPT_QUICK=1 (toy sizes), MPLBACKEND=Agg, its working folder a fresh `tmp_path` and
PROBEOPT_NOTEBOOK_OUT pointing into it, so nothing is written into the repository.
"""

import json
import os
import pathlib
import sys

import pytest

jupytext = pytest.importorskip("jupytext")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = pathlib.Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.py"))
KERNEL = "probeopt-notebook-test"
# Seconds one cell may take: a quick cell takes at most ~20 s alone on two cores (the design
# cell, mostly compilation); the rest is headroom for a machine loaded by parallel tests.
CELL_TIMEOUT_S = 600


def test_every_notebook_is_collected():
    names = {p.stem for p in NOTEBOOKS}
    assert {"design_for_your_place", "compare_bases", "export_and_check"} <= names, names


@pytest.fixture
def kernel_spec(tmp_path_factory, monkeypatch):
    """A kernel spec named `KERNEL` that starts `sys.executable -m ipykernel_launcher`."""
    root = tmp_path_factory.mktemp("jupyter")
    spec = root / "kernels" / KERNEL
    spec.mkdir(parents=True)
    kernel = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "probeopt tests",
        "language": "python",
        "env": {
            "PROBEOPT_QUICK": "1",
            "MPLBACKEND": "Agg",
            # Share compiled programs between the notebooks and with later runs, as the test
            # suite does (tests/conftest.py); it never changes results.
            "JAX_COMPILATION_CACHE_DIR": os.environ.get(
                "JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache")
            ),
            # Every program, however small: a notebook compiles hundreds of little ones.
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        },
        "metadata": {"debugger": False},
    }
    (spec / "kernel.json").write_text(json.dumps(kernel))
    monkeypatch.setenv(
        "JUPYTER_PATH", os.pathsep.join([str(root), os.environ.get("JUPYTER_PATH", "")])
    )
    return KERNEL


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, kernel_spec, tmp_path, monkeypatch):
    notebook = jupytext.read(path)
    assert any(cell.cell_type == "code" for cell in notebook.cells), f"{path.name} has no code"
    out = tmp_path / "out"
    # The kernel inherits this environment (plus the spec's env).
    monkeypatch.setenv("PROBEOPT_NOTEBOOK_OUT", str(out))
    client = nbclient.NotebookClient(
        notebook,
        kernel_name=kernel_spec,
        timeout=CELL_TIMEOUT_S,
        resources={"metadata": {"path": str(tmp_path)}},
    )
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as error:
        # The message holds the failing cell's source and the kernel's traceback.
        pytest.fail(f"{path.name} failed:\n{error}", pytrace=False)
    # Each notebook writes its results into the out folder, not into the repository.
    assert out.is_dir() and any(out.iterdir()), f"{path.name} wrote nothing into {out}"
    errors = [
        output
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.get("outputs", [])
        if output.get("output_type") == "error"
    ]
    assert not errors, errors
