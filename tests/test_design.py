"""ProbeDesign, the design file format and the presets."""

import json
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.spatial
from helpers import random_directions

from probeopt.design import (
    PRESET_NAMES,
    SCHEMA,
    DesignFileError,
    Metadata,
    ProbeDesign,
    UnmeasuredCellWarning,
    cell_summary,
    coulomb_energy,
    design_to_json,
    load_design,
    minimal_energy_code,
    preset,
    save_design,
)
from probeopt.partition import mean_directions, voronoi_topology

# Published minimal Thomson energies (Wales et al., Cambridge Cluster Database; Wikipedia's
# "Thomson problem" table), to the 9 decimals printed there.
THOMSON = {12: 49.165253058, 14: 69.306363297, 32: 412.261274651}


def _write(tmp_path, obj, name="d.json"):
    path = tmp_path / name
    path.write_text(json.dumps(obj))
    return path


# --- presets ------------------------------------------------------------------------------


@pytest.mark.parametrize("n", sorted(THOMSON))
def test_minimal_energy_code_reaches_published_minimum(n):
    u = minimal_energy_code(n)
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, atol=1e-14)
    # 1e-9: the table's printed precision.
    assert abs(coulomb_energy(u) - THOMSON[n]) < 1e-9


def test_6d_is_the_cube():
    d = np.asarray(preset("6d").directions)
    assert sorted(map(tuple, d.round(12).tolist())) == sorted(
        map(tuple, np.concatenate([np.eye(3), -np.eye(3)]).tolist())
    )


def test_14d_is_the_thomson_code():
    d = np.asarray(preset("14d").directions)
    assert d.shape == (14, 3)
    assert abs(coulomb_energy(d) - THOMSON[14]) < 1e-9


def test_14d_indoor_is_denser_above():
    d = np.asarray(preset("14d-indoor").directions)
    up, down = d[d[:, 2] > 0], d[d[:, 2] < 0]
    assert len(up) == 10 and len(down) == 4
    # Evenly spread within each part: nearest-neighbour angles vary little within the part.
    for part in (up, down):
        cos = part @ part.T
        np.fill_diagonal(cos, -1.0)
        nn = np.arccos(np.clip(cos.max(axis=1), -1, 1))
        assert nn.min() / nn.max() > 0.8
    # Denser above: upper cells are smaller on average than lower ones.
    areas = scipy.spatial.SphericalVoronoi(d).calculate_areas()
    assert areas[d[:, 2] > 0].mean() < areas[d[:, 2] < 0].mean()


def test_110d_is_uniform():
    d = np.asarray(preset("110d").directions)
    areas = scipy.spatial.SphericalVoronoi(d).calculate_areas()
    assert d.shape == (110, 3)
    assert areas.max() / areas.min() < 1.25


@pytest.mark.parametrize("name", [n for n in PRESET_NAMES if n != "14d-outdoor"])
def test_presets_are_valid_and_deterministic(name):
    a, b = preset(name), preset(name)
    assert a.name == name
    np.testing.assert_array_equal(np.asarray(a.directions), np.asarray(b.directions))
    np.testing.assert_allclose(
        np.asarray(a.normals),
        np.asarray(mean_directions(a.directions, voronoi_topology(np.asarray(a.directions)))),
        atol=1e-14,
    )


def test_outdoor_preset_needs_a_place():
    with pytest.raises(ValueError, match="14d-outdoor"):
        preset("14d-outdoor")
    with pytest.raises((ValueError, TypeError), match="nope"):  # TypeError: runtime jaxtyping
        preset("nope")


# --- the pytree ---------------------------------------------------------------------------


def test_design_is_a_pytree_with_static_metadata():
    design = preset("6d")
    leaves = jax.tree_util.tree_leaves(design)
    assert len(leaves) == 2  # directions and normals; name and metadata are static
    hash(design.provenance)

    @eqx.filter_jit
    def total(d):
        return jnp.sum(d.directions * d.normals)

    np.testing.assert_allclose(total(design), 6.0)
    moved = eqx.tree_at(lambda d: d.normals, design, -design.normals)
    assert moved.name == "6d" and float(total(moved)) == pytest.approx(-6.0)


def test_default_normals_need_concrete_directions():
    d = preset("6d").directions

    @jax.jit
    def f(x):
        return ProbeDesign(x).normals

    with pytest.raises(ValueError, match="`normals` must be given"):
        f(d)


def test_bad_shapes_rejected():
    with pytest.raises(ValueError, match=r"shape \(k, 3\) with k >= 4, got \(3, 3\)"):
        ProbeDesign(np.eye(3))
    with pytest.raises((ValueError, TypeError), match="normals"):  # TypeError: jaxtyping hook
        ProbeDesign(np.asarray(preset("6d").directions), np.eye(3))


def test_metadata_is_frozen_and_compares_by_content():
    m = Metadata({"a": [1, {"b": 2.0}], "c": None})
    assert m == {"a": [1, {"b": 2.0}], "c": None}
    assert hash(m) == hash(Metadata({"c": None, "a": [1, {"b": 2.0}]}))
    assert m.to_json() == {"a": [1, {"b": 2.0}], "c": None}
    with pytest.raises(TypeError):
        m["a"] = 3  # type: ignore[index]
    with pytest.raises(ValueError, match="finite JSON"):
        Metadata({"x": float("nan")})


# --- the file format ----------------------------------------------------------------------


def test_minimal_hand_written_file(tmp_path):
    rng = np.random.default_rng(1)
    d = random_directions(rng, 9)
    design = load_design(_write(tmp_path, {"schema": SCHEMA, "directions": d.tolist()}))
    assert design.k == 9 and design.name == "d"
    np.testing.assert_allclose(
        np.asarray(design.normals),
        np.asarray(mean_directions(d, voronoi_topology(d))),
        atol=1e-14,
    )


def test_round_trip_is_exact(tmp_path):
    design = ProbeDesign(
        np.asarray(preset("14d").directions),
        name="mine",
        prior={"kind": "indoor", "k": 14},
        provenance={"seed": 3},
    )
    path = tmp_path / "out.json"
    save_design(design, path)
    back = load_design(path)
    np.testing.assert_array_equal(np.asarray(back.directions), np.asarray(design.directions))
    np.testing.assert_array_equal(np.asarray(back.normals), np.asarray(design.normals))
    assert back.name == "mine" and back.prior == {"kind": "indoor", "k": 14}
    assert back.provenance == {"seed": 3}
    assert design_to_json(back) == json.loads(path.read_text(encoding="utf-8"))
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]  # no temp file left


def _good():
    return preset("6d")


BAD_FILES = {
    "k < 4": (
        {"schema": SCHEMA, "directions": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]},
        "k >= 4",
    ),
    "wrong schema": ({"schema": "probeopt.design/9", "directions": [[1, 0, 0]]}, "`schema`"),
    "unknown key": (
        {"schema": SCHEMA, "directions": np.eye(3).tolist() * 2, "normal": []},
        "unknown key 'normal'",
    ),
    "not triples": ({"schema": SCHEMA, "directions": [[1, 0], [0, 1]]}, "triples"),
    "non-unit": (
        {
            "schema": SCHEMA,
            "directions": [[2, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
        },
        r"directions\[0\]` must be a unit vector",
    ),
    "coincident": (
        {
            "schema": SCHEMA,
            "directions": [
                [1, 0, 0],
                [1, 0, 0],
                [-1, 0, 0],
                [0, 1, 0],
                [0, -1, 0],
                [0, 0, 1],
                [0, 0, -1],
            ],
        },
        "within 1e-06 rad|coincid",
    ),
    "one hemisphere": (
        {
            "schema": SCHEMA,
            "directions": [[0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0.6, 0.0, 0.8]],
        },
        "hemisphere",
    ),
    "normals count": (
        {
            "schema": SCHEMA,
            "directions": np.concatenate([np.eye(3), -np.eye(3)]).tolist(),
            "normals": [[0, 0, 1]],
        },
        "one vector per direction",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_files_rejected(tmp_path, case):
    obj, message = BAD_FILES[case]
    path = _write(tmp_path, obj)
    with pytest.raises(DesignFileError, match=message) as info:
        load_design(path)
    assert str(path) in str(info.value)


def test_non_finite_and_broken_json_rejected(tmp_path):
    path = tmp_path / "nan.json"
    path.write_text('{"schema": "probeopt.design/1", "directions": [[NaN, 0, 0]]}')
    with pytest.raises(DesignFileError, match="NaN"):
        load_design(path)
    path.write_text('{"schema": "probeopt.design/1", "directions": [[1, 0, 0]')
    with pytest.raises(DesignFileError, match="not valid JSON"):
        load_design(path)
    with pytest.raises(DesignFileError, match="no such design file"):
        load_design(tmp_path / "missing.json")


def test_normal_far_from_its_cell_warns(tmp_path):
    d = np.concatenate([np.eye(3), -np.eye(3)])
    n = d.copy()
    n[0] = [0.0, 0.0, -1.0]  # cell +x seen from a patch facing down: most of it at > 90°
    obj = {"schema": SCHEMA, "directions": d.tolist(), "normals": n.tolist()}
    with pytest.warns(UnmeasuredCellWarning, match="cells 0"):
        load_design(_write(tmp_path, obj))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_design(_write(tmp_path, {"schema": SCHEMA, "directions": d.tolist()}, "ok.json"))


# --- the cell summary (what `info` prints) --------------------------------------------------


@pytest.mark.parametrize("k", [4, 7, 14, 60, 200])
def test_cell_summary_matches_scipy(k):
    rng = np.random.default_rng(k)
    d = random_directions(rng, k)
    summary = cell_summary(ProbeDesign(d))
    areas = np.array([c["solid_angle_sr"] for c in summary["cells"]])
    # 1e-9: the acceptance bound; both are closed forms in float64.
    np.testing.assert_allclose(
        areas, scipy.spatial.SphericalVoronoi(d).calculate_areas(), atol=1e-9
    )
    assert abs(summary["total_solid_angle_sr"] - 4 * np.pi) < 1e-9


# --- 14d-outdoor ----------------------------------------------------------------------------


def test_outdoor_preset_follows_the_sun_path():
    from probeopt.design import outdoor_preset
    from probeopt.solar import local_sun_path

    lat, lon, date = 47.3769, 8.5417, "2026-06-21"
    design = outdoor_preset(lat, lon, date)
    d = np.asarray(design.directions)
    sun = np.asarray(local_sun_path(lat, lon, date, step_minutes=2.0).directions)
    # The first 9 directions lie on the daylight arc (within the 2-minute sampling chord).
    dist_to_path = np.degrees(np.arccos(np.clip((d @ sun.T).max(axis=1), -1, 1)))
    assert np.all(dist_to_path[:9] < 0.3)
    assert np.all(dist_to_path[9:] > 10.0)  # the rest cover the remainder of the sphere
    # Cells along the path are finer than the rest.
    areas = scipy.spatial.SphericalVoronoi(d).calculate_areas()
    assert areas[:9].mean() < 0.7 * areas[9:].mean()
    assert design.prior["kind"] == "sunpath" and design.prior["dates"] == (date,)


def test_outdoor_preset_hours_and_polar_cases():
    from probeopt.design import outdoor_preset

    morning = outdoor_preset(47.3769, 8.5417, "2026-06-21", hours=(6.0, 10.0), tz="Europe/Zurich")
    east = np.asarray(morning.directions)[:9, 0]
    assert np.all(east > 0)  # the morning sun is in the East
    outdoor_preset(78.0, 15.0, "2026-06-21")  # polar day: a closed arc
    with pytest.raises(ValueError, match="no daylight"):
        outdoor_preset(78.0, 15.0, "2026-12-21")
