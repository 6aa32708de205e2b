"""probeopt.model: what a shading probe measures, what it reconstructs, and how far that is from
the truth (radiance and shading losses), with the SH baseline for comparison.

A design's patch i measures S_i = ρ/π ∫_{P_i} L(ω)(n_i·ω)⁺ dω (the analytic sun added exactly)
and infers the cell's mean radiance c_i = S_i / (ρ/π C_i). Integrals over the sky use a
quadrature grid; the cells are the exact Voronoi cells of its nodes, with a straight-through
gradient (see docs/model.md).

The reconstructions (`AbstractReconstruction`) turn those readings into lighting:
`PiecewiseConstant` (the paper's L̂(ω) = c_{i(ω)}), `SunAware` (the sun as a directional light
at its known direction, the cells for the sky) and `PriorLinear` (a Wiener estimate trained on a
prior, `LinearEstimator`, which also fills unseen patches); `reconstruct_lighting` applies one to
real readings. The losses take the reconstruction they score.

The lighting bases B_m(ω) (`AbstractBasis`: `CellBasis`, `SHBasis`) live here, for the whole
library (`probeopt.prt` precomputes their transport); `AbstractDiscrete` is a basis on a
quadrature grid with the coefficients its device infers, what the losses score.
"""

from ._apply import ReconstructedLighting as ReconstructedLighting
from ._apply import ideal_sun_signature as ideal_sun_signature
from ._apply import reconstruct_lighting as reconstruct_lighting
from ._apply import train_estimator as train_estimator
from ._assign import TEMPERATURE_SPACINGS as TEMPERATURE_SPACINGS
from ._assign import default_temperature as default_temperature
from ._basis import AbstractBasis as AbstractBasis
from ._basis import CellBasis as CellBasis
from ._basis import SHBasis as SHBasis
from ._basis import cosine_lobe_sh as cosine_lobe_sh
from ._discrete import AbstractDiscrete as AbstractDiscrete
from ._discrete import DiscreteCells as DiscreteCells
from ._discrete import DiscreteSH as DiscreteSH
from ._discrete import cell_basis as cell_basis
from ._estimator import READING_NOISE as READING_NOISE
from ._estimator import LinearEstimator as LinearEstimator
from ._estimator import SunMoments as SunMoments
from ._estimator import fit_estimator as fit_estimator
from ._estimator_file import ESTIMATOR_SCHEMA as ESTIMATOR_SCHEMA
from ._estimator_file import estimator_json as estimator_json
from ._estimator_file import load_estimator as load_estimator
from ._estimator_file import save_estimator as save_estimator
from ._evaluate import EVAL_TRANSPORT as EVAL_TRANSPORT
from ._evaluate import design_metrics as design_metrics
from ._evaluate import evaluation_loss as evaluation_loss
from ._evaluate import prepare_loss as prepare_loss
from ._evaluate import score_design as score_design
from ._evaluate import sh_metrics as sh_metrics
from ._evaluate import sh_shading_per_environment as sh_shading_per_environment
from ._evaluate import shading_per_environment as shading_per_environment
from ._jitter import RotationJitter as RotationJitter
from ._loss import SUN_SOLID_ANGLE_SR as SUN_SOLID_ANGLE_SR
from ._loss import TRAIN_TRANSPORT as TRAIN_TRANSPORT
from ._loss import AbstractLoss as AbstractLoss
from ._loss import AbstractPrepared as AbstractPrepared
from ._loss import RadianceLoss as RadianceLoss
from ._loss import ShadingLoss as ShadingLoss
from ._measure import basis_coefficients as basis_coefficients
from ._measure import measure as measure
from ._measure import probe_coefficients as probe_coefficients
from ._measure import reconstruct as reconstruct
from ._reconstruction import RECONSTRUCTIONS as RECONSTRUCTIONS
from ._reconstruction import AbstractReconstruction as AbstractReconstruction
from ._reconstruction import Estimate as Estimate
from ._reconstruction import PiecewiseConstant as PiecewiseConstant
from ._reconstruction import PriorLinear as PriorLinear
from ._reconstruction import SunAware as SunAware
from ._reconstruction import SunSight as SunSight
from ._reconstruction import reconstruction_from_name as reconstruction_from_name
from ._reconstruction import sun_neighbour_weights as sun_neighbour_weights
from ._sh import sh_coefficients as sh_coefficients
from ._sh import sh_window as sh_window
from ._transport import AbstractTransport as AbstractTransport
from ._transport import AbstractTransportBatch as AbstractTransportBatch
from ._transport import OccludedCosines as OccludedCosines
from ._transport import RandomOccluders as RandomOccluders
