"""Monte Carlo ground truth for diffuse scenes under distant lighting (sky map + analytic sun).

At a surface point x with unit normal n and albedo ρ the outgoing radiance is

    L_o(x) = ρ/π [ ∫_disk (E_sun/Ω_sun) V(x, ω) (n·ω)⁺ dω + ∫_{H(n)} L_in(x, ω) (n·ω) dω ],

L_in(x, ω) = L_sky(ω) when the ray escapes and, with interreflections, L_o of the point it hits.
Each sample draws one direction uniformly in the sun's cone (next-event estimation, a shadow
ray: estimate ρ/π E_sun V (n·ω_s)⁺) and one cosine-weighted direction (pdf (n·ω)/π, estimate
ρ L_in(ω)); a path continues through up to `bounces` diffuse hits with throughput Π ρ_j. With
`bounces = 0` occluded directions contribute nothing (direct lighting with shadows), as the PRT
renders do. The estimator is unbiased, so the error falls as 1/√spp; samples are independent
across pixels and passes and drawn from a NumPy PCG64 stream seeded by the JAX `key`.
"""

import math

import jax
import numpy as np
from jaxtyping import PRNGKeyArray

from ..sphere import tangent_frames
from ._environment import Lighting
from ._gbuffer import GBuffer
from ._raycast import Tracer


def numpy_rng(key: PRNGKeyArray) -> np.random.Generator:
    """A NumPy generator determined by the JAX key's bits."""
    data = np.asarray(jax.random.key_data(key)).astype(np.uint64).ravel()
    return np.random.default_rng([int(v) for v in data])


def cosine_directions(rng: np.random.Generator, n: np.ndarray) -> np.ndarray:
    """Cosine-weighted unit directions about the normals n (m, 3): pdf (n·ω)/π."""
    u = rng.random((len(n), 2))
    r, phi = np.sqrt(u[:, 0]), 2.0 * math.pi * u[:, 1]
    t, b = tangent_frames(n)
    z = np.sqrt(np.maximum(1.0 - u[:, 0], 0.0))
    return (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + z[:, None] * n


def cone_directions(rng: np.random.Generator, axis: np.ndarray, half_angle: float, m: int):
    """m directions uniform in the cone of `half_angle` (radians) about the unit `axis` (3,)."""
    u = rng.random((m, 2))
    cos_t = 1.0 - u[:, 0] * (1.0 - math.cos(half_angle))
    sin_t = np.sqrt(np.maximum(1.0 - cos_t**2, 0.0))
    phi = 2.0 * math.pi * u[:, 1]
    axes = np.broadcast_to(axis, (m, 3))
    t, b = tangent_frames(axes)
    return (
        (sin_t * np.cos(phi))[:, None] * t
        + (sin_t * np.sin(phi))[:, None] * b
        + cos_t[:, None] * axes
    )


def _one_pass(rng, tracer, lighting, albedo_of, points, normals, albedo, bounces, sun):
    """One sample of L_o for each of the m surface points (m, 3) → (m, 3)."""
    m = len(points)
    out = np.zeros((m, 3))
    alive = np.arange(m)
    throughput = albedo.copy()
    x, n = points, normals
    for depth in range(bounces + 1):
        if sun is not None:
            s_dir, e_sun, half = sun
            w = cone_directions(rng, s_dir, half, len(alive))
            cos = np.einsum("ij,ij->i", n, w)
            front = np.flatnonzero(cos > 0)
            vis = tracer.visible(x[front], n[front], w[front])
            lit = front[vis]
            out[alive[lit]] += (throughput[lit] * cos[lit] / math.pi)[:, None] * e_sun
        w = cosine_directions(rng, n)
        if depth == bounces:
            escaped = tracer.visible(x, n, w)
            out[alive[escaped]] += throughput[escaped, None] * lighting.radiance(w[escaped])
            break
        hits = tracer.first_hits(tracer.offset(x, n, w), w)
        escaped = ~hits.hit
        out[alive[escaped]] += throughput[escaped, None] * lighting.radiance(w[escaped])
        keep = hits.hit
        alive, x, n = alive[keep], hits.points[keep], hits.normals[keep]
        throughput = throughput[keep] * albedo_of(hits.faces[keep])
        if len(alive) == 0:
            break
    return out


def monte_carlo_radiance(
    tracer: Tracer,
    lighting: Lighting,
    face_albedo: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    albedo: np.ndarray,
    *,
    spp: int,
    bounces: int = 0,
    key: PRNGKeyArray,
    progress=None,
) -> np.ndarray:
    """The Monte Carlo estimate of L_o (module docstring) at m surface points.

    **Arguments:** `tracer` (the scene's ray caster), `lighting`, `face_albedo` (F,) grey
    albedo of the scene's faces, `points` and `normals` (m, 3) ENU (normals unit, on the side
    the light arrives), `albedo` (m,), `spp` samples per point, `bounces` diffuse
    interreflections (0: direct with shadows), `key` (PRNG key), `progress` (optional callable
    `progress(done, total)` after each pass).

    **Returns:** (m, 3) linear RGB radiance, W·sr⁻¹·m⁻².
    """
    if isinstance(spp, bool) or not isinstance(spp, int) or spp < 1:
        raise ValueError(f"`spp` must be a positive integer, got {spp!r}")
    if isinstance(bounces, bool) or not isinstance(bounces, int) or bounces < 0:
        raise ValueError(f"`bounces` must be an integer >= 0, got {bounces!r}")
    rng = numpy_rng(key)
    sun = None
    if lighting.has_sun:
        sun = (
            np.asarray(lighting.sun.direction, dtype=np.float64),
            np.asarray(lighting.sun.irradiance, dtype=np.float64),
            math.radians(0.5 * lighting.sun.angular_diameter_deg),
        )
    albedo_of = lambda faces: face_albedo[faces]
    total = np.zeros((len(points), 3))
    for i in range(spp):
        total += _one_pass(
            rng, tracer, lighting, albedo_of, points, normals, albedo.astype(float), bounces, sun
        )
        if progress is not None:
            progress(i + 1, spp)
    return total / spp


def render_monte_carlo(
    gbuffer: GBuffer,
    tracer: Tracer,
    lighting: Lighting,
    face_albedo: np.ndarray,
    *,
    spp: int,
    bounces: int = 0,
    key: PRNGKeyArray,
    progress=None,
) -> np.ndarray:
    """`monte_carlo_radiance` at the primary hits of `gbuffer`; returns (h, 3) for the hits."""
    return monte_carlo_radiance(
        tracer,
        lighting,
        face_albedo,
        gbuffer.points[gbuffer.hit],
        gbuffer.normals[gbuffer.hit],
        gbuffer.albedo[gbuffer.hit],
        spp=spp,
        bounces=bounces,
        key=key,
        progress=progress,
    )
