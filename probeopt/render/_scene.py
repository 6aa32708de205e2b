"""Scenes for the reference renderer: a triangle mesh on a ground plane, with albedos and a
default camera.

Built-ins (ENU, scene units ≈ metres, ground at z = 0):

- ``poles``: thin vertical cylinders on the ground, whose sun shadows are long thin lines: the
  high-frequency shadows that separate a sharp lighting basis from a blurry one.
- ``blob``: a gyroid sheet cut by a ball (manifold3d's level set), a porous self-shadowing
  object that stands in for the paper's dragon.
- `scene_from_mesh(path)`: a user mesh, scaled to a nominal size and stood on the ground at its
  lowest point.

Every scene carries a default camera, made the same way for all three (see `Scene`).
"""

import dataclasses
import math
import os
from typing import Literal

import numpy as np

from ._camera import Camera

SceneName = Literal["poles", "blob"]
SCENE_NAMES = ("poles", "blob")


@dataclasses.dataclass(frozen=True)
class Scene:
    """A diffuse scene: one triangle mesh (objects and ground), per-face albedo and a camera.

    - `mesh`: a `trimesh.Trimesh` in ENU, scene units.
    - `face_albedo`: (F,) grey diffuse albedo ρ of each face, in [0, 1).
    - `face_object`: (F,) int, 0 for the ground and 1, 2, ... for the objects.
    - `smooth`: (F,) bool, shade with interpolated vertex normals (else the face normal).
    - `camera`: the default `Camera` (its size is replaced by the caller's).
    - `name`: a label.

    The built-in scenes and `scene_from_mesh` make the default camera the same way: a pinhole
    with up = +z and a vertical field of view of 40°, looking at the objects' centre c from
    azimuth 160° (clockwise from North: South-South-East) and elevation 30°, at the distance
    d = 1.25 s / tan 20° ≈ 3.43 s that frames an object of size s, so
    position = c + d (sin 160° cos 30°, cos 160° cos 30°, sin 30°), ENU scene units. For
    ``poles`` c = (−0.3, 0.4, 0.3) and s = 1.6, for ``blob`` c = (0, 0, 0.9) and s = 1.8, and
    for a mesh c = (0, 0, h/2) (h its height after scaling) and s = its `size`.
    `render_comparison(camera=...)`, or ``probeopt render --camera-position/--camera-target/
    --camera-up/--fov``, replaces it; `Camera.describe()` is what ``metrics.json`` records.
    """

    mesh: object
    face_albedo: np.ndarray
    face_object: np.ndarray
    smooth: np.ndarray
    camera: Camera
    name: str

    def __post_init__(self):
        f = len(self.mesh.faces)
        for field in ("face_albedo", "face_object", "smooth"):
            if np.shape(getattr(self, field)) != (f,):
                raise ValueError(
                    f"`{field}` must have shape ({f},), got {np.shape(getattr(self, field))}"
                )
        albedo = np.asarray(self.face_albedo)
        if not np.all((albedo >= 0) & (albedo < 1)):
            raise ValueError("`face_albedo` must lie in [0, 1) (an energy-conserving diffuse BRDF)")

    @property
    def extent(self) -> float:
        """The size of the objects' bounding box (largest side), scene units."""
        keep = self.face_object > 0
        v = np.asarray(self.mesh.vertices)[np.unique(np.asarray(self.mesh.faces)[keep])]
        return float(np.max(v.max(axis=0) - v.min(axis=0)))


def _ground(half: float, n: int, albedo: float):
    """A square of side 2·half at z = 0, split into n × n quads (vertices for per-vertex
    transport), normals up."""
    import trimesh

    t = np.linspace(-half, half, n + 1)
    x, y = np.meshgrid(t, t, indexing="xy")
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=-1)
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    a, b, c, d = i, i + 1, i + n + 2, i + n + 1
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    return trimesh.Trimesh(vertices, faces, process=False), albedo


def _assemble(objects, *, ground_half, ground_albedo, smooth_objects, camera, name) -> Scene:
    """Concatenate the ground and the objects [(mesh, albedo), ...] into one Scene."""
    import trimesh

    ground, g_albedo = _ground(ground_half, 24, ground_albedo)
    parts = [(ground, g_albedo), *objects]
    mesh = trimesh.util.concatenate([m for m, _ in parts])
    albedo = np.concatenate([np.full(len(m.faces), a) for m, a in parts])
    owner = np.concatenate([np.full(len(m.faces), i) for i, (m, _) in enumerate(parts)])
    smooth = (owner > 0) & smooth_objects
    return Scene(mesh, albedo, owner, smooth, camera, name)


# The default view (`Scene`'s docstring): azimuth from North and elevation, degrees; the vertical
# field of view; at the centre the view's half-height is 1.25 × the object's size.
_AZIMUTH_DEG, _ELEVATION_DEG, _FOV_DEG, _MARGIN = 160.0, 30.0, 40.0, 1.25


def _default_camera(centre: np.ndarray, size: float) -> Camera:
    """A view from the South-South-East, 30° above the horizon, framing an object of `size`."""
    az, el = math.radians(_AZIMUTH_DEG), math.radians(_ELEVATION_DEG)
    view = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
    distance = _MARGIN * size / math.tan(math.radians(0.5 * _FOV_DEG))
    return Camera(centre + distance * view, centre, fov_deg=_FOV_DEG)


def poles_scene(*, albedo: float = 0.7, ground_albedo: float = 0.5) -> Scene:
    """Five thin poles (radius 0.03, heights 0.8–1.2) on a ground square of side 8."""
    import trimesh

    spots = [(-0.6, 0.3, 1.0), (-0.2, -0.3, 1.2), (0.25, 0.4, 0.8), (0.6, -0.1, 1.1), (0, 0, 0.9)]
    objects = []
    for x, y, h in spots:
        pole = trimesh.creation.cylinder(radius=0.03, height=h, sections=24)
        pole.apply_translation((x, y, 0.5 * h))
        objects.append((pole, albedo))
    camera = _default_camera(np.array([-0.3, 0.4, 0.3]), 1.6)
    return _assemble(
        objects,
        ground_half=4.0,
        ground_albedo=ground_albedo,
        smooth_objects=False,
        camera=camera,
        name="poles",
    )


def _gyroid_ball(radius: float, period: float, thickness: float, edge: float):
    """A gyroid sheet |g(p)| < thickness inside the ball |p − (0, 0, r)| < r (manifold3d)."""
    import manifold3d
    import trimesh

    w = 2.0 * math.pi / period
    sin, cos, sqrt = math.sin, math.cos, math.sqrt

    def sdf(x: float, y: float, z: float) -> float:
        z = z - radius
        g = sin(w * x) * cos(w * y) + sin(w * y) * cos(w * z) + sin(w * z) * cos(w * x)
        # Positive inside: the ball and the sheet, each roughly in distance units.
        return min(radius - sqrt(x * x + y * y + z * z), (thickness - abs(g)) / w)

    r = radius + 2 * edge
    bounds = [-r, -r, -2 * edge, r, r, 2 * radius + 2 * edge]
    solid = manifold3d.Manifold.level_set(sdf, bounds, edge)
    out = solid.to_mesh()
    mesh = trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts))
    # The level set's lowest vertex sits just above z = 0; stand it on the ground.
    mesh.apply_translation((0.0, 0.0, -float(mesh.vertices[:, 2].min())))
    return mesh


def blob_scene(*, albedo: float = 0.7, ground_albedo: float = 0.5, edge: float = 0.05) -> Scene:
    """A gyroid ball of radius 1 (period 0.9) on a ground square of side 12; `edge` sets the
    level set's triangle size (0.05: about 56 000 triangles, under a second)."""
    mesh = _gyroid_ball(1.0, 0.9, 0.9, edge)
    camera = _default_camera(np.array([0.0, 0.0, 0.9]), 1.8)
    return _assemble(
        [(mesh, albedo)],
        ground_half=6.0,
        ground_albedo=ground_albedo,
        smooth_objects=True,
        camera=camera,
        name="blob",
    )


def scene_from_mesh(
    path: str | os.PathLike,
    *,
    size: float = 2.0,
    albedo: float = 0.7,
    ground_albedo: float = 0.5,
    smooth: bool = True,
) -> Scene:
    """A user mesh as a scene: scaled so its largest side is `size`, centred over the origin
    and stood on a ground square (side 6·size) at its lowest point. The file's +z is Up.

    The scene's camera looks at (0, 0, h/2), h the scaled mesh's height, from the
    South-South-East (azimuth 160°, elevation 30°) at 1.25·size / tan 20° ≈ 3.43·size, with a
    vertical field of view of 40° and up = +z (`Scene` gives the formula). For the
    default `size` = 2 it stands at (2.03, −5.59, h/2 + 3.43), ENU scene units.

    **Raises:** `ValueError` with a one-line message when the file cannot be read as a mesh.
    """
    import trimesh

    path = os.fspath(path)
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as error:
        raise ValueError(f"cannot read mesh {path!r}: {type(error).__name__}: {error}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"cannot read mesh {path!r}: the file holds no triangles")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.all(np.isfinite(vertices)):
        raise ValueError(f"cannot read mesh {path!r}: it has non-finite vertices")
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float(np.max(hi - lo))
    if not extent > 0:
        raise ValueError(f"cannot read mesh {path!r}: it is degenerate (zero size)")
    if not size > 0:
        raise ValueError(f"`size` must be > 0, got {size!r}")
    scale = size / extent
    centre = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2]])
    mesh = trimesh.Trimesh((vertices - centre) * scale, np.asarray(mesh.faces), process=True)
    height = float(mesh.vertices[:, 2].max())
    camera = _default_camera(np.array([0.0, 0.0, 0.5 * height]), size)
    return _assemble(
        [(mesh, albedo)],
        ground_half=3.0 * size,
        ground_albedo=ground_albedo,
        smooth_objects=smooth,
        camera=camera,
        name=os.path.splitext(os.path.basename(path))[0] or "mesh",
    )


def builtin_scene(name: str) -> Scene:
    """The built-in scene `name` ("poles" or "blob")."""
    if name == "poles":
        return poles_scene()
    if name == "blob":
        return blob_scene()
    raise ValueError(f"`scene` must be one of {SCENE_NAMES} or a mesh file, got {name!r}")
