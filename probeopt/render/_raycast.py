"""Ray casting through a scene's mesh with Embree (`probeopt.fabricate.ray_intersector`)."""

import dataclasses

import numpy as np

from ..fabricate import ray_intersector


@dataclasses.dataclass(frozen=True)
class Hits:
    """First hits of a batch of n rays.

    - `hit`: (n,) bool; `points`: (n, 3) hit points (origin where there is no hit);
    - `normals`: (n, 3) unit shading normals turned to face the ray's origin (zero where no hit);
    - `faces`: (n,) triangle index (−1 where no hit); `distance`: (n,) (inf where no hit).
    """

    hit: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    distance: np.ndarray


class Tracer:
    """First-hit and any-hit queries against one triangle mesh (ENU, scene units).

    Shadow and continuation rays start `epsilon` off the surface along the normal (turned to the
    side the ray leaves), which keeps Embree's float32 arithmetic from hitting the start face.
    """

    def __init__(self, mesh, *, smooth: np.ndarray | bool = False, epsilon: float | None = None):
        self.mesh = mesh
        self.engine = ray_intersector([mesh])
        self.face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
        self.triangles = np.asarray(mesh.triangles, dtype=np.float64)
        self.vertex_normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
        self.faces = np.asarray(mesh.faces)
        # Per-face flag: interpolate vertex normals (smooth) or use the face normal (flat).
        self.smooth = np.broadcast_to(np.asarray(smooth, dtype=bool), (len(self.faces),))
        scale = float(np.max(mesh.extents))
        self.epsilon = 1e-4 * scale if epsilon is None else float(epsilon)

    def first_hits(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """The nearest hit along each ray; origins and unit directions of shape (n, 3)."""
        n = len(origins)
        faces = np.full(n, -1, dtype=np.int64)
        points = origins.astype(np.float64, copy=True)
        if n:
            tri, ray, loc = self.engine.intersects_id(
                origins, directions, multiple_hits=False, return_locations=True
            )
            faces[ray] = tri
            points[ray] = loc
        hit = faces >= 0
        distance = np.where(hit, np.einsum("ij,ij->i", points - origins, directions), np.inf)
        normals = np.zeros((n, 3))
        if hit.any():
            normals[hit] = self.shading_normals(faces[hit], points[hit])
            # Two-sided surfaces: the normal faces the viewer (decided by the geometric normal,
            # so a smooth normal turned past the silhouette is not flipped on its own).
            flip = np.einsum("ij,ij->i", self.face_normals[faces[hit]], directions[hit]) > 0
            normals[np.flatnonzero(hit)[flip]] *= -1.0
        return Hits(hit, points, normals, faces, distance)

    def shading_normals(self, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Unit normals at `points` (m, 3) on `faces` (m,): flat, or barycentric vertex normals
        on smooth faces (oriented like the face normal)."""
        normals = self.face_normals[faces].copy()
        smooth = self.smooth[faces]
        if smooth.any():
            import trimesh

            f = faces[smooth]
            bary = trimesh.triangles.points_to_barycentric(self.triangles[f], points[smooth])
            interp = np.einsum("mk,mkj->mj", bary, self.vertex_normals[self.faces[f]])
            length = np.linalg.norm(interp, axis=-1, keepdims=True)
            good = length[:, 0] > 1e-12
            interp = np.where(good[:, None], interp / np.where(good, length[:, 0], 1.0)[:, None], 0)
            interp = np.where(good[:, None], interp, normals[smooth])
            same = np.einsum("ij,ij->i", interp, normals[smooth]) < 0
            interp[same] *= -1.0
            normals[smooth] = interp
        return normals

    def offset(self, points: np.ndarray, normals: np.ndarray, directions: np.ndarray):
        """Ray origins just off the surface on the side `directions` leave towards."""
        side = np.sign(np.einsum("ij,ij->i", normals, directions))
        side = np.where(side == 0, 1.0, side)
        return points + (self.epsilon * side)[:, None] * normals

    def visible(self, points: np.ndarray, normals: np.ndarray, directions: np.ndarray):
        """(n,) bool: the ray from `points` (offset off the surface) along `directions` escapes."""
        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        origins = self.offset(points, normals, directions)
        return ~np.asarray(self.engine.intersects_any(origins, directions), dtype=bool)
