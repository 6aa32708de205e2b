"""The probe design: partition directions, patch normals, a name and metadata."""

from collections.abc import Mapping, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._metadata import Metadata
from ._observability import CAMERA_ELEVATION_DEG, check_camera_elevation


class ProbeDesign(eqx.Module):
    """A shading-probe design (a pytree).

    Patch i of the printed probe sees the spherical-Voronoi cell P_i of ``directions[i]`` and has
    normal ``normals[i]``; it measures S_i = ρ/π ∫_{P_i} L(ω)(n_i·ω)⁺ dω.

    **Arguments:**

    - `directions`: `(k, 3)` unit vectors in the ENU world frame (x East, y North, z Up), the
      generators of the partition.
    - `normals`: `(k, 3)` unit patch normals, ENU. When omitted, each defaults to its cell's mean
      direction, the normalised ∫_{P_i} ω dω (computed eagerly, so pass them explicitly under jit).
    - `name`: a short name, e.g. ``"14d-indoor"``.
    - `prior`: the lighting prior the design was made for, as JSON (optional).
    - `provenance`: how it was made (tool versions, seed, metrics), as JSON.
    - `camera_elevation_deg`: (lo, hi), the camera elevations in degrees above the board
      plane the probe will be photographed from (default `CAMERA_ELEVATION_DEG`, 15° to 90°);
      which patches they see is `observable_solid_angles` (docs/capture.md).

    Shapes and finiteness are checked here; the geometric checks a design file must pass (unit
    length, distinct directions, not in one hemisphere, cells within 90° of their normals) are
    in `validate_design`, which `load_design` and the presets run.
    """

    directions: Float[Array, "k 3"]
    normals: Float[Array, "k 3"]
    name: str = eqx.field(static=True)
    prior: Metadata | None = eqx.field(static=True)
    provenance: Metadata = eqx.field(static=True)
    camera_elevation_deg: tuple[float, float] = eqx.field(static=True)

    def __init__(
        self,
        directions: Float[ArrayLike, "k 3"],
        normals: Float[ArrayLike, "k 3"] | None = None,
        *,
        name: str = "custom",
        prior: Mapping[str, Any] | None = None,
        provenance: Mapping[str, Any] | None = None,
        camera_elevation_deg: Sequence[float] = CAMERA_ELEVATION_DEG,
    ):
        directions = jnp.asarray(directions)
        if directions.ndim != 2 or directions.shape[-1] != 3 or directions.shape[0] < 4:
            raise ValueError(
                f"`directions` must have shape (k, 3) with k >= 4, got {tuple(directions.shape)}"
            )
        if normals is None:
            try:
                concrete = np.asarray(directions)
            except jax.errors.TracerArrayConversionError:
                raise ValueError(
                    "`normals` must be given when `directions` is traced (under jit/grad): "
                    "the default mean-direction normals need the partition's topology"
                ) from None
            from ..partition import mean_directions, voronoi_topology

            normals = mean_directions(directions, voronoi_topology(concrete))
        normals = jnp.asarray(normals)
        if normals.shape != directions.shape:
            raise ValueError(
                f"`normals` must have the shape of `directions` {tuple(directions.shape)}, "
                f"got {tuple(normals.shape)}"
            )
        if not isinstance(name, str) or not name:
            raise ValueError(f"`name` must be a non-empty string, got {name!r}")
        self.directions = directions
        self.normals = normals
        self.name = name
        self.prior = None if prior is None else Metadata(prior)
        self.provenance = Metadata(provenance)
        self.camera_elevation_deg = check_camera_elevation(camera_elevation_deg)

    @property
    def k(self) -> int:
        """The number of partitions (patches)."""
        return self.directions.shape[0]
