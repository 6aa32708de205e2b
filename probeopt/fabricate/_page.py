"""The page under the probe: a diffuse plane that the patches see below the horizon.

The probe stands on its marker page, the plane z = z₀ (probe frame, mm; z₀ the foot plane).
Every patch ray ω with ω_z < 0 that leaves the tunnel meets the page at X = p + t ω,
t = (z₀ − p_z)/ω_z, instead of the environment below the horizon. The page is Lambertian with
albedo ρ_b (`PAGE_ALBEDO` by default) and is lit by the sky and the sun, less what the probe
itself (shell, stem, kernel) hides from it:

    L_page(X) = ρ_b/π [ Σ_j w_j (ω_j·z)⁺ vis(X, ω_j) L(ω_j) + E_sun (s·z)⁺ vis(X, s) ].

The sky part is linear in the environment at the grid nodes: `Page.irradiance` holds the
(P, n) matrix w_j (ω_j·z)⁺ vis(X_p, ω_j) on a polar grid of page points X_p about the foot
(radii geometric from `INNER_RADIUS_MM` to `OUTER_RADII` × the shell radius; beyond it the
probe hides under 0.1 % of the sky and the page is taken as unoccluded), and
`Page.interpolate` spreads a hit point over its four grid neighbours (bilinear in log r and
azimuth). The page is taken as infinite: a real page ends (A4 is 210 × 297 mm) and the table
beyond it is darker, so rays at grazing angles see less than modelled.
"""

import dataclasses
import math

import numpy as np

#: ρ_b of the page: diffuse reflectance of plain white office paper (80 g/m², CIE whiteness
#: about 150) is 0.8–0.9 across the visible; 0.85 is the middle. Override it for a grey card or
#: a table (`ProbeParameters.page_albedo`, the export's tables.json `conversion.page_albedo`).
PAGE_ALBEDO = 0.85
#: The innermost ring of page points (mm from the foot's centre).
INNER_RADIUS_MM = 0.5
#: The outermost ring, in shell radii: a sphere of radius R seen from 20 R away hides 0.08 %
#: of the sky's cosine-weighted irradiance.
OUTER_RADII = 20.0


@dataclasses.dataclass(frozen=True, eq=False)
class Page:
    """The page's geometry and its sky irradiance operator (see the module docstring).

    - `height`: z₀, mm (probe frame); `centre`: (2,) the foot's (x, y), mm; `albedo`: ρ_b.
    - `radii`: (nr,) mm; `azimuths`: (na,) rad, evenly spaced from 0.
    - `irradiance`: (nr · na + 1, n) w_j (ω_j·z)⁺ vis(X_p, ω_j), sr, for the grid nodes ω_j;
      row p = ir · na + ia, and the last row the unoccluded page (vis = 1).
    """

    height: float
    centre: np.ndarray
    albedo: float
    radii: np.ndarray
    azimuths: np.ndarray
    irradiance: np.ndarray

    @classmethod
    def build(
        cls,
        engine,
        height: float,
        centre,
        shell_radius: float,
        directions: np.ndarray,
        weights: np.ndarray,
        *,
        albedo: float = PAGE_ALBEDO,
        n_radii: int = 24,
        n_azimuths: int = 32,
    ) -> "Page":
        """Cast w_j (ω_j·z)⁺ vis(X_p, ω_j) from every grid point X_p of the page against
        ``engine`` (a `ray_intersector` of every printed part), for the grid ``directions``
        (n, 3) with ``weights`` (n,) sr."""
        centre = np.asarray(centre, dtype=np.float64)[:2]
        radii = np.geomspace(INNER_RADIUS_MM, OUTER_RADII * shell_radius, n_radii)
        azimuths = 2.0 * np.pi * np.arange(n_azimuths) / n_azimuths
        points = page_points(height, centre, radii, azimuths)
        up = np.flatnonzero(directions[:, 2] > 0)
        cosw = weights[up] * directions[up, 2]
        rows = np.zeros((len(points) + 1, len(directions)))
        rows[-1, up] = cosw
        # Chunks of page points keep the ray arrays small.
        step = max(1, 400_000 // max(len(up), 1))
        for start in range(0, len(points), step):
            chunk = points[start : start + step]
            o = np.repeat(chunk + np.array([0.0, 0.0, 1e-3]), len(up), axis=0)
            d = np.tile(directions[up], (len(chunk), 1))
            free = ~engine.intersects_any(o, d).reshape(len(chunk), len(up))
            rows[start : start + len(chunk), up] = free * cosw
        return cls(float(height), centre, float(albedo), radii, azimuths, rows)

    def hits(self, points: np.ndarray, directions: np.ndarray):
        """`page_hits` on this page."""
        return page_hits(self.height, points, directions)

    def interpolate(self, x: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """(rows,) the page grid's weights a_p with Σ_p a_p irradiance[p] the bilinear
        interpolation (log r, azimuth) of the irradiance operator at page points ``x`` (m, 3),
        summed with ``weights`` (m,) (default ones): points beyond the outer ring take the
        unoccluded row, points inside the inner ring the inner ring."""
        x = np.asarray(x, dtype=np.float64)
        weights = np.ones(len(x)) if weights is None else np.asarray(weights, np.float64)
        rel = x[:, :2] - self.centre
        r = np.linalg.norm(rel, axis=1)
        phi = np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2.0 * np.pi)
        nr, na = len(self.radii), len(self.azimuths)
        out = np.zeros(nr * na + 1)
        far = r >= self.radii[-1]
        out[-1] = weights[far].sum()
        near = ~far
        lr = np.log(np.maximum(r[near], self.radii[0]))
        log_radii = np.log(self.radii)
        fr = np.interp(lr, log_radii, np.arange(nr))
        i0 = np.minimum(np.floor(fr).astype(int), nr - 2)
        tr = fr - i0
        fa = phi[near] / (2.0 * np.pi) * na
        j0 = np.floor(fa).astype(int) % na
        ta = fa - np.floor(fa)
        j1 = (j0 + 1) % na
        w = weights[near]
        for ri, wr in ((i0, 1.0 - tr), (i0 + 1, tr)):
            for aj, wa in ((j0, 1.0 - ta), (j1, ta)):
                np.add.at(out, ri * na + aj, w * wr * wa)
        return out


def page_hits(height: float, points: np.ndarray, directions: np.ndarray):
    """Where rays from ``points`` (m, 3) along unit ``directions`` (m, 3) meet the page
    z = ``height``: (X (m, 3), hit (m,) bool: the ray goes down from above the page)."""
    dz = directions[:, 2]
    hit = (dz < 0) & (points[:, 2] > height)
    t = np.where(hit, (height - points[:, 2]) / np.where(hit, dz, -1.0), 0.0)
    return points + t[:, None] * directions, hit


def page_points(height: float, centre: np.ndarray, radii: np.ndarray, azimuths: np.ndarray):
    """(nr · na, 3) the polar grid's page points, row ir · na + ia."""
    r, a = np.meshgrid(radii, azimuths, indexing="ij")
    x = centre[0] + (r * np.cos(a)).ravel()
    y = centre[1] + (r * np.sin(a)).ravel()
    return np.stack([x, y, np.full(x.shape, height)], axis=1)


def page_response(
    page: Page,
    points: np.ndarray,
    directions: np.ndarray,
    weights: np.ndarray,
) -> np.ndarray:
    """(n,) the page's share of one patch's response row: with patch rays from ``points``
    (m, 3) along ``directions`` (m, 3), each of weight ``weights`` (m,) (w_d (n·ω_d)⁺ vis / S
    for S sample points: the ray reaches the page unless the shell stops it),

        page_j = ρ_b/π Σ_m weights_m irradiance(X_m)_j,

    so that the page adds ρ/π Σ_j page_j L(ω_j) to the reading S."""
    x, hit = page.hits(points, directions)
    a = page.interpolate(x[hit], weights[hit])
    return (page.albedo / math.pi) * (a @ page.irradiance)
