"""A preview image of the parts, ray cast with Embree (orthographic, exploded along z)."""

import numpy as np

from ._rays import ray_intersector

_MATERIALS = ("kernel", "shell")
_COLOURS = np.array([[235.0, 235.0, 235.0], [70.0, 70.0, 75.0]])
_BACKGROUND = np.array([250.0, 244.0, 236.0])  # BGR, a warm white


def render_preview(
    parts: "list[tuple[str, object]]", shell_radius_mm: float, *, width: int = 640
) -> np.ndarray:
    """An exploded view: top shell lifted by 1.2 R, the kernel in place, the bottom shell (with
    its stem) lowered by 1.2 R, seen from the south-east and above. ``parts`` are
    (material, trimesh.Trimesh) in top-to-bottom order. Returns (H, W, 3) uint8 BGR."""
    import trimesh

    R = shell_radius_mm
    shifts = np.linspace(1.2 * R, -1.2 * R, len(parts))
    meshes, material = [], []
    for (name, mesh), dz in zip(parts, shifts, strict=True):
        moved = mesh.copy()
        moved.apply_translation([0.0, 0.0, dz])
        meshes.append(moved)
        material.append(np.full(len(mesh.faces), _MATERIALS.index(name)))
    scene = trimesh.util.concatenate(meshes)
    material = np.concatenate(material)
    view = np.array([1.0, -1.6, 0.9])
    view /= np.linalg.norm(view)
    right = np.cross([0.0, 0.0, 1.0], view)
    right /= np.linalg.norm(right)
    up = np.cross(view, right)
    corners = scene.bounds
    box = np.array([[x, y, z] for x in corners[:, 0] for y in corners[:, 1] for z in corners[:, 2]])
    u, v = box @ right, box @ up
    pad = 0.05 * (v.max() - v.min())
    height = int(width * (v.max() - v.min() + 2 * pad) / (u.max() - u.min() + 2 * pad))
    us = np.linspace(u.min() - pad, u.max() + pad, width)
    vs = np.linspace(v.max() + pad, v.min() - pad, height)
    uu, vv = np.meshgrid(us, vs)
    origins = uu.reshape(-1, 1) * right + vv.reshape(-1, 1) * up + 4 * R * 3 * view
    directions = np.broadcast_to(-view, origins.shape)
    tri = ray_intersector([scene]).intersects_first(origins, directions)
    image = np.broadcast_to(_BACKGROUND, (len(tri), 3)).copy()
    hit = tri >= 0
    normals = scene.face_normals[tri[hit]]
    light = np.array([0.3, -0.5, 0.8])
    light /= np.linalg.norm(light)
    shade = (
        0.35 + 0.65 * np.clip(normals @ light, 0.0, 1.0) * 0.7 + 0.3 * np.clip(normals @ view, 0, 1)
    )
    base = _COLOURS[material[tri[hit]]]
    image[hit] = np.clip(base * shade[:, None], 0, 255)
    return image.reshape(height, width, 3).astype(np.uint8)
