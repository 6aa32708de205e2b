"""The checks every design passes before a command uses it."""

import warnings

import numpy as np

from ._design import ProbeDesign

#: Unit vectors in files must have |v| within this of 1 (the file format's documented bound).
UNIT_TOLERANCE = 1e-6


class UnmeasuredCellWarning(UserWarning):
    """Part of a cell lies more than 90° from its patch normal, so the patch cannot see it."""


def check_vectors(name: str, v: np.ndarray) -> None:
    if not np.all(np.isfinite(v)):
        i = int(np.argwhere(~np.isfinite(v))[0, 0])
        raise ValueError(f"`{name}[{i}]` must be finite numbers, got {v[i].tolist()}")
    norms = np.linalg.norm(v, axis=-1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > UNIT_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"`{name}[{i}]` must be a unit vector (|v| = 1 within {UNIT_TOLERANCE:g}), "
            f"got |v| = {norms[i]:.9g}"
        )


def validate_design(design: ProbeDesign) -> ProbeDesign:
    """Check that ``design`` describes a printable partition of the whole sphere.

    Raises `ValueError` when a direction or normal is not a finite unit vector (to 1e-6), two
    directions lie within 1e-6 rad of each other, or all directions lie in one closed hemisphere
    (their Voronoi cells would not tile the sphere into bounded cells). Warns with
    `UnmeasuredCellWarning` when a cell reaches more than 90° from its normal, since the patch
    cannot see that part. Returns the design unchanged, for chaining.
    """
    from ..partition import max_angle_to_normal, voronoi_topology

    directions = np.asarray(design.directions, dtype=np.float64)
    normals = np.asarray(design.normals, dtype=np.float64)
    check_vectors("directions", directions)
    check_vectors("normals", normals)
    topology = voronoi_topology(directions)
    angles = np.degrees(np.asarray(max_angle_to_normal(directions, normals, topology)))
    far = np.flatnonzero(angles > 90.0)
    if far.size:
        listed = ", ".join(f"{i} ({angles[i]:.1f}°)" for i in far[:5])
        warnings.warn(
            f"cells {listed} reach more than 90° from their patch normals; that part of the "
            "sphere goes unmeasured",
            UnmeasuredCellWarning,
            stacklevel=2,
        )
    return design
