"""What a real-time engine draws with per-vertex PRT: the transport interpolated over each
triangle, shaded at the pixels of the reference renderer's camera."""

import numpy as np
from jaxtyping import Float

from ._transport import _interpolate
from ._view import View


def render_vertex_prt(
    view: View,
    transport: Float[np.ndarray, "v m"],
    coefficients: Float[np.ndarray, "m 3"],
    *,
    sun_direction: Float[np.ndarray, "3"] | None = None,
    sun_irradiance: Float[np.ndarray, "3"] | None = None,
) -> np.ndarray:
    """The image (H, W, 3), linear RGB radiance W·sr⁻¹·m⁻², of `view` shaded as a GPU shades a
    mesh with per-vertex transport (the glTF's ``_PROBE_T`` attributes, `probeopt.prt`'s GLSL):

        L_o(x) = ρ(x) Σ_m T_m(x) c_m  [+ ρ/π Ê (n·s)⁺ V(x, s)],

    T(x) = Σ_k β_k T(v_k) the transport of the hit triangle's vertices v_k interpolated with
    the hit's barycentrics β (what rasterisation's perspective-correct interpolation gives at
    the pixel centre), ρ the scene's albedo at the hit, black where a pixel misses. With a sun
    (`sun_direction` s, ENU unit vector, and its normal irradiance `sun_irradiance` Ê, W·m⁻²),
    the shading normal n and one shadow ray V per pixel give the sun term, as
    `probeoptSun` does with an engine's shadow map.

    - `transport`: (v, m) T per vertex of `view.scene.mesh`, in the mesh's vertex order.
    - `coefficients`: (m, 3) c, linear RGB (cell radiances for the probe basis).

    **Raises:** `ValueError` when the shapes do not match the mesh.
    """
    mesh = view.scene.mesh
    t = np.asarray(transport, dtype=np.float64)
    c = np.asarray(coefficients, dtype=np.float64)
    if t.ndim != 2 or t.shape[0] != len(mesh.vertices):
        raise ValueError(
            f"`transport` must have shape ({len(mesh.vertices)}, m), one row per vertex, "
            f"got {t.shape}"
        )
    if c.shape != (t.shape[1], 3):
        raise ValueError(f"`coefficients` must have shape ({t.shape[1]}, 3), got {c.shape}")
    g = view.gbuffer
    at_hits = _interpolate(view.tracer, g, t[None])[0]
    rho = g.albedo[g.hit]
    values = rho[:, None] * (at_hits @ c)
    if sun_direction is not None and sun_irradiance is not None:
        s = np.asarray(sun_direction, dtype=np.float64)
        n = g.normals[g.hit]
        cos = np.maximum(n @ s, 0.0)
        lit = np.zeros(len(n), dtype=bool)
        front = cos > 0
        points = g.points[g.hit][front]
        lit[front] = view.tracer.visible(points, n[front], np.broadcast_to(s, points.shape))
        weight = rho / np.pi * cos * lit
        values = values + weight[:, None] * np.asarray(sun_irradiance, dtype=np.float64)[None]
    return g.image(values, 0.0)
