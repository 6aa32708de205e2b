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
from jaxtyping import Array, Float, Int, PRNGKeyArray

from ..lighting import EnvironmentBatch
from ..partition import nearest_cell
from ..sphere import SphereGrid, wider_float
from ._discrete import AbstractDiscrete, DiscreteCells, add_sun, safe_divide
from ._estimator import LinearEstimator, fit_estimator, spd_solve
from ._reconstruction import (
    AbstractReconstruction,
    PiecewiseConstant,
    check_reconstruction,
)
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
    reconstruction: eqx.AbstractVar[AbstractReconstruction]
    #: (r, 3) the sun's direction as the reconstruction assumes it.
    sun_direction: eqx.AbstractVar[Float[Array, "r 3"]]
    #: (k,) which patches were read (all unless the loss hides some).
    hidden: eqx.AbstractVar[tuple[int, ...]]

    def seen(self, basis: AbstractDiscrete) -> Array:
        return jnp.ones(basis.size, bool).at[jnp.asarray(self.hidden, int)].set(False)

    def estimate(self, basis: AbstractDiscrete, readings: Array, *, fit) -> tuple[Array, Array]:
        """ĉ and Ê of every row from its `readings` (the device's coefficients, (r, k))
        through the loss's reconstruction."""
        return basis.estimate_from(
            readings,
            self.reconstruction,
            sun_direction=self.sun_direction,
            seen=self.seen(basis),
            fit=fit,
        )

    def _suns(self, rows: Rows) -> Float[Array, "r 3"] | None:
        """The rows' suns for a sun-aware estimate's `SunMoments` (the zero vector where a row
        has no sun), or None for a reconstruction that does not use the sun."""
        if not self.reconstruction.uses_sun:
            return None
        return jnp.where((rows.sun_irradiance > 0)[:, None], rows.sun_direction, 0.0)

    @abc.abstractmethod
    def per_row(self, basis: AbstractDiscrete) -> dict[str, Float[Array, " r"]]:
        """Each metric per environment row."""

    @abc.abstractmethod
    def row_arrays(self) -> tuple[Array, ...]:
        """The arrays with a leading row axis (what sharding splits across devices)."""

    def node_arrays(self) -> tuple[Array, ...]:
        """The node-major arrays, (n, r), whose last axis is the rows' (sharding splits it)."""
        return (self.rows.nodes,)

    def metrics(self, basis: AbstractDiscrete) -> dict[str, Float[Array, ""]]:
        """Every metric, averaged over the environment rows."""
        return {name: row_mean(v, self.rows) for name, v in self.per_row(basis).items()}

    def __call__(self, basis: AbstractDiscrete) -> Float[Array, ""]:
        """The loss value: metric `self.metric` averaged over rows."""
        return row_mean(self.per_row(basis)[self.metric], self.rows)


class AbstractLoss(eqx.Module):
    """A loss of a probe design against a batch of environments.

    Calling a loss, ``loss(design, envs, grid, key=key)``, evaluates the *hard* objective (the
    exact Voronoi cells on the grid) with the straight-through gradient in the design. The
    probe's lighting is its `reconstruction`'s (default `PiecewiseConstant()`, the paper's),
    from every patch but those in `hidden` (patches no camera sees).
    """

    channels: eqx.AbstractVar[Channels]
    reconstruction: eqx.AbstractVar[AbstractReconstruction]
    hidden: eqx.AbstractVar[tuple[int, ...]]

    @abc.abstractmethod
    def prepare(
        self,
        envs: EnvironmentBatch,
        grid: SphereGrid,
        *,
        key: PRNGKeyArray | None = None,
        pad_to: int = 1,
        real: Int[Array, ""] | None = None,
    ) -> AbstractPrepared:
        """Precompute what does not depend on the design. `key` draws random parts (the
        transport functions); `pad_to` pads the rows to a multiple (for sharding); `real`
        counts the real environments of a padded batch (`as_rows`)."""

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
    reconstruction: AbstractReconstruction = PiecewiseConstant()
    hidden: tuple[int, ...] = eqx.field(static=True, default=())

    def __check_init__(self):
        check_channels(self.channels)
        if self.sun not in ("exclude", "disk"):
            raise ValueError(f"`sun` must be 'exclude' or 'disk', got {self.sun!r}")
        check_reconstruction(self.reconstruction)
        if self.sun == "disk" and not isinstance(self.reconstruction, PiecewiseConstant):
            raise ValueError(
                "RadianceLoss(sun='disk') scores the piecewise-constant reconstruction only: "
                "a reconstruction's sun is a direction, not a disk; use sun='exclude'"
            )
        check_hidden(self.hidden)

    def prepare(self, envs, grid, *, key=None, pad_to=1, real=None) -> "PreparedRadiance":
        del key
        rows = as_rows(envs, self.channels, pad_to=pad_to, real=real)
        sun_direction = assumed_sun(self.reconstruction, rows)
        fit = None
        prior = self.reconstruction.prior
        if prior is not None and prior.samples is not None:
            fit_rows = as_rows(check_samples(prior.samples, grid), self.channels)
            fit = (fit_rows, sky_norm2(fit_rows, grid))
        # The norms in the wider of the rows' and the grid's dtypes (float32 training rows).
        norm2 = sky_norm2(rows, grid)
        wide = wider_float(norm2.dtype, rows.sun_irradiance.dtype)
        norm2 = norm2.astype(wide)
        if self.sun == "disk":
            nearest = nearest_cell(rows.sun_direction, grid.directions)
            sky_at_sun = rows.nodes[nearest, jnp.arange(rows.size)].astype(wide)
            e = rows.sun_irradiance.astype(wide)
            norm2 = norm2 + 2 * e * sky_at_sun + e**2 / SUN_SOLID_ANGLE_SR
        return PreparedRadiance(
            rows,
            norm2,
            self.sun == "disk",
            self.reconstruction,
            sun_direction,
            self.hidden,
            fit,
        )

    def describe(self) -> dict:
        out = {"type": "RadianceLoss", "channels": self.channels, "sun": self.sun}
        return out | describe_reconstruction(self.reconstruction, self.hidden)


def sky_norm2(rows: Rows, grid: SphereGrid) -> Float[Array, " r"]:
    """‖L_sky‖² per row, in the wider of the rows' and the grid's dtypes."""
    wide = wider_float(rows.nodes.dtype, grid.weights.dtype)
    return grid.weights.astype(wide) @ (rows.nodes**2).astype(wide)


class PreparedRadiance(AbstractPrepared):
    rows: Rows
    norm2: Float[Array, " r"]
    with_sun: bool = eqx.field(static=True)
    reconstruction: AbstractReconstruction
    sun_direction: Float[Array, "r 3"]
    hidden: tuple[int, ...] = eqx.field(static=True)
    #: The prior's samples (rows and their ‖L‖²), or None to fit on `rows`.
    fit_data: tuple | None = None
    metric: str = eqx.field(static=True, default="radiance")

    def fit(
        self, basis: DiscreteCells, shared: tuple[Array, Array] | None = None
    ) -> LinearEstimator:
        """The prior estimate for `basis`: sky cell means y_i = ∫_{P_i} L / |P_i| from the
        sky's coefficients, every sample weighted by 1/‖L‖², in the metric diag |P_i|.
        `shared`: the samples' sky coefficients and cell integrals when the caller has them
        (`per_row`)."""
        rows, norm2 = (self.rows, self.norm2) if self.fit_data is None else self.fit_data
        c, integrals = (
            (basis.coefficients(rows, sun=False), basis.integrate(rows.nodes))
            if shared is None
            else shared
        )
        omega = basis.solid_angles
        y = safe_divide(integrals, omega[None, :])
        w = safe_divide(rows.weight.astype(norm2.dtype), norm2)
        prior = self.reconstruction.prior
        return fit_estimator(
            c,
            y.astype(c.dtype),
            w,
            metric=jnp.diag(omega),
            noise=prior.noise,
            suns=self._suns(rows),
        )

    def per_row(self, basis):
        rows = self.rows
        # A sun-aware reconstruction reads the sun and returns the sky; the others are scored on
        # the sky's readings (the sun excluded by linearity) unless the sun is a disk.
        sun = self.with_sun or self.reconstruction.uses_sun
        sky, sun_part = basis.coefficient_parts(rows)
        readings = add_sun(sky, sun_part) if sun else sky
        integrals = basis.integrate(rows.nodes)

        def fit(b: DiscreteCells) -> LinearEstimator:
            # As `PreparedShading.per_row`: one pass over the rows for the estimate, its fit
            # and the error's projection.
            own = self.fit_data is None and b is basis
            return self.fit(b, (sky, integrals) if own else None)

        c, _ = self.estimate(basis, readings, fit=fit)
        proj = integrals
        if self.with_sun:
            proj = add_sun(proj, rows.sun_irradiance[:, None] * basis.evaluate(rows.sun_direction))
        proj = proj.astype(wider_float(proj.dtype, c.dtype))
        err2 = basis.quadratic(c) - 2 * jnp.sum(c * proj, axis=1) + self.norm2
        return {"radiance": safe_divide(err2, self.norm2)}

    def row_arrays(self):
        r = self.rows
        return (
            r.sun_direction,
            r.sun_irradiance,
            r.weight,
            self.norm2,
            self.sun_direction,
        )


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
    reconstruction: AbstractReconstruction = PiecewiseConstant()
    hidden: tuple[int, ...] = eqx.field(static=True, default=())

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
        check_reconstruction(self.reconstruction)
        check_hidden(self.hidden)

    def prepare(self, envs, grid, *, key=None, pad_to=1, real=None) -> "PreparedShading":
        if key is None:
            raise ValueError("ShadingLoss needs `key` to draw its transport functions")
        rows = as_rows(envs, self.channels, pad_to=pad_to, real=real)
        batch = self.transport.sample(key, self.n_transport)
        # The table per_row integrates runs in the rows' dtype (float32 rows in training),
        # node-major like the rows; the design-independent truth and scale are summed once, in
        # the wider of the rows' and the grid's dtypes (the table rounded to the rows' first).
        t_grid = batch(grid.directions).T.astype(rows.nodes.dtype)  # (n, M)
        truth = shading_truth(rows, batch, t_grid, grid)
        sun_direction = assumed_sun(self.reconstruction, rows)
        sun_transport = batch(sun_direction).T.astype(truth.sky.dtype)
        fit = None
        prior = self.reconstruction.prior
        if prior is not None and prior.samples is not None:
            fit_rows = as_rows(check_samples(prior.samples, grid), self.channels)
            fit = shading_truth(fit_rows, batch, t_grid, grid)
        occluded = batch.occluded.astype(t_grid.dtype)
        metric = "shading" if self.subset == "all" else "shadow"
        return PreparedShading(
            rows,
            t_grid,
            truth,
            occluded,
            self.reconstruction,
            sun_direction,
            sun_transport,
            self.hidden,
            fit,
            metric,
        )

    def describe(self) -> dict:
        out = {
            "type": "ShadingLoss",
            "transport": self.transport.describe(),
            "n_transport": self.n_transport,
            "channels": self.channels,
            "subset": self.subset,
        }
        return out | describe_reconstruction(self.reconstruction, self.hidden)


class ShadingTruth(eqx.Module):
    """The exact shading of r rows under M transport functions, and its scale.

    - `rows`: the environments; `sky`: (r, M) ∫ T_m L_sky; `sun`: (r, M) E T_m(s);
    - `scale`: (r,) D, the mean unshadowed shading (sun included).
    """

    rows: Rows
    sky: Float[Array, "r m"]
    sun: Float[Array, "r m"]
    scale: Float[Array, " r"]

    @property
    def total(self) -> Float[Array, "r m"]:
        return self.sky + self.sun


def shading_truth(rows: Rows, batch, t_grid: Array, grid: SphereGrid) -> ShadingTruth:
    """∫ T L of every row, summed in the wider of the rows' and the grid's dtypes."""
    wide = wider_float(rows.nodes.dtype, grid.weights.dtype)
    nodes, w = rows.nodes.astype(wide), grid.weights[:, None].astype(wide)
    e = rows.sun_irradiance[:, None].astype(wide)
    sky = jnp.einsum("nr,nm->rm", nodes, t_grid.astype(wide) * w)
    sun = e * batch(rows.sun_direction).T
    u_grid = batch.unshadowed(grid.directions).T  # (n, M)
    lit = jnp.einsum("nr,nm->rm", nodes, u_grid * w) + e * batch.unshadowed(rows.sun_direction).T
    return ShadingTruth(rows, sky, sun.astype(sky.dtype), jnp.mean(lit, axis=1))


class PreparedShading(AbstractPrepared):
    rows: Rows
    #: (n, M) T_m at the grid's nodes, node-major like the rows.
    transport: Float[Array, "n m"]
    truth_parts: ShadingTruth
    occluded: Float[Array, " m"]
    reconstruction: AbstractReconstruction
    sun_direction: Float[Array, "r 3"]
    #: (r, M) T_m at the assumed sun: the sun term's exact visibility.
    sun_transport: Float[Array, "r m"]
    hidden: tuple[int, ...] = eqx.field(static=True)
    #: The prior's samples' shading, or None to fit on the scored rows.
    fit_data: ShadingTruth | None
    metric: str = eqx.field(static=True)

    @property
    def truth(self) -> Float[Array, "r m"]:
        """(r, M) ∫ T_m L, the sun included."""
        return self.truth_parts.total

    @property
    def scale(self) -> Float[Array, " r"]:
        return self.truth_parts.scale

    def fit(
        self, basis: DiscreteCells, cell_transport: Array, coefficients: Array | None = None
    ) -> LinearEstimator:
        """The prior estimate for `basis`: targets y = argmin Σ_m (yᵀ t_m − ∫ T_m L)², the
        shading-optimal cell coefficients (G y = H, G = (1/M) Σ t_m t_mᵀ, t_m = ∫_{P_i} T_m),
        every sample weighted by 1/D², in the metric G. A sun-aware reconstruction fits the
        sky alone (the sun taken out of the readings and the truth). `coefficients`: the
        samples' coefficients when the caller has them (`per_row`)."""
        data = self.truth_parts if self.fit_data is None else self.fit_data
        sky_only = self.reconstruction.uses_sun
        c = (
            basis.coefficients(data.rows, sun=not sky_only)
            if coefficients is None
            else coefficients
        )
        target = data.sky if sky_only else data.total
        wide = wider_float(c.dtype, cell_transport.dtype, target.dtype)
        t = cell_transport.astype(wide)
        m = t.shape[0]
        gram = t.T @ t / m
        gram = gram + 1e-9 * jnp.trace(gram) / gram.shape[0] * jnp.eye(gram.shape[0], dtype=wide)
        y = spd_solve(gram, (target.astype(wide) @ t / m).T).T
        w = safe_divide(data.rows.weight.astype(wide), data.scale.astype(wide) ** 2)
        prior = self.reconstruction.prior
        return fit_estimator(
            c.astype(wide), y, w, metric=gram, noise=prior.noise, suns=self._suns(data.rows)
        )

    def per_row(self, basis):
        # (M, k): ∫ T_m B_i, in the transport's dtype (that of the rows).
        cell_transport = basis.integrate(self.transport)
        sky, sun = basis.coefficient_parts(self.rows)
        readings = add_sun(sky, sun)

        def fit(b: DiscreteCells) -> LinearEstimator:
            # Fitted on the scored rows through this very basis (not a misregistered device's
            # nominal one): their coefficients are at hand, and one pass over the rows serves
            # the estimate and its fit (the gradient's pass too).
            own = self.fit_data is None and b is basis
            shared = (sky if self.reconstruction.uses_sun else readings) if own else None
            return self.fit(b, cell_transport, shared)

        c, e = self.estimate(basis, readings, fit=fit)
        # The errors in the widest of the three (float64 truth against float32 training rows).
        wide = wider_float(c.dtype, cell_transport.dtype, self.truth.dtype)
        estimate = c.astype(wide) @ cell_transport.T.astype(wide)
        estimate = estimate + e[:, None].astype(wide) * self.sun_transport.astype(wide)
        err2 = (estimate - self.truth.astype(wide)) ** 2
        mse_all = jnp.mean(err2, axis=1)
        occluded = self.occluded.astype(wide)
        mse_occ = safe_divide(err2 @ occluded, jnp.sum(occluded))
        return {
            "shading": safe_divide(safe_sqrt(mse_all), self.scale),
            "shadow": safe_divide(safe_sqrt(mse_occ), self.scale),
        }

    def row_arrays(self):
        r, t = self.rows, self.truth_parts
        return (
            r.sun_direction,
            r.sun_irradiance,
            r.weight,
            t.sky,
            t.sun,
            t.scale,
            self.sun_direction,
            self.sun_transport,
        )


def check_loss(loss: object) -> AbstractLoss:
    if not isinstance(loss, AbstractLoss):
        raise ValueError(
            "`loss` must be a probeopt.model loss such as ShadingLoss() or RadianceLoss(), "
            f"got {loss!r}"
        )
    return loss


def check_hidden(hidden: object) -> None:
    if not (isinstance(hidden, tuple) and all(isinstance(i, int) and i >= 0 for i in hidden)):
        raise ValueError(f"`hidden` must be a tuple of patch indices >= 0, got {hidden!r}")


def check_samples(samples: object, grid: SphereGrid) -> EnvironmentBatch:
    if not isinstance(samples, EnvironmentBatch):
        raise ValueError(
            f"PriorLinear's `samples` must be an EnvironmentBatch, got {type(samples).__name__}"
        )
    if samples.radiance.shape[1] != grid.size:
        raise ValueError(
            f"PriorLinear's `samples` were sampled on {samples.radiance.shape[1]} directions, "
            f"the loss's grid has {grid.size}"
        )
    return samples


def assumed_sun(reconstruction: AbstractReconstruction, rows: Rows) -> Float[Array, "r 3"]:
    """The sun's direction as `reconstruction` assumes it (its heading error applied)."""
    return reconstruction.assumed_sun(rows.sun_direction)


def describe_reconstruction(reconstruction: AbstractReconstruction, hidden) -> dict:
    if isinstance(reconstruction, PiecewiseConstant) and not hidden:
        return {}  # the paper's: recorded as before
    return {"reconstruction": reconstruction.describe(), "hidden": list(hidden)}
