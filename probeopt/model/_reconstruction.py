"""Reconstructions: from a probe's readings to the lighting its consumers shade with.

Every reconstruction returns cell coefficients ĉ_i (the sky, piecewise constant on the cells, so
the transport of the cell basis still applies) and, when it knows the sun, a directional sun of
normal irradiance Ê ≥ 0 at the known direction s. All are affine in the readings once the sun
is known, so PRT stays a dot product. Inputs are the piecewise-constant coefficients
c_i = S_i / (ρ/π C_i) (zero on cells that were not seen):

- `PiecewiseConstant`: ĉ = c, the paper's reconstruction; unseen cells stay unknown.
- `PriorLinear`: ĉ = W_O c, the prior-trained Wiener estimate with shrinkage toward c
  (`_estimator.py`); unseen cells are filled and flagged as estimated.
- `SunAware`: the sun is a directional light at s (from `probeopt.solar` at the capture
  instant). A unit sun at s moves the coefficients by its *signature* v(s) (ideal probe:
  v_i = (n_i·s)⁺ [s ∈ P_i] / C_i; a printed probe: its calibrated response to a directional
  light, which leaks into every patch). With the sky in the sun's cell i* estimated from the
  other seen cells, x_{i*} = aᵀ x (by the 3 nearest seen cells' mean, or by the prior's
  regression on the samples whose sun was near s, `SunMoments`), the readings c = x + Ê v give

      Ê = (c_{i*} − aᵀ c) / (v_{i*} − aᵀ v),   x = c − Ê v,

  and the sky x goes on to `sky` (`PiecewiseConstant`, or `PriorLinear` with x_{i*} = aᵀx
  read as the sun's cell's sky). A sun below the horizon, or a patch that barely faces it
  (v_{i*} below `MIN_SIGNATURE`), or Ê ≤ 0 (behind a cloud) gives no sun term:
  `Estimate.sun_detected`.
"""

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ..lighting import EnvironmentBatch
from ._estimator import READING_NOISE, LinearEstimator, nearest_seen_cells

#: The smallest sun signature v_{i*} C_{i*} = (n_{i*}·s)⁺ for which the sun is estimated: below
#: it (the sun's patch at more than 87° from the sun) the sun adds under 5 % of its normal
#: irradiance to the reading, and noise would be amplified 20×.
MIN_SIGNATURE = 0.05
#: The seen cells nearest the sun's cell whose mean estimates its sky (`SunAware` without a
#: prior). Three neighbours and inverse-square-angle weights over all cells scored alike
#: (2.5 % and 2.6 % held-out shading error, Zürich 21 June, 14d, 2 % noise).
SUN_NEIGHBOURS = 3

Name = str


class SunSight(eqx.Module):
    """What a reconstruction knows of the sun, per row (r rows of readings).

    - `direction`: (r, 3) the sun's assumed unit direction, probe frame (ENU).
    - `cell`: (r,) the cell that holds it.
    - `signature`: (r, k) v, the coefficients a unit normal irradiance from `direction` adds.
    - `usable`: (r,) whether a sun term may be estimated: the sun above the horizon and its
      cell's patch facing it by at least `MIN_SIGNATURE` (see `sun_sight`).
    """

    direction: Float[Array, "r 3"]
    cell: Int[Array, " r"]
    signature: Float[Array, "r k"]
    usable: Bool[Array, " r"]


class Estimate(eqx.Module):
    """A reconstruction's output, per row.

    - `coefficients`: (r, k) ĉ, W·sr⁻¹·m⁻² (the sky when `sun_detected`).
    - `sun_irradiance`: (r,) Ê, W·m⁻² at normal incidence (0 without a sun term).
    - `known`: (r, k) whether ĉ_i has a value (False: unseen under `PiecewiseConstant`).
    - `estimated`: (r, k) whether ĉ_i was filled by estimation rather than read.
    - `sun_detected`: (r,) whether the sun term applies.
    """

    coefficients: Float[Array, "r k"]
    sun_irradiance: Float[Array, " r"]
    known: Bool[Array, "r k"]
    estimated: Bool[Array, "r k"]
    sun_detected: Bool[Array, " r"]


class AbstractReconstruction(eqx.Module):
    """How a probe's readings become lighting (see the module docstring)."""

    @property
    @abc.abstractmethod
    def name(self) -> Name:
        """The command line's name: "piecewise", "prior", "sun" or "sun+prior"."""

    @property
    @abc.abstractmethod
    def uses_sun(self) -> bool:
        """Whether it needs the sun's direction."""

    @property
    @abc.abstractmethod
    def prior(self) -> "PriorLinear | None":
        """The prior estimate it needs fitted (`LinearEstimator`), if any."""

    @abc.abstractmethod
    def estimate(
        self,
        coefficients: Float[Array, "r k"],
        seen: Bool[Array, " k"],
        *,
        sun: SunSight | None = None,
        estimator: LinearEstimator | None = None,
        directions: Float[Array, "k 3"],
    ) -> Estimate:
        """The estimate from the piecewise-constant `coefficients` (zero where not `seen`),
        the design's cell `directions`, the `sun` (for `uses_sun`) and the fitted
        `estimator` (for `prior`)."""

    @abc.abstractmethod
    def assumed_sun(self, directions: Float[Array, "r 3"]) -> Float[Array, "r 3"]:
        """Where it takes the sun at `directions` (r, 3) to be (for robustness studies)."""

    @abc.abstractmethod
    def fitted_on(self, samples) -> "AbstractReconstruction":
        """The same reconstruction with its prior estimate fitted on `samples` (an
        `EnvironmentBatch`) when a loss scores it, rather than on the scored environments;
        itself when it has no prior."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """The reconstruction as JSON."""


def _no_sun(c: Array) -> tuple[Array, Array]:
    r = c.shape[0]
    return jnp.zeros(r, c.dtype), jnp.zeros(r, bool)


def _seen_rows(seen: Array, c: Array) -> Array:
    return jnp.broadcast_to(seen, c.shape)


class PiecewiseConstant(AbstractReconstruction):
    """The paper's reconstruction L̂(ω) = L_i for ω ∈ P_i, c_i = S_i / (ρ/π C_i)."""

    @property
    def name(self) -> Name:
        return "piecewise"

    @property
    def uses_sun(self) -> bool:
        return False

    @property
    def prior(self) -> None:
        return None

    def estimate(self, coefficients, seen, *, sun=None, estimator=None, directions):
        del sun, estimator, directions
        c = jnp.where(seen[None, :], coefficients, 0.0)
        e, detected = _no_sun(c)
        known = _seen_rows(seen, c)
        return Estimate(c, e, known, jnp.zeros_like(known), detected)

    def assumed_sun(self, directions):
        return directions

    def fitted_on(self, samples) -> "PiecewiseConstant":
        del samples
        return self

    def describe(self) -> dict:
        return {"name": self.name}


class PriorLinear(AbstractReconstruction):
    """The prior-trained linear (Wiener) estimate with shrinkage toward `PiecewiseConstant`.

    - `noise`: the relative reading noise σ it is fitted for.
    - `samples`: for a loss, the environments it is fitted on (an `EnvironmentBatch` on the
      loss's grid); None fits it on the environments being scored (in-sample, what design
      optimisation does).
    """

    noise: float = eqx.field(static=True, default=READING_NOISE)
    samples: EnvironmentBatch | None = None

    @property
    def name(self) -> Name:
        return "prior"

    @property
    def uses_sun(self) -> bool:
        return False

    @property
    def prior(self) -> "PriorLinear":
        return self

    def estimate(self, coefficients, seen, *, sun=None, estimator=None, directions):
        del sun, directions
        if estimator is None:
            raise ValueError("PriorLinear needs its fitted `estimator` (a LinearEstimator)")
        c = jnp.where(seen[None, :], coefficients, 0.0)
        w = estimator.matrix(seen).astype(c.dtype)
        out = c @ w.T
        e, detected = _no_sun(c)
        estimated = _seen_rows(~seen, c)
        return Estimate(out, e, jnp.ones_like(estimated), estimated, detected)

    def assumed_sun(self, directions):
        return directions

    def fitted_on(self, samples) -> "PriorLinear":
        return PriorLinear(self.noise, samples)

    def describe(self) -> dict:
        return {"name": self.name, "noise": self.noise}


def sun_neighbour_weights(
    directions: Float[Array, "k 3"], cell: Int[Array, " r"], seen: Bool[Array, " k"]
) -> Float[Array, "r k"]:
    """a (r, k): the mean of the `SUN_NEIGHBOURS` seen cells whose generators are nearest
    `cell`'s (fewer if fewer are seen)."""
    k = directions.shape[0]
    order, usable = nearest_seen_cells(directions, cell, seen, min(SUN_NEIGHBOURS, k - 1))
    pick = usable.astype(directions.dtype)
    rows = jnp.arange(cell.shape[0])[:, None]
    a = jnp.zeros((cell.shape[0], k), directions.dtype).at[rows, order].add(pick)
    return a / jnp.maximum(jnp.sum(a, axis=1, keepdims=True), 1.0)


class SunAware(AbstractReconstruction):
    """The sun as a directional light at its known direction, the cells for the sky (`sky`:
    `PiecewiseConstant`, which estimates the sun's cell by its nearest seen neighbours, or
    `PriorLinear`, which estimates it and every unseen cell from the prior). See the module
    docstring for the equations."""

    sky: PiecewiseConstant | PriorLinear = PiecewiseConstant()
    #: For robustness studies in a loss: the sun is assumed this many degrees clockwise (seen
    #: from above) of where it is, as by a probe set this far off North.
    heading_error_deg: float = eqx.field(static=True, default=0.0)

    @property
    def name(self) -> Name:
        return "sun" if self.sky.prior is None else "sun+prior"

    @property
    def uses_sun(self) -> bool:
        return True

    @property
    def prior(self) -> PriorLinear | None:
        return self.sky.prior

    def estimate(self, coefficients, seen, *, sun=None, estimator=None, directions):
        if sun is None:
            raise ValueError("SunAware needs the sun (`sun`, a SunSight)")
        c = jnp.where(seen[None, :], coefficients, 0.0)
        r, k = c.shape
        v, cell = sun.signature.astype(c.dtype), sun.cell
        rows = jnp.arange(r)
        if self.sky.prior is None:
            a = sun_neighbour_weights(directions.astype(c.dtype), cell, seen)
        elif estimator is None:
            raise ValueError("SunAware(sky=PriorLinear()) needs its fitted `estimator`")
        else:
            # One inverse for the pooled readings and the estimate.
            inverse = estimator.inverse(seen)
            # Each row's sun cell read from the others, by the moment of the samples whose
            # sun was near this row's (`SunMoments`; the pooled moment without).
            a = estimator.sun_readings(seen, cell, sun.direction, directions, inverse)
            a = a.astype(c.dtype)
        g = -a.at[rows, cell].add(-1.0)  # e_{i*} − a (a is zero at i*)
        den = jnp.sum(g * v, axis=1)
        usable = sun.usable & seen[cell] & (den > 0)
        excess = jnp.sum(g * c, axis=1)
        e = jnp.where(usable, excess / jnp.where(usable, den, 1.0), 0.0)
        # Ê > 0 beyond the sum's rounding (a sky with no excess in the sun's cell gives 0).
        rounding = k * jnp.finfo(c.dtype).eps * jnp.sum(jnp.abs(g * c), axis=1)
        detected = usable & (excess > rounding)
        e = jnp.where(detected, e, 0.0)
        x = c - e[:, None] * v
        in_cell = detected[:, None] & (jnp.arange(k)[None, :] == cell[:, None])
        x = jnp.where(in_cell, jnp.sum(a * x, axis=1, keepdims=True), x)
        read = _seen_rows(seen, c) & ~in_cell
        if self.sky.prior is None:
            known = _seen_rows(seen, c)
            return Estimate(x, e, known, known & ~read, detected)
        # The prior's estimate from every seen cell, the sun's cell read as its sky
        # x_{i*} = aᵀx: the sky of the aureole that the sun-conditioned a reads stays in the
        # sky. (Holding the sun's cell out and filling it from the pooled moment scored the
        # same with the pooled a, 0.777 % and 2.220 % on Zürich with 14d and 6d, and put the
        # aureole back: 0.864 % and 2.802 % with the sun-conditioned a.)
        xs = jnp.where(seen[None, :], x, 0.0)
        out = xs @ estimator.matrix(seen, inverse).T.astype(c.dtype)
        return Estimate(out, e, jnp.ones_like(read), ~read, detected)

    def fitted_on(self, samples) -> "SunAware":
        return SunAware(self.sky.fitted_on(samples), self.heading_error_deg)

    def assumed_sun(self, directions):
        if not self.heading_error_deg:
            return directions
        return turned_about_up(directions, self.heading_error_deg)

    def describe(self) -> dict:
        out = {"name": self.name, "sky": self.sky.describe()}
        if self.heading_error_deg:
            out["heading_error_deg"] = self.heading_error_deg
        return out


#: The command line's names of the reconstructions.
RECONSTRUCTIONS = ("piecewise", "sun", "prior", "sun+prior")


def reconstruction_from_name(name: Name, *, noise: float = READING_NOISE) -> AbstractReconstruction:
    """The reconstruction called `name` (one of `RECONSTRUCTIONS`)."""
    if name == "piecewise":
        return PiecewiseConstant()
    if name == "prior":
        return PriorLinear(noise)
    if name == "sun":
        return SunAware()
    if name == "sun+prior":
        return SunAware(PriorLinear(noise))
    raise ValueError(f"`reconstruction` must be one of {RECONSTRUCTIONS}, got {name!r}")


def check_reconstruction(reconstruction: object) -> AbstractReconstruction:
    if not isinstance(reconstruction, AbstractReconstruction):
        raise ValueError(
            "`reconstruction` must be a probeopt.model reconstruction such as "
            f"PiecewiseConstant(), SunAware() or PriorLinear(), got {reconstruction!r}"
        )
    return reconstruction


def turned_about_up(directions: Float[Array, "r 3"], degrees: float) -> Float[Array, "r 3"]:
    """Directions (ENU) turned clockwise seen from above (azimuth + `degrees`) about Up."""
    t = jnp.deg2rad(degrees)
    c, s = jnp.cos(t), jnp.sin(t)
    x, y, z = directions[:, 0], directions[:, 1], directions[:, 2]
    # Azimuth from North through East: E = sin az, N = cos az; +δ in azimuth.
    return jnp.stack([x * c + y * s, -x * s + y * c, z], axis=1)
