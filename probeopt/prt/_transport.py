"""Transport precomputation: t_m(x) = (1/π) ∫ V(x, ω)(n·ω)⁺ B_m(ω) dω, plus interreflections."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

from .._progress import progress_bar
from ..fabricate import ray_intersector
from ..model import AbstractBasis
from ..sphere import cosine_fibonacci
from ._bounces import Gather, hit_barycentrics
from ._mesh import check_manifold

#: Rays per Embree call: large enough to amortise the call, small enough for memory.
CHUNK_RAYS = 1 << 18


class Transport(eqx.Module):
    """Precomputed radiance transport at v surface points for an m-function lighting basis.

    - `points`: (v, 3) surface points, the mesh's units and frame (ENU).
    - `normals`: (v, 3) unit normals, ENU.
    - `bounces`: (b, v, m); ``bounces[0]`` is the direct transport
      t_{0,m}(x) = (1/π) ∫ V(x, ω)(n·ω)⁺ B_m(ω) dω (V ≡ 1 when unshadowed), ``bounces[j]`` the
      j-th interreflection with the albedos factored out, so that a diffuse point of albedo ρ
      in a scene of uniform albedo ρ_s reflects L_o = ρ Σ_j ρ_s^j Σ_m t_{j,m} c_m.
    """

    points: Float[Array, "v 3"]
    normals: Float[Array, "v 3"]
    bounces: Float[Array, "b v m"]

    def __check_init__(self):
        v = self.bounces.shape[1]
        if self.points.shape != (v, 3) or self.normals.shape != (v, 3):
            raise ValueError(
                f"`points` and `normals` must have shape ({v}, 3) to match `bounces` "
                f"{tuple(self.bounces.shape)}, got {tuple(self.points.shape)} and "
                f"{tuple(self.normals.shape)}"
            )

    @property
    def size(self) -> int:
        """The number of basis functions m."""
        return self.bounces.shape[2]

    def radiance(
        self,
        coefficients: Float[ArrayLike, " m *c"],
        *,
        albedo: float | Float[ArrayLike, "..."] = 1.0,
        scene_albedo: float | Float[ArrayLike, "..."] = 0.0,
    ) -> Float[Array, "v ..."]:
        """Outgoing radiance L_o(x) = ρ Σ_j ρ_s^j Σ_m t_{j,m}(x) c_m.

        **Arguments:**

        - `coefficients`: c_m, (m,) or (m, 3) RGB, in the basis's units (radiance for the
          probe basis).
        - `albedo`: ρ of the shaded points: a scalar, (3,), (v,) or (v, 3).
        - `scene_albedo`: ρ_s of the interreflecting scene: a scalar or (3,) (RGB needs (m, 3)
          coefficients). Ignored when there are no interreflection terms.

        **Returns:** (v,) or (v, 3), the units of the coefficients' radiance.
        """
        c = jnp.asarray(coefficients)
        b, v, m = self.bounces.shape
        if c.ndim not in (1, 2) or c.shape[0] != m:
            raise ValueError(f"`coefficients` must have shape ({m},) or ({m}, c), got {c.shape}")
        per = jnp.tensordot(self.bounces, c, axes=((2,), (0,)))  # (b, v, *c)
        rs = jnp.asarray(scene_albedo, dtype=per.dtype)
        powers = jnp.arange(b, dtype=per.dtype)
        if rs.ndim == 0:
            weights = (rs**powers).reshape((b,) + (1,) * (per.ndim - 1))
        elif rs.shape == (3,) and c.ndim == 2 and c.shape[1] == 3:
            weights = (rs[None, :] ** powers[:, None]).reshape(b, 1, 3)
        else:
            raise ValueError(
                f"`scene_albedo` must be a scalar or (3,) with (m, 3) coefficients, got {rs.shape}"
            )
        out = jnp.sum(weights * per, axis=0)
        rho = jnp.asarray(albedo, dtype=out.dtype)
        if rho.ndim == 0:
            return rho * out
        if rho.shape == (3,):  # RGB albedo: RGB output even for scalar coefficients
            return rho[None, :] * (out if out.ndim == 2 else out[:, None])
        if rho.shape == (v,):
            return rho.reshape((v,) + (1,) * (out.ndim - 1)) * out
        if rho.shape == (v, 3):
            return rho * (out if out.ndim == 2 else out[:, None])
        raise ValueError(f"`albedo` must be a scalar, (3,), ({v},) or ({v}, 3), got {rho.shape}")


def _as_points(name: str, x, default) -> np.ndarray:
    a = np.asarray(default if x is None else x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise ValueError(f"`{name}` must have shape (v, 3) with v >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` must be finite")
    return a


def precompute_transport(
    mesh,
    basis: AbstractBasis,
    *,
    points: Float[ArrayLike, "v 3"] | None = None,
    normals: Float[ArrayLike, "v 3"] | None = None,
    ground=None,
    shadowed: bool = True,
    bounces: int = 0,
    n_directions: int = 256,
    key: PRNGKeyArray,
    progress=None,
    ray_offset: float = 1e-4,
) -> Transport:
    """Precompute the transport of a diffuse mesh lit by distant light in ``basis``.

    Direct: t_{0,m}(x) = (1/π) ∫ V(x, ω)(n·ω)⁺ B_m(ω) dω. Unshadowed (``shadowed=False``) it is
    the basis's closed form (exact: C_i(n)/π for the probe, (Â_l/π) Y_lm(n) for SH). Shadowed,
    V is found by casting rays (Embree `intersects_any`) along the directions the basis asks for
    (`AbstractBasis.sample`: per-cell stratified samples for `CellBasis`, about s =
    ``n_directions`` per hemisphere; s cosine-weighted Fibonacci directions for `SHBasis`), each
    point's set randomised by its own shift from ``key``, and the basis estimates t from them.

    Interreflections (Sloan, Kautz & Snyder 2002): bounce j + 1 gathers bounce j over s
    cosine-weighted rays per point (cast for the gather),
    t_{j+1}(x) = (1/s) Σ_{rays hitting the mesh's front side at y} t_j(y), with t_j(y)
    interpolated from the hit triangle's vertices (barycentrics), which needs ``points`` to be
    the mesh vertices and the mesh to be an oriented manifold. Hits on the back side of a face
    and on the ``ground`` occluder contribute nothing (they are black).

    **Arguments:**

    - `mesh`: a `trimesh.Trimesh` (ENU frame, any length unit); the occluder and, with
      bounces, the interreflector.
    - `basis`: an `AbstractBasis` (`CellBasis`, `SHBasis`).
    - `points`, `normals`: (v, 3) surface points and unit normals; default the mesh's vertices
      and vertex normals.
    - `ground`: None, a height z0 (an infinite black plane z = z0 occludes the side of it away
      from each point), or a `trimesh.Trimesh` added as an extra black occluder.
    - `shadowed`: cast rays for visibility (needed for ``bounces > 0``).
    - `bounces`: the number of interreflection terms b − 1 >= 0.
    - `n_directions`: the ray budget s per point (per hemisphere; see the basis).
    - `key`: a JAX PRNG key; the result is a deterministic function of it.
    - `progress`: None/False, True (a rich progress bar), or a `rich.progress.Progress`.
    - `ray_offset`: ray origins move x + ε n with ε = ``ray_offset`` × the mesh's bounding-box
      diagonal, so that a ray does not hit the face it starts on.

    **Returns:** a `Transport` with `bounces` of shape (1 + bounces, v, m).

    **Raises:** `ValueError` for bad arguments or a non-manifold mesh with ``bounces > 0``;
    `RuntimeError` when trimesh has no Embree.
    """
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"`mesh` must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if not isinstance(basis, AbstractBasis):
        raise ValueError(f"`basis` must be an AbstractBasis, got {type(basis).__name__}")
    if not isinstance(bounces, int) or isinstance(bounces, bool) or bounces < 0:
        raise ValueError(f"`bounces` must be an integer >= 0, got {bounces!r}")
    if not isinstance(n_directions, int) or n_directions < 1:
        raise ValueError(f"`n_directions` must be an integer >= 1, got {n_directions!r}")
    if bounces > 0 and not shadowed:
        raise ValueError("`bounces` > 0 needs `shadowed=True` (the bounces cast the same rays)")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    p = _as_points("points", points, vertices)
    n = _as_points("normals", normals, mesh.vertex_normals)
    if n.shape != p.shape:
        raise ValueError(f"`normals` must have the shape of `points` {p.shape}, got {n.shape}")
    length = np.linalg.norm(n, axis=1, keepdims=True)
    if np.any(length < 1e-12):
        raise ValueError("`normals` must be non-zero (the mesh has degenerate vertex normals?)")
    n = n / length
    if bounces > 0:
        if points is not None and not (p.shape == vertices.shape and np.array_equal(p, vertices)):
            raise ValueError("`bounces` > 0 needs `points` to be the mesh vertices (the default)")
        check_manifold(mesh)
    plane = None
    occluder = mesh
    if ground is not None:
        if isinstance(ground, trimesh.Trimesh):
            occluder = trimesh.util.concatenate([mesh, ground])
        elif isinstance(ground, int | float) and not isinstance(ground, bool):
            plane = float(ground)
        else:
            raise ValueError(f"`ground` must be None, a height or a Trimesh, got {ground!r}")

    direct = np.array(basis.unshadowed(jnp.asarray(n)), dtype=np.float64)
    if not shadowed:
        return Transport(jnp.asarray(p), jnp.asarray(n), jnp.asarray(direct[None]))

    engine = ray_intersector([occluder])
    epsilon = ray_offset * float(np.linalg.norm(mesh.bounds[1] - mesh.bounds[0]))
    # Per-point uniforms: columns 0-1 randomise the basis's samples, 2-3 the gather's.
    shifts = np.asarray(jax.random.uniform(key, (p.shape[0], 4)), dtype=np.float64)
    faces = np.asarray(mesh.faces)
    face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
    gather = Gather(p.shape[0], len(vertices), n_directions) if bounces else None
    # Batch size from the row width at a few points (widths vary little with the normal).
    per_point = basis.n_samples(n[:64], n_directions) + (n_directions if bounces else 0)
    step = max(1, CHUNK_RAYS // per_point)
    with progress_bar(progress, p.shape[0], "transport") as advance:
        for start in range(0, p.shape[0], step):
            sl = slice(start, min(start + step, p.shape[0]))
            dirs = basis.sample(n[sl], n_directions, shifts[sl, :2])
            visible = _visible(engine, p[sl] + epsilon * n[sl], n[sl], dirs, plane)
            direct[sl] = basis.estimate(n[sl], dirs, visible, direct[sl], n_directions)
            if gather is not None:
                cosine = cosine_fibonacci(
                    n[sl], n_directions, shifts[sl, 2], 2.0 * np.pi * shifts[sl, 3]
                )
                o = np.repeat(p[sl] + epsilon * n[sl], n_directions, axis=0)
                d = cosine.reshape(-1, 3)
                tri = np.asarray(engine.intersects_first(o, d))
                _gather_hits(
                    gather, tri, o, d, start, n_directions, vertices, faces, face_normals, plane
                )
            advance(sl.stop - sl.start)
    terms = [direct]
    if gather is not None:
        w = gather.matrix()
        for _ in range(bounces):
            terms.append(np.asarray(w @ terms[-1]))
    return Transport(jnp.asarray(p), jnp.asarray(n), jnp.asarray(np.stack(terms)))


def _visible(engine, origins, normals, dirs, plane) -> np.ndarray:
    """(v, s) bool: the ray from each origin (v, 3) along dirs (v, s, 3) escapes the occluder
    and the ground plane; only rays above the point's tangent plane are cast (the others are
    reported blocked, and every estimator weighs them by (n·ω)⁺ = 0 or never makes them)."""
    v, s, _ = dirs.shape
    up = np.einsum("vsx,vx->vs", dirs, normals) > 0.0
    if up.all():  # cosine samples: no compaction needed
        d, o = dirs.reshape(-1, 3), np.repeat(origins, s, axis=0)
    else:
        rows, cols = np.nonzero(up)
        d, o = dirs[rows, cols], origins[rows]
    hit = np.asarray(engine.intersects_any(o, d), dtype=bool) if len(d) else np.zeros(0, bool)
    if plane is not None:
        hit |= np.where(o[:, 2] >= plane, d[:, 2] < 0.0, d[:, 2] > 0.0)
    if up.all():
        return ~hit.reshape(v, s)
    visible = np.zeros((v, s), dtype=bool)
    visible[rows, cols] = ~hit
    return visible


def _gather_hits(gather, tri, o, d, start, s, vertices, faces, face_normals, plane):
    """Record the rays that hit the mesh itself (not an added ground), on a face's front side,
    before any ground plane."""
    ok = (tri >= 0) & (tri < len(faces))
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return
    t = tri[idx]
    front = np.einsum("ij,ij->i", d[idx], face_normals[t]) < 0.0
    idx, t = idx[front], t[front]
    distance, bary = hit_barycentrics(vertices, faces, t, o[idx], d[idx])
    if plane is not None:
        dz = d[idx, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            to_plane = (plane - o[idx, 2]) / dz
        keep = ~((to_plane > 0.0) & (to_plane < distance))
        idx, t, bary = idx[keep], t[keep], bary[keep]
    gather.add(start + idx // s, faces[t], bary)
