"""Losses: how far a probe's reconstruction L̂ is from the environment L, in radiance or shading.

Every loss is evaluated in two steps. `prepare` does the design-independent work once (the
environment rows, the transport functions, the exact shading ∫ T L, the norms); the prepared
loss then scores a discretised basis (`DiscreteCells` for a probe, `DiscreteSH` for SH)
in a few matrix products. Both losses are written through *cell integrals* ∫_{P_i} f dω only,
so the straight-through assignment gives them the continuum gradient (see `_assign.py`).
"""

import abc
from typing import Literal

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

from ..lighting import EnvironmentBatch
from ..partition import nearest_cell
from ..sphere import SphereGrid, wider_float
from ._discrete import AbstractDiscrete, safe_divide
from ._rows import Channels, Rows, as_rows, check_channels, row_mean
from ._transport import AbstractTransport, RandomOccluders

#: `ShadingLoss`'s default number of transport functions M: what `probeopt.optimize.design`
#: and the command line train with (the estimate's variance over draws of T falls as 1/M).
#: Evaluations use more (`EVAL_TRANSPORT`).
TRAIN_TRANSPORT = 128
#: Solid angle of the sun's disk, 0.533° across: 2π(1 − cos 0.2665°) sr.
SUN_SOLID_ANGLE_SR = 6.8e-5


def safe_sqrt(x: Array) -> Array:
    """√x for x >= 0, with a zero (not infinite) gradient at x = 0 (double where)."""
    ok = x > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


class AbstractPrepared(eqx.Module):
    """A loss with its design-independent data, ready to score bases."""

    rows: eqx.AbstractVar[Rows]
    metric: eqx.AbstractVar[str]

    @abc.abstractmethod
    def per_row(self, basis: AbstractDiscrete) -> dict[str, Float[Array, " r"]]:
        """Each metric per environment row."""

    @abc.abstractmethod
    def row_arrays(self) -> tuple[Array, ...]:
        """The arrays with a leading row axis (what sharding splits across devices)."""

    def metrics(self, basis: AbstractDiscrete) -> dict[str, Float[Array, ""]]:
        """Every metric, averaged over the environment rows."""
        return {name: row_mean(v, self.rows) for name, v in self.per_row(basis).items()}

    def __call__(self, basis: AbstractDiscrete) -> Float[Array, ""]:
        """The loss value: metric `self.metric` averaged over rows."""
        return row_mean(self.per_row(basis)[self.metric], self.rows)


class AbstractLoss(eqx.Module):
    """A loss of a probe design against a batch of environments.

    Calling a loss, ``loss(design, envs, grid, key=key)``, evaluates the *hard* objective (the
    exact Voronoi cells on the grid) with the straight-through gradient in the design.
    """

    channels: eqx.AbstractVar[Channels]

    @abc.abstractmethod
    def prepare(
        self,
        envs: EnvironmentBatch,
        grid: SphereGrid,
        *,
        key: PRNGKeyArray | None = None,
        pad_to: int = 1,
    ) -> AbstractPrepared:
        """Precompute what does not depend on the design. `key` draws random parts (the
        transport functions); `pad_to` pads the rows to a multiple (for sharding)."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """The loss's configuration as JSON."""

    def __call__(
        self,
        design,
        envs: EnvironmentBatch,
        grid: SphereGrid,
        *,
        key: PRNGKeyArray | None = None,
        temperature: float | None = None,
    ) -> Float[Array, ""]:
        """The loss of `design` (a `ProbeDesign`, with its normals) on `envs` sampled on
        `grid`; `temperature` is the surrogate width τ in radians (default 1.5 grid spacings)."""
        from ._evaluate import evaluate_loss

        return evaluate_loss(self, design, envs, grid, key=key, temperature=temperature)


class RadianceLoss(AbstractLoss):
    r"""Relative squared L² error of the reconstructed radiance, per environment:

        ε = ‖L̂ − L‖² / ‖L‖²,  ‖f‖² = ∫_{S²} f(ω)² dω,

    averaged over environments (over rows: luminance, or each RGB channel as its own row).
    Through cell integrals only: ‖L̂ − L‖² = Σ_i L_i² |P_i| − 2 Σ_i L_i ∫_{P_i} L + ‖L‖².

    The sun (a disk of 6.8·10⁻⁵ sr) is, with `sun="exclude"` (the default), left out of both L
    and L̂ (L̂ is reconstructed from the sky's measurement alone, by linearity). Spread over its
    disk (`sun="disk"`, analytic: ‖L_sun‖² = E²/Ω_sun, ⟨L̂, L_sun⟩ = E L̂(s)) the sun dominates
    ‖L‖² by orders of magnitude (E²/Ω_sun ≈ 10¹⁰ against ≈ 10⁵ for a sky) and ε ≈ 1 for every
    design with cells much larger than the disk, so it cannot rank designs; the sun's effect is
    scored exactly by `ShadingLoss`.
    """

    channels: Channels = eqx.field(static=True, default="luminance")
    sun: Literal["exclude", "disk"] = eqx.field(static=True, default="exclude")

    def __check_init__(self):
        check_channels(self.channels)
        if self.sun not in ("exclude", "disk"):
            raise ValueError(f"`sun` must be 'exclude' or 'disk', got {self.sun!r}")

    def prepare(self, envs, grid, *, key=None, pad_to=1) -> "PreparedRadiance":
        del key
        rows = as_rows(envs, self.channels, pad_to=pad_to)
        # The norms in the wider of the rows' and the grid's dtypes (float32 training rows).
        wide = wider_float(rows.values.dtype, grid.weights.dtype, rows.sun_irradiance.dtype)
        norm2 = (rows.values**2).astype(wide) @ grid.weights.astype(wide)
        if self.sun == "disk":
            nearest = nearest_cell(rows.sun_direction, grid.directions)
            sky_at_sun = jnp.take_along_axis(rows.values, nearest[:, None], axis=1)[:, 0]
            sky_at_sun = sky_at_sun.astype(wide)
            e = rows.sun_irradiance.astype(wide)
            norm2 = norm2 + 2 * e * sky_at_sun + e**2 / SUN_SOLID_ANGLE_SR
        return PreparedRadiance(rows, norm2, self.sun == "disk")

    def describe(self) -> dict:
        return {"type": "RadianceLoss", "channels": self.channels, "sun": self.sun}


class PreparedRadiance(AbstractPrepared):
    rows: Rows
    norm2: Float[Array, " r"]
    with_sun: bool = eqx.field(static=True)
    metric: str = eqx.field(static=True, default="radiance")

    def per_row(self, basis):
        rows = self.rows
        c = basis.coefficients(rows, sun=self.with_sun)
        proj = rows.values @ basis.weights.astype(rows.values.dtype)
        if self.with_sun:
            sun = rows.sun_irradiance[:, None] * basis.evaluate(rows.sun_direction)
            proj = proj.astype(wider_float(proj.dtype, sun.dtype)) + sun
        proj = proj.astype(wider_float(proj.dtype, c.dtype))
        err2 = basis.quadratic(c) - 2 * jnp.sum(c * proj, axis=1) + self.norm2
        return {"radiance": safe_divide(err2, self.norm2)}

    def row_arrays(self):
        r = self.rows
        return (r.values, r.sun_direction, r.sun_irradiance, r.weight, self.norm2)


class ShadingLoss(AbstractLoss):
    r"""Relative RMSE of diffuse shading under random transport functions T_m, m < M:

        e_m = ∫ T_m (L̂ − L) dω = Σ_i L_i ∫_{P_i} T_m dω − (∫ T_m L_sky dω + E T_m(s)),
        D = (1/M) Σ_m ∫ (n_m·ω)⁺ L dω   (the mean unshadowed shading, sun included),
        ε = √((1/M) Σ_m e_m²) / D   per environment, averaged over environments.

    D normalises like an image's relative RMSE (one scale per environment, not per pair, so
    deeply shadowed points count by their absolute error). The sun enters ∫ T L exactly as
    E T(s). T_m are drawn once per `prepare` from `transport` with `key` (the same set for every
    environment). Channels: "luminance" scores Y = 0.2126 R + 0.7152 G + 0.0722 B (by linearity
    exactly the luminance of the RGB errors); "rgb" scores each channel as its own row.

    Metrics: "shading" (all T_m) and "shadow" (the same ε over the occluded T_m only, with the
    same D); `subset` picks which one is the loss value.
    """

    transport: AbstractTransport = RandomOccluders()
    n_transport: int = eqx.field(static=True, default=TRAIN_TRANSPORT)
    channels: Channels = eqx.field(static=True, default="luminance")
    subset: Literal["all", "occluded"] = eqx.field(static=True, default="all")

    def __check_init__(self):
        check_channels(self.channels)
        if not isinstance(self.transport, AbstractTransport):
            raise ValueError(
                f"`transport` must be an AbstractTransport, got {type(self.transport).__name__}"
            )
        if not (isinstance(self.n_transport, int) and self.n_transport >= 1):
            raise ValueError(f"`n_transport` must be an integer >= 1, got {self.n_transport!r}")
        if self.subset not in ("all", "occluded"):
            raise ValueError(f"`subset` must be 'all' or 'occluded', got {self.subset!r}")

    def prepare(self, envs, grid, *, key=None, pad_to=1) -> "PreparedShading":
        if key is None:
            raise ValueError("ShadingLoss needs `key` to draw its transport functions")
        rows = as_rows(envs, self.channels, pad_to=pad_to)
        batch = self.transport.sample(key, self.n_transport)
        # The table per_row multiplies runs in the rows' dtype (float32 rows in training); the
        # design-independent truth and scale are summed once, in the wider of the rows' and
        # the grid's dtypes (the table is rounded to the rows' dtype first in both).
        t_grid = batch(grid.directions).astype(rows.values.dtype)  # (M, n)
        wide = wider_float(rows.values.dtype, grid.weights.dtype)
        values, w = rows.values.astype(wide), grid.weights[None, :].astype(wide)
        e = rows.sun_irradiance[:, None].astype(wide)
        truth = values @ (t_grid.astype(wide) * w).T + e * batch(rows.sun_direction).T
        u_grid = batch.unshadowed(grid.directions)
        lit = values @ (u_grid * w).T + e * batch.unshadowed(rows.sun_direction).T
        occluded = batch.occluded.astype(t_grid.dtype)
        metric = "shading" if self.subset == "all" else "shadow"
        return PreparedShading(rows, t_grid, truth, jnp.mean(lit, axis=1), occluded, metric)

    def describe(self) -> dict:
        return {
            "type": "ShadingLoss",
            "transport": self.transport.describe(),
            "n_transport": self.n_transport,
            "channels": self.channels,
            "subset": self.subset,
        }


class PreparedShading(AbstractPrepared):
    rows: Rows
    transport: Float[Array, "m n"]
    truth: Float[Array, "r m"]
    scale: Float[Array, " r"]
    occluded: Float[Array, " m"]
    metric: str = eqx.field(static=True)

    def per_row(self, basis):
        c = basis.coefficients(self.rows)
        # (M, k): ∫ T_m B_i, in the transport's dtype (that of the rows).
        cell_transport = self.transport @ basis.weights.astype(self.transport.dtype)
        # The errors in the widest of the three (float64 truth against float32 training rows).
        wide = wider_float(c.dtype, cell_transport.dtype, self.truth.dtype)
        estimate = c.astype(wide) @ cell_transport.T.astype(wide)
        err2 = (estimate - self.truth.astype(wide)) ** 2
        mse_all = jnp.mean(err2, axis=1)
        occluded = self.occluded.astype(wide)
        mse_occ = safe_divide(err2 @ occluded, jnp.sum(occluded))
        return {
            "shading": safe_divide(safe_sqrt(mse_all), self.scale),
            "shadow": safe_divide(safe_sqrt(mse_occ), self.scale),
        }

    def row_arrays(self):
        r = self.rows
        return (r.values, r.sun_direction, r.sun_irradiance, r.weight, self.truth, self.scale)


def check_loss(loss: object) -> AbstractLoss:
    if not isinstance(loss, AbstractLoss):
        raise ValueError(
            "`loss` must be a probeopt.model loss such as ShadingLoss() or RadianceLoss(), "
            f"got {loss!r}"
        )
    return loss
