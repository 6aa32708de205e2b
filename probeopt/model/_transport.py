"""Distributions of transport functions T(ω): what a surface point does with distant light.

A diffuse point with normal n, partly occluded, has T(ω) = (n·ω)⁺ V(ω), so its shading is
∫ T L dω. `RandomOccluders` draws such T: uniformly random normals, and for a fraction of them a
visibility mask V made of spherical-cap occluders (an object nearby: V = 0 where a·ω > cos r)
and optionally a ground half-space (contact with a floor: V = 0 where g·ω < 0, g near Up).

To shade with transport tabulated off real scenes (PRT, `probeopt.prt`), subclass
`AbstractTransport` and `AbstractTransportBatch` (for instance a table on the grid looked up at
the sun by nearest node); the losses only call the methods below.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, PRNGKeyArray


class AbstractTransportBatch(eqx.Module):
    """m transport functions T_m(ω), evaluable at any direction."""

    @abc.abstractmethod
    def __call__(self, directions: Float[Array, "p 3"]) -> Float[Array, "m p"]:
        """T_m at unit directions (p, 3), ENU; dimensionless."""

    @abc.abstractmethod
    def unshadowed(self, directions: Float[Array, "p 3"]) -> Float[Array, "m p"]:
        """(n_m·ω)⁺, the same points without occlusion (the shading scale D uses it)."""

    @property
    @abc.abstractmethod
    def occluded(self) -> Bool[Array, " m"]:
        """Which T_m have a visibility mask (the "shadow" error averages over these)."""


class AbstractTransport(eqx.Module):
    """A distribution of transport functions."""

    @abc.abstractmethod
    def sample(self, key: PRNGKeyArray, m: int) -> AbstractTransportBatch:
        """Draw `m` transport functions from `key` (deterministic)."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """The distribution as JSON (recorded in a design's provenance)."""


class OccludedCosines(AbstractTransportBatch):
    """T_m(ω) = (n_m·ω)⁺ Π_c [a_mc·ω <= cos r_mc] · ([g_m·ω >= 0] if ground_m else 1).

    - `normals`: (m, 3) unit surface normals n_m.
    - `cap_axes`: (m, c, 3) unit occluder-cap centres a_mc; `cap_cos`: (m, c) cos r_mc (a value
      above 1 disables a cap).
    - `ground_normals`: (m, 3) unit ground-plane normals g_m; `ground`: (m,) whether it applies.
    """

    normals: Float[Array, "m 3"]
    cap_axes: Float[Array, "m c 3"]
    cap_cos: Float[Array, "m c"]
    ground_normals: Float[Array, "m 3"]
    ground: Bool[Array, " m"]

    # Compiled (`eqx.filter_jit`), as is `RandomOccluders.sample`: called eagerly (a brute-force
    # reference, a fabrication check), each small operation would compile on its own for
    # every shape; inside a loss they are traced into its program as before.
    @eqx.filter_jit
    def visibility(self, directions: Float[Array, "p 3"]) -> Float[Array, "m p"]:
        """V_m(ω) ∈ {0, 1}."""
        in_cap = jnp.einsum("mcx,px->mcp", self.cap_axes, directions) > self.cap_cos[..., None]
        below = (self.ground_normals @ directions.T < 0) & self.ground[:, None]
        return (~(jnp.any(in_cap, axis=1) | below)).astype(directions.dtype)

    @eqx.filter_jit
    def unshadowed(self, directions: Float[Array, "p 3"]) -> Float[Array, "m p"]:
        return jnp.maximum(self.normals @ directions.T, 0.0)

    @eqx.filter_jit
    def __call__(self, directions: Float[Array, "p 3"]) -> Float[Array, "m p"]:
        return self.unshadowed(directions) * self.visibility(directions)

    @property
    def occluded(self) -> Bool[Array, " m"]:
        return jnp.any(self.cap_cos <= 1.0, axis=1) | self.ground


def _unit(key: PRNGKeyArray, shape: tuple, dtype) -> Array:
    v = jax.random.normal(key, (*shape, 3), dtype)
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def ground_normals(key: PRNGKeyArray, m: int, tilt_deg: float, dtype) -> Float[Array, "m 3"]:
    """m unit ground normals g ∝ Up + u sin(tilt) a: Up tilted towards a uniformly random
    direction a by a fraction u ~ U(0, 1) of sin(`tilt_deg`). The direction and the magnitude
    come from independent sub-keys of `key`."""
    k_direction, k_magnitude = jax.random.split(key)
    tilt = _unit(k_direction, (m,), dtype) * np.sin(np.radians(tilt_deg))
    up = jnp.zeros((m, 3), dtype).at[:, 2].set(1.0)
    g = up + tilt * jax.random.uniform(k_magnitude, (m, 1), dtype)
    return g / jnp.linalg.norm(g, axis=-1, keepdims=True)


class RandomOccluders(AbstractTransport):
    """Clamped cosines for uniformly random normals; a fraction `occluded_fraction` of them are
    shadowed by 1 to `max_caps` spherical caps of angular radius uniform in `cap_radius_deg`
    (degrees), centred uniformly on the normal's upper hemisphere, and, with probability
    `ground_fraction`, by a ground half-space whose normal is Up tilted by up to
    `ground_tilt_deg` degrees."""

    occluded_fraction: float = eqx.field(static=True, default=0.75)
    max_caps: int = eqx.field(static=True, default=2)
    cap_radius_deg: tuple[float, float] = eqx.field(static=True, default=(10.0, 50.0))
    ground_fraction: float = eqx.field(static=True, default=0.5)
    ground_tilt_deg: float = eqx.field(static=True, default=15.0)

    def __check_init__(self):
        for name in ("occluded_fraction", "ground_fraction"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"`{name}` must be in [0, 1], got {value!r}")
        if not (isinstance(self.max_caps, int) and self.max_caps >= 1):
            raise ValueError(f"`max_caps` must be an integer >= 1, got {self.max_caps!r}")
        lo, hi = self.cap_radius_deg
        if not 0.0 < lo <= hi < 180.0:
            raise ValueError(f"`cap_radius_deg` must satisfy 0 < lo <= hi < 180, got {(lo, hi)}")

    @eqx.filter_jit
    def sample(self, key: PRNGKeyArray, m: int) -> OccludedCosines:
        dtype = jnp.zeros(()).dtype  # float64 under x64, else float32
        kn, ko, kc, ka, kr, kg, kt = jax.random.split(key, 7)
        c = self.max_caps
        normals = _unit(kn, (m,), dtype)
        occluded = jax.random.uniform(ko, (m,)) < self.occluded_fraction
        ground = occluded & (jax.random.uniform(kg, (m,)) < self.ground_fraction)
        # 1..c caps, or 0..c with a ground plane (which already shadows).
        n_caps = jax.random.randint(kc, (m,), 0, c + 1)
        n_caps = jnp.where(ground, n_caps, jnp.maximum(n_caps, 1))
        use = occluded[:, None] & (jnp.arange(c)[None, :] < n_caps[:, None])
        axes = _unit(ka, (m, c), dtype)
        flip = jnp.sum(axes * normals[:, None, :], axis=-1, keepdims=True) < 0
        axes = jnp.where(flip, -axes, axes)
        lo, hi = np.radians(self.cap_radius_deg)
        radius = jax.random.uniform(kr, (m, c), dtype, lo, hi)
        cap_cos = jnp.where(use, jnp.cos(radius), 2.0)
        g = ground_normals(kt, m, self.ground_tilt_deg, dtype)
        return OccludedCosines(normals, axes, cap_cos, g, ground)

    def describe(self) -> dict:
        return {
            "type": "RandomOccluders",
            "occluded_fraction": self.occluded_fraction,
            "max_caps": self.max_caps,
            "cap_radius_deg": list(self.cap_radius_deg),
            "ground_fraction": self.ground_fraction,
            "ground_tilt_deg": self.ground_tilt_deg,
        }
