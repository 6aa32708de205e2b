"""Scoring probe designs and the SH baseline on environments: one prepare-then-score path.

Every score in the library takes two compiled steps. `prepare_loss` does a loss's
design-independent work on a batch of environments once (`AbstractLoss.prepare`: the rows, the
transport functions, the exact shading ∫ T L); `score_design` then discretises one design on the
grid and scores it with the prepared loss. The metrics table (`design_metrics`, `sh_metrics`),
the per-environment errors (`shading_per_environment`), calling a loss on a design and the
optimiser's training and validation all go through these two steps, so each compiles once per
batch shape and a design's name and metadata never reach the compiled programs.
"""

import dataclasses
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, PRNGKeyArray

from ..design import ProbeDesign
from ..lighting import EnvironmentBatch
from ..sphere import SphereGrid
from ._assign import default_temperature
from ._discrete import AbstractDiscrete, cell_basis, sh_grid_basis
from ._loss import AbstractLoss, AbstractPrepared, RadianceLoss, ShadingLoss, check_loss
from ._measure import check_inputs
from ._rows import pad_environments
from ._sh import Window, sh_window

#: Transport functions behind the evaluation's shading errors. The shading error is an
#: expectation over random transport; with 64 functions the paired difference of two k = 14
#: designs under the indoor prior moved by ±0.4 percentage points between transport draws,
#: more than its 95 % interval over environments. 512 functions bring that spread to
#: ~0.1 points at a small cost (the environments dominate).
EVAL_TRANSPORT = 512


def evaluation_loss(loss: ShadingLoss | None = None) -> ShadingLoss:
    """`loss` (default `ShadingLoss()`) with at least `EVAL_TRANSPORT` transport functions: the
    same metric, estimated with less noise."""
    loss = ShadingLoss() if loss is None else loss
    return dataclasses.replace(loss, n_transport=max(loss.n_transport, EVAL_TRANSPORT))


Output = Literal["value", "metrics", "rows"]
_OUTPUTS = ("value", "metrics", "rows")


def check_temperature(temperature: float | None, grid: SphereGrid) -> float:
    if temperature is None:
        return default_temperature(grid.size)
    if not (isinstance(temperature, int | float) and temperature > 0):
        raise ValueError(f"`temperature` must be a number > 0 (radians), got {temperature!r}")
    return float(temperature)


def prepare_loss(
    loss: AbstractLoss,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray | None = None,
    pad_to: int = 1,
    batch_to: int | None = None,
) -> AbstractPrepared:
    """`loss.prepare(envs, grid, key=key, pad_to=pad_to)` as one compiled program (eagerly,
    each of its many small operations would compile on its own for every batch shape). Prepare
    once, then score any number of designs on the same environments with `score_design`.

    `batch_to` pads `envs` with dark environments of weight 0 to that many first
    (`pad_environments`): batches of different sizes padded to one `batch_to` share one
    compiled program here and one in `score_design`, and score as their real rows alone."""
    real = None
    if batch_to is not None:
        if not (isinstance(batch_to, int) and batch_to >= envs.size):
            raise ValueError(
                f"`batch_to` must be an integer >= the {envs.size} environments, got {batch_to!r}"
            )
        real = jnp.asarray(envs.size, jnp.int32)
        envs = pad_environments(envs, batch_to)
    return _prepare(loss, envs, grid, key, pad_to, real)


@eqx.filter_jit
def _prepare(loss, envs, grid, key, pad_to, real):
    return loss.prepare(envs, grid, key=key, pad_to=pad_to, real=real)


class _Cells(eqx.Module):
    """A probe's arrays, discretised on the grid inside the compiled score (the design itself
    stays outside: its name and metadata are static and would recompile per design)."""

    directions: Float[Array, "k 3"]
    normals: Float[Array, "k 3"]
    temperature: float = eqx.field(static=True)

    def __call__(self, grid: SphereGrid) -> AbstractDiscrete:
        return cell_basis(self.directions, self.normals, grid, self.temperature)


class _SH(eqx.Module):
    window: Float[Array, " s"]
    lmax: int = eqx.field(static=True)

    @classmethod
    def windowed(cls, lmax: int, window: Window, width: float | None) -> "_SH":
        """The SH baseline to `lmax`, its bands windowed by `sh_window(lmax, window, width)`."""
        return cls(jnp.asarray(sh_window(lmax, window, width)), lmax)

    def __call__(self, grid: SphereGrid) -> AbstractDiscrete:
        return sh_grid_basis(grid, self.lmax, self.window)


@eqx.filter_jit
def _score(prepared: AbstractPrepared, basis: _Cells | _SH, grid: SphereGrid, output: Output):
    discretised = basis(grid)
    if output == "value":
        return prepared(discretised)
    if output == "metrics":
        return prepared.metrics(discretised)
    return prepared.per_row(discretised)


def score_design(
    prepared: AbstractPrepared,
    design: ProbeDesign,
    grid: SphereGrid,
    *,
    temperature: float | None = None,
    output: Output = "value",
) -> Float[Array, ""] | dict[str, Float[Array, "..."]]:
    """Score `design` (its cells on `grid`, with its normals) with a loss prepared on the same
    grid by `prepare_loss`: the hard loss value (`output="value"`), every metric averaged over
    the environment rows (`"metrics"`) or every metric per row (`"rows"`). Differentiable in the
    design's arrays (straight-through, surrogate width `temperature` in radians, default 1.5
    grid spacings)."""
    if not isinstance(design, ProbeDesign):
        raise ValueError(f"`design` must be a ProbeDesign, got {type(design).__name__}")
    if output not in _OUTPUTS:
        raise ValueError(f"`output` must be one of {_OUTPUTS}, got {output!r}")
    t = check_temperature(temperature, grid)
    return _score(prepared, _Cells(design.directions, design.normals, t), grid, output)


def evaluate_loss(
    loss: AbstractLoss,
    design: ProbeDesign,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray | None,
    temperature: float | None,
) -> Float[Array, ""]:
    """`loss(design, envs, grid, key=key, temperature=temperature)`."""
    check_loss(loss)
    check_inputs(design, envs, grid)
    if isinstance(loss, ShadingLoss) and key is None:
        raise ValueError("ShadingLoss needs `key` to draw its transport functions")
    prepared = prepare_loss(loss, envs, grid, key=key)
    return score_design(prepared, design, grid, temperature=temperature)


def _table_row(
    basis: _Cells | _SH,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    key: PRNGKeyArray,
    shading: AbstractLoss | None,
    radiance: AbstractLoss | None,
    batch_to: int | None,
) -> dict[str, float]:
    shading = ShadingLoss() if shading is None else check_loss(shading)
    radiance = RadianceLoss() if radiance is None else check_loss(radiance)
    out = {}
    for loss, draws in ((shading, key), (radiance, None)):
        prepared = prepare_loss(loss, envs, grid, key=draws, batch_to=batch_to)
        out.update(_score(prepared, basis, grid, "metrics"))
    return {name: float(v) for name, v in jax.device_get(out).items()}


def design_metrics(
    design: ProbeDesign,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray,
    shading: AbstractLoss | None = None,
    radiance: AbstractLoss | None = None,
    batch_to: int | None = None,
) -> dict[str, float]:
    """The evaluation table's row for a probe design, on environments `envs` sampled on `grid`:

    - "radiance": `RadianceLoss` ε = ‖L̂ − L‖²/‖L‖² (sky only), mean over environments;
    - "shading": `ShadingLoss` relative RMSE of ∫ T L̂ over all transport functions;
    - "shadow": the same over the occluded transport functions only.

    All hard (exact cells on the grid). `key` draws the transport functions: use the same key
    to compare designs on the same T. Returns plain floats. `batch_to`: see `prepare_loss`
    (splits of different sizes scored with one compiled program).
    """
    check_inputs(design, envs, grid)
    probe = _Cells(design.directions, design.normals, default_temperature(grid.size))
    return _table_row(probe, envs, grid, key, shading, radiance, batch_to)


def sh_metrics(
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray,
    lmax: int = 4,
    window: Window = "none",
    width: float | None = None,
    shading: AbstractLoss | None = None,
    radiance: AbstractLoss | None = None,
) -> dict[str, float]:
    """`design_metrics` for the SH baseline (SH-25 for `lmax=4`), the sun projected as a delta
    (windowed by `window`/`width`, see `sh_window`)."""
    basis = _SH.windowed(lmax, window, width)
    return _table_row(basis, envs, grid, key, shading, radiance, None)


def shading_per_environment(
    design: ProbeDesign,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray,
    loss: ShadingLoss | None = None,
) -> np.ndarray:
    """ε_e, the `ShadingLoss` relative RMSE of each environment e (shape `(b,)`; the mean is
    `design_metrics`' "shading"), with the transport functions drawn from `key`. With
    `channels="rgb"` the environment's value is the mean of its three channel rows."""
    check_inputs(design, envs, grid)
    loss = ShadingLoss() if loss is None else loss
    prepared = prepare_loss(loss, envs, grid, key=key)
    rows = score_design(prepared, design, grid, output="rows")["shading"]
    return _per_environment(rows, envs)


def sh_shading_per_environment(
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray,
    lmax: int = 4,
    window: Window = "none",
    width: float | None = None,
    loss: ShadingLoss | None = None,
) -> np.ndarray:
    """`shading_per_environment` for the SH baseline of `sh_metrics` (SH-25 for `lmax=4`):
    ε_e of each environment e, shape `(b,)`, on the transport functions drawn from `key`."""
    loss = ShadingLoss() if loss is None else check_loss(loss)
    basis = _SH.windowed(lmax, window, width)
    rows = _score(prepare_loss(loss, envs, grid, key=key), basis, grid, "rows")["shading"]
    return _per_environment(rows, envs)


def _per_environment(rows, envs: EnvironmentBatch) -> np.ndarray:
    # With channels="rgb" an environment has three rows: its value is their mean.
    return np.asarray(rows, np.float64).reshape(envs.size, -1).mean(axis=1)
