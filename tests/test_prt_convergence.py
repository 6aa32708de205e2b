"""experiments/prt_convergence.py at quick size: the PRT render converges to the ground truth
as k grows (6d → 14d → 110d) in the mean over a sun path, and writes its tables."""

import importlib.util
import json
import pathlib

import numpy as np
import pytest

SCRIPT = pathlib.Path(__file__).resolve().parent.parent / "experiments" / "prt_convergence.py"


def _module():
    spec = importlib.util.spec_from_file_location("prt_convergence", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def check_convergence(out: pathlib.Path, *, quick: bool) -> None:
    """What the script must write at the test's sizes (quick: 32² pixels, 128 rays, 32 spp, 4
    instants; else 48² and the full 13 instants); each assertion fails on a result with two
    methods' numbers swapped."""
    results = json.loads((out / "convergence.json").read_text(encoding="utf-8"))
    names = ["6d", "14d", "110d", "SH-25"]
    hours = (9, 11, 15, 17) if quick else tuple(range(7, 20))
    rows = results["instants"]
    assert [r["time"] for r in rows] == [f"2024-06-21T{h:02d}:00:00+02:00" for h in hours]
    for r in rows:
        assert list(r["relative_rmse"]) == names and list(r["shadow_rmse"]) == names
        # The sun at 47.38° N on the June solstice culminates at 90 − 47.38 + 23.44 = 66.06°.
        assert 0 < r["sun_elevation_deg"] < 66.1, r
    mean = results["mean"]["relative_rmse"]
    for metric, values in results["mean"].items():
        for n in names:
            per_instant = [r[metric][n] for r in rows]
            assert values[n] == pytest.approx(np.nanmean(per_instant), rel=1e-12), (metric, n)
    # The mean over the path falls with k; measured at quick size 0.36 / 0.17 / 0.15.
    assert mean["6d"] > mean["14d"] > mean["110d"], mean
    assert results["monotone"]
    text = (out / "convergence.md").read_text(encoding="utf-8")
    for r in rows:
        cells = " | ".join(f"{r['relative_rmse'][n]:.3f}" for n in names)
        assert f"| {r['time'][11:16]} | {r['sun_elevation_deg']:.1f} | {cells} |" in text
    cells = " | ".join(f"**{mean[n]:.3f}**" for n in names)
    assert f"| mean | | {cells} |" in text
    assert "decreases monotonically" in text and "NOT" not in text


@pytest.mark.slow
def test_convergence_is_monotone_over_the_sun_path(tmp_path, quick):
    module = _module()
    args = ["-o", str(tmp_path), "--no-figure"] + (["--quick"] if quick else ["--size", "48"])
    assert module.main(args) == 0
    check_convergence(tmp_path, quick=quick)
