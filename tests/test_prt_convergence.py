"""experiments/prt_convergence.py at quick size: the PRT render converges to the ground truth
as k grows (6d → 14d → 110d) in the mean over a sun path, and writes its tables."""

import importlib.util
import json
import pathlib

import pytest

SCRIPT = pathlib.Path(__file__).resolve().parent.parent / "experiments" / "prt_convergence.py"


def _module():
    spec = importlib.util.spec_from_file_location("prt_convergence", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_convergence_is_monotone_over_the_sun_path(tmp_path, quick):
    module = _module()
    args = ["-o", str(tmp_path), "--no-figure"] + (["--quick"] if quick else ["--size", "48"])
    assert module.main(args) == 0
    results = json.loads((tmp_path / "convergence.json").read_text(encoding="utf-8"))
    mean = results["mean"]["relative_rmse"]
    # The mean over the path falls with k; measured at quick size 0.36 / 0.17 / 0.15.
    assert mean["6d"] > mean["14d"] > mean["110d"], mean
    assert results["monotone"]
    assert len(results["instants"]) == (4 if quick else 13)
    assert "| mean |" in (tmp_path / "convergence.md").read_text(encoding="utf-8")
