"""Synthetic photos of the printed probe, for the closed capture loop (no physical probe).

The scene, in the probe frame (mm): the exported kernel (white, albedo ρ), the two shell
halves (black) and the ChArUco page of the export (marker.png) on the board plane, seen by a
`probeopt.render.Camera` pinhole. A kernel point p on patch i is shaded with the integral that
`probeopt.fabricate.simulate_response` uses, on the same direction grid ω_j, w_j:

    L_o(p) = ρ/π [ Σ_{j: ω_j,z ≥ 0} w_j (n_i·ω_j)⁺ vis(p, ω_j) L_sky(ω_j)
                 + Σ_{j: ω_j,z < 0} w_j (n_i·ω_j)⁺ vis(p, ω_j) L_page(X_pj)
                 + (n_i·s)⁺ vis(p, s) [s_z > 0] E_sun ],

the sun at its exact direction s (a shadow ray per lookup point), and below the horizon the
page the probe stands on (`probeopt.fabricate._page`: albedo ρ_b, lit by the sky through its
own polar grid of page points and by the sun through one shadow ray per page point X_pj, so
the probe's shadow is sharp). With ``page_albedo=None`` the rays below the horizon see the
environment (no page). The disk average of L_o is the printed probe's reading S_i = ρ/π
(M_b L + E m_s)_i up to the response's sampling, so what remains of a closed-loop error is
registration, sampling, quantisation and the disk's own non-uniformity.
vis is cast against the exported shell (Embree) for every direction within a band about the
cell's boundary; deeper inside P_i a tunnel D_i ⊕ cone(P_i) sees everything, and beyond
1.5 × the margin bound (+ 2°) outside nothing, so those are set without casting. L_o is
computed on a G × G grid over the patch opening and looked up bilinearly.

The page, table and shell are given camera-linear values directly (they carry geometry, not
the lighting under test). The page is one homography of its texture, drawn with 3 × 3 samples
per pixel from an area-averaged pyramid and box-filtered to pixels, as a sensor integrates:
point samples alias the markers at grazing views (the detector then misses the board), and a
¼-texel pyramid shift biased the corners by ~0.3 px. Rays past the probe's silhouette see that
filtered page. The linear image u = exposure · L_o (patches) is encoded with the
camera transfer, given Gaussian noise of ``noise`` code values and quantised to 8 bits.
"""

import math

import numpy as np

from ..fabricate import KERNEL_ALBEDO, PAGE_ALBEDO, Page, ray_intersector
from ..partition import nearest_cell
from ..render import Camera, Lighting
from ._intrinsics import Intrinsics, pinhole
from ._placement import Placement
from ._probe import load_probe
from ._transfer import Transfer, transfer_from
from ._virtual import VirtualProbe

_PAGE_PX_PER_MM = 10.0
_PARTS = ("kernel", "shell_top", "shell_bottom")
#: Page samples per pixel along each axis (box-filtered to the pixel).
_PAGE_SUPERSAMPLE = 3


def camera_pose(camera: Camera) -> tuple[Intrinsics, np.ndarray, np.ndarray]:
    """(intrinsics, R, t) of a `probeopt.render.Camera` in OpenCV's model: X_cam = R X + t
    with camera axes x right, y down, z forward; the same pixel rays as `Camera.rays`."""
    f, r, u = camera.frame()
    rotation = np.stack([r, -u, f])
    return (
        pinhole(camera.width, camera.height, fov_deg=camera.fov_deg),
        rotation,
        -rotation @ camera.position,
    )


def orbit_cameras(
    n: int,
    *,
    distance_mm: float = 200.0,
    elevations_deg: tuple[float, float] = (30.0, 75.0),
    fov_deg: float = 45.0,
    width: int = 1024,
    height: int = 768,
    phase_deg: float = 0.0,
) -> list[Camera]:
    """``n`` cameras around the probe (probe frame, mm), as a user walks round it: azimuths
    evenly spread from ``phase_deg``, elevations swept between ``elevations_deg``, each
    looking at a point 30 mm below the probe centre with +z up."""
    cams = []
    for j in range(n):
        az = math.radians(phase_deg + 360.0 * j / n)
        t = 0.5 if n == 1 else j / (n - 1)
        el = math.radians(elevations_deg[0] + (elevations_deg[1] - elevations_deg[0]) * t)
        d = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
        cams.append(
            Camera(distance_mm * d, (0.0, 0.0, -30.0), fov_deg=fov_deg, width=width, height=height)
        )
    return cams


def _lookup(texture: np.ndarray, u: np.ndarray, v: np.ndarray, *, border: float | None):
    """Bilinear samples of ``texture`` (h, w[, c]) at float pixel coordinates (n,) (pixel
    centres at integers): outside, ``border`` (None: the nearest edge texel)."""
    import cv2

    n = len(u)
    width = 1024
    rows = max(1, -(-n // width))
    pad = rows * width - n
    mu = np.pad(u.astype(np.float32), (0, pad)).reshape(rows, width)
    mv = np.pad(v.astype(np.float32), (0, pad)).reshape(rows, width)
    mode = cv2.BORDER_REPLICATE if border is None else cv2.BORDER_CONSTANT
    out = cv2.remap(texture, mu, mv, cv2.INTER_LINEAR, borderMode=mode, borderValue=border or 0.0)
    return out.reshape(rows * width, -1)[:n]


def _band_distance(directions: np.ndarray, d: np.ndarray, i: int) -> np.ndarray:
    """A signed angle (rad) of ω to cell i's boundary: min_j asin(ω·(d_i − d_j)/|d_i − d_j|),
    positive inside; outside it is a lower bound of the distance to the cell."""
    others = np.delete(d, i, axis=0)
    diff = d[i] - others
    norm = np.linalg.norm(diff, axis=1)
    return np.arcsin(np.clip((directions @ diff.T) / norm, -1.0, 1.0)).min(axis=1)


class SyntheticProbe:
    """The exported probe ready to photograph (see the module docstring).

    **Arguments:** `design`: the exported folder (needs response.npz), its `ProbeExport` or
    its `load_probe`;
    `albedo`: ρ of the kernel; `grid`: G, lookup points across the opening;
    `page_albedo`: ρ_b of the page under the probe (None: no page, the environment below).
    """

    def __init__(
        self,
        design,
        *,
        albedo: float = KERNEL_ALBEDO,
        grid: int = 12,
        page_albedo: float | None = PAGE_ALBEDO,
    ):
        probe = load_probe(design)
        if probe.response is None:
            raise ValueError(f"{probe.name!r} has no response.npz to shade the patches")
        self.probe = probe
        self.albedo = float(albedo)
        self.virtual = VirtualProbe(probe)
        self.grid = grid
        self._rays = {}
        response = probe.response
        omega = np.asarray(response.directions, dtype=np.float64)
        weights = np.asarray(response.weights, dtype=np.float64)
        self.directions = omega
        self.node_weights = weights
        self.half = probe.patch_radius_mm / math.cos(math.pi / probe.circle_segments)
        coords = (np.arange(grid) + 0.5) / grid * 2.0 - 1.0
        gx, gy = np.meshgrid(coords * self.half, coords * self.half)
        local = np.stack([gx.ravel(), gy.ravel()], axis=1)
        inside = np.linalg.norm(local, axis=1) <= self.half
        # Grid points outside the opening take their nearest inside value (lookup padding).
        nearest = np.flatnonzero(inside)[
            np.argmin(np.linalg.norm(local[:, None] - local[inside][None], axis=2), axis=1)
        ]
        self._nearest = nearest
        self._inside = np.flatnonzero(inside)
        inner = math.radians(2.0)
        outer = math.radians(1.5 * probe.margin_bound_deg + 2.0)
        self._fronts, self._vis, self._cosw = [], [], []
        self._points, self._page_x, self._page_a = [], [], []
        self.page = None
        if page_albedo is not None:
            foot = np.asarray(probe.export.tables["assembly"]["foot_mm"], dtype=np.float64)
            radius = float(probe.export.tables["parameters"]["shell_radius_mm"])
            engine = ray_intersector([probe.export.meshes[p] for p in _PARTS])
            # A finer page grid than the response's: an independent sampling of the page.
            self.page = Page.build(
                engine,
                foot[2],
                foot[:2],
                radius,
                omega,
                weights,
                albedo=page_albedo,
                n_radii=32,
                n_azimuths=48,
            )
            self._engine = engine
        for i in range(probe.k):
            n = probe.normals[i]
            cos = omega @ n
            front = np.flatnonzero(cos > 0)
            sd = _band_distance(omega[front], probe.directions, i)
            e1, e2 = probe.patch_frames[i]
            points = probe.patch_centres[i] + local[inside] @ np.stack([e1, e2])
            vis = np.zeros((len(points), len(front)), dtype=bool)
            vis[:, sd >= inner] = True
            band = np.flatnonzero((sd < inner) & (sd > -outer))
            if len(band):
                o = np.repeat(points, len(band), axis=0)
                dirs = np.tile(omega[front][band], (len(points), 1))
                hit = self.virtual.unoccluded(o, np.broadcast_to(n, o.shape), dirs)
                vis[:, band] = hit.reshape(len(points), len(band))
            cosw = cos[front] * weights[front]
            if self.page is not None:
                # Below the horizon the rays meet the page: their sky term is the page's.
                down = omega[front, 2] < 0
                xs, ws, owners = [], [], []
                rows = np.zeros((len(points), self.page.irradiance.shape[0]))
                for q, p in enumerate(points):
                    sel = np.flatnonzero(vis[q] & down)
                    x, _ = self.page.hits(np.broadcast_to(p, (len(sel), 3)), omega[front][sel])
                    rows[q] = self.page.interpolate(x, cosw[sel])
                    xs.append(x)
                    ws.append(cosw[sel])
                    owners.append(np.full(len(sel), q))
                # Page points X_pj (lifted off the page), their weights and lookup points.
                self._page_x.append(
                    (
                        np.concatenate(xs) + np.array([0.0, 0.0, 1e-3]),
                        np.concatenate(ws),
                        np.concatenate(owners),
                    )
                )
                self._page_a.append(rows)
                vis = vis & ~down[None, :]
            self._points.append(points)
            self._fronts.append(front)
            self._vis.append(vis)
            self._cosw.append(cosw)

    def patch_textures(self, lighting: Lighting) -> np.ndarray:
        """(k, G, G, 3) L_o on each patch's lookup grid (row: e2, column: e1), W·sr⁻¹·m⁻²."""
        sky = lighting.radiance(self.directions)
        sun = None
        if lighting.has_sun:
            sun = np.asarray(lighting.sun.direction, dtype=np.float64)
            sun = sun / np.linalg.norm(sun)
            e_sun = np.asarray(lighting.sun.irradiance, dtype=np.float64)
        page_sky = None if self.page is None else self.page.irradiance @ sky  # (rows, 3)
        rho_b = 0.0 if self.page is None else self.page.albedo / math.pi
        g = self.grid
        out = np.zeros((self.probe.k, g * g, 3))
        for i, (front, vis, cosw) in enumerate(
            zip(self._fronts, self._vis, self._cosw, strict=True)
        ):
            values = (vis * cosw) @ sky[front]
            if page_sky is not None:
                values = values + rho_b * self._page_a[i] @ page_sky
            if sun is not None and (self.page is None or sun[2] > 0):
                n = self.probe.normals[i]
                cos = float(n @ sun)
                lit = np.zeros(len(values))
                if cos > 0:
                    p = self._points[i]
                    free = self.virtual.unoccluded(
                        p, np.broadcast_to(n, p.shape), np.broadcast_to(sun, p.shape)
                    )
                    lit = cos * free
                if self.page is not None:
                    x, w, owner = self._page_x[i]
                    if len(x):
                        shade = ~self._engine.intersects_any(x, np.broadcast_to(sun, x.shape))
                        lit = lit + rho_b * sun[2] * np.bincount(
                            owner, weights=w * shade, minlength=len(lit)
                        )
                values = values + np.outer(lit, e_sun)
            full = np.zeros((g * g, 3))
            full[self._inside] = values
            out[i] = full[self._nearest]
        return (self.albedo / math.pi) * out.reshape(self.probe.k, g, g, 3)

    def predicted(self, lighting: Lighting, *, calibrated: bool = False) -> np.ndarray:
        """(k, 3) the coefficients the simulated response predicts on the page,
        L_i = (Q (M_b L + E m_s))_i / C_i (Q = I unless ``calibrated``; m_s
        `Response.sun_response`, exact)."""
        r = self.probe.response
        s = r.on_page @ lighting.radiance(self.directions)
        if lighting.has_sun:
            m_s = r.sun_response(np.asarray(lighting.sun.direction))
            s = s + np.outer(m_s, np.asarray(lighting.sun.irradiance))
        if calibrated:
            s = np.asarray(r.calibration) @ s
        return s / np.asarray(r.cosine_integrals)[:, None]

    def render(
        self,
        camera: Camera,
        textures: np.ndarray,
        *,
        exposure: float,
        transfer: "Transfer | str | float" = "srgb",
        noise: float = 0.6,
        supersample: int = 1,
        rng: np.random.Generator | None = None,
        page: float = 0.7,
        table: float = 0.12,
        background: float = 0.25,
        shell: float = 0.05,
        placement: Placement | None = None,
    ) -> np.ndarray:
        """One photo (H, W, 3) RGB uint8 from ``camera`` (probe frame, mm) with the patch
        ``textures`` (`patch_textures`) scaled by ``exposure`` into camera-linear units; the
        page's white at ``page``, the table and background at their values, and the black
        shell at ``shell`` × the median patch value (its albedo relative to the kernel's,
        lit like the patches). `placement`: where the probe stands on its page (`Placement`;
        default the printed footprint): the page moves under the probe, the camera stays
        in the probe frame."""
        import cv2

        rng = np.random.default_rng(0) if rng is None else rng
        transfer = transfer_from(transfer)
        intr, rot, trans = camera_pose(camera)
        h, w = camera.height, camera.width
        centre = camera.position
        kinv = np.linalg.inv(intr.matrix)
        to_board = self.probe.probe_to_board
        if placement is not None:
            to_board = placement.probe_to_board(to_board, self.probe.foot_on_board)
        from_board = np.linalg.inv(to_board)
        plane_point, plane_normal = from_board[:3, 3], from_board[:3, 2]
        ss_page = _PAGE_SUPERSAMPLE
        texture, scale = self._page_texture(camera, ss_page)
        origin = np.asarray(self.probe.marker["board_origin_on_page_mm"], dtype=np.float64)
        # The page is a plane: the whole image is one homography of its texture,
        # H = K [r1 r2 t] (board → image) after texel → board mm. It is drawn on an
        # s×-finer grid and box-filtered to pixels (cv2.INTER_AREA at an integer factor), as
        # a sensor integrates over its pixel: point samples alias the markers at grazing
        # views, and the detector then misses them.
        r_cb = rot @ from_board[:3, :3]
        t_cb = rot @ from_board[:3, 3] + trans
        board_to_image = intr.matrix @ np.stack([r_cb[:, 0], r_cb[:, 1], t_cb], axis=1)
        sx, sy = scale
        texel_to_board = np.array(
            [[1 / sx, 0, 0.5 / sx - origin[0]], [0, 1 / sy, 0.5 / sy - origin[1]], [0, 0, 1]]
        )
        # Pixel centres at integers on both grids: fine x_f = s x + (s − 1)/2.
        to_fine = np.array([[ss_page, 0, 0.5 * (ss_page - 1)], [0, ss_page, 0.5 * (ss_page - 1)]])
        to_fine = np.vstack([to_fine, [0, 0, 1]])
        warped = cv2.warpPerspective(
            texture,
            to_fine @ board_to_image @ texel_to_board,
            (w * ss_page, h * ss_page),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=-1.0,
        )
        fine = np.where(warped >= 0, np.float32(page) * warped, np.float32(table))
        flat = cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA)
        # Rays meet the plane where (P0 − C)·n / (d·n) > 0, d = Rᵀ K⁻¹ (u, v, 1): linear in u, v
        # (the horizon is left aliased: nothing is measured there).
        g = (kinv.T @ rot) @ plane_normal * ((plane_point - centre) @ plane_normal)
        side = g[0] * np.arange(w)[None, :] + g[1] * np.arange(h)[:, None] + g[2]
        flat = np.where(side > 0, flat, np.float32(background))
        # Grey everywhere but the probe: encoded once per pixel, not per channel.
        codes = np.repeat(transfer.encode(flat)[..., None], 3, axis=2)

        def plane_distance(dirs):
            """The board plane's distance along unit probe-frame rays (n, 3) (inf where the
            ray misses it): the mesh is seen only where it is nearer."""
            denom = dirs @ plane_normal
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ((plane_point - centre) @ plane_normal) / denom
            return np.where(np.isfinite(t) & (t > 0), t, np.inf)

        box = self._probe_box(intr, rot, trans)
        if box is not None:
            x0, y0, x1, y1 = box
            ss = supersample
            key = (*camera.position, *camera.look_at, camera.fov_deg, w, h, ss)
            if key not in self._rays:
                # The ray casts depend on the pose only: kept for other lightings.
                offsets = (np.arange(ss) + 0.5) / ss - 0.5
                bx, by = np.meshgrid(
                    np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64)
                )
                ox, oy = np.meshgrid(offsets, offsets)
                px = (bx[..., None] + ox.ravel()).ravel()
                py = (by[..., None] + oy.ravel()).ravel()
                sub = np.stack([px, py, np.ones_like(px)], axis=1) @ (rot.T @ kinv).T
                sub /= np.linalg.norm(sub, axis=1, keepdims=True)
                if len(self._rays) > 64:
                    self._rays.clear()
                self._rays[key] = (sub, *self.virtual.cast(centre, sub))
            sub, best, part, face = self._rays[key]
            level = shell * exposure * float(np.median(textures))
            # Sub-rays that miss the probe see the (anti-aliased) page behind their pixel.
            behind = np.repeat(flat[y0:y1, x0:x1].reshape(-1), ss * ss)
            values = self._shade(
                centre,
                sub,
                best,
                part,
                face,
                textures * exposure,
                level,
                behind,
                plane_distance(sub),
            )
            block = values.reshape(y1 - y0, x1 - x0, ss * ss, 3).mean(axis=2)
            codes[y0:y1, x0:x1] = transfer.encode(block.astype(np.float32))
        codes += noise * rng.standard_normal(codes.shape, np.float32)
        return np.clip(np.round(codes), 0, 255).astype(np.uint8)

    def _page_texture(self, camera: Camera, supersample: int) -> tuple[np.ndarray, tuple]:
        """The page reflectance (0..1, float32) at the pyramid level whose texels are no
        finer than the head-on footprint of a 1/``supersample`` pixel, and its texels per mm
        (x, y). Levels halve by area averaging (`cv2.INTER_AREA`), which keeps texel centres
        at (i + ½)/scale; `cv2.pyrDown` would shift them by ¼ texel per level."""
        import cv2

        if not hasattr(self, "_pyramid"):
            page = self.probe.export.marker
            levels = [page.astype(np.float32) / 255.0]
            for _ in range(4):
                hh, ww = levels[-1].shape
                size = (max(1, round(ww / 2)), max(1, round(hh / 2)))
                levels.append(cv2.resize(levels[-1], size, interpolation=cv2.INTER_AREA))
            self._pyramid = levels
        intr, _, _ = camera_pose(camera)
        mm_per_px = np.linalg.norm(camera.position) / intr.matrix[0, 0] / supersample
        level = int(np.clip(math.floor(math.log2(max(_PAGE_PX_PER_MM * mm_per_px, 1.0))), 0, 4))
        tex = self._pyramid[level]
        page_mm = self.probe.marker["page_mm"]
        return tex, (tex.shape[1] / float(page_mm[0]), tex.shape[0] / float(page_mm[1]))

    def _probe_box(self, intr, rot, trans):
        import itertools

        lo, hi = self.virtual.bounds
        corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
        cam = corners @ rot.T + trans
        if np.any(cam[:, 2] <= 0):
            return 0, 0, intr.width, intr.height
        uv = (cam @ intr.matrix.T)[:, :2] / cam[:, 2:3]
        x0, y0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - 2, 0)
        x1 = min(int(np.ceil(uv[:, 0].max())) + 3, intr.width)
        y1 = min(int(np.ceil(uv[:, 1].max())) + 3, intr.height)
        if x1 <= x0 or y1 <= y0:
            return None
        return int(x0), int(y0), x1, y1

    def _shade(self, centre, dirs, best, part, face, textures, shell, behind, plane_t):
        """Per sub-ray (n, 3) RGB: the kernel's patch texture, the shell at ``shell`` (lit
        more where it faces the camera), else ``behind`` (n,), the page seen past the probe."""
        n = len(dirs)
        out = np.repeat(behind[:, None], 3, axis=1).astype(np.float64)
        on_mesh = (part >= 0) & (best < plane_t)
        shells = on_mesh & (part > 0)
        if shells.any():
            normal = np.zeros((n, 3))
            for index in (1, 2):
                sel = shells & (part == index)
                normal[sel] = self.virtual.shells[index - 1].face_normals[face[sel]]
            facing = np.abs(np.einsum("ij,ij->i", normal[shells], dirs[shells]))
            out[shells] = (shell * (0.4 + 0.6 * facing))[:, None]
        kern = np.flatnonzero(on_mesh & (part == 0))
        if len(kern):
            probe, g = self.probe, self.grid
            points = centre + best[kern, None] * dirs[kern]
            normals = self.virtual.kernel.face_normals[face[kern]]
            cell = nearest_cell(normals, np.asarray(probe.normals))
            rel = points - probe.patch_centres[cell]
            frames = probe.patch_frames[cell]
            x = np.einsum("ij,ij->i", rel, frames[:, 0])
            y = np.einsum("ij,ij->i", rel, frames[:, 1])
            gx = (x / self.half + 1.0) * 0.5 * g - 0.5
            gy = (y / self.half + 1.0) * 0.5 * g - 0.5
            for i in np.unique(cell):
                sel = cell == i
                tex = textures[i].astype(np.float32)
                out[kern[sel]] = _lookup(tex, gx[sel], gy[sel], border=None)
        return out
