"""The reconstructions in the tables: readings → the coefficients the transport uses, + the sun.

Every reconstruction of `probeopt.model` is affine in the readings once the sun is known, so an
app applies it with a few small matrix products before the PRT dot product (docs/formats.md,
``reconstructions`` in tables.json). With S the calibrated readings (k, per channel) and
c = D Q S, D = diag(coefficient_scale), the paper's piecewise-constant coefficients:

- ``piecewise``: ĉ = c (`reconstruction_piecewise` = D Q).
- ``prior``: ĉ = W c, W the fitted `LinearEstimator`'s matrix with every patch seen
  (`reconstruction_prior` = W D Q); for unseen patches solve it again from the estimator file.
- ``sun``: with the sun at s in cell i* and a = `sun_neighbours`[i*] (the sky of the sun's cell
  from its nearest cells), v = v(s) the sun's signature (ideal probe: v_i = (n_i·s)⁺ [i = i*]
  / C_i; a printed probe: `sun_signature` at the node of `sun_signature_directions` nearest s),
  Ê = (c_{i*} − a·c) / (v_{i*} − a·v) when positive (else no sun), x = c − Ê v,
  x_{i*} = a·x; shade with ĉ = x and the directional light Ê at s.
- ``sun+prior``: the same with a = `sun_prior_reading`[b, i*], b the row of `sun_prior_anchors`
  nearest s (the prior's regression on the samples whose sun was near there; one anchor for an
  estimate without `SunMoments`), then ĉ = `sun_prior_matrix` x (x with x_{i*} = a·x, as for
  ``sun``; the matrix is W of ``prior``, on coefficients).
"""

import numpy as np

from ..design import ProbeDesign
from ..fabricate import Response
from ..model import LinearEstimator, sun_neighbour_weights


def reconstruction_arrays(
    design: ProbeDesign,
    readings_to_coefficients: np.ndarray,
    *,
    estimator: LinearEstimator | None = None,
    response: Response | None = None,
) -> dict[str, np.ndarray]:
    """The arrays of the module docstring, float64, from the piecewise conversion D Q (k, k),
    the fitted `estimator` (adds the prior's) and a printed probe's `response` (adds its sun
    signature table)."""
    import jax.numpy as jnp

    k = design.k
    d = np.asarray(design.directions, np.float64)
    seen = jnp.ones(k, bool)
    out = {
        "reconstruction_piecewise": readings_to_coefficients,
        "sun_neighbours": np.asarray(
            sun_neighbour_weights(jnp.asarray(d), jnp.arange(k), seen), np.float64
        ),
    }
    if estimator is not None:
        if estimator.k != k:
            raise ValueError(f"the estimator is for k = {estimator.k}, the design has k = {k}")
        w = np.asarray(estimator.matrix(seen), np.float64)
        out["reconstruction_prior"] = w @ readings_to_coefficients
        if estimator.sun is None:
            out["sun_prior_anchors"] = np.array([[0.0, 0.0, 1.0]])
            out["sun_prior_reading"] = np.asarray(estimator.readings(seen), np.float64)[None]
        else:
            out["sun_prior_anchors"] = np.asarray(estimator.sun.anchors, np.float64)
            tables = estimator.sun_tables(seen, jnp.asarray(d))
            out["sun_prior_reading"] = np.asarray(tables, np.float64)
        out["sun_prior_matrix"] = w
    if response is not None:
        m = np.asarray(response.matrix, np.float64) / np.asarray(response.weights)[None, :]
        q = np.asarray(response.calibration, np.float64)
        c = np.asarray(response.cosine_integrals, np.float64)
        out["sun_signature"] = ((q @ m) / c[:, None]).T  # (n, k)
        out["sun_signature_directions"] = np.asarray(response.directions, np.float64)
    return out


def reconstructions_doc(arrays: dict, estimator: dict | None) -> dict:
    """tables.json's ``reconstructions`` entry."""
    names = ["piecewise", "sun"]
    if "reconstruction_prior" in arrays:
        names += ["prior", "sun+prior"]
    return {
        "available": names,
        "arrays": sorted(arrays),
        "definition": (
            "c = reconstruction_piecewise @ S (S: calibrated patch readings per channel). "
            "prior: c_hat = reconstruction_prior @ S. sun (sun at unit s in cell i*): "
            "a = sun_neighbours[i*] (sun+prior: sun_prior_reading[b, i*], b the row of "
            "sun_prior_anchors nearest s), v = signature of s "
            "(ideal: v_i = max(n_i.s, 0)/C_i at i = i*, else 0; printed: sun_signature at the "
            "nearest row of sun_signature_directions), E = (c[i*] - a.c)/(v[i*] - a.v) if > 0 "
            "else no sun; x = c - E v; x[i*] = a.x; sun: c_hat = x; sun+prior: "
            "c_hat = sun_prior_matrix @ x. Shade: PRT dot product with c_hat plus "
            "albedo/pi * E * max(n.s, 0) * V(s) (the engine's shadow map: see shaders)."
        ),
        "estimator": estimator,
    }
