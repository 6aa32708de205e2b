"""Evaluating losses and the metrics table for probe designs and the SH baseline."""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

from ..design import ProbeDesign
from ..lighting import EnvironmentBatch
from ..sphere import SphereGrid
from ._assign import default_temperature
from ._discrete import cell_basis, sh_grid_basis
from ._loss import AbstractLoss, RadianceLoss, ShadingLoss, check_loss
from ._measure import check_inputs
from ._sh import Window, sh_window


def check_temperature(temperature: float | None, grid: SphereGrid) -> float:
    if temperature is None:
        return default_temperature(grid.size)
    if not (isinstance(temperature, int | float) and temperature > 0):
        raise ValueError(f"`temperature` must be a number > 0 (radians), got {temperature!r}")
    return float(temperature)


@eqx.filter_jit
def _loss_value(loss, directions, normals, envs, grid, key, temperature):
    prepared = loss.prepare(envs, grid, key=key)
    return prepared(cell_basis(directions, normals, grid, temperature))


def evaluate_loss(
    loss: AbstractLoss,
    design: ProbeDesign,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray | None,
    temperature: float | None,
) -> Float[Array, ""]:
    check_loss(loss)
    check_inputs(design, envs, grid)
    if isinstance(loss, ShadingLoss) and key is None:
        raise ValueError("ShadingLoss needs `key` to draw its transport functions")
    t = check_temperature(temperature, grid)
    # Pass the arrays, not the design: its static metadata would recompile per design name.
    return _loss_value(loss, design.directions, design.normals, envs, grid, key, t)


@eqx.filter_jit
def _metrics(basis_fn, envs, grid, key, shading, radiance):
    basis = basis_fn(grid)
    out = dict(shading.prepare(envs, grid, key=key).metrics(basis))
    out.update(radiance.prepare(envs, grid).metrics(basis))
    return out


class _Cells(eqx.Module):
    directions: Float[Array, "k 3"]
    normals: Float[Array, "k 3"]

    def __call__(self, grid):
        return cell_basis(self.directions, self.normals, grid, default_temperature(grid.size))


class _SH(eqx.Module):
    window: Float[Array, " s"]
    lmax: int = eqx.field(static=True)

    def __call__(self, grid):
        return sh_grid_basis(grid, self.lmax, self.window)


def _floats(metrics: dict) -> dict[str, float]:
    return {name: float(v) for name, v in jax.device_get(metrics).items()}


def design_metrics(
    design: ProbeDesign,
    envs: EnvironmentBatch,
    grid: SphereGrid,
    *,
    key: PRNGKeyArray,
    shading: AbstractLoss | None = None,
    radiance: AbstractLoss | None = None,
) -> dict[str, float]:
    """The evaluation table's row for a probe design, on environments `envs` sampled on `grid`:

    - "radiance": `RadianceLoss` ε = ‖L̂ − L‖²/‖L‖² (sky only), mean over environments;
    - "shading": `ShadingLoss` relative RMSE of ∫ T L̂ over all transport functions;
    - "shadow": the same over the occluded transport functions only.

    All hard (exact cells on the grid). `key` draws the transport functions: use the same key
    to compare designs on the same T. Returns plain floats.
    """
    check_inputs(design, envs, grid)
    shading = ShadingLoss() if shading is None else check_loss(shading)
    radiance = RadianceLoss() if radiance is None else check_loss(radiance)
    cells = _Cells(design.directions, design.normals)
    return _floats(_metrics(cells, envs, grid, key, shading, radiance))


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
    shading = ShadingLoss() if shading is None else check_loss(shading)
    radiance = RadianceLoss() if radiance is None else check_loss(radiance)
    basis = _SH(jnp.asarray(sh_window(lmax, window, width)), lmax)
    return _floats(_metrics(basis, envs, grid, key, shading, radiance))
