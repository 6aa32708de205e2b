"""experiments/physical_response.py runs end to end in --quick mode and reports what it claims."""

import importlib.util
import json
import pathlib

import numpy as np
import pytest

EXPERIMENT = pathlib.Path(__file__).resolve().parent.parent / "experiments" / "physical_response.py"

TOL_PHYSICAL = {
    # The capture loop's seen coefficients vs the printed prediction: test_capture's
    # acceptance bound (registration, sampling an inner disk, 8-bit quantisation).
    "captured_rel": 0.03,
    # End-to-end vs printed + calibrated shading error (absolute, in ε): the unseen patches
    # take the prediction, so only the seen ones' ≤ 3 % coefficient errors remain.
    "end_to_end_abs": 0.01,
}


def _load():
    spec = importlib.util.spec_from_file_location("experiment_physical_response", EXPERIMENT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_physical_response_quick(tmp_path):
    out = tmp_path / "physical"
    assert _load().main(["--quick", "-o", str(out)]) == 0
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert (out / "shading_error.png").stat().st_size > 0
    table = report["shading_error"]
    assert set(table) == {"14d"}
    for kind in ("sunpath", "indoor"):
        errors = table["14d"][kind]
        assert set(errors) == {"ideal", "printed", "printed + calibrated"}
        assert all(np.isfinite(v) and 0 < v < 1 for v in errors.values())
    # Indoors (smooth light) the tunnels' blur costs the printed probe, and Q buys it back.
    indoor = table["14d"]["indoor"]
    assert indoor["printed + calibrated"] < indoor["printed"]
    for row in report["capture_loop"]["14d"].values():
        assert row["frames_registered"] == row["frames"] and row["seen"] >= 4
        assert row["coefficient_error_max"] < TOL_PHYSICAL["captured_rel"]
        errors = row["errors"]
        gap = abs(errors["captured + calibrated"] - errors["printed + calibrated"])
        assert gap < TOL_PHYSICAL["end_to_end_abs"], errors
    text = (out / "results.md").read_text(encoding="utf-8")
    assert text.count("| 14d |") == 4  # 2 environment kinds × (table + loop)
