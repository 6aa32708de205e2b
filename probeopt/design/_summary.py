"""Per-cell numbers of a design: what `probeopt info` prints and the tables start from."""

from typing import Any

import numpy as np

from ._design import ProbeDesign


def cell_summary(design: ProbeDesign) -> dict[str, Any]:
    """The partition of ``design`` in plain Python types.

    Returns ``{"k", "total_solid_angle_sr", "cells"}``, where ``cells[i]`` holds ``direction`` and
    ``normal`` (ENU unit vectors), ``solid_angle_sr`` = |P_i|, ``cosine_integral_sr`` =
    C_i = ∫_{P_i} (n_i·ω)⁺ dω and ``max_angle_to_normal_deg``, the largest angle between n_i and
    a point of P_i. All closed forms (see `probeopt.partition`).
    """
    from ..partition import partition_geometry, voronoi_topology

    directions = np.asarray(design.directions, dtype=np.float64)
    normals = np.asarray(design.normals, dtype=np.float64)
    geometry = partition_geometry(directions, normals, topology=voronoi_topology(directions))
    solid_angles = np.asarray(geometry.solid_angles, dtype=np.float64)
    cosine_integrals = np.asarray(geometry.cosine_integrals, dtype=np.float64)
    max_angles = np.degrees(np.asarray(geometry.max_angle_to_normal, dtype=np.float64))
    cells = [
        {
            "direction": directions[i].tolist(),
            "normal": normals[i].tolist(),
            "solid_angle_sr": float(solid_angles[i]),
            "cosine_integral_sr": float(cosine_integrals[i]),
            "max_angle_to_normal_deg": float(max_angles[i]),
        }
        for i in range(design.k)
    ]
    return {
        "name": design.name,
        "k": design.k,
        "total_solid_angle_sr": float(np.sum(solid_angles)),
        "cells": cells,
    }
