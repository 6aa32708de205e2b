"""The experiment scripts run end to end in --quick mode and write parseable tables."""

import importlib.util
import json
import pathlib

import pytest
from conftest import QUICK

EXPERIMENTS = pathlib.Path(__file__).resolve().parent.parent / "experiments"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"experiment_{name}", EXPERIMENTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tables(markdown: str) -> list[list[list[str]]]:
    """The Markdown tables of a report: lists of rows of cells; every row of a table must have
    the header's number of cells and the second row must be the rule."""
    tables, current = [], []
    for line in [*markdown.splitlines(), ""]:
        if line.startswith("|"):
            current.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif current:
            tables.append(current)
            current = []
    for table in tables:
        assert len(table) >= 3, table
        assert all(set(c) <= set("-: ") for c in table[1]), table[1]
        assert all(len(row) == len(table[0]) for row in table), table
    return tables


@pytest.mark.slow
def test_reproduce_paper_quick(tmp_path):
    out = tmp_path / "paper"
    assert _load("reproduce_paper").main(["--quick", "-o", str(out)]) == 0
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert set(report["cases"]) == {"poles-sun", "blob-sun", "blob-indoor"}
    for name, case in report["cases"].items():
        assert (out / name / "comparison.png").stat().st_size > 0
        assert set(case["metrics"]) >= {"14d", "14d-indoor", "14d-outdoor", "SH-25", "110d"}
    assert (out / "sharpness.png").stat().st_size > 0
    claims = {c["id"]: c for c in report["claims"]}
    assert {"C1 poles-sun", "C2 poles-sun", "C1 blob-sun", "C3 blob-indoor"} <= set(claims)
    assert all(c["holds"] in (True, False) for c in claims.values() if c["numbers"])
    tables = _tables((out / "results.md").read_text(encoding="utf-8"))
    claim_rows = tables[0][2:]
    assert len(claim_rows) == len(claims)
    assert all(row[1].strip("*") in ("HOLDS", "NOT", "NOT RUN") for row in claim_rows)


@pytest.mark.skipif(
    QUICK,
    reason="CI time: the full local suite runs this script's --quick mode; CI runs reproduce_paper",
)
@pytest.mark.slow
def test_optimized_vs_handmade_quick(tmp_path):
    out = tmp_path / "optimized"
    module = _load("optimized_vs_handmade")
    assert module.main(["--quick", "-o", str(out)]) == 0
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert (out / "error_vs_k.png").stat().st_size > 0
    assert len(list((out / "hdri").glob("*.exr"))) == len(report["settings"]["hdri_generated"])
    for prior in report["priors"].values():
        methods = {r["method"] for r in prior["rows"]}
        assert {"optimized", "6d", "SH-9", "SH-25"} <= methods
        assert all(0 <= r["shading"] < 10 for r in prior["rows"])
    tables = _tables((out / "results.md").read_text(encoding="utf-8"))
    assert len(tables) == len(report["priors"])
    # --replot redraws the curve from results.json alone, and refuses a folder without one.
    (out / "error_vs_k.png").unlink()
    assert module.main(["--replot", "-o", str(out)]) == 0
    assert (out / "error_vs_k.png").stat().st_size > 0
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--replot", "-o", str(tmp_path / "empty")])
    assert exit_info.value.code == 2


@pytest.mark.skipif(
    QUICK,
    reason="CI time: the full local suite runs this script's --quick mode; CI runs reproduce_paper",
)
@pytest.mark.slow
def test_robustness_quick(tmp_path):
    out = tmp_path / "robustness"
    assert _load("robustness").main(["--quick", "-o", str(out)]) == 0
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert (out / "error_vs_angle.png").stat().st_size > 0
    angles = report["settings"]["angles_deg"]
    assert {"optimized", "jitter-optimized", "14d"} <= set(report["errors"])
    for values in report["errors"].values():
        assert len(values) == len(angles)
    for values in report["errors"].values():
        assert all(0 < v < 10 for v in values)
        assert values[-1] != values[0]  # a 5° rotation changes what the probe reads
    (table,) = _tables((out / "results.md").read_text(encoding="utf-8"))
    assert len(table[0]) == 1 + len(angles)
