"""Meshes for PRT: loading anything trimesh reads and the manifold check (rays are cast by
`probeopt.fabricate.ray_intersector`)."""

import os
from pathlib import Path

import numpy as np


def load_mesh(path: "str | os.PathLike[str]"):
    """Load a triangle mesh (OBJ, PLY, GLB/glTF, STL, … anything trimesh reads) as one
    `trimesh.Trimesh` in the file's coordinates (PRT takes them as ENU: x East, y North, z Up).

    A scene with several geometries is flattened (its node transforms applied) and concatenated.

    **Raises:** `ValueError` naming the file when it does not exist, cannot be parsed, or holds
    no triangles.
    """
    import trimesh

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"mesh file {str(p)!r} does not exist")
    try:
        loaded = trimesh.load(p, process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise ValueError(f"could not read mesh file {str(p)!r}: {e}") from None
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        if not meshes:
            raise ValueError(f"mesh file {str(p)!r} holds no triangle geometry")
        mesh = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    elif isinstance(loaded, trimesh.Trimesh):
        mesh = loaded
    else:
        raise ValueError(
            f"mesh file {str(p)!r} holds a {type(loaded).__name__}, not a triangle mesh"
        )
    if len(mesh.faces) == 0:
        raise ValueError(f"mesh file {str(p)!r} holds no triangles")
    return mesh


def check_manifold(mesh, *, name: str = "mesh") -> None:
    """Raise a `ValueError` unless ``mesh`` is an oriented 2-manifold (possibly with boundary):
    no edge shared by more than two faces, and consistent winding, so that each vertex has one
    well-defined side (its normal) to carry interreflected light."""
    edges = np.sort(np.asarray(mesh.edges), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    bad = int(np.sum(counts > 2))
    if bad:
        raise ValueError(
            f"`{name}` is not manifold: {bad} edges are shared by more than two faces; "
            "interreflections (bounces > 0) need a manifold mesh"
        )
    if not mesh.is_winding_consistent:
        raise ValueError(
            f"`{name}` has inconsistent face winding; interreflections (bounces > 0) need an "
            "oriented manifold mesh (try trimesh.repair.fix_winding)"
        )
