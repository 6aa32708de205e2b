"""Per-pixel PRT transport for several lighting bases at once, and the render einsum.

Shading a pixel whose primary ray hits x (normal n, albedo ρ) is L_o(x) = ρ Σ_m t_m(x) c_m with
the direct transport t_m(x) = (1/π) ∫ V(x, ω)(n·ω)⁺ B_m(ω) dω (`probeopt.prt`). The transport
is precomputed once per image at the pixels' own hit points (so shadows are as sharp as the
pixel grid), for every method's basis in one batch of visibility rays (`StackedBasis`: each
basis casts the samples it stratifies for itself), and a render is then one matrix product per
method.

Interreflections (optional, `bounces` > 0): the indirect terms t_j (j ≥ 1) vary slowly over
surfaces, so they are precomputed per mesh vertex (`probeopt.prt.precompute_transport` with the
mesh's vertices) and interpolated to the pixels with the barycentrics of the hit triangle;
L_o = ρ [t_0(x) + Σ_{j≥1} ρ_s^j t_j(x)]·c with one scene albedo ρ_s (the mesh's area-weighted
mean albedo, exact when the scene's albedo is uniform, as the built-in scenes' is).
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import PRNGKeyArray

from ..model import AbstractBasis
from ..prt import precompute_transport
from ._gbuffer import GBuffer
from ._scene import Scene

#: Offsets added to a point's shifts for part q of a stack (mod 1): decorrelated rays per part.
_PART_SHIFT = np.array([2.0 / (1.0 + 5.0**0.5), 2.0**0.5 - 1.0])


class StackedBasis(AbstractBasis):
    """The concatenation of several bases (B_1, ..., B_q): each part casts its own samples
    (its `sample`), all in one batch of rays."""

    parts: tuple[AbstractBasis, ...]

    @property
    def size(self) -> int:
        return sum(p.size for p in self.parts)

    @property
    def offsets(self) -> np.ndarray:
        """Column offsets (q + 1,) of the parts."""
        return np.concatenate([[0], np.cumsum([p.size for p in self.parts])]).astype(int)

    def sample_offsets(self, normals, count: int) -> np.ndarray:
        """Sample offsets (q + 1,) of the parts along the samples axis."""
        sizes = [p.n_samples(normals, count) for p in self.parts]
        return np.concatenate([[0], np.cumsum(sizes)]).astype(int)

    def evaluate(self, directions):
        return jnp.concatenate([p.evaluate(directions) for p in self.parts], axis=-1)

    def rotated(self, rotation):
        return StackedBasis(tuple(p.rotated(rotation) for p in self.parts))

    def unshadowed(self, normals):
        # A writable float64 NumPy array: the transport fills its rows in place.
        parts = [np.asarray(p.unshadowed(normals), dtype=np.float64) for p in self.parts]
        return np.concatenate(parts, axis=-1)

    def n_samples(self, normals, count):
        return int(self.sample_offsets(normals, count)[-1])

    def sample(self, normals, count, shifts):
        return np.concatenate(
            [
                p.sample(normals, count, np.mod(shifts + q * _PART_SHIFT, 1.0))
                for q, p in enumerate(self.parts)
            ],
            axis=1,
        )

    def estimate(self, normals, directions, visible, unshadowed, count):
        o, j = self.offsets, self.sample_offsets(normals, count)
        return np.concatenate(
            [
                p.estimate(
                    normals,
                    directions[:, j[i] : j[i + 1]],
                    visible[:, j[i] : j[i + 1]],
                    unshadowed[:, o[i] : o[i + 1]],
                    count,
                )
                for i, p in enumerate(self.parts)
            ],
            axis=-1,
        )

    def describe(self) -> dict:
        return {"kind": "stacked", "parts": [p.describe() for p in self.parts]}


@dataclasses.dataclass(frozen=True)
class PixelTransport:
    """Transport at the h primary hits of a `GBuffer` for q bases.

    - `direct`: q arrays (h, m_b), t_0 at the hit points.
    - `indirect`: q arrays (B, h, m_b), the interpolated interreflection terms (B = 0: none).
    - `albedo`: (h,) ρ of the hits; `scene_albedo`: ρ_s for the interreflections.
    """

    direct: tuple[np.ndarray, ...]
    indirect: tuple[np.ndarray, ...]
    albedo: np.ndarray
    scene_albedo: float

    def radiance(self, index: int, coefficients: np.ndarray) -> np.ndarray:
        """L_o (h, 3) for basis `index` and its coefficients c (m_b, 3):
        ρ (t_0 + Σ_j ρ_s^j t_j) c."""
        t = self.direct[index]
        c = np.asarray(coefficients, dtype=t.dtype)
        if c.shape != (t.shape[1], 3):
            raise ValueError(f"`coefficients` must have shape ({t.shape[1]}, 3), got {c.shape}")
        out = t @ c
        for j, term in enumerate(self.indirect[index], start=1):
            out += self.scene_albedo**j * (term @ c)
        return self.albedo[:, None] * out


def _interpolate(tracer, gbuffer: GBuffer, values: np.ndarray) -> np.ndarray:
    """Vertex values (B, n_vertices, m) at the primary hits, barycentrically → (B, h, m)."""
    import trimesh

    faces = gbuffer.faces[gbuffer.hit]
    bary = trimesh.triangles.points_to_barycentric(
        tracer.triangles[faces], gbuffer.points[gbuffer.hit]
    )
    bary = np.clip(bary, 0.0, 1.0)
    bary /= np.maximum(bary.sum(axis=1, keepdims=True), 1e-300)
    corners = tracer.faces[faces]
    return np.einsum("hk,bhkm->bhm", bary, values[:, corners, :])


def pixel_transport(
    scene: Scene,
    tracer,
    gbuffer: GBuffer,
    bases: tuple[AbstractBasis, ...],
    *,
    n_directions: int = 256,
    bounces: int = 0,
    vertex_directions: int = 256,
    key: PRNGKeyArray,
    progress=None,
) -> PixelTransport:
    """Precompute the shadowed transport of every basis at the hits of `gbuffer` (a budget of
    `n_directions` visibility rays per pixel and hemisphere for each basis, `AbstractBasis.sample`)
    and, with `bounces` > 0, the
    interreflection terms per vertex (`vertex_directions` rays) interpolated to the pixels."""
    stacked = StackedBasis(tuple(bases))
    offsets = stacked.offsets
    k_direct, k_vertex = jax.random.split(key)
    hit = gbuffer.hit
    transport = precompute_transport(
        scene.mesh,
        stacked,
        points=gbuffer.points[hit],
        normals=gbuffer.normals[hit],
        shadowed=True,
        bounces=0,
        n_directions=n_directions,
        key=k_direct,
        progress=progress,
        ray_offset=tracer.epsilon / float(np.linalg.norm(np.ptp(scene.mesh.vertices, axis=0))),
    )
    t0 = np.asarray(transport.bounces[0])
    direct = tuple(t0[:, offsets[i] : offsets[i + 1]] for i in range(len(bases)))
    indirect: tuple[np.ndarray, ...] = tuple(np.zeros((0, t.shape[0], t.shape[1])) for t in direct)
    areas = np.asarray(scene.mesh.area_faces)
    rho_s = float(np.sum(areas * scene.face_albedo) / np.sum(areas))
    if bounces > 0:
        vertex = precompute_transport(
            scene.mesh,
            stacked,
            shadowed=True,
            bounces=bounces,
            n_directions=vertex_directions,
            key=k_vertex,
            progress=progress,
        )
        terms = _interpolate(tracer, gbuffer, np.asarray(vertex.bounces[1:]))
        indirect = tuple(terms[:, :, offsets[i] : offsets[i + 1]] for i in range(len(bases)))
    return PixelTransport(direct, indirect, gbuffer.albedo[hit].astype(float), rho_s)
