"""Tests of the procedural indoor rooms: form factors, radiosity energy balance, probe view."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from probeopt.lighting import EnvMap
from probeopt.lighting.outdoor import outdoor_environment
from probeopt.lighting.rooms import (
    Room,
    box_room,
    form_factor_point_polygon,
    random_room,
    room_radiance,
    uniform_albedo,
)
from probeopt.lighting.rooms._radiosity import (
    box_patches,
    exit_patch,
    form_factor_matrix,
    patch_faces,
)
from probeopt.sphere import azel_to_direction, fibonacci_grid

TOL_ROOM = {
    # Lambert's contour formula vs. the closed form for a parallel rectangle: both exact, float64.
    "form_factor_closed_form": 1e-12,
    # Row sums of a closed box: exact up to the rounding of ~4 n² arctangents.
    "row_sum": 1e-12,
    # The linear solve in float64 with condition number ~ 1 / (1 − ρ) <= 10.
    "solve": 1e-10,
    # Total exitance vs. Σ A E / (1 − ρ): it holds when Σ_i A_i F_ij = A_j (reciprocity), which the
    # receiver-averaged point-to-patch form factors satisfy only to discretisation error; 3 % at
    # n = 8 (the error is largest in patches along the box's edges).
    "energy_vs_closed_box": 0.03,
}

SIZE = jnp.array([5.0, 4.0, 3.0])
PROBE = jnp.array([2.0, 1.5, 1.2])


@pytest.fixture(scope="module")
def outdoor():
    sun = azel_to_direction(jnp.deg2rad(90.0), jnp.deg2rad(20.0))  # low in the East
    return outdoor_environment(sun, turbidity=jnp.asarray(3.0))


def ceiling_panel(n, radiance=30.0):
    """Emission (P, 3) with a 2 × 2 patch panel in the middle of the ceiling."""
    e = np.zeros((6 * n * n, 3))
    mid = n // 2
    for i in (mid - 1, mid):
        for j in (mid - 1, mid):
            e[n * n + i * n + j] = np.pi * radiance
    return jnp.asarray(e)


def closed(n, albedo, emission, outdoor):
    # One lamp that is off: the same pytree structure as `test_lamp_is_seen_directly` (one
    # compilation per n).
    return box_room(
        SIZE,
        PROBE,
        albedo=uniform_albedo(n, albedo),
        emission=emission,
        window=jnp.zeros(6 * n * n, dtype=bool),
        outdoor=outdoor,
        lamp_centres=jnp.array([[1.0, 1.0, 1.0]]),
        lamp_radii=jnp.array([0.1]),
        lamp_radiance=jnp.zeros((1, 3)),
        n_per_side=n,
    )


def test_point_polygon_form_factor_matches_closed_form():
    # Differential area at the origin facing +z, rectangle [0, a] × [0, b] at height c:
    # F = (1/2π)[A/√(1+A²) atan(B/√(1+A²)) + B/√(1+B²) atan(A/√(1+B²))], A = a/c, B = b/c.
    for a, b, c in [(1.0, 2.0, 1.0), (0.3, 0.2, 2.5), (4.0, 4.0, 0.5)]:
        poly = jnp.array([[0.0, 0, c], [a, 0, c], [a, b, c], [0, b, c]])
        ours = form_factor_point_polygon(jnp.zeros(3), jnp.array([0.0, 0, 1]), poly)
        aa, bb = a / c, b / c
        sa, sb = np.sqrt(1 + aa**2), np.sqrt(1 + bb**2)
        ref = (aa / sa * np.arctan(bb / sa) + bb / sb * np.arctan(aa / sb)) / (2 * np.pi)
        np.testing.assert_allclose(ours, ref, rtol=TOL_ROOM["form_factor_closed_form"])


def test_form_factor_rows_sum_to_one_and_are_nearly_reciprocal():
    n = 6
    ff = jax.jit(form_factor_matrix, static_argnums=1)(SIZE, n)
    np.testing.assert_allclose(ff.sum(axis=1), 1.0, atol=TOL_ROOM["row_sum"])
    faces = patch_faces(n)
    assert jnp.all(ff[faces[:, None] == faces[None, :]] == 0)
    areas = box_patches(SIZE, n)[3]
    flux = areas[:, None] * ff
    # Reciprocity A_i F_ij = A_j F_ji holds in aggregate per face pair to ~1 %.
    for f in range(6):
        for g in range(6):
            if f != g:
                a = float(flux[faces == f][:, faces == g].sum())
                b = float(flux[faces == g][:, faces == f].sum())
                assert abs(a / b - 1) < 0.01, (f, g, a, b)


def test_form_factor_symmetry_blocks_match_every_pair_directly():
    """The matrix assembled from 9 mirror-symmetric face-pair blocks equals the exact
    point-to-patch form factor computed for every (receiver point, patch) pair of a box with
    three different sides (no accidental symmetry) and odd n (a middle row maps to itself)."""
    from probeopt.lighting.rooms._radiosity import gauss_weights, receiver_points

    size, n = jnp.array([5.0, 3.5, 2.7]), 3
    corners, _, normals, _ = box_patches(size, n)
    points = receiver_points(size, n, 2)
    direct = form_factor_point_polygon(
        points[:, :, None, :], normals[:, None, None, :], corners[None, None]
    )  # (P, s, P)
    faces = patch_faces(n)
    reference = jnp.where(
        faces[:, None] == faces[None, :],
        0.0,
        jnp.einsum("s,psq->pq", jnp.asarray(gauss_weights(2)), direct),
    )
    ff = jax.jit(form_factor_matrix, static_argnums=1)(size, n)
    np.testing.assert_allclose(ff, reference, rtol=0, atol=TOL_ROOM["row_sum"])


@pytest.mark.slow
def test_window_bound_gives_the_same_room_and_guards_itself(outdoor):
    """`max_window_patches` only limits which pairs the window term looks up: a bound that
    holds gives the unbounded solve; one that does not raises instead of dropping windows.
    The windowless view (`seen_radiance(..., windows=False)`) matches `room_radiance`."""
    import equinox as eqx

    from probeopt.lighting.rooms._room import seen_radiance

    n = 4
    faces = patch_faces(n)
    window = jnp.asarray((faces == 3) & (np.arange(6 * n * n) % (n * n) < 3))  # 3 patches
    kwargs = dict(
        albedo=uniform_albedo(n, 0.5), emission=ceiling_panel(n), window=window,
        outdoor=outdoor, n_per_side=n,
    )  # fmt: skip
    full = box_room(SIZE, PROBE, **kwargs)
    bounded = box_room(SIZE, PROBE, max_window_patches=5, **kwargs)
    np.testing.assert_allclose(bounded.radiosity, full.radiosity, rtol=TOL_ROOM["solve"])
    assert float(jnp.max(full.radiosity)) > 0
    with pytest.raises(eqx.EquinoxRuntimeError, match="more window patches"):
        box_room(SIZE, PROBE, max_window_patches=2, **kwargs)
    with pytest.raises(ValueError, match="`max_window_patches`"):
        box_room(SIZE, PROBE, max_window_patches=-1, **kwargs)
    closed_room = closed(n, 0.5, ceiling_panel(n), outdoor)
    d = fibonacci_grid(500).directions
    np.testing.assert_array_equal(
        seen_radiance(closed_room, d, windows=False), room_radiance(closed_room, d)
    )
    with pytest.raises(eqx.EquinoxRuntimeError, match="has windows"):
        eqx.filter_jit(seen_radiance)(full, d, windows=False)


def test_furnace_room_is_exact(outdoor):
    # Every patch emits E and reflects ρ: B = E / (1 − ρ) exactly, because every row of F sums to 1.
    n = 4
    rho = jnp.array([0.3, 0.5, 0.8])
    emission = jnp.full((6 * n * n, 3), 10.0)
    room = closed(n, rho, emission, outdoor)
    np.testing.assert_allclose(
        room.radiosity, jnp.broadcast_to(10.0 / (1 - rho), room.radiosity.shape),
        rtol=TOL_ROOM["solve"],
    )  # fmt: skip


def test_black_walls_show_only_the_emitters(outdoor):
    n = 8
    emission = ceiling_panel(n)
    room = closed(n, 0.0, emission, outdoor)
    np.testing.assert_allclose(room.radiosity, emission, atol=TOL_ROOM["solve"])
    d = fibonacci_grid(2000).directions
    seen = room_radiance(room, d)
    lit = jnp.any(seen > 0, axis=-1)
    assert 0 < int(lit.sum()) < 2000
    np.testing.assert_allclose(seen[lit], 30.0, rtol=1e-12)  # the panel's radiance E / π
    assert jnp.all(d[lit][:, 2] > 0)  # only the ceiling lights up


def test_energy_balance_of_a_closed_room(outdoor):
    rho = 0.6
    errors = []
    for n in (4, 8):
        emission = ceiling_panel(n)
        room = closed(n, rho, emission, outdoor)
        areas = room.patch_areas
        leaving = areas @ room.radiosity
        emitted = areas @ room.emission
        # Power balance of the linear system: Σ A B = Σ A E + Σ ρ A H.
        reflected = areas @ (room.albedo * room.irradiance)
        np.testing.assert_allclose(leaving, emitted + reflected, rtol=TOL_ROOM["solve"])
        # Closed box: every emitted watt bounces until absorbed, Σ A B = Σ A E / (1 − ρ),
        # and the absorbed power Σ A (1 − ρ) H equals the emitted power.
        errors.append(float(jnp.max(jnp.abs(leaving * (1 - rho) / emitted - 1))))
        absorbed = areas @ ((1 - room.albedo) * room.irradiance)
        np.testing.assert_allclose(absorbed, emitted, rtol=TOL_ROOM["energy_vs_closed_box"])
        # No surface exceeds what the emitters allow.
        assert float(room.radiosity.max()) <= float(emission.max()) / (1 - rho) + 1e-9
    assert errors[1] < TOL_ROOM["energy_vs_closed_box"]
    assert errors[1] < errors[0]  # converges with refinement


def test_ceiling_lights_make_the_upper_hemisphere_brighter(outdoor):
    n = 8
    room = closed(n, 0.5, ceiling_panel(n), outdoor)
    grid = fibonacci_grid(4000)
    lum = room_radiance(room, grid.directions) @ jnp.array([0.2126, 0.7152, 0.0722])
    up = grid.directions[:, 2] > 0
    assert float(lum[up].mean()) > 1.5 * float(lum[~up].mean())
    assert float(lum[~up].min()) > 0  # the floor is lit by interreflection and the panel


def test_window_shows_outdoors_and_lets_in_a_sun_patch(outdoor):
    n = 8
    faces = patch_faces(n)
    # A window in the East wall (face 3), rows 3–5, columns 2–5.
    ij = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    in_rect = (ij[:, 0] >= 2) & (ij[:, 0] <= 5) & (ij[:, 1] >= 3) & (ij[:, 1] <= 5)
    window = jnp.asarray((faces == 3) & np.tile(in_rect, 6))
    room = box_room(
        SIZE, PROBE, albedo=uniform_albedo(n, 0.5), emission=jnp.zeros((6 * n * n, 3)),
        window=window, outdoor=outdoor, n_per_side=n,
    )  # fmt: skip
    # Looking through the window the probe sees the outdoor radiance itself.
    _, centres, _, _ = box_patches(SIZE, n)
    w = int(jnp.argmax(window))
    d = (centres[w] - PROBE) / jnp.linalg.norm(centres[w] - PROBE)
    np.testing.assert_allclose(room_radiance(room, d), outdoor.radiance(d), rtol=1e-12)
    # The sun (East, 20° up) enters: some floor patches get direct sun, others none, and a
    # sunlit patch is one whose ray towards the sun leaves through the window.
    floor = faces == 0
    b_floor = room.radiosity[floor] @ jnp.array([0.2126, 0.7152, 0.0722])
    assert float(b_floor.max()) > 5 * float(jnp.median(b_floor))
    k = int(jnp.argmax(b_floor))
    patch, _ = exit_patch(SIZE, n, centres[floor][k], outdoor.sun.direction)
    assert bool(window[patch])
    # Energy: light enters only through the window; nothing is created.
    assert jnp.all(room.radiosity >= 0)
    areas = room.patch_areas
    sun_in = float(areas[floor] @ (room.irradiance[floor] @ jnp.array([0.2126, 0.7152, 0.0722])))
    window_area = float(areas[window].sum())
    # Everything that arrives entered through the window: at most (E_sun + sky) per m² of it,
    # amplified by interreflection at most 1 / (1 − ρ).
    e_max = float(outdoor.sun.irradiance[1] + jnp.pi * outdoor.radiance(d)[1] * 10)
    assert sun_in < window_area * e_max / (1 - 0.5)


def test_lamp_is_seen_directly(outdoor):
    n = 4
    centre = jnp.array([[3.5, 2.5, 2.0]])
    room = box_room(
        SIZE, PROBE, albedo=uniform_albedo(n, 0.5), emission=jnp.zeros((6 * n * n, 3)),
        window=jnp.zeros(6 * n * n, dtype=bool), outdoor=outdoor, lamp_centres=centre,
        lamp_radii=jnp.array([0.1]), lamp_radiance=jnp.array([[100.0, 90.0, 80.0]]), n_per_side=n,
    )  # fmt: skip
    d = (centre[0] - PROBE) / jnp.linalg.norm(centre[0] - PROBE)
    np.testing.assert_allclose(room_radiance(room, d), [100.0, 90.0, 80.0])
    # Lamp power Φ = 4π² r² L lands on the walls, which reflect ρ of every bounce:
    # Σ A B = ρ Φ / (1 − ρ) in a closed box (= Φ for ρ = 0.5).
    power = 4 * np.pi**2 * 0.1**2 * np.array([100.0, 90.0, 80.0])
    np.testing.assert_allclose(
        room.patch_areas @ room.radiosity, power * 0.5 / (1 - 0.5),
        rtol=TOL_ROOM["energy_vs_closed_box"],
    )  # fmt: skip


def test_random_room_is_deterministic_and_varied():
    a = random_room(jax.random.key(7), n_per_side=6)
    b = random_room(jax.random.key(7), n_per_side=6)
    c = random_room(jax.random.key(8), n_per_side=6)
    assert isinstance(a, Room)
    np.testing.assert_array_equal(a.radiosity, b.radiosity)
    np.testing.assert_array_equal(a.probe, b.probe)
    assert not np.allclose(a.size, c.size)
    for room in (a, c):
        lo = 0.5 - 1e-12
        assert jnp.all(room.probe >= lo) and jnp.all(room.probe <= room.size - lo)
        assert jnp.all(
            (room.size >= jnp.array([3.0, 3.0, 2.4])) & (room.size <= jnp.array([10.0, 10.0, 4.0]))
        )
        assert jnp.all(jnp.isfinite(room.radiosity)) and jnp.all(room.radiosity >= 0)
        # At least one emitter is on.
        assert float(room.emission.max()) > 0 or float(room.lamp_radiance.max()) > 0
        assert jnp.all((room.albedo <= 0.95) & ((room.albedo >= 0.18) | room.window[:, None]))


@pytest.mark.slow
def test_passing_outdoor_changes_no_other_draw():
    """`outdoor` comes from a key of its own: with or without it, the room's box, probe,
    surfaces, panels, lamps and windows are the same draws (a regression of the key consumed
    only when `outdoor` is None, which shifted every later draw)."""
    key = jax.random.key(11)
    drawn = random_room(key, n_per_side=6)
    given = random_room(key, outdoor=outdoor_environment(jnp.array([0.0, 0.0, 1.0])), n_per_side=6)
    for field in (
        "size", "probe", "albedo", "emission", "window", "lamp_centres", "lamp_radii",
        "lamp_radiance",
    ):  # fmt: skip
        np.testing.assert_array_equal(getattr(given, field), getattr(drawn, field), err_msg=field)
    # The outdoors itself does differ, and with it the light the room receives.
    assert not np.allclose(given.outdoor.sun_direction, drawn.outdoor.sun_direction)
    if bool(jnp.any(drawn.window)):
        assert not np.allclose(given.irradiance, drawn.irradiance)
    # Vmapped over keys (as `IndoorPrior` draws rooms) the same holds for every key.
    keys = jax.random.split(key, 3)
    outdoor = outdoor_environment(jnp.array([0.6, 0.0, 0.8]))
    rooms = jax.vmap(lambda k: random_room(k, n_per_side=4))(keys)
    rooms_given = jax.vmap(lambda k: random_room(k, outdoor=outdoor, n_per_side=4))(keys)
    np.testing.assert_array_equal(rooms.probe, rooms_given.probe)
    np.testing.assert_array_equal(rooms.window, rooms_given.window)


def test_room_to_envmap():
    room = random_room(jax.random.key(3), n_per_side=6)
    env = room.to_envmap(16)
    assert isinstance(env, EnvMap)
    assert env.radiance.shape == (16, 32, 3)
    assert bool(jnp.all(jnp.isfinite(env.radiance)))
    # Without the sun disk the map is the point-sampled radiance itself.
    plain = room.to_envmap(16, include_sun_disk=False)
    np.testing.assert_allclose(
        plain.radiance, room_radiance(room, env.directions).astype(jnp.float32), rtol=1e-6
    )
