"""The printed probe's exact response to a directional light (the sun), by ray casting.

For the unit normal irradiance from the unit direction s (probe frame), patch i reads
S_i = ρ/π m_i(s) with

    m_i(s) = (n_i·s)⁺ (1/S) Σ_p vis(p, s) [s_z > 0]
             + ρ_b/π (s_z)⁺ Σ_{p,d} (w_d (n_i·ω_d)⁺ vis(p, ω_d) / S') vis(X_pd, s),

the first sum over S equal-area points p of the read disk, radius `READ_FRACTION` · a (what a
photo averages; the tunnel's penumbra is a few degrees wide, so a response grid node ~2.6° away
misses it, and the whole disk's lit share differs from the read disk's), the second over S'
points of the same disk and the
response grid's downward nodes ω_d that reach the page at X_pd (`probeopt.fabricate._page`):
the sunlit page, less the probe's own shadow, seen through the tunnel. Without a page the
second term is absent and the sun may stand below the horizon.

The patch rays of the second term are cast once per patch and kept; each sun then casts one
shadow ray per page point X_pd.
"""

import math

import numpy as np

from ._page import page_hits
from ._parameters import READ_FRACTION
from ._rays import ray_intersector
from ._solids import in_plane_frame


class PrintedSun:
    """m(s) (k,) of the printed probe (see the module docstring).

    **Arguments:** `meshes`: {"kernel", "shell_top", "shell_bottom"} (trimesh, mm, probe
    frame); `normals`, `centres`: (k, 3) patch normals and centres; `radius`: a, mm (the
    sums run over the read disk, `READ_FRACTION` · a);
    `page_height`: z₀ of the page under the probe (mm) or None (no page), `page_albedo`: its
    ρ_b; `directions`, `weights`: the response grid
    (n, 3), (n,) sr (for the page term's patch rays); `points`: S, `page_points`: S'.
    The Embree engines are built on first use.
    """

    def __init__(
        self,
        meshes,
        normals: np.ndarray,
        centres: np.ndarray,
        radius: float,
        page_height: float | None,
        page_albedo: float | None,
        directions: np.ndarray,
        weights: np.ndarray,
        *,
        points: int = 256,
        page_points: int = 16,
    ):
        self.meshes = meshes
        self.normals = np.asarray(normals, dtype=np.float64)
        self.centres = np.asarray(centres, dtype=np.float64)
        self.radius = float(radius)
        self.page_height = None if page_height is None else float(page_height)
        self.page_albedo = 0.0 if page_albedo is None else float(page_albedo)
        self.directions = np.asarray(directions, dtype=np.float64)
        self.weights = np.asarray(weights, dtype=np.float64)
        self.points = points
        self.page_points = page_points
        self._frames = np.stack([in_plane_frame(n) for n in self.normals])
        self._shell = None
        self._all = None
        self._page_rays = {}

    def _engines(self):
        if self._shell is None:
            self._shell = ray_intersector([self.meshes["shell_top"], self.meshes["shell_bottom"]])
            self._all = ray_intersector(
                [self.meshes[p] for p in ("kernel", "shell_top", "shell_bottom")]
            )
        return self._shell, self._all

    def disk(self, i: int, count: int) -> np.ndarray:
        """(count, 3) equal-area points of patch i's read disk (radius `READ_FRACTION` · a),
        lifted 1e-3 mm off the patch."""
        from ._checks import patch_sample_points

        read = READ_FRACTION * self.radius
        p = patch_sample_points(self.centres[i], self._frames[i], read, count)
        return p + 1e-3 * self.normals[i]

    def _page_hits(self, i: int):
        """(X (m, 3), weight (m,)): page points patch i sees, w_d (n·ω_d)⁺ / S' each."""
        if i not in self._page_rays:
            shell, _ = self._engines()
            n = self.normals[i]
            cos = self.directions @ n
            down = np.flatnonzero((cos > 0) & (self.directions[:, 2] < 0))
            p = self.disk(i, self.page_points)
            o = np.repeat(p, len(down), axis=0)
            d = np.tile(self.directions[down], (len(p), 1))
            w = np.tile(self.weights[down] * cos[down], len(p)) / len(p)
            free = ~shell.intersects_any(o, d)
            x, hit = page_hits(self.page_height, o[free], d[free])
            self._page_rays[i] = (x[hit], w[free][hit])
        return self._page_rays[i]

    def response(self, direction) -> tuple[np.ndarray, np.ndarray]:
        """(direct, page), each (k,): the two terms of m(s) (reading per unit normal
        irradiance, over ρ/π) for the unit ``direction`` (3,) in the probe frame."""
        s = np.asarray(direction, dtype=np.float64).reshape(3)
        s = s / np.linalg.norm(s)
        shell, every = self._engines()
        k = len(self.normals)
        out, page = np.zeros(k), np.zeros(k)
        if self.page_height is not None and s[2] <= 0:
            return out, page
        for i in range(k):
            cos = float(self.normals[i] @ s)
            if cos > 0:
                p = self.disk(i, self.points)
                free = ~shell.intersects_any(p, np.broadcast_to(s, p.shape))
                out[i] = cos * free.mean()
            if self.page_height is not None:
                x, w = self._page_hits(i)
                if len(x):
                    o = x + np.array([0.0, 0.0, 1e-3])
                    lit = ~every.intersects_any(o, np.broadcast_to(s, o.shape))
                    page[i] = self.page_albedo / math.pi * s[2] * float(w @ lit)
        return out, page
