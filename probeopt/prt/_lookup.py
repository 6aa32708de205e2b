"""Cell-index lookup maps: equirect (project layout) and OpenGL cubemap faces.

GL world frame (an assumption every engine converter shares): Y up, right-handed, with ENU
x (East) → GL +X, ENU z (Up) → GL +Y, ENU y (North) → GL −Z, i.e. GL = R ENU with
R = [[1, 0, 0], [0, 0, 1], [0, −1, 0]]. With ``heading_deg`` h, GL −Z points at azimuth h
(clockwise from North) instead, and GL +X at h + 90°.

Cubemap faces follow the OpenGL specification ("Selection of cube map images"): face order
+X, −X, +Y, −Y, +Z, −Z; a GL direction r with major axis ma gives (s, t) = ½(sc/|ma| + 1,
tc/|ma| + 1) with (sc, tc) = (−r_z, −r_y), (r_z, −r_y), (r_x, r_z), (r_x, −r_z), (r_x, −r_y),
(−r_x, −r_y) for the six faces. Texel (row i, column j) of a face has s = (j + ½)/R and
t = (i + ½)/R: row 0 is the first row passed to glTexImage2D (t = 0).
"""

import math

import numpy as np

from ..partition import nearest_cell

FACES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")
FACE_FILES = ("posx", "negx", "posy", "negy", "posz", "negz")


def enu_to_gl(heading_deg: float = 0.0) -> np.ndarray:
    """The rotation R (3, 3), GL = R · ENU (rows: GL +X, +Y, +Z in ENU coordinates)."""
    h = math.radians(heading_deg)
    return np.array(
        [
            [math.cos(h), -math.sin(h), 0.0],
            [0.0, 0.0, 1.0],
            [-math.sin(h), -math.cos(h), 0.0],
        ]
    )


def cubemap_gl_directions(resolution: int) -> np.ndarray:
    """Unit GL-frame directions of the texel centres, (6, R, R, 3) in the face order above."""
    s = (np.arange(resolution) + 0.5) / resolution
    sc = np.broadcast_to(2.0 * s[None, :] - 1.0, (resolution, resolution))
    tc = np.broadcast_to(2.0 * s[:, None] - 1.0, (resolution, resolution))
    one = np.ones_like(sc)
    faces = [
        (one, -tc, -sc),
        (-one, -tc, sc),
        (sc, one, tc),
        (sc, -one, -tc),
        (sc, -tc, one),
        (-sc, -tc, -one),
    ]
    d = np.stack([np.stack(f, axis=-1) for f in faces])
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def cubemap_directions(resolution: int, *, heading_deg: float = 0.0) -> np.ndarray:
    """Unit ENU directions of the GL cubemap texel centres, (6, R, R, 3)."""
    return cubemap_gl_directions(resolution) @ enu_to_gl(heading_deg)


def direction_to_cubemap(
    directions: np.ndarray, resolution: int, *, heading_deg: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face, row, column) of ENU directions (n, 3) in the GL cubemap (the spec's table)."""
    r = np.asarray(directions, dtype=np.float64) @ enu_to_gl(heading_deg).T
    ax = np.abs(r)
    major = np.argmax(ax, axis=1)
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    positive = r[np.arange(len(r)), major] >= 0
    face = 2 * major + (~positive)
    table = {
        0: (-z, -y), 1: (z, -y), 2: (x, z), 3: (x, -z), 4: (x, -y), 5: (-x, -y),
    }  # fmt: skip
    sc = np.zeros(len(r))
    tc = np.zeros(len(r))
    ma = ax[np.arange(len(r)), major]
    for f, (a, b) in table.items():
        sel = face == f
        sc[sel], tc[sel] = a[sel], b[sel]
    s = 0.5 * (sc / ma + 1.0)
    t = 0.5 * (tc / ma + 1.0)
    col = np.clip((s * resolution).astype(int), 0, resolution - 1)
    row = np.clip((t * resolution).astype(int), 0, resolution - 1)
    return face, row, col


def cell_index(generators: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """argmax_i ω·d_i for directions (..., 3): the Voronoi cell of each (ties: lowest index)."""
    shape = directions.shape[:-1]
    flat = np.asarray(directions).reshape(-1, 3)
    return nearest_cell(flat, np.asarray(generators)).reshape(shape)


def lookup_dtype(k: int):
    """uint8 when k < 256, else uint16 (the PNG depths)."""
    return np.uint8 if k < 256 else np.uint16
