"""The virtual probe: the exported meshes as Embree ray casters (render's `Tracer`)."""

import numpy as np

from ._probe import ProbeFiles


class VirtualProbe:
    """Ray casting against the exported parts of ``probe`` (mm, probe frame): the white
    `kernel` and the two black shell halves `shells`, each a `probeopt.render` tracer."""

    def __init__(self, probe: ProbeFiles):
        from ..render import Tracer

        self.probe = probe
        meshes = probe.export.meshes
        self.kernel = Tracer(meshes["kernel"], epsilon=1e-3)
        self.shells = tuple(
            Tracer(meshes[part], epsilon=1e-3) for part in ("shell_top", "shell_bottom")
        )
        vertices = np.concatenate(
            [np.asarray(t.mesh.vertices) for t in (self.kernel, *self.shells)]
        )
        #: (2, 3) corners of the parts' bounding box, mm.
        self.bounds = np.stack([vertices.min(axis=0), vertices.max(axis=0)])

    def unoccluded(self, points: np.ndarray, normals: np.ndarray, directions: np.ndarray):
        """(n,) bool: the ray from ``points`` (n, 3) on the kernel, started just off the
        surface along ``normals``, leaves along unit ``directions`` without hitting a shell
        half (the kernel is convex and the rays face out of it, so it cannot block them)."""
        ok = np.ones(len(points), dtype=bool)
        for shell in self.shells:
            ok &= shell.visible(points, normals, directions)
        return ok

    def cast(self, centre: np.ndarray, directions: np.ndarray):
        """The nearest hit of each ray from ``centre`` (3,) along unit ``directions`` (n, 3)
        among the parts: (distance (n,) mm, inf for none; part (n,): 0 kernel, 1–2 shell
        halves, −1 none; triangle (n,), −1 for none)."""
        n = len(directions)
        origins = np.broadcast_to(centre, (n, 3)).astype(np.float64)
        best = np.full(n, np.inf)
        part = np.full(n, -1)
        face = np.full(n, -1)
        for index, tracer in enumerate((self.kernel, *self.shells)):
            # First-hit triangle ids only; the distance follows from the triangle's plane.
            tri = np.asarray(tracer.engine.intersects_first(origins, directions))
            hit = np.flatnonzero(tri >= 0)
            normal = tracer.face_normals[tri[hit]]
            v0 = tracer.triangles[tri[hit], 0]
            t = np.einsum("ij,ij->i", v0 - centre, normal) / np.einsum(
                "ij,ij->i", directions[hit], normal
            )
            closer = t < best[hit]
            best[hit[closer]] = t[closer]
            part[hit[closer]] = index
            face[hit[closer]] = tri[hit[closer]]
        return best, part, face
