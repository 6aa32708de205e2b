"""The ray engine: Embree through trimesh (embreex), refused when only the slow engine exists.

`ray_intersector` is the package's one wrapper of trimesh's Embree engine: `probeopt.prt` (PRT
transport) and `probeopt.render` (the reference renderer) cast their rays through it too.
"""

from collections.abc import Sequence

import numpy as np


def ray_intersector(meshes: Sequence):
    """An Embree `trimesh.ray.ray_pyembree.RayMeshIntersector` over ``meshes``: a sequence of
    `trimesh.Trimesh`, concatenated when there are several (one mesh is used as it is).

    Its queries (`intersects_any`, `intersects_first`, `intersects_id`) take ray origins and
    unit directions of shape (n, 3) in the meshes' frame and units; Embree works in float32.

    **Raises:** `RuntimeError` when trimesh has no Embree (install ``embreex``, a core
    dependency): the pure-Python fallback is ~1000× slower and would make the response
    simulation, PRT transport and rendering take hours.
    """
    import trimesh

    if not trimesh.ray.has_embree:
        raise RuntimeError(
            "trimesh has no Embree ray engine; install `embreex` (pip install embreex)"
        )
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    mesh = trimesh.util.concatenate(list(meshes)) if len(meshes) > 1 else meshes[0]
    return RayMeshIntersector(mesh)


def fibonacci_directions(n: int) -> np.ndarray:
    """n directions of `probeopt.sphere.fibonacci_grid` as float64 numpy (weights 4π/n)."""
    from ..sphere import fibonacci_grid

    return np.asarray(fibonacci_grid(n).directions, dtype=np.float64)
