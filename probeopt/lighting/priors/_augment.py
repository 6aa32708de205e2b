"""`Augmentation`: random tilts, exposure and white balance of training environments."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

from .._checks import Number, check_number
from ..images import LUMA

#: Largest tilt of a training map about a horizontal axis, degrees: a tripod or a photographer's
#: horizon is seldom off by more.
DEFAULT_TILT_DEG = 3.0
#: Standard deviation of the log exposure scale: e^{±0.3} is about ±1/2 stop.
DEFAULT_EXPOSURE_SIGMA = 0.3
#: Standard deviation of each channel's log white-balance gain (about ±5 %: a camera's
#: white-balance error under daylight and warm light).
DEFAULT_WHITE_BALANCE_SIGMA = 0.05


def tilt_matrix(axis_azimuth_rad: Float[Array, ""], angle_rad: Float[Array, ""]) -> Array:
    """The rotation by `angle_rad` about the horizontal ENU axis a = (sin φ, cos φ, 0) at
    azimuth φ = `axis_azimuth_rad` (clockwise from North): Rodrigues'
    R = cos θ I + sin θ [a]ₓ + (1 − cos θ) a aᵀ. It tilts Up by θ, (R Up) · Up = cos θ."""
    a = jnp.stack([jnp.sin(axis_azimuth_rad), jnp.cos(axis_azimuth_rad), jnp.zeros(())])
    cross = jnp.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    c, s = jnp.cos(angle_rad), jnp.sin(angle_rad)
    return c * jnp.eye(3) + s * cross + (1.0 - c) * jnp.outer(a, a)


class Augmentation(eqx.Module):
    """Random changes of a training environment that a design should not depend on.

    Per sample: a tilt R by an angle θ uniform in [0, `tilt_deg`] about a horizontal axis of
    uniform azimuth (`tilt_matrix`), an exposure scale s = exp(σ_e z − σ_e²/2) with z ~ N(0, 1)
    (log-normal with mean E[s] = 1) and white-balance gains g_c = exp(σ_w z_c) / Σ_c Y_c
    exp(σ_w z_c) (Rec.709 weights Y, so the gains keep luminance: Σ_c Y_c g_c = 1). The sample
    becomes L'(ω) = s g ⊙ L(Rᵀ ω), its sun R d with irradiance s g ⊙ E.

    **Fields:** `tilt_deg` (degrees, in [0, 45]), `exposure_sigma` and `white_balance_sigma`
    (natural-log units, in [0, 2]). Defaults: `DEFAULT_TILT_DEG` (3°),
    `DEFAULT_EXPOSURE_SIGMA` (0.3) and `DEFAULT_WHITE_BALANCE_SIGMA` (0.05).
    """

    tilt_deg: float = eqx.field(static=True)
    exposure_sigma: float = eqx.field(static=True)
    white_balance_sigma: float = eqx.field(static=True)

    def __init__(
        self,
        *,
        tilt_deg: Number = DEFAULT_TILT_DEG,
        exposure_sigma: Number = DEFAULT_EXPOSURE_SIGMA,
        white_balance_sigma: Number = DEFAULT_WHITE_BALANCE_SIGMA,
    ):
        self.tilt_deg = check_number("tilt_deg", tilt_deg, 0.0, 45.0)
        self.exposure_sigma = check_number("exposure_sigma", exposure_sigma, 0.0, 2.0)
        self.white_balance_sigma = check_number(
            "white_balance_sigma", white_balance_sigma, 0.0, 2.0
        )

    @classmethod
    def none(cls) -> "Augmentation":
        """No augmentation: every draw is the identity."""
        return cls(tilt_deg=0.0, exposure_sigma=0.0, white_balance_sigma=0.0)

    @property
    def tilts(self) -> bool:
        """Whether draws tilt the map (else R = I and the map is not resampled)."""
        return self.tilt_deg > 0.0

    def draw(self, key: PRNGKeyArray) -> tuple[Float[Array, "3 3"], Float[Array, "3"]]:
        """One sample's (rotation R, RGB gain s g), from `key`."""
        k_axis, k_angle, k_exposure, k_white = jax.random.split(key, 4)
        rotation = tilt_matrix(
            jax.random.uniform(k_axis, (), maxval=2.0 * math.pi),
            jax.random.uniform(k_angle, (), maxval=math.radians(self.tilt_deg)),
        )
        sigma = self.exposure_sigma
        scale = jnp.exp(sigma * jax.random.normal(k_exposure, ()) - 0.5 * sigma**2)
        gains = jnp.exp(self.white_balance_sigma * jax.random.normal(k_white, (3,)))
        gains = gains / (jnp.asarray(LUMA) @ gains)
        return rotation, scale * gains

    def describe(self) -> dict:
        """The augmentation as JSON."""
        return {
            "tilt_deg": self.tilt_deg,
            "exposure_sigma": self.exposure_sigma,
            "white_balance_sigma": self.white_balance_sigma,
        }


#: The augmentation an `HDRIPrior` trains with unless told: `Augmentation()`.
DEFAULT_AUGMENTATION = Augmentation()
