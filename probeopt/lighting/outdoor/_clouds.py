"""Procedural cloud cover: smooth random noise on a cloud plane, thresholded to a cover fraction,
lit as a CIE overcast sky."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

from ...sphere import check_directions

#: Ratio of global horizontal irradiance under full overcast to clear sky, 1 − 0.75 · 1^3.4
#: (Kasten & Czeplak 1980, Solar Energy 24 177–189, their cloud-cover relation for N = 8/8).
OVERCAST_GHI_RATIO = 0.25

#: Brightening of broken (sunlit) clouds over a full overcast deck: the cloud zenith radiance is
#: L_oc,z · (1 + BROKEN_CLOUD_GAIN (1 − N)). 1.5 puts a half-covered sky's clouds at ~20 kcd/m²,
#: the range measured for sunlit cumulus.
BROKEN_CLOUD_GAIN = 1.5

# The cloud plane seen from the ground: ω ↦ (x, y) / (z + _PLANE_OFFSET). The offset keeps the
# map finite at the horizon while clouds still shrink toward it as on a real layer.
_PLANE_OFFSET = 0.25


class CloudLayer(eqx.Module):
    """A random cloud field c(ω) ∈ [0, 1] on the sky dome.

    n(ω) = Σ_k a_k cos(k_k · p(ω) + φ_k) / √(Σ_k a_k² / 2) is a sum of random plane waves on the
    cloud plane p(ω) = (ω_x, ω_y) / (ω_z + 1/4) (unit variance, nearly Gaussian by the central limit
    theorem). The density c = smoothstep((n − n*) / s + 1/2) with threshold n* = Φ⁻¹(1 − N) covers
    about the fraction N (`cover`) of the cloud plane; s is the softness of the cloud edges.

    **Fields:**

    - `wave_vectors`: k_k, shape `(m, 2)`, radians per plane unit.
    - `phases`: φ_k, shape `(m,)`, radians.
    - `amplitudes`: a_k, shape `(m,)`.
    - `cover`: N ∈ [0, 1], scalar.
    - `softness`: s (static).
    """

    wave_vectors: Float[Array, "m 2"]
    phases: Float[Array, " m"]
    amplitudes: Float[Array, " m"]
    cover: Float[Array, ""]
    softness: float = eqx.field(static=True, default=0.4)

    def __check_init__(self):
        m = self.phases.shape
        if self.wave_vectors.shape != (*m, 2) or self.amplitudes.shape != m:
            raise ValueError(
                f"`wave_vectors`, `phases`, `amplitudes` must have shapes (m, 2), (m,), (m,), got "
                f"{self.wave_vectors.shape}, {self.phases.shape}, {self.amplitudes.shape}"
            )

    def noise(self, directions: Float[Array, "*b 3"]) -> Float[Array, "*b"]:
        """The unit-variance noise n(ω), shape `(*b)`, for unit ENU `directions` `(*b, 3)`."""
        check_directions("directions", directions)
        z = jnp.maximum(directions[..., 2], 0.0)
        p = directions[..., :2] / (z + _PLANE_OFFSET)[..., None]
        phase = p @ self.wave_vectors.T + self.phases.reshape((1,) * (p.ndim - 1) + (-1,))
        scale = jnp.sqrt(0.5 * jnp.sum(self.amplitudes**2))
        return (jnp.cos(phase) @ self.amplitudes) / scale

    def density(self, directions: Float[Array, "*b 3"]) -> Float[Array, "*b"]:
        """Cloud density c(ω) ∈ [0, 1], shape `(*b)`; exactly 0 for N = 0 and 1 for N = 1."""
        cover = jnp.clip(self.cover, 0.0, 1.0)
        threshold = jax.scipy.special.ndtri(1.0 - jnp.clip(cover, 1e-6, 1.0 - 1e-6))
        s = jnp.clip((self.noise(directions) - threshold) / self.softness + 0.5, 0.0, 1.0)
        c = s * s * (3.0 - 2.0 * s)
        return jnp.where(cover <= 0.0, 0.0, jnp.where(cover >= 1.0, 1.0, c))


def random_clouds(
    key: PRNGKeyArray,
    cover: Float[ArrayLike, ""],
    *,
    octaves: int = 4,
    waves_per_octave: int = 12,
    base_frequency: float = 0.8,
) -> CloudLayer:
    """Sample a `CloudLayer` of cover N: `octaves` octaves of `waves_per_octave` random plane waves.

    Octave o has wave number 2π f₀ 2^o (f₀ = `base_frequency` cycles per plane unit, the plane
    unit being the cloud height) with random directions and phases, and amplitude 2^−o with a
    ±25 % random factor (a 1/f spectrum: large cloud banks with finer detail). Deterministic
    per key.

    **Arguments:**

    - `key`: PRNG key (positional here because it is the point of the function).
    - `cover`: N ∈ [0, 1], the cloud fraction of the sky.
    - `octaves`, `waves_per_octave`, `base_frequency`: static noise configuration.

    **Returns:** a `CloudLayer`.
    """
    if octaves < 1 or waves_per_octave < 1:
        raise ValueError(
            f"`octaves` and `waves_per_octave` must be >= 1, got {octaves}, {waves_per_octave}"
        )
    m = octaves * waves_per_octave
    k_angle, k_phase, k_amp = jax.random.split(key, 3)
    angle = jax.random.uniform(k_angle, (m,), minval=0.0, maxval=2.0 * jnp.pi)
    octave = np.repeat(np.arange(octaves), waves_per_octave)
    wavenumber = 2.0 * np.pi * base_frequency * 2.0**octave
    wave_vectors = jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1) * wavenumber[:, None]
    phases = jax.random.uniform(k_phase, (m,), minval=0.0, maxval=2.0 * jnp.pi)
    amplitudes = 2.0**-octave * jax.random.uniform(k_amp, (m,), minval=0.75, maxval=1.25)
    return CloudLayer(wave_vectors, phases, amplitudes, jnp.asarray(cover, dtype=float))


def overcast_radiance(
    directions: Float[Array, "*b 3"], zenith_radiance: Float[ArrayLike, ""]
) -> Float[Array, "*b 3"]:
    """CIE standard overcast sky (Moon & Spencer 1942): L(θ) = L_z (1 + 2 cos θ) / 3, grey.

    Its horizontal irradiance is E_h = ∫ L cos θ dω = (7π / 9) L_z. Zero below the horizon.

    **Arguments:**

    - `directions`: unit directions, shape `(*b, 3)`, ENU frame.
    - `zenith_radiance`: L_z, W·sr⁻¹·m⁻² (the same in R, G and B: clouds are neutral).

    **Returns:** radiance, shape `(*b, 3)`.
    """
    check_directions("directions", directions)
    mu = directions[..., 2]
    value = jnp.where(mu > 0, zenith_radiance * (1.0 + 2.0 * mu) / 3.0, 0.0)
    return jnp.broadcast_to(value[..., None], directions.shape)


def cloud_zenith_radiance(
    cover: Float[ArrayLike, ""], clear_global_horizontal: Float[ArrayLike, ""]
) -> Float[Array, ""]:
    """Zenith radiance of the clouds, L_z = 9 / (7π) · 0.25 G_clear · (1 + 1.5 (1 − N)).

    A full overcast deck (N = 1) then delivers E_h = (7π/9) L_z = 0.25 G_clear, the Kasten &
    Czeplak (1980) overcast global irradiance; broken clouds are brighter (sunlit sides).

    **Arguments:**

    - `cover`: N ∈ [0, 1].
    - `clear_global_horizontal`: G_clear, the clear-sky global horizontal irradiance (sun + sky
      luminance-weighted), W/m².

    **Returns:** L_z, W·sr⁻¹·m⁻².
    """
    n = jnp.clip(jnp.asarray(cover, dtype=float), 0.0, 1.0)
    overcast = 9.0 / (7.0 * jnp.pi) * OVERCAST_GHI_RATIO * clear_global_horizontal
    return overcast * (1.0 + BROKEN_CLOUD_GAIN * (1.0 - n))
