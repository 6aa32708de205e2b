"""`RotationJitter`: a loss averaged over small rotations of the probe (registration errors).

A probe is placed in a scene and registered to the world through its marker; a registration
error leaves the physical probe rotated by some R against the pose the reconstruction assumes.
Patch i then sees the rotated cell R·P_i with normal R·n_i, while the app still reconstructs
with the nominal cells P_i. Averaging a loss over random R makes a design robust to that.
"""

import math
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int, PRNGKeyArray

from ..lighting import EnvironmentBatch
from ..sphere import SphereGrid
from ._basis import AbstractBasis
from ._discrete import AbstractDiscrete
from ._loss import AbstractLoss, AbstractPrepared
from ._rows import Rows

# The rotations are drawn from fold_in(key, _STREAM) so that the wrapped loss, which gets
# `key` itself, draws exactly the transport functions it would draw unwrapped.
_STREAM = 0x7107
_ANGLES = ("uniform", "fixed")


def random_rotations(
    key: PRNGKeyArray, n: int, max_angle_rad: float, angles: Literal["uniform", "fixed"]
) -> Float[Array, "n 3 3"]:
    """n rotation matrices R = I + sin θ K + (1 − cos θ) K² (Rodrigues; K the cross-product
    matrix of the unit axis a), axes uniform on the sphere. `angles="uniform"`: the rotation
    vector θa uniform in the ball of radius `max_angle_rad` (θ = θ_max u^{1/3}); `"fixed"`:
    θ = θ_max exactly. θ in radians."""
    k_axis, k_angle = jax.random.split(key)
    v = jax.random.normal(k_axis, (n, 3))
    norm = jnp.linalg.norm(v, axis=-1, keepdims=True)
    axis = v / jnp.where(norm > 0, norm, 1.0)  # a zero draw has probability 0; keep it finite
    if angles == "uniform":
        theta = max_angle_rad * jax.random.uniform(k_angle, (n,)) ** (1.0 / 3.0)
    else:
        theta = jnp.full((n,), max_angle_rad)
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    zero = jnp.zeros_like(x)
    cross = jnp.stack(
        [jnp.stack([zero, -z, y], -1), jnp.stack([z, zero, -x], -1), jnp.stack([-y, x, zero], -1)],
        axis=-2,
    )
    s, c = jnp.sin(theta)[:, None, None], jnp.cos(theta)[:, None, None]
    return jnp.eye(3)[None] + s * cross + (1.0 - c) * (cross @ cross)


class _Misregistered(AbstractDiscrete):
    """The nominal basis with the coefficients that the rotated device measures: what the app
    reconstructs when it assumes the nominal pose."""

    nominal: AbstractDiscrete
    rotated_device: AbstractDiscrete

    @property
    def basis(self) -> AbstractBasis:
        return self.nominal.basis

    def integrate(self, nodes: Float[Array, "n r"]) -> Float[Array, "r k"]:
        return self.nominal.integrate(nodes)

    def coefficient_parts(self, rows: Rows) -> tuple[Float[Array, "r k"], Float[Array, "r k"]]:
        return self.rotated_device.coefficient_parts(rows)

    def quadratic(self, c: Float[Array, "r k"]) -> Float[Array, " r"]:
        return self.nominal.quadratic(c)

    def estimate_from(self, c, reconstruction, *, sun_direction, seen, fit):
        # The app reconstructs with the nominal cells (and a prior fitted to them).
        return self.nominal.estimate_from(
            c, reconstruction, sun_direction=sun_direction, seen=seen, fit=fit
        )

    def rotated(self, rotation: Float[Array, "3 3"], grid: SphereGrid) -> "_Misregistered":
        return _Misregistered(self.nominal, self.rotated_device.rotated(rotation, grid))


class PreparedJitter(AbstractPrepared):
    """The wrapped prepared loss, the rotations R_j and the grid."""

    inner: AbstractPrepared
    rotations: Float[Array, "j 3 3"]
    grid: SphereGrid

    @property
    def rows(self) -> Rows:
        return self.inner.rows

    @property
    def metric(self) -> str:
        return self.inner.metric

    @property
    def reconstruction(self):
        return self.inner.reconstruction

    @property
    def sun_direction(self) -> Float[Array, "r 3"]:
        return self.inner.sun_direction

    @property
    def hidden(self) -> tuple[int, ...]:
        return self.inner.hidden

    def per_row(self, basis: AbstractDiscrete) -> dict[str, Float[Array, " r"]]:
        def one(rotation):
            return self.inner.per_row(_Misregistered(basis, basis.rotated(rotation, self.grid)))

        # One rotation after another: the cells' segment sums are per design (batched by
        # vmap they run 10-15x slower).
        per = jax.lax.map(one, self.rotations)
        return {name: jnp.mean(v, axis=0) for name, v in per.items()}

    def row_arrays(self) -> tuple[Array, ...]:
        return self.inner.row_arrays()

    def node_arrays(self) -> tuple[Array, ...]:
        return self.inner.node_arrays()


class RotationJitter(AbstractLoss):
    r"""`loss` averaged over J random rotations R_j of the probe (misregistration):

        ε_jitter = (1/J) Σ_j ε(L̂_j),  L̂_j(ω) = c_{i(ω)}(R_j),

    where c_i(R) are the coefficients that the probe rotated by R measures (patch i sees the
    cell R·P_i with the normal R·n_i: S_i = ρ/π ∫_{R P_i} L(ω)(R n_i·ω)⁺ dω, the sun exactly)
    and the reconstruction L̂ uses the nominal cells P_i. For SH, c_lm(R) = ∫ L(ω) Y_lm(Rᵀω) dω.
    Every metric of `loss` (e.g. "shading" and "shadow") is averaged the same way.

    **Arguments:**

    - `loss`: the wrapped `AbstractLoss` (`ShadingLoss(...)`, `RadianceLoss(...)`).
    - `max_angle_deg`: the largest rotation angle, degrees, in [0, 180]. 0 is `loss` itself
      (`prepare` returns the wrapped loss's prepared form, so the values agree exactly).
    - `n_rotations`: J, the number of rotations (>= 1).
    - `angles`: "uniform" (default): rotation vectors uniform in the ball of radius
      `max_angle_deg`; "fixed": every angle exactly `max_angle_deg` about a random axis (for
      measuring the error at one misregistration angle).

    The rotations are drawn in `prepare` from `key` (deterministic given the key; a different
    stream from the one the wrapped loss draws its transport functions from), so `prepare`
    needs a key whenever `max_angle_deg` > 0. Usable wherever `loss=` is accepted, e.g.
    `probeopt.optimize.design(prior, 14, loss=RotationJitter(ShadingLoss(), 3.0), key=key)`;
    each evaluation costs J measurements.
    """

    loss: AbstractLoss
    max_angle_deg: float = eqx.field(static=True)
    n_rotations: int = eqx.field(static=True)
    angles: Literal["uniform", "fixed"] = eqx.field(static=True)

    def __init__(
        self,
        loss: AbstractLoss,
        max_angle_deg: float | int,
        n_rotations: int = 8,
        *,
        angles: Literal["uniform", "fixed"] = "uniform",
    ):
        if not isinstance(loss, AbstractLoss):
            raise ValueError(f"`loss` must be an AbstractLoss, got {loss!r}")
        if isinstance(max_angle_deg, bool) or not isinstance(max_angle_deg, int | float):
            raise ValueError(f"`max_angle_deg` must be a number in [0, 180], got {max_angle_deg!r}")
        if not 0.0 <= max_angle_deg <= 180.0:
            raise ValueError(f"`max_angle_deg` must be a number in [0, 180], got {max_angle_deg!r}")
        if isinstance(n_rotations, bool) or not isinstance(n_rotations, int) or n_rotations < 1:
            raise ValueError(f"`n_rotations` must be an integer >= 1, got {n_rotations!r}")
        if angles not in _ANGLES:
            raise ValueError(f"`angles` must be one of {_ANGLES}, got {angles!r}")
        self.loss = loss
        self.max_angle_deg = float(max_angle_deg)
        self.n_rotations = int(n_rotations)
        self.angles = angles

    @property
    def channels(self):
        return self.loss.channels

    @property
    def reconstruction(self):
        return self.loss.reconstruction

    @property
    def hidden(self) -> tuple[int, ...]:
        return self.loss.hidden

    def prepare(
        self,
        envs: EnvironmentBatch,
        grid: SphereGrid,
        *,
        key: PRNGKeyArray | None = None,
        pad_to: int = 1,
        real: Int[Array, ""] | None = None,
    ) -> AbstractPrepared:
        inner = self.loss.prepare(envs, grid, key=key, pad_to=pad_to, real=real)
        if self.max_angle_deg == 0.0:
            return inner
        if key is None:
            raise ValueError("RotationJitter needs `key` to draw its rotations")
        rotations = random_rotations(
            jax.random.fold_in(key, _STREAM),
            self.n_rotations,
            math.radians(self.max_angle_deg),
            self.angles,
        ).astype(grid.directions.dtype)
        return PreparedJitter(inner, rotations, grid)

    def describe(self) -> dict:
        return {
            "type": "RotationJitter",
            "loss": self.loss.describe(),
            "max_angle_deg": self.max_angle_deg,
            "n_rotations": self.n_rotations,
            "angles": self.angles,
        }
