"""The ray engine: Embree through trimesh (embreex), refused when only the slow engine exists."""

import numpy as np


def intersector(meshes):
    """An Embree `RayMeshIntersector` over the concatenation of ``meshes`` (trimesh.Trimesh).

    **Raises:** `RuntimeError` when trimesh has no Embree (install ``embreex``): the pure-Python
    fallback is ~1000× slower and would make the response simulation take hours.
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
