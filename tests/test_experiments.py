"""The experiment scripts run end to end in --quick mode and write parseable tables."""

import importlib.util
import json
import pathlib

import numpy as np
import pytest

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


def check_reproduce_paper(out: pathlib.Path) -> None:
    """What `reproduce_paper.py --quick` (64² pixels, 16 spp, 32 PRT rays, no optimized design)
    must write; each assertion fails on a result with two methods' numbers swapped."""
    from probeopt.render import poles_scene

    module = _load("reproduce_paper")
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    settings = report["settings"]
    assert settings["quick"] and settings["size"] == [64, 64] and settings["spp"] == 16
    cases = report["cases"]
    assert list(cases) == ["poles-sun", "blob-sun", "blob-indoor"]
    assert (out / "sharpness.png").stat().st_size > 0
    # --quick renders the outdoor cases piecewise and sun-aware (no sun+prior).
    reconstructions = settings["reconstructions"]
    assert reconstructions == list(module.QUICK_RECONSTRUCTIONS) == ["piecewise", "sun"]
    for name, case in cases.items():
        assert (out / name / "comparison.png").stat().st_size > 0
        # --quick makes no optimized indoor design: the paper's five methods, and outdoors
        # each probe also as "m (sun)".
        expected = list(module.METHODS)
        if case["kind"] == "outdoor":
            expected = [
                module.method_name(m, r)
                for m in module.METHODS
                for r in (reconstructions if m != "SH-25" else ["piecewise"])
            ]
        assert (
            list(case["metrics"]) == expected == module.case_methods(case["kind"], reconstructions)
        ), name
        for m, v in case["metrics"].items():
            # 16-spp ground-truth noise alone costs a few per cent (measured 0.025-0.030 for
            # the sun-aware renders, whose shading is otherwise near exact), so 0 means a
            # render compared with itself; a black render scores 1 (measured 0.12-0.49).
            low = 0.01 if m.endswith("(sun)") else 0.02
            assert low < v["relative_rmse"] < 1, (name, m, v)
            assert np.isfinite(v["shadow_rmse"]) and v["edge_sharpness"] > 0, (name, m, v)
        camera = case["info"]["camera"]
        assert [camera["width"], camera["height"]] == settings["size"], name
    # The camera used is recorded: the scenes' documented default cameras.
    assert cases["poles-sun"]["info"]["camera"] == poles_scene().camera.resized(64, 64).describe()
    assert cases["blob-sun"]["info"]["camera"] == cases["blob-indoor"]["info"]["camera"]
    # Orderings with a margin of ~2x at quick sizes (measured relative RMSE 0.12 / 0.13 / 0.23,
    # S 0.71 / 0.41): under the low sun the sun-path 14D and the 110D resolve the poles'
    # shadows, which the 14D blurs; outdoors the indoor preset, aimed at rooms, is worst of
    # the 14D probes (blob-sun: 0.31 against 0.18 for the sun-path one).
    poles, blob = cases["poles-sun"]["metrics"], cases["blob-sun"]["metrics"]
    rmse = {m: v["relative_rmse"] for m, v in poles.items()}
    assert rmse["14d-outdoor"] < rmse["14d"] and rmse["110d"] < rmse["14d"], rmse
    assert poles["110d"]["edge_sharpness"] > poles["14d"]["edge_sharpness"]
    assert blob["14d-outdoor"]["relative_rmse"] < blob["14d-indoor"]["relative_rmse"]
    indoor = cases["blob-indoor"]
    assert set(indoor["upper_sharpness"]) == set(module.METHODS)
    assert indoor["upper_band_pixels"] > 0
    # The sun term: every probe's sun shadows as sharp as the truth's (measured S 0.996-1.022
    # against 0.41-0.82 piecewise) and far closer overall (relative RMSE 0.025-0.030 against
    # 0.12-0.31).
    for case in (poles, blob):
        for m in module.METHODS:
            if m == "SH-25":
                continue
            sun = case[module.method_name(m, "sun")]
            assert sun["edge_sharpness"] >= module.S_SUN, (m, sun)
            assert sun["relative_rmse"] < 0.5 * case[m]["relative_rmse"], (m, sun, case[m])

    # The verdicts follow from the numbers by the documented criteria (module docstring).
    sharp = module.S_SHARP
    expected = {}
    for name in ("poles-sun", "blob-sun"):
        s = {m: v["edge_sharpness"] for m, v in cases[name]["metrics"].items()}
        for r in reconstructions:
            at = lambda m, r=r: module.method_name(m, r)
            tag = "" if r == "piecewise" else f" [{r}]"
            smooth = [s[at(m)] for m in module.SMOOTH_METHODS]
            outdoor = s[at("14d-outdoor")]
            expected[f"C1 {name}{tag}"] = (
                outdoor >= sharp and s[at("110d")] >= sharp and outdoor > max(smooth)
            )
            expected[f"C2 {name}{tag}"] = max(smooth) < sharp
            if r != "piecewise":
                k14 = [s[at(m)] for m in module.K14_METHODS]
                expected[f"C1-k14 {name}{tag}"] = min(k14) >= module.S_SUN
    up = indoor["upper_sharpness"]
    expected["C3 blob-indoor"] = up["14d-indoor"] > up["14d"]
    expected["C3-opt blob-indoor"] = None  # not run: no optimized design in --quick
    claims = report["claims"]
    assert {c["id"]: c["holds"] for c in claims} == expected
    assert len(claims) == len(expected)
    for c in claims:
        case = cases[c["id"].split()[1]]
        values = case.get("upper_sharpness") if c["id"].startswith("C3") else None
        values = values or {m: v["edge_sharpness"] for m, v in case["metrics"].items()}
        assert all(values[m] == v for m, v in c["numbers"].items()), c

    # results.md: the claims table in the same order with the same verdicts, then one table
    # per case with one row per method and the JSON's numbers.
    tables = _tables((out / "results.md").read_text(encoding="utf-8"))
    assert len(tables) == 2 + len(cases)
    words = {True: "HOLDS", False: "NOT", None: "NOT RUN"}
    verdicts = [row[1].strip("*") for row in tables[0][2:]]
    assert verdicts == [words[c["holds"]] for c in claims]
    # The per-reconstruction table: a row per outdoor case and reconstruction, with its S
    # and the verdicts of the claims table.
    rows = tables[1][2:]
    assert [(row[0], row[1]) for row in rows] == [
        (name, r) for name in ("poles-sun", "blob-sun") for r in reconstructions
    ]
    for row in rows:
        name, r = row[0], row[1]
        tag = "" if r == "piecewise" else f" [{r}]"
        s = cases[name]["metrics"][module.method_name("14d", r)]["edge_sharpness"]
        assert row[2] == f"{s:.3f}", row
        assert row[-3].strip("*") == words[expected[f"C1 {name}{tag}"]], row
        assert row[-2].strip("*") == words[expected[f"C2 {name}{tag}"]], row
    for table, case in zip(tables[2:], cases.values(), strict=True):
        rows = {row[0]: row for row in table[2:]}
        assert list(rows) == list(case["metrics"])
        for m, v in case["metrics"].items():
            assert rows[m][1] == f"{v['relative_rmse']:.4f}", (m, rows[m])
            assert rows[m][2] == f"{v['shadow_rmse']:.4f}", (m, rows[m])


@pytest.mark.slow
def test_reproduce_paper_quick(tmp_path):
    out = tmp_path / "paper"
    assert _load("reproduce_paper").main(["--quick", "-o", str(out)]) == 0
    check_reproduce_paper(out)


def check_optimized_vs_handmade(out: pathlib.Path) -> None:
    """What `optimized_vs_handmade.py --quick` (k = 6 only, 8 training and 8 held-out samples,
    5 steps; the Zürich June sun path and 4 generated clear skies) must write; each assertion
    fails on a result with two methods' numbers swapped."""
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert (out / "error_vs_k.png").stat().st_size > 0
    settings = report["settings"]
    assert settings["quick"] and settings["ks"] == [6] and settings["n_test"] == 8
    generated = {f["file"] for f in settings["hdri_generated"]}
    assert generated == {f"sky_{i:02d}.exr" for i in range(4)}  # quick: 4 skies, no rooms
    assert {p.name for p in (out / "hdri").glob("*.exr")} == generated
    priors = report["priors"]
    assert list(priors) == ["sunpath-47.3769N-06-21", "hdri"]
    *tables, summary = _tables((out / "results.md").read_text(encoding="utf-8"))
    assert len(tables) == len(priors)
    # The summary: one row per prior, the optimized shading error and its gain at each k.
    assert summary[0] == ["prior", "k = 6"] and len(summary) == 2 + len(priors)
    for prior, row in zip(priors.values(), summary[2:], strict=True):
        (gain,) = prior["gains"]
        opt = next(r["shading"] for r in prior["rows"] if r["method"] == "optimized")
        assert row[0] == prior["title"].split(" (")[0] and row[1].startswith(
            f"{100 * opt:.1f} % ("
        ), row
        assert (f"{gain['best_handmade']} kept" in row[1]) == (gain["gain"] == 0.0), row
    for (name, prior), table in zip(priors.items(), tables, strict=True):
        rows = {r["method"]: r for r in prior["rows"]}
        assert list(rows) == ["optimized", "6d", "SH-9", "SH-25"], name  # the sorted order
        assert {m: r["k"] for m, r in rows.items()} == {
            "optimized": 6,
            "6d": 6,
            "SH-9": 9,
            "SH-25": 25,
        }
        for r in rows.values():
            # At k <= 25 under the sun no method is near 0 or beyond a black reconstruction's 1
            # (measured shading 19-69 %); the radiance error is squared, so the smaller
            # (measured 1-9 %).
            assert 0.05 < r["shading"] < 1 and 0 < r["radiance"] < r["shading"], r
        # SH-25 holds SH-9: the larger projection is closer in radiance and in shading
        # (measured 1.3-2.1 % against 3.8-4.3 %, and 19-20 % against 28-30 %).
        for metric in ("radiance", "shading"):
            assert rows["SH-25"][metric] < rows["SH-9"][metric], (name, metric)
        # `design` never returns worse than its preset start on validation (8 samples); on 8
        # other held-out samples a design that won there can lose by sampling noise, a few
        # per cent (measured: 16 % better on the sun path, and 6d kept for the HDRIs).
        assert rows["optimized"]["shading"] <= 1.05 * rows["6d"]["shading"], name
        (gain,) = prior["gains"]
        assert gain["k"] == 6 and gain["best_handmade"] == "6d"
        expected = 1 - rows["optimized"]["shading"] / rows["6d"]["shading"]
        assert gain["gain"] == pytest.approx(expected, rel=1e-12)
        md = {row[0]: row for row in table[2:]}
        assert list(md) == list(rows)
        for m, r in rows.items():
            assert md[m][1] == str(r["k"]) and md[m][3] == f"{100 * r['shading']:.2f} %", md[m]
    # The sun path's optimized design beats 6d clearly (measured 46 % against 55 %): five
    # steps from 6d's start already turn its cells towards the sun path.
    assert priors["sunpath-47.3769N-06-21"]["gains"][0]["gain"] > 0.05


@pytest.mark.slow
def test_optimized_vs_handmade_quick(tmp_path):
    out = tmp_path / "optimized"
    module = _load("optimized_vs_handmade")
    assert module.main(["--quick", "-o", str(out)]) == 0
    check_optimized_vs_handmade(out)
    # --replot redraws the curve from results.json alone, and refuses a folder without one.
    (out / "error_vs_k.png").unlink()
    assert module.main(["--replot", "-o", str(out)]) == 0
    assert (out / "error_vs_k.png").stat().st_size > 0
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--replot", "-o", str(tmp_path / "empty")])
    assert exit_info.value.code == 2


def check_robustness(out: pathlib.Path) -> None:
    """What `robustness.py --quick` (k = 14, 8 training and 8 held-out sun-path samples, 5
    steps, θ = 0, 2, 5° over 2 axes) must write; each assertion fails on a result with two
    methods' or two angles' numbers swapped."""
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert (out / "error_vs_angle.png").stat().st_size > 0
    angles = report["settings"]["angles_deg"]
    assert report["settings"]["quick"] and angles == [0.0, 2.0, 5.0]
    errors = report["errors"]
    assert list(errors) == ["14d", "14d-indoor", "14d-outdoor", "optimized", "jitter-optimized"]
    for name, values in errors.items():
        assert len(values) == len(angles), name
        # A 5° misregistration moves what a 14-cell probe (cells ~30° wide) reads a little:
        # measured ≤ 1.3 % of the error, never 0 (the rotation is applied), 5 % at most.
        assert values[-1] != values[0], name
        assert all(abs(v / values[0] - 1) < 0.05 for v in values), (name, values)
        assert all(0 < v < 1 for v in values), (name, values)
    # On its own sun path the sun-path preset and the optimized design beat the generic 14d at
    # every angle (measured 29 % and 28 % against 35 %).
    for i in range(len(angles)):
        assert errors["14d-outdoor"][i] < errors["14d"][i], i
        assert errors["optimized"][i] < errors["14d"][i], i
    gains = [
        1 - j / o for j, o in zip(errors["jitter-optimized"], errors["optimized"], strict=True)
    ]
    assert report["gains"] == pytest.approx(gains, rel=1e-12)
    # Sun-aware reconstructions of 14d: heading error δ and the sun dimmed by a cloud.
    settings = report["settings"]
    headings, fractions = settings["headings_deg"], settings["sun_fractions"]
    assert headings == [0.0, 10.0] and fractions == [0.0, 1.0]
    sun = report["sun_aware"]
    heading, cloud = sun["heading"], sun["cloud"]
    assert list(heading) == list(cloud) == ["piecewise", "sun", "sun+prior"]
    # Piecewise-constant does not use the sun: the same at every δ, and equal to the rotation
    # study's 14d at θ = 0 (the same environments, transport functions and loss).
    assert heading["piecewise"] == [errors["14d"][0]] * len(headings)
    assert cloud["piecewise"][-1] == heading["piecewise"][0]
    assert (
        heading["sun"][0] == cloud["sun"][-1] and heading["sun+prior"][0] == cloud["sun+prior"][-1]
    )
    # The clear sun known: the sun-aware error is a small fraction of piecewise's (measured
    # 2.0 % and 1.6 % against 37 %), and a 10° heading error costs it (the sun's shadows cast
    # in the wrong place: measured 22 % and 21 %); it stays below piecewise-constant's.
    for name in ("sun", "sun+prior"):
        assert heading[name][0] < 0.2 * heading["piecewise"][0], name
        assert heading[name][0] < heading[name][-1] < heading["piecewise"][0], name
    # Without the sun (f = 0) every reconstruction sees the same sky-only environments: the
    # errors are those of skies without a sun (measured 3.0-3.9 %), all far below the
    # clear-sun piecewise error (37 %).
    assert all(0 < cloud[n][0] < cloud["piecewise"][-1] for n in cloud), cloud
    # results.md: one row per method and the gain row, with the JSON's numbers; then the
    # heading and cloud tables.
    table, heading_table, cloud_table = _tables((out / "results.md").read_text(encoding="utf-8"))
    for t, axis, values in ((heading_table, headings, heading), (cloud_table, fractions, cloud)):
        assert len(t[0]) == 1 + len(axis) and [row[0] for row in t[2:]] == list(values)
        for row, v in zip(t[2:], values.values(), strict=True):
            assert row[1:] == [f"{100 * x:.2f} %" for x in v], row
    assert (out / "sun_aware.png").stat().st_size > 0
    assert table[0][1:] == [f"θ = {a:g}°" for a in angles]
    assert [row[0] for row in table[2:]] == [*errors, "gain of jitter-optimized over optimized"]
    for row, values in zip(table[2:], errors.values(), strict=False):
        assert row[1:] == [f"{100 * v:.2f} %" for v in values], row
    assert table[-1][1:] == [f"{100 * g:+.1f} %" for g in gains]


@pytest.mark.slow
def test_robustness_quick(tmp_path):
    out = tmp_path / "robustness"
    assert _load("robustness").main(["--quick", "-o", str(out)]) == 0
    check_robustness(out)


def check_reconstructions(out: pathlib.Path) -> None:
    """What `reconstructions.py --quick` (grid 1024, 16 training and 16 held-out environments,
    no optimized design) must write: every case, and the targets table whose verdicts follow
    from the numbers; each assertion fails on a result with two reconstructions swapped."""
    module = _load("reconstructions")
    report = json.loads((out / "results.json").read_text(encoding="utf-8"))
    settings = report["settings"]
    assert settings["quick"] and settings["grid_size"] == module.QUICK_GRID
    assert settings["n_test"] == module.QUICK_TEST
    zurich = report["zurich"]["shading"]
    assert list(zurich) == ["14d", "6d", "14d-outdoor"]
    for d, by in zurich.items():
        assert list(by) == ["piecewise", "sun", "prior", "sun+prior"], d
        # Knowing the sun removes most of the error (measured 2-5 % against 29-53 %); the
        # prior on top of it lowers it further (measured 0.9-2.8 %).
        assert by["sun"] < 0.25 * by["piecewise"] and by["sun+prior"] < by["sun"], (d, by)
        assert by["prior"] <= by["piecewise"] * (1 + 1e-9), (d, by)
    for d, by in report["e_sun"]["designs"].items():
        assert list(by) == ["sun", "sun, no reading noise"], d
        for v in by.values():
            assert v["n"] == settings["n_test"] and 0 < v["median"] <= v["p95"] <= v["max"], d
    cie = report["e_sun_cie"]["cases"]
    assert list(cie) == [f"{d}, CIE type {t}" for d in ("14d", "6d") for t in (11, 12, 13)]
    for case, by in cie.items():
        assert list(by) == ["sun"], case  # the prior's rows are not run in --quick
        v = by["sun"]
        assert v["n"] == settings["n_test"] and 0 < v["median"] <= v["p95"] <= v["max"], case
    rooms = report["rooms"]["shading"]
    assert list(rooms) == ["14d-indoor", "14d"] and report["rooms"]["optimized"] is None
    hidden = report["hidden"]
    assert len(hidden["patches"]) == 7  # 14d's downward patches
    for case, v in hidden["cases"].items():
        fits = v["fits"]
        assert list(fits) == [f"{module.QUICK_TRAIN} samples"], case
        for f in fits.values():
            # Hiding half the probe never helps (measured 1.06x and 2.7x).
            assert f["hidden"] > f["full"] and f["ratio"] == pytest.approx(f["hidden"] / f["full"])
    # The full view of the hidden study is the same score as the cases' prior column.
    full = hidden["cases"]["Zürich"]["fits"][f"{module.QUICK_TRAIN} samples"]["full"]
    assert full == pytest.approx(zurich["14d"]["prior"], rel=1e-12)

    # The targets: the JSON's list, in order, each verdict following from its numbers.
    targets = report["targets"]
    names = [t["target"] for t in targets]
    assert len(names) == 4 + 4 + 3 + 2, names
    expected = {}
    for d, limit in module.SUN_TARGET.items():
        for r in ("sun", "sun+prior"):
            expected[f"Zürich {d} {r} <= {100 * limit:.0f} %"] = zurich[d][r] <= limit
    for d in module.SUN_TARGET:
        v = report["e_sun"]["designs"][d]["sun"]
        e = module.E_SUN_TARGET
        expected[f"E_sun {d} sun: median of Ê/E error <= {100 * e:.0f} %"] = v["median"] <= e
        expected[f"E_sun {d} sun: 95th percentile of Ê/E error <= {100 * e:.0f} %"] = v["p95"] <= e
    gain = module.PRIOR_GAIN_TARGET
    for d in ("14d-indoor", "14d", "optimized"):
        name = f"rooms {d}: prior >= {100 * gain:.0f} % lower than piecewise"
        by = rooms.get(d)
        expected[name] = None if by is None else 1 - by["prior"] / by["piecewise"] >= gain
    for case in ("rooms", "Zürich"):
        f = hidden["cases"][case]["fits"][f"{module.QUICK_TRAIN} samples"]
        name = (
            f"hidden {case}: prior hidden <= {module.HIDDEN_RATIO_TARGET:g}× full view "
            f"({module.QUICK_TRAIN} training samples)"
        )
        expected[name] = f["ratio"] <= module.HIDDEN_RATIO_TARGET
    assert {t["target"]: t["met"] for t in targets} == expected
    assert names == list(expected)

    # results.md: one table per case and the targets table, with the JSON's numbers.
    tables = _tables((out / "results.md").read_text(encoding="utf-8"))
    assert len(tables) == 6
    first = {row[0]: row[1:] for row in tables[0][2:]}
    assert list(first) == list(zurich)
    for d, by in zurich.items():
        assert first[d] == [f"{100 * v:.2f} %" for v in by.values()], d
    words = {True: "**met**", False: "**not met**", None: "not run"}
    assert [row[0] for row in tables[-1][2:]] == names
    assert [row[1] for row in tables[-1][2:]] == [words[t["met"]] for t in targets]


@pytest.mark.slow
def test_reconstructions_quick(tmp_path):
    out = tmp_path / "reconstructions"
    assert _load("reconstructions").main(["--quick", "-o", str(out)]) == 0
    check_reconstructions(out)


def test_hdri_real_decodes_the_package_offline(tmp_path, monkeypatch):
    """`hdri_real.fetch_maps` on a local stand-in for the npm tarball (the real one is
    downloaded by the experiment only, never in tests): the base64 EXRs are decoded, and a
    tarball whose SHA-256 differs is refused."""
    import base64
    import hashlib
    import io
    import tarfile
    import urllib.request

    from probeopt.lighting.images import read_hdr_image, write_hdr_image

    module = _load("hdri_real")
    image = np.linspace(0.0, 5.0, 8 * 16 * 3, dtype=np.float32).reshape(8, 16, 3)
    write_hdr_image(tmp_path / "src.exr", image)
    text = "export default 'data:application/exr;base64,"
    text += base64.b64encode((tmp_path / "src.exr").read_bytes()).decode() + "'\n"
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        for name, data in (("package/hdri/tiny.exr.js", text.encode()), ("package/x.js", b"")):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "pmndrs-assets-1.7.0.tgz").write_bytes(buffer.getvalue())

    def offline(*args, **kwargs):
        raise AssertionError("no download expected")

    monkeypatch.setattr(urllib.request, "urlopen", offline)
    with pytest.raises(ValueError, match="SHA-256"):
        module.fetch_maps(cache)
    monkeypatch.setattr(module, "PACKAGE_SHA256", hashlib.sha256(buffer.getvalue()).hexdigest())
    folder, stats = module.fetch_maps(cache)
    assert [p.name for p in folder.glob("*.exr")] == ["tiny.exr"]
    assert np.array_equal(read_hdr_image(folder / "tiny.exr"), image)
    assert stats == {"tiny.exr": {"negative_pixels": 0, "negative_energy_share": 0.0}}


@pytest.mark.slow
def test_placement_quick(tmp_path):
    out = tmp_path / "placement"
    module = _load("placement")
    assert module.main(["--quick", "-o", str(out)]) == 0
    doc = json.loads((out / "placement.json").read_text(encoding="utf-8"))
    assert doc["quick"] and [r["true"] for r in doc["rows"]] == [
        list(p) for p in module.QUICK_PLACEMENTS
    ]
    inside, beyond = doc["rows"][:2], doc["rows"][2]
    for row in inside:
        # The target: readings within 3 % of the correctly placed probe's.
        assert row["after"]["max_rel_error"] < 0.03, row
        np.testing.assert_allclose(row["after"]["estimate"], row["true"], atol=0.1)
    assert inside[1]["before"]["max_rel_error"] > 0.2  # read at the printed footprint
    assert "3.5 mm" in beyond["after"]["refused"], beyond
    table = (out / "placement.md").read_text(encoding="utf-8").splitlines()
    assert table[0].startswith("# Placement-robust capture (14d, 8 photos each)")
    assert len(table) == 4 + len(doc["rows"])


def test_base_on_page_6d(tmp_path):
    """The share of each 6d reading that comes from the base's area: none for the three upper
    faces (they see no page), some for the three lower ones, within [0, 1]; the table's
    reading changes are the albedo ratio's times the largest share."""
    out = tmp_path / "base"
    module = _load("base_on_page")
    assert module.main(["-o", str(out), "--grid", "1000", "--design", "6d"]) == 0
    (row,) = json.loads((out / "base_on_page.json").read_text(encoding="utf-8"))
    share = np.array(row["share"])
    assert np.all(share[:3] == 0.0) and np.all((share[3:] > 0.0) & (share[3:] < 1.0))
    assert row["share_max"] == share.max() and row["worst_patch"] == int(share.argmax())
    seen = [i for i in range(6) if i not in row["unobservable"]]
    assert row["share_max_observable"] == share[seen].max()
    white = row["reading_change_max"]["white"]
    assert white == pytest.approx((0.8 / 0.85 - 1.0) * share.max())
    (table,) = _tables((out / "base_on_page.md").read_text(encoding="utf-8"))
    assert table[2][0] == "6d"
