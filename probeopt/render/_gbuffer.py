"""Primary visibility: what each pixel sees (surface point, normal, albedo or background)."""

import dataclasses

import numpy as np

from ._camera import Camera
from ._environment import Lighting
from ._raycast import Tracer
from ._scene import Scene


@dataclasses.dataclass(frozen=True)
class GBuffer:
    """Per-pixel primary hits of a camera, flattened row-major (p = H·W pixels).

    - `width`, `height`: the image size; `view`: (p, 3) unit primary ray directions, ENU.
    - `hit`: (p,) bool; `points`, `normals`: (p, 3) hit points and unit normals facing the
      camera (zero where there is no hit); `faces`: (p,) triangle (−1: background);
    - `albedo`: (p,) grey albedo ρ (0 on background); `object`: (p,) 0 ground, ≥ 1 objects,
      −1 background.
    """

    width: int
    height: int
    view: np.ndarray
    hit: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    albedo: np.ndarray
    object: np.ndarray

    def image(self, values: np.ndarray, background: np.ndarray | float = 0.0) -> np.ndarray:
        """Scatter per-hit values (h, *c) into an image (H, W, *c) over `background`."""
        extra = values.shape[1:]
        out = np.empty((self.height * self.width, *extra), dtype=np.float64)
        out[...] = background
        out[self.hit] = values
        return out.reshape(self.height, self.width, *extra)


def trace_primary(scene: Scene, camera: Camera, tracer: Tracer) -> GBuffer:
    """Cast one ray through each pixel centre of `camera` into `scene`."""
    origins, view = camera.rays()
    origins, view = origins.reshape(-1, 3), view.reshape(-1, 3)
    hits = tracer.first_hits(origins, view)
    faces = hits.faces
    albedo = np.where(hits.hit, scene.face_albedo[np.maximum(faces, 0)], 0.0)
    owner = np.where(hits.hit, scene.face_object[np.maximum(faces, 0)], -1)
    return GBuffer(
        camera.width, camera.height, view, hits.hit, hits.points, hits.normals, faces, albedo, owner
    )


def background_image(gbuffer: GBuffer, lighting: Lighting, *, sun_disk: bool) -> np.ndarray:
    """(H, W, 3) the environment seen directly through the pixels that miss the scene."""
    out = np.zeros((gbuffer.height * gbuffer.width, 3))
    miss = ~gbuffer.hit
    out[miss] = lighting.background(gbuffer.view[miss], sun_disk=sun_disk)
    return out.reshape(gbuffer.height, gbuffer.width, 3)


def sun_facing_and_visible(
    gbuffer: GBuffer, lighting: Lighting, tracer: Tracer, *, direction: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per hit: (n·s)⁺ (h,) and whether the ray to the sun's centre escapes (h,) bool; s the
    lighting's sun, or `direction` (3,) (ENU unit vector: where a reconstruction puts it)."""
    n = gbuffer.normals[gbuffer.hit]
    s = lighting.sun.direction if direction is None else direction
    s = np.broadcast_to(np.asarray(s, dtype=np.float64), n.shape)
    cos = np.maximum(np.einsum("ij,ij->i", n, s), 0.0)
    visible = np.zeros(len(n), dtype=bool)
    front = cos > 0
    visible[front] = tracer.visible(gbuffer.points[gbuffer.hit][front], n[front], s[front])
    return cos, visible
