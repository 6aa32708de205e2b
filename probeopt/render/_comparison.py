"""`render_comparison`: ground truth, probe designs and SH-25 rendered side by side."""

import dataclasses
import json
import os
import re
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import jax
import numpy as np
from jaxtyping import PRNGKeyArray

from .._atomic import write_text
from .._progress import progress_bar
from ..design import ProbeDesign
from ..fabricate import ProbeExport, Response, load_response
from ..lighting import AbstractPrior
from ..lighting.images import LUMA
from ..model import (
    AbstractReconstruction,
    CellBasis,
    LinearEstimator,
    ReconstructedLighting,
    SHBasis,
)
from ..sphere import equirect_directions
from ._camera import Camera
from ._coefficients import (
    measured_probe_coefficients,
    measured_sh_coefficients,
    probe_reconstruction,
    sh_reconstruction,
)
from ._environment import as_lighting
from ._gbuffer import background_image, sun_facing_and_visible
from ._images import exposure_scale, tonemap, write_exr, write_png
from ._metrics import (
    edge_sharpness,
    relative_rmse,
    shadow_boundary,
    shadow_crop,
    shadow_mask,
)
from ._reconstructed import (
    estimator_key,
    fitted_estimator,
    reconstructed_probe_lighting,
    reconstruction_preview,
    sun_term,
)
from ._scene import Scene
from ._transport import pixel_transport
from ._view import View, make_view, render_ground_truth

GROUND_TRUTH = "ground truth"


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9.]+", "-", name.lower()).strip("-") or "method"


@dataclasses.dataclass(frozen=True)
class ComparisonResult:
    """The renders of one comparison, their errors and what each method saw.

    - `methods`: q names, the ground truth first.
    - `images`: name → (H, W, 3) linear RGB radiance, W·sr⁻¹·m⁻² (background included).
    - `reconstructions`: name → (h, 2h, 3) the environment as the method sees it (L̂ for a
      probe, with a reconstruction's detected sun painted as a small disk; the SH-25
      expansion; the true lighting with the sun disk for the ground truth).
    - `metrics`: name → {"relative_rmse", "shadow_rmse", "edge_sharpness", "render_seconds"}.
    - `surface`, `shadow`: (H, W) bool masks (metrics are over surface pixels; see
      `probeopt.render._metrics` for the shadow mask); `crop`: (row0, row1, col0, col1).
    - `info`: the settings and timings (JSON-ready), with the camera as `Camera.describe`;
      with `reconstructions`, per reconstructed method its design, reconstruction
      (`describe()`), whether it detected the sun, Ê (W·m⁻², RGB) and its estimated and
      unknown cells (`info["reconstructions"]`).
    """

    methods: tuple[str, ...]
    images: dict[str, np.ndarray]
    reconstructions: dict[str, np.ndarray]
    metrics: dict[str, dict[str, float]]
    surface: np.ndarray
    shadow: np.ndarray
    crop: tuple[int, int, int, int]
    info: dict

    def error_map(self, name: str) -> np.ndarray:
        """(H, W) |Y(I) − Y(G)| / mean_surface Y(G), zero on the background."""
        g = self.images[self.methods[0]] @ np.asarray(LUMA)
        mean = float(np.mean(g[self.surface])) if self.surface.any() else 1.0
        return np.where(self.surface, np.abs(self.images[name] @ np.asarray(LUMA) - g), 0.0) / mean

    def exposure(self) -> float:
        """The common exposure: the ground truth's log-average surface luminance to 0.18."""
        return exposure_scale(self.images[self.methods[0]], self.surface)

    def figure(self):
        """The comparison figure (`probeopt.plot.comparison_figure`)."""
        from ..plot import comparison_figure

        k = self.exposure()
        renders = [tonemap(self.images[m], k) for m in self.methods]
        env_k = exposure_scale(self.reconstructions[self.methods[0]])
        insets = [tonemap(self.reconstructions[m], env_k) for m in self.methods]
        errors = [None] + [self.error_map(m) for m in self.methods[1:]]
        metrics = [None] + [self.metrics[m] for m in self.methods[1:]]
        negatives = [self.reconstructions[m] @ np.asarray(LUMA) < 0 for m in self.methods]
        return comparison_figure(
            list(self.methods),
            renders,
            insets,
            crop=self.crop,
            errors=errors,
            metrics=metrics,
            negatives=negatives,
        )

    def write(self, out_dir: str | os.PathLike) -> dict[str, Path]:
        """Write `<method>.exr` (linear float32) and `<method>.png` (tone-mapped with the common
        exposure) per method, `comparison.png` (the figure), `metrics.json` and `metrics.md`
        into `out_dir` (created if needed); each file atomically. Returns name → path."""
        from ..plot import save_figure

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        k = self.exposure()
        written: dict[str, Path] = {}
        for m in self.methods:
            slug = _slug(m)
            write_exr(out / f"{slug}.exr", self.images[m])
            write_png(out / f"{slug}.png", tonemap(self.images[m], k))
            written[f"{slug}.exr"] = out / f"{slug}.exr"
            written[f"{slug}.png"] = out / f"{slug}.png"
        save_figure(self.figure(), out / "comparison.png")
        written["comparison.png"] = out / "comparison.png"
        report = {"methods": list(self.methods), "metrics": self.metrics, "info": self.info}
        write_text(out / "metrics.json", json.dumps(report, indent=1, allow_nan=True) + "\n")
        write_text(out / "metrics.md", self.markdown())
        written["metrics.json"] = out / "metrics.json"
        written["metrics.md"] = out / "metrics.md"
        return written

    def markdown(self) -> str:
        """The metrics as a Markdown table."""
        lines = [
            f"# Render comparison: {self.info.get('scene', '')}",
            "",
            f"{self.info.get('width')}x{self.info.get('height')} pixels, ground truth "
            f"{self.info.get('spp')} spp, {self.info.get('bounces')} bounce(s); shadow pixels: "
            f"{int(self.shadow.sum())}.",
            "",
            "| method | relative RMSE | shadow-region RMSE | edge sharpness | shading time |",
            "|---|---|---|---|---|",
        ]
        for m in self.methods[1:]:
            v = self.metrics[m]
            lines.append(
                f"| {m} | {v['relative_rmse']:.4f} | {v['shadow_rmse']:.4f} | "
                f"{v['edge_sharpness']:.3f} | {format_seconds(v['render_seconds'])} |"
            )
        lines += [
            "",
            "Relative RMSE: ‖I − G‖ / ‖G‖ over the object's pixels (RGB), G the ground truth. "
            "Shadow-region RMSE: the same over the cast-shadow pixels only (facing the sun, their "
            "ray to it blocked); G is dark there, so it can exceed 1. Edge sharpness: the mean "
            "luminance gradient on the shadow boundary relative to the ground truth's (1: as "
            "sharp). Shading time: applying the method's coefficients to the precomputed "
            "transport, once per frame (the transport itself is precomputed once).",
        ]
        return "\n".join(lines) + "\n"


def format_seconds(seconds: float) -> str:
    """A duration for people: "<1 ms", "12.3 ms", "1.23 s" (3 significant digits)."""
    if not np.isfinite(seconds):
        return "n/a"
    if seconds < 1e-3:
        return "<1 ms"
    if seconds < 1.0:
        return f"{1e3 * seconds:.3g} ms"
    return f"{seconds:.3g} s"


def _methods(designs, include_sh: bool):
    """[(name, design or None for SH)], SH-25 placed before the first design with k > 25."""
    if isinstance(designs, ProbeDesign):
        designs = [designs]
    if isinstance(designs, Mapping):
        items = list(designs.items())
    else:
        items = [(d.name, d) for d in designs]
    for name, d in items:
        if not isinstance(d, ProbeDesign):
            raise ValueError(f"design {name!r} must be a ProbeDesign, got {type(d).__name__}")
    names = [n for n, _ in items]
    if len(set(names)) != len(names) or GROUND_TRUTH in names or "SH-25" in names:
        raise ValueError(f"design names must be distinct and not reserved, got {names}")
    out: list[tuple[str, ProbeDesign | None]] = list(items)
    if include_sh:
        at = next((i for i, (_, d) in enumerate(out) if d.k > 25), len(out))
        out.insert(at, ("SH-25", None))
    return out


@dataclasses.dataclass(frozen=True)
class _Method:
    """One rendered method: a probe design with a reconstruction (None: the piecewise-constant
    coefficients as measured, today's render), or SH-25 (no design)."""

    name: str
    design_name: str
    design: ProbeDesign | None
    reconstruction: AbstractReconstruction | None


def _reconstructed_name(design_name: str, reconstruction: AbstractReconstruction) -> str:
    if reconstruction.name == "piecewise":
        return design_name
    return f"{design_name} ({reconstruction.name})"


def _expand(methods, reconstructions) -> list[_Method]:
    """Each design × its reconstructions (`render_comparison`'s `reconstructions`)."""
    designs = [n for n, d in methods if d is not None]
    if reconstructions is None:
        per_design = {}
    elif isinstance(reconstructions, Mapping):
        unknown = set(reconstructions) - set(designs)
        if unknown:
            raise ValueError(
                f"`reconstructions` names designs that are not given: {sorted(unknown)}"
            )
        per_design = dict(reconstructions)
    elif isinstance(reconstructions, str):
        raise ValueError(
            "`reconstructions` must be probeopt.model reconstructions (e.g. "
            f"reconstruction_from_name({reconstructions!r})), got the string {reconstructions!r}"
        )
    elif isinstance(reconstructions, AbstractReconstruction):
        per_design = dict.fromkeys(designs, reconstructions)
    else:
        per_design = dict.fromkeys(designs, tuple(reconstructions))
    out = []
    for name, design in methods:
        if design is None:
            out.append(_Method(name, name, None, None))
            continue
        chosen = per_design.get(name)
        if chosen is None:
            out.append(_Method(name, name, design, None))
            continue
        chosen = (chosen,) if isinstance(chosen, AbstractReconstruction) else tuple(chosen)
        if not chosen:
            raise ValueError(f"`reconstructions` gives design {name!r} no reconstruction")
        for r in chosen:
            if not isinstance(r, AbstractReconstruction):
                raise ValueError(
                    "`reconstructions` must hold probeopt.model reconstructions such as "
                    f"PiecewiseConstant(), SunAware() or PriorLinear(), got {r!r}"
                )
            plain = r.name == "piecewise"
            out.append(_Method(_reconstructed_name(name, r), name, design, None if plain else r))
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        raise ValueError(f"the methods' names must be distinct, got {names}")
    return out


def _response(response) -> Response | None:
    if isinstance(response, ProbeExport):
        return response.response
    if response is not None and not isinstance(response, Response):
        return load_response(response)
    return response


def render_comparison(
    designs: Sequence[ProbeDesign] | Mapping[str, ProbeDesign] | ProbeDesign,
    scene: "Scene | str | os.PathLike",
    environment,
    *,
    spp: int = 256,
    size: int | tuple[int, int] = (256, 256),
    key: PRNGKeyArray,
    include_sh: bool = True,
    progress=None,
    bounces: int = 0,
    n_directions: int = 256,
    responses: Mapping[str, "Response | ProbeExport | str | os.PathLike"] | None = None,
    grid=None,
    camera: Camera | None = None,
    sun_disk: bool = True,
    reconstructions: "Sequence[AbstractReconstruction] | AbstractReconstruction | "
    "Mapping[str, AbstractReconstruction | Sequence[AbstractReconstruction]] | None" = None,
    prior: AbstractPrior | None = None,
    estimators: Mapping[str, LinearEstimator] | None = None,
) -> ComparisonResult:
    """Render `scene` under `environment` with Monte Carlo (the ground truth) and with PRT
    from each method's coefficients, and measure the errors.

    Each probe design's coefficients are the cell radiances L_i it measures from the same
    lighting (ideal, or through a simulated printed response with its calibration when
    `responses[name]` is given: a `probeopt.fabricate.Response`, a `ProbeExport` or an export
    folder or its ``response.npz``); SH-25's are
    the l ≤ 4 projection (the sun as a delta). The PRT transport is computed once at the
    pixels' hit points for all methods (`n_directions` visibility rays per pixel) and each
    render is ρ t(x)·c. With `bounces` = 0 (the default, like for like) both the ground truth
    and PRT are direct lighting with shadows; with `bounces` > 0 the ground truth follows the
    paths and PRT adds per-vertex interreflection transport.

    With `reconstructions`, a design is rendered with what a `probeopt.model` reconstruction
    makes of its coefficients (`probeopt.model.reconstruct_lighting`, the sun at the
    lighting's sun direction as the reconstruction assumes it): ρ t(x)·ĉ for the sky plus,
    when the reconstruction detects a sun, ρ/π Ê (n·ŝ)⁺ V(x, ŝ) with one shadow ray per pixel
    (`probeopt.render._reconstructed`; direct light only, also with `bounces` > 0). The
    method is named after the design ("14d (sun)"; a `PiecewiseConstant` keeps the design's
    own name and today's render).

    **Arguments:**

    - `designs`: probe designs (a sequence named by `design.name`, or name → design).
    - `scene`: a `Scene`, "poles", "blob" or a mesh path (`scene_from_mesh`).
    - `environment`: an `EnvMap`, an `EnvironmentBatch` (member 0; pass its `grid`), an
      `OutdoorEnvironment`, a `Room` or a `Lighting` (see `as_lighting`).
    - `spp`: ground-truth samples per pixel; `size`: (width, height) pixels.
    - `key`: a JAX PRNG key (Monte Carlo and transport rays); results are deterministic in it.
    - `include_sh`: add SH-25; `progress`: None/False, True (rich progress bars) or a
      `rich.progress.Progress` (a task for the ground truth's passes and for the transport).
    - `camera`: overrides the scene's default camera; `sun_disk`: paint the sun in the
      background.
    - `reconstructions`: None (every design piecewise constant, the paper's render), a
      reconstruction or a sequence of them applied to every design (one method each), or
      design name → reconstruction(s).
    - `prior`: the `probeopt.lighting` prior on which the estimate of a reconstruction with a
      prior (`PriorLinear`, `SunAware(PriorLinear())`) is trained (`train_estimator`,
      `probeopt.optimize.ESTIMATOR_TRAIN` samples); `estimators`: method name → a fitted
      `LinearEstimator` instead.

    **Returns:** a `ComparisonResult`; `.write(out_dir)` writes the images, figure and metrics.
    """
    methods = _expand(_methods(designs, include_sh), reconstructions)
    responses = dict(responses or {})
    unknown = set(responses) - {m.design_name for m in methods if m.design is not None}
    if unknown:
        raise ValueError(f"`responses` names designs that are not given: {sorted(unknown)}")
    estimators = dict(estimators or {})
    unknown = set(estimators) - {m.name for m in methods if m.reconstruction is not None}
    if unknown:
        raise ValueError(
            f"`estimators` names methods that are not rendered with a reconstruction: "
            f"{sorted(unknown)}"
        )
    for m in methods:
        needs = m.reconstruction is not None and m.reconstruction.prior is not None
        if needs and m.name not in estimators and prior is None:
            raise ValueError(
                f"method {m.name!r} needs a `prior` to train its estimate on, or its "
                "fitted `estimators` entry"
            )
    lighting = as_lighting(environment, grid=grid)
    k_mc, k_prt = jax.random.split(key)
    info: dict = {"spp": spp, "bounces": bounces, "n_directions": n_directions}
    start = time.perf_counter()
    view: View = make_view(scene, size=size, camera=camera)
    info.update(scene=view.scene.name, width=view.camera.width, height=view.camera.height)
    info["camera"] = view.camera.describe()  # ENU, scene units, degrees (`Camera.describe`)
    info["primary_seconds"] = time.perf_counter() - start

    start = time.perf_counter()
    with progress_bar(progress, spp, "ground truth") as advance:
        truth = render_ground_truth(
            view,
            lighting,
            spp=spp,
            key=k_mc,
            bounces=bounces,
            sun_disk=sun_disk,
            progress=lambda done, total: advance(1),
        )
    info["ground_truth_seconds"] = time.perf_counter() - start

    coefficients, bases, previews = [], [], {}
    basis_index: list[int] = []
    design_basis: dict[str, int] = {}
    reconstructed: dict[str, ReconstructedLighting] = {}
    loaded = {name: _response(r) for name, r in responses.items()}
    d = np.asarray(equirect_directions(64))
    truth_env = lighting.background(d.reshape(-1, 3), sun_disk=True).reshape(d.shape)
    previews[GROUND_TRUTH] = truth_env
    for i, m in enumerate(methods):
        if m.design is None:
            c = measured_sh_coefficients(lighting, lmax=4)
            bases.append(SHBasis(4))
            basis_index.append(len(bases) - 1)
            previews[m.name] = sh_reconstruction(c, d)
            coefficients.append(c)
            continue
        if m.design_name not in design_basis:  # one transport per design
            design_basis[m.design_name] = len(bases)
            bases.append(CellBasis(m.design))
        basis_index.append(design_basis[m.design_name])
        response = loaded.get(m.design_name)
        if m.reconstruction is None:
            c = measured_probe_coefficients(m.design, lighting, response=response)
            previews[m.name] = probe_reconstruction(m.design, c, d)
        else:
            estimator = estimators.get(m.name)
            if estimator is None and m.reconstruction.prior is not None:
                start = time.perf_counter()
                estimator = fitted_estimator(
                    m.design, prior, m.reconstruction, key=estimator_key(key, i)
                )
                info.setdefault("estimator_seconds", {})[m.name] = time.perf_counter() - start
            rec = reconstructed_probe_lighting(
                m.design, lighting, m.reconstruction, response=response, estimator=estimator
            )
            reconstructed[m.name] = rec
            c = np.nan_to_num(rec.coefficients, nan=0.0)  # an unknown cell gives no light
            previews[m.name] = reconstruction_preview(m.design, rec, d)
        coefficients.append(c)

    start = time.perf_counter()
    transport = pixel_transport(
        view.scene,
        view.tracer,
        view.gbuffer,
        tuple(bases),
        n_directions=n_directions,
        bounces=bounces,
        key=k_prt,
        progress=progress,
    )
    info["transport_seconds"] = time.perf_counter() - start

    surface = view.surface
    cos, visible = sun_facing_and_visible(view.gbuffer, lighting, view.tracer)
    shadow = shadow_mask(view.gbuffer, lighting, truth, cos, visible) & surface
    band = shadow_boundary(shadow, surface)
    background = background_image(view.gbuffer, lighting, sun_disk=sun_disk)
    # The reconstructions' suns: one shadow ray per pixel towards each assumed direction.
    start = time.perf_counter()
    true_sun = np.asarray(lighting.sun.direction, dtype=np.float64)
    sun_rays: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
    for rec in reconstructed.values():
        if rec.sun_detected:
            s = rec.sun_direction
            if tuple(s) not in sun_rays:
                same = lighting.has_sun and np.array_equal(s, true_sun)
                sun_rays[tuple(s)] = (
                    (cos, visible)
                    if same
                    else sun_facing_and_visible(view.gbuffer, lighting, view.tracer, direction=s)
                )
    if reconstructed:
        info["sun_ray_seconds"] = time.perf_counter() - start
        info["reconstructions"] = {
            m.name: {
                "design": m.design_name,
                "reconstruction": rec.reconstruction,
                "sun_detected": rec.sun_detected,
                "sun_irradiance": rec.sun_irradiance.tolist(),
                "estimated_cells": int(np.sum(rec.estimated)),
                "unknown_cells": int(np.sum(~np.isfinite(rec.coefficients).all(axis=1))),
            }
            for m in methods
            if (rec := reconstructed.get(m.name)) is not None
        }
    images = {GROUND_TRUTH: truth}
    metrics: dict[str, dict[str, float]] = {}
    for i, m in enumerate(methods):
        start = time.perf_counter()
        values = transport.radiance(basis_index[i], coefficients[i])
        rec = reconstructed.get(m.name)
        if rec is not None and rec.sun_detected:
            sun_cos, sun_visible = sun_rays[tuple(rec.sun_direction)]
            values = values + sun_term(transport.albedo, sun_cos, sun_visible, rec.sun_irradiance)
        seconds = time.perf_counter() - start
        image = view.gbuffer.image(values, 0.0) + background
        images[m.name] = image
        metrics[m.name] = {
            "relative_rmse": relative_rmse(image, truth, surface),
            "shadow_rmse": relative_rmse(image, truth, shadow),
            "edge_sharpness": edge_sharpness(image, truth, band),
            "render_seconds": seconds,
        }
    names = (GROUND_TRUTH, *(m.name for m in methods))
    return ComparisonResult(
        methods=names,
        images=images,
        reconstructions=previews,
        metrics=metrics,
        surface=surface,
        shadow=shadow,
        crop=shadow_crop(band, surface),
        info=info,
    )
