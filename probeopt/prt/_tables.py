"""`basis_tables`: everything an app needs to turn a photographed probe into lighting."""

import dataclasses
import os

import numpy as np

from ..design import ProbeDesign
from ..fabricate import KERNEL_ALBEDO, Response
from ..model import LinearEstimator, estimator_json
from ._camera import check_transfer
from ._engines import ENGINES, engine_heading, engine_matrix
from ._lookup import cell_index, cubemap_directions
from ._projection import cell_polygons, sh_projection_matrix
from ._reconstructions import reconstruction_arrays


@dataclasses.dataclass(frozen=True)
class Tables:
    """The PRT-ready tables of a design (float64 numpy, ENU frame; see docs/formats.md).

    - `name`, `k`; per cell: `directions`, `normals` (k, 3), `polygons` (k arrays (m_i, 3),
      the Voronoi vertices counter-clockwise seen from outside), `solid_angles` |P_i| and
      `cosine_integrals` C_i (k,) in sr.
    - conversion: `albedo` ρ, `camera_transfer` ("srgb" or a gamma), `calibration` Q (k, k)
      or None, `coefficient_scale` π/(ρ C_i) (k,) sr⁻¹: L_i = scale_i (Q S)_i.
    - `equirect` (H, 2H) and `cubemap` (6, R, R) cell indices (R = H = `lookup_resolution`).
    - `projection` P (25, k), P_{lm,i} = ∫_{P_i} Y_lm dω (SH-9 is its first 9 rows), and
      `projection_pinv` P⁺ (k, 25).
    - `engines`: {name: (9, k)} matrices A P₉ taking probe coefficients L (per channel) to each
      engine's nine SH values (see `probeopt.prt.sh_to_engine` for the layouts).
    - `heading_deg`: the azimuth of the engines' −Z axis (0: North); ARKit's matrix is
      North-fixed whatever it is (`probeopt.prt.engine_matrix`).
    - `reconstructions`: the arrays that apply each reconstruction (`_reconstructions.py`);
      `estimator`: the prior estimate's `probeopt.estimator/2` text, or None.
    """

    name: str
    k: int
    directions: np.ndarray
    normals: np.ndarray
    polygons: tuple
    solid_angles: np.ndarray
    cosine_integrals: np.ndarray
    albedo: float
    camera_transfer: "str | float"
    calibration: np.ndarray | None
    coefficient_scale: np.ndarray
    lookup_resolution: int
    equirect: np.ndarray
    cubemap: np.ndarray
    projection: np.ndarray
    projection_pinv: np.ndarray
    engines: dict
    heading_deg: float
    reconstructions: dict
    estimator: str | None


def calibration_from_response(path: "str | os.PathLike[str]") -> np.ndarray:
    """The calibration Q (k, k) stored by `probeopt.fabricate.export_probe` in response.npz
    (``path`` is that file or its folder; read by `probeopt.fabricate.load_calibration`)."""
    from ..fabricate import load_calibration

    return load_calibration(path)


def basis_tables(
    design: ProbeDesign,
    *,
    albedo: float = KERNEL_ALBEDO,
    camera_transfer: "str | float" = "srgb",
    calibration=None,
    lookup_resolution: int = 256,
    heading_deg: float = 0.0,
    estimator: LinearEstimator | None = None,
    estimator_info: dict | None = None,
    response: Response | None = None,
) -> Tables:
    """Tables for ``design``: cell geometry, the patch-value → coefficient conversion

        v → u = EOTF(v / v_max) → S = k u → L_i = π (Q S)_i / (ρ C_i)

    (`probeopt.prt.patch_coefficients`; k the user's exposure), cell-index lookup maps, the
    exact SH projection and the engine converters.

    **Arguments:**

    - `design`: a `ProbeDesign`.
    - `albedo`: the patches' diffuse albedo ρ in (0, 1] (default
      `probeopt.fabricate.KERNEL_ALBEDO`, 0.8: matte white PLA).
    - `camera_transfer`: "srgb" (IEC 61966-2-1 EOTF) or a gamma γ (u = v^γ).
    - `calibration`: None, a (k, k) Q, or a response.npz path (or its folder) from
      `export_probe`.
    - `lookup_resolution`: the equirect height H (width 2H) and the cubemap face size R.
    - `heading_deg`: azimuth (clockwise from North) of the engines' −Z axis (and of the cubemap's);
      ARKit's frame is North-fixed, so its matrix ignores it.
    - `estimator`: the fitted prior estimate (`probeopt.model.train_estimator`), which adds the
      prior's reconstructions; `estimator_info`: its reconstruction and prior (`describe()`).
    - `response`: a printed probe's `probeopt.fabricate.Response`, which adds its sun
      signature table.
    """
    if not isinstance(design, ProbeDesign):
        raise ValueError(f"`design` must be a ProbeDesign, got {type(design).__name__}")
    if isinstance(albedo, bool) or not isinstance(albedo, int | float) or not 0 < albedo <= 1:
        raise ValueError(f"`albedo` must be in (0, 1], got {albedo!r}")
    transfer = check_transfer(camera_transfer)
    if not isinstance(lookup_resolution, int) or lookup_resolution < 1:
        raise ValueError(f"`lookup_resolution` must be an integer >= 1, got {lookup_resolution!r}")
    from ..partition import cell_cosine_integrals, voronoi_topology
    from ..sphere import equirect_directions

    d = np.asarray(design.directions, dtype=np.float64)
    n = np.asarray(design.normals, dtype=np.float64)
    k = d.shape[0]
    polygons, geometry = cell_polygons(d)
    cosine = np.asarray(cell_cosine_integrals(d, n, voronoi_topology(d)), dtype=np.float64)
    q = None
    if calibration is not None:
        if isinstance(calibration, str | os.PathLike):
            q = calibration_from_response(calibration)
        else:
            q = np.asarray(calibration, dtype=np.float64)
        if q.shape != (k, k):
            raise ValueError(f"`calibration` must be ({k}, {k}) for this design, got {q.shape}")
    scale = np.where(cosine > 0, np.pi / (albedo * np.where(cosine > 0, cosine, 1.0)), 0.0)
    r = lookup_resolution
    equirect = cell_index(d, np.asarray(equirect_directions(r)))
    cube = cell_index(d, cubemap_directions(r, heading_deg=heading_deg))
    projection = sh_projection_matrix(d, 4)
    engines = {
        e: engine_matrix(e, heading_deg=engine_heading(e, heading_deg)) @ projection[:9]
        for e in ENGINES
    }
    conversion = scale[:, None] * (np.eye(k) if q is None else q)
    arrays = reconstruction_arrays(design, conversion, estimator=estimator, response=response)
    text = None
    if estimator is not None:
        info = estimator_info or {}
        text = estimator_json(
            estimator,
            design,
            reconstruction=info.get("reconstruction", {}),
            prior=info.get("prior", {}),
        )
    return Tables(
        name=design.name,
        k=k,
        directions=d,
        normals=n / np.linalg.norm(n, axis=1, keepdims=True),
        polygons=tuple(polygons),
        solid_angles=np.asarray(geometry.solid_angles, dtype=np.float64),
        cosine_integrals=cosine,
        albedo=float(albedo),
        camera_transfer=transfer,
        calibration=q,
        coefficient_scale=scale,
        lookup_resolution=r,
        equirect=equirect,
        cubemap=cube,
        projection=projection,
        projection_pinv=np.linalg.pinv(projection),
        engines=engines,
        heading_deg=float(heading_deg),
        reconstructions=arrays,
        estimator=text,
    )
