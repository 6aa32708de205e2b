"""Radiosity in an empty box room: patch geometry, exact point-to-patch form factors, ray exits.

The box is [0, W] × [0, D] × [0, H] in the ENU frame (x East, y North, z Up). Its six faces are,
in order: floor (z = 0), ceiling (z = H), west (x = 0), east (x = W), south (y = 0), north
(y = D), each cut into n × n patches; patch index = face · n² + i · n + j with i along the face's
u axis and j along its v axis (see `FACES`). A convex empty box needs no visibility term.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

#: Per face: (fixed axis, fixed at the far wall?, u axis, v axis).
FACES = ((2, 0, 0, 1), (2, 1, 0, 1), (0, 0, 1, 2), (0, 1, 1, 2), (1, 0, 0, 2), (1, 1, 0, 2))
FACE_NAMES = ("floor", "ceiling", "west", "east", "south", "north")

_EYE = np.eye(3)


def _face_point(size: Array, face: int, u: Array, v: Array) -> Array:
    """Points (…, 3) on `face` at face coordinates (u, v) in metres."""
    fixed, far, ua, va = FACES[face]
    lead = (1,) * u.ndim + (3,)
    base = (far * size[fixed] * jnp.asarray(_EYE[fixed])).reshape(lead)
    e_u, e_v = jnp.asarray(_EYE[ua]).reshape(lead), jnp.asarray(_EYE[va]).reshape(lead)
    return base + u[..., None] * e_u + v[..., None] * e_v


def face_normals() -> np.ndarray:
    """Inward unit normals of the six faces, shape (6, 3)."""
    return np.stack([(1.0 - 2.0 * far) * _EYE[fixed] for fixed, far, _, _ in FACES])


def box_patches(
    size: Float[Array, "3"], n: int
) -> tuple[Float[Array, "p 4 3"], Float[Array, "p 3"], Float[Array, "p 3"], Float[Array, " p"]]:
    """The 6 n² patches of the box: corners (in order around each patch), centres, inward
    normals and areas (m²).

    **Arguments:**

    - `size`: (W, D, H) in metres, shape `(3,)`.
    - `n`: patches per face side (static).

    **Returns:** `(corners (P, 4, 3), centres (P, 3), normals (P, 3), areas (P,))`, P = 6 n².
    """
    grid = (np.arange(n) + 0.5) / n
    corner_uv = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]) / n
    corners, centres, areas = [], [], []
    for f, (_, _, ua, va) in enumerate(FACES):
        lu, lv = size[ua], size[va]
        ii, jj = np.meshgrid(grid, grid, indexing="ij")
        cu, cv = jnp.asarray(ii.reshape(-1)), jnp.asarray(jj.reshape(-1))
        centres.append(_face_point(size, f, cu * lu, cv * lv))
        ku = (cu[:, None] + jnp.asarray(corner_uv[None, :, 0])) * lu
        kv = (cv[:, None] + jnp.asarray(corner_uv[None, :, 1])) * lv
        corners.append(_face_point(size, f, ku, kv))
        areas.append(jnp.full(n * n, lu * lv / (n * n)))
    normals = np.repeat(face_normals(), n * n, axis=0)
    return (
        jnp.concatenate(corners),
        jnp.concatenate(centres),
        jnp.asarray(normals),
        jnp.concatenate(areas),
    )


def patch_faces(n: int) -> np.ndarray:
    """Face index of every patch, shape (6 n²,)."""
    return np.repeat(np.arange(6), n * n)


def _safe_unit(v: Array) -> tuple[Array, Array]:
    n2 = jnp.sum(v * v, axis=-1, keepdims=True)
    ok = n2 > 0
    norm = jnp.sqrt(jnp.where(ok, n2, 1.0))
    return jnp.where(ok, v / norm, 0.0), norm[..., 0]


def form_factor_point_polygon(
    points: Float[Array, "*#b 3"],
    normals: Float[Array, "*#b 3"],
    polygons: Float[Array, "*#b k 3"],
) -> Float[Array, "..."]:
    """Exact form factor from a differential area to a planar polygon (no occlusion).

    Lambert's contour formula: F = |Σ_k γ_k n · (a_k × a_{k+1}) / |a_k × a_{k+1}|| / (2π), with
    a_k = (v_k − x) / |v_k − x| and γ_k = ∠(a_k, a_{k+1}). It equals ∫_poly cos θ_x dω / π for a
    polygon wholly in front of the point.

    **Arguments:**

    - `points`: x, shape `(*b, 3)`, metres.
    - `normals`: unit normals at x, shape `(*b, 3)`.
    - `polygons`: vertices v_k in order, shape `(*b, k, 3)`; the `*b` axes broadcast.

    **Returns:** F ∈ [0, 1], shape `(*b)` (broadcast).
    """
    a, _ = _safe_unit(polygons - points[..., None, :])
    b = jnp.roll(a, -1, axis=-2)
    cross = jnp.cross(a, b)
    c_hat, c_norm = _safe_unit(cross)
    gamma = jnp.arctan2(c_norm, jnp.sum(a * b, axis=-1))
    total = jnp.sum(gamma * jnp.sum(c_hat * normals[..., None, :], axis=-1), axis=-1)
    return jnp.abs(total) / (2.0 * jnp.pi)


def receiver_points(size: Float[Array, "3"], n: int, samples: int) -> Float[Array, "p s 3"]:
    """`samples`² Gauss–Legendre points inside every patch (shape (P, samples², 3)), used to
    average point-to-patch quantities over the receiving patch."""
    x, _ = np.polynomial.legendre.leggauss(samples)
    offs = np.stack(np.meshgrid(0.5 * x, 0.5 * x, indexing="ij"), axis=-1).reshape(-1, 2) / n
    grid = (np.arange(n) + 0.5) / n
    out = []
    for f, (_, _, ua, va) in enumerate(FACES):
        ii, jj = np.meshgrid(grid, grid, indexing="ij")
        cu = jnp.asarray(ii.reshape(-1, 1) + offs[None, :, 0])
        cv = jnp.asarray(jj.reshape(-1, 1) + offs[None, :, 1])
        out.append(_face_point(size, f, cu * size[ua], cv * size[va]))
    return jnp.concatenate(out)


def gauss_weights(samples: int) -> np.ndarray:
    """Weights (samples²,) of `receiver_points`, summing to 1 (an average over the patch)."""
    _, w = np.polynomial.legendre.leggauss(samples)
    return (np.outer(w, w) / 4.0).reshape(-1)


def _mirror_index(face: int, mirror: tuple[bool, bool, bool], n: int) -> tuple[int, np.ndarray]:
    """The image of `face` under the box's mirrors x → size − x on the axes in `mirror`: the
    image face, and for each patch of `face` (in order) its image patch's index in that face."""
    fixed, far, ua, va = FACES[face]
    image = FACES.index((fixed, far ^ int(mirror[fixed]), ua, va))
    i, j = np.divmod(np.arange(n * n), n)
    i = n - 1 - i if mirror[ua] else i
    j = n - 1 - j if mirror[va] else j
    return image, i * n + j


@functools.cache
def _face_pair_blocks(n: int) -> tuple[list[tuple[int, int]], np.ndarray]:
    """The box's 30 non-coplanar ordered face pairs fall into 9 orbits of its mirror symmetry
    (3 opposite, 6 adjacent pairs of axes). Returns one representative (receiver face, source
    face) per orbit, and an index array G (P, P) into the stacked representative blocks
    (flattened, with a trailing zero for coplanar pairs) such that F = blocks.ravel()[G]."""
    lo = {fixed: FACES.index((fixed, 0, ua, va)) for fixed, _, ua, va in FACES}
    reps = [(lo[a], lo[a] + 1) for a in (2, 0, 1)]
    reps += [(lo[a], lo[b]) for a in (2, 0, 1) for b in (2, 0, 1) if a != b]
    block = n * n
    p = 6 * block
    gather = np.full((p, p), len(reps) * block * block, dtype=np.int64)
    for r, (f0, g0) in enumerate(reps):
        for mirror in np.ndindex(2, 2, 2):
            flags = tuple(bool(m) for m in mirror)
            f, fi = _mirror_index(f0, flags, n)
            g, gi = _mirror_index(g0, flags, n)
            # F[f·n² + fi[a], g·n² + gi[b]] = block_r[a, b] (mirror images are equal).
            rows = f * block + fi[:, None]
            cols = g * block + gi[None, :]
            gather[rows, cols] = (
                r * block * block + np.arange(block)[:, None] * block + np.arange(block)[None, :]
            )
    return reps, gather


def form_factor_matrix(size: Float[Array, "3"], n: int, samples: int = 2) -> Float[Array, "p p"]:
    """Patch-to-patch form factors F_ij of the box, averaged over `samples`² points of patch i.

    F_ij = (1 / A_i) ∫_{A_i} F_{dA→j} dA with the exact point-to-patch `form_factor_point_polygon`
    and a Gauss–Legendre rule on the receiver. Coplanar pairs are 0. Every row sums to 1 up to
    rounding (the box is closed: the other five faces tile the hemisphere of any interior point).

    The box's mirror symmetries (x → W − x, y → D − y, z → H − z) map the receiver rule and the
    patches onto themselves, so only 9 of the 30 non-coplanar face-pair blocks are computed and
    the rest are their mirror images (a quarter of the work).

    **Arguments:**

    - `size`: (W, D, H), metres. `n`: patches per side; `samples`: receiver rule (static).

    **Returns:** F, shape `(P, P)`.
    """
    corners, _, normals, _ = box_patches(size, n)
    points = receiver_points(size, n, samples)
    weights = jnp.asarray(gauss_weights(samples))
    reps, gather = _face_pair_blocks(n)
    block = n * n

    def one(args):
        pts, normal, polygons = args  # (n², s, 3), (3,), (n², 4, 3)
        ff = form_factor_point_polygon(
            pts[:, :, None, :],
            jnp.broadcast_to(normal, pts.shape)[:, :, None, :],
            polygons[None, None],
        )  # (n², s, n²)
        return jnp.einsum("s,asb->ab", weights, ff)

    receiver = np.asarray([f for f, _ in reps])
    source = np.asarray([g for _, g in reps])
    # One block at a time (lax.map) bounds the memory of the (n², s, n², 4, 3) contour terms.
    blocks = jax.lax.map(
        one,
        (
            points.reshape(6, block, *points.shape[1:])[receiver],
            normals[receiver * block],
            corners.reshape(6, block, 4, 3)[source],
        ),
    )
    flat = jnp.concatenate([blocks.reshape(-1), jnp.zeros(1, blocks.dtype)])
    return flat[jnp.asarray(gather)]


def exit_patch(
    size: Float[Array, "3"],
    n: int,
    origins: Float[Array, "*b 3"],
    directions: Float[Array, "*b 3"],
) -> tuple[Int[Array, "*b"], Float[Array, "*b"]]:
    """Where rays from inside the box leave it: the patch index and the distance.

    t = min_a t_a with t_a = (bound_a − o_a) / d_a, bound_a = size_a for d_a > 0 and 0 for
    d_a < 0 (axes with d_a = 0 never exit). The hit point's face coordinates give the patch.

    **Arguments:**

    - `size`: (W, D, H), metres. `n`: patches per side (static).
    - `origins`: points inside the box, shape `(*b, 3)`; `directions`: unit, shape `(*b, 3)`.

    **Returns:** `(patch index (*b), distance t (*b) in metres)`.
    """
    pos = directions > 0
    moving = directions != 0
    bound = jnp.where(pos, size.reshape((1,) * (pos.ndim - 1) + (3,)), 0.0)
    t_axis = jnp.where(moving, (bound - origins) / jnp.where(moving, directions, 1.0), jnp.inf)
    axis = jnp.argmin(t_axis, axis=-1)
    t = jnp.min(t_axis, axis=-1)
    hit = origins + t[..., None] * directions
    far = jnp.take_along_axis(pos, axis[..., None], axis=-1)[..., 0]
    # Face from (axis, far): z → floor/ceiling (0/1), x → west/east (2/3), y → south/north (4/5).
    face = jnp.asarray([2, 4, 0])[axis] + far.astype(int)
    u_axis = jnp.asarray([f[2] for f in FACES])[face]
    v_axis = jnp.asarray([f[3] for f in FACES])[face]
    u = jnp.take_along_axis(hit, u_axis[..., None], axis=-1)[..., 0] / size[u_axis]
    v = jnp.take_along_axis(hit, v_axis[..., None], axis=-1)[..., 0] / size[v_axis]
    i = jnp.clip(jnp.floor(u * n).astype(int), 0, n - 1)
    j = jnp.clip(jnp.floor(v * n).astype(int), 0, n - 1)
    return face * n * n + i * n + j, t


def sphere_irradiance(
    points: Float[Array, "*b 3"],
    normals: Float[Array, "*b 3"],
    centres: Float[Array, "l 3"],
    radii: Float[Array, " l"],
    radiance: Float[Array, "l 3"],
) -> Float[Array, "*b 3"]:
    """Irradiance from uniformly emitting spheres (lamps), E = Σ_l π L_l (r_l / d_l)² max(cos β, 0).

    Exact for a sphere wholly above the receiver's tangent plane (β the angle between the normal
    and the direction to the centre, d the distance); spheres do not occlude each other.

    **Returns:** E, shape `(*b, 3)`, W/m².
    """
    lead = (1,) * (points.ndim - 1)
    delta = centres.reshape(lead + centres.shape) - points[..., None, :]
    d2 = jnp.sum(delta * delta, axis=-1)
    unit, _ = _safe_unit(delta)
    cos = jnp.maximum(jnp.sum(unit * normals[..., None, :], axis=-1), 0.0)
    return jnp.pi * ((radii.reshape(lead + radii.shape) ** 2 / d2) * cos) @ radiance
