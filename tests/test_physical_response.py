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
    # Part C with the sun's irradiance known: the largest relative error of any cell's reading
    # (measured 5.0 % at full size; the quick run's positions are a subset).
    "sun_known_e": 0.08,
    # Indoors on the page, calibrated against uncalibrated shading error (absolute ε; measured
    # 1.8 points apart on the quick rooms with the export's prior-fitted Q).
    "indoor_page": 0.04,
    # Outdoors, calibrated against ideal shading error (absolute ε; measured 0.6 points).
    "sunpath_gap": 0.02,
}


def _load():
    spec = importlib.util.spec_from_file_location("experiment_physical_response", EXPERIMENT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def check_physical_response(out: pathlib.Path) -> None:
    """What `physical_response.py --quick` (14d only, 4 clear skies and 2 rooms, 32 occluded
    cosines, one loop environment per kind, 2 rings of 3 frames) must write; each assertion
    fails on a result with two methods' or two kinds' numbers swapped."""
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert (out / "shading_error.png").stat().st_size > 0
    settings = report["settings"]
    assert settings["quick"] and settings["presets"] == ["14d"] and settings["frames"] == 6
    assert settings["environments"] == {"sunpath": 4, "indoor": 2}
    table = report["shading_error"]
    assert list(table) == ["14d"] and list(table["14d"]) == ["sunpath", "indoor"]
    for errors in table["14d"].values():
        assert list(errors) == ["ideal", "printed", "printed + calibrated"]
        assert all(np.isfinite(v) and 0 < v < 1 for v in errors.values())
    sunpath, indoor = table["14d"]["sunpath"], table["14d"]["indoor"]
    # Indoors the printed probe on its page cannot see the room below the horizon (floor and
    # walls as bright as the room above): it reads the page instead (measured 20.1 % against
    # 8.6 % ideal on the quick rooms), and the export's Q, fitted on the indoor prior's own
    # rooms, cannot give it back on these two (21.95 %; on 64 of the prior's rooms it does in
    # part: README). See docs/model.md, "110d on its page".
    assert indoor["ideal"] < min(indoor["printed"], indoor["printed + calibrated"])
    assert abs(indoor["printed + calibrated"] - indoor["printed"]) < TOL_PHYSICAL["indoor_page"]
    # Outdoors Q with the page and the ground model buys the printed probe back to the ideal
    # (measured 64.5 % printed, 42.1 % calibrated, 42.8 % ideal).
    assert sunpath["printed + calibrated"] < sunpath["printed"]
    assert abs(sunpath["printed + calibrated"] - sunpath["ideal"]) < TOL_PHYSICAL["sunpath_gap"]
    # Under the sun, 14 piecewise-constant cells cannot place the sun's delta: every method's
    # error is above every indoor one (measured 42-44 % against 8-13 %).
    assert min(sunpath.values()) > max(indoor.values()), table
    loop = report["capture_loop"]
    assert list(loop) == ["14d"] and list(loop["14d"]) == ["sunpath #0", "indoor #0"]
    for row in loop["14d"].values():
        assert row["frames_registered"] == row["frames"] == settings["frames"]
        assert 4 <= row["seen"] <= row["k"] == 14
        assert row["coefficient_error_max"] < TOL_PHYSICAL["captured_rel"]
        errors = row["errors"]
        assert set(errors) == {"ideal", "printed", "printed + calibrated", "captured + calibrated"}
        gap = abs(errors["captured + calibrated"] - errors["printed + calibrated"])
        assert gap < TOL_PHYSICAL["end_to_end_abs"], errors
    room = loop["14d"]["indoor #0"]["errors"]
    assert room["ideal"] < room["printed"]
    sky = loop["14d"]["sunpath #0"]["errors"]
    assert sky["printed + calibrated"] < sky["printed"]
    # results.md: one row per preset and kind (table) and per loop environment, with the
    # JSON's numbers in the JSON's columns.
    text = (out / "results.md").read_text(encoding="utf-8")
    for kind, errors in table["14d"].items():
        cells = " | ".join(f"{100 * errors[m]:.2f} %" for m in errors)
        assert f"| 14d | {kind} | {cells} |" in text, kind
    for env, row in loop["14d"].items():
        e = row["errors"]
        tail = " | ".join(
            f"{100 * e[m]:.2f} %"
            for m in ("ideal", "printed + calibrated", "captured + calibrated")
        )
        (line,) = [x for x in text.splitlines() if x.startswith(f"| 14d | {env} |")]
        assert line.startswith(f"| 14d | {env} | {row['seen']}/14 | 6/6 |"), line
        assert line.endswith(f" {tail} |"), line
    assert text.count("| 14d |") == 4  # 2 environment kinds × (table + loop)
    check_sun_in_cells(report["sun_in_cells"], text)


def check_sun_in_cells(result: dict, text: str) -> None:
    """Part C: per sun cell and method max / p50 / p95; the page, the prior-fitted Q and the
    exact sun removal beat today's Q by far (measured 109 % median today, 0.4 % after)."""
    from_json = _load()
    methods = list(from_json.SUN_METHODS)
    for where in ("response", "photos"):
        table = result[where]
        assert list(table) == methods
        for rows in table.values():
            assert "all" in rows
            assert all(0 <= r["p50"] <= r["p95"] <= r["max"] for r in rows.values())
    response = result["response"]
    assert response["known E (after)"]["all"]["max"] < response["piecewise (today)"]["all"]["max"]
    assert (
        response["sun-aware (after)"]["all"]["p50"]
        < 0.1 * response["sun-aware (today)"]["all"]["p50"]
    )
    # E by least squares over every cell halves the worst case of SunAware's own estimate
    # near a cell edge (measured 75.6 % against 153 % at full size), but is no fix.
    assert response["after, joint E"]["all"]["max"] < response["sun-aware (after)"]["all"]["max"]
    # With E known the readings are within the calibration's own error (measured ≤ 5 %).
    assert response["known E (after)"]["all"]["max"] < TOL_PHYSICAL["sun_known_e"]
    # The board: today the page-lit cells below the horizon read far above the ground's ideal
    # (measured ≥ 250 %); with the page modelled and the sun known, within a few per cent.
    board = result["below_horizon"]["errors"]
    assert board["known E (after)"]["max"] < 0.1 * board["piecewise (today)"]["max"]
    assert "## A 1° sun anywhere in a cell (14d)" in text


@pytest.mark.slow
def test_physical_response_quick(tmp_path):
    out = tmp_path / "physical"
    assert _load().main(["--quick", "-o", str(out)]) == 0
    check_physical_response(out)
