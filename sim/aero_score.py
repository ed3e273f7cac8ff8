"""Scoring of the aerodynamicist's stage (estimator.aero) against the truth: the ``aero``
block of the run summary (issue 19).

Each quantity is compared with the truth at the BET epochs (the truth interpolated
linearly in time from its 120 Hz samples) over the samples where the true q̄ ≥
``qbar_min_pa``: C_L, C_D against the coefficients JSBSim applied, L/D = C_L/C_D, α, β,
Mach, q̄ against JSBSim's, ρ (reconstructed from the drag) against the density JSBSim
flew. ``within_3sigma_fraction``: the share of (sample, quantity) pairs over these nine
with |error| ≤ 3σ. ``*_sigma_rel_rms``: rms of the formal relative σ, for the Monte Carlo
σ-ratio.
"""

from __future__ import annotations

import numpy as np

DEG = np.pi / 180.0
RELATIVE = ("cl", "cd", "ld", "mach", "qbar", "rho")
ANGLES = ("alpha", "beta")


def truth_on(result, truth) -> dict:
    """The truth's counterparts of the stage's outputs at its epochs."""
    t = result.t
    get = {name: np.interp(t, truth.t, getattr(truth, name))
           for name in ("alpha", "beta", "mach", "qbar", "cl", "cd", "cy", "rho", "alt")}
    get["ld"] = get["cl"] / get["cd"]
    return get


def aero_errors(result, truth) -> tuple[dict, np.ndarray]:
    """({name: estimate − truth}, the truth at the epochs) for every output."""
    true = truth_on(result, truth)
    return {name: result.values[name] - true[name] for name in (*RELATIVE, *ANGLES, "cy")}, true


def aero_summary(result, truth, qbar_min_pa: float) -> dict:
    """The ``aero`` block (module docstring)."""
    err, true = aero_errors(result, truth)
    sel = true["qbar"] >= qbar_min_pa
    out = {"atmosphere": result.atmosphere, "qbar_min_pa": qbar_min_pa, "samples": int(sel.sum())}
    if not sel.any():
        return out | {f"{n}_rel_rms": None for n in RELATIVE} | {"alpha_rms_deg": None, "beta_rms_deg": None,
                                                                 "within_3sigma_fraction": None}
    rms = lambda x: float(np.sqrt(np.mean(x[sel] ** 2)))
    for name in RELATIVE:
        out[f"{name}_rel_rms"] = rms(err[name] / true[name])
    for name in ANGLES:
        out[f"{name}_rms_deg"] = rms(err[name]) / DEG
    inside = [np.abs(err[n][sel]) <= 3 * result.sigma[n][sel] for n in (*RELATIVE, *ANGLES)]
    out["within_3sigma_fraction"] = float(np.mean(np.concatenate(inside)))
    for name in ("cd", "rho"):
        out[f"{name}_sigma_rel_rms"] = rms(result.sigma[name] / true[name])
        out[f"{name}_within_3sigma_fraction"] = float(np.mean(np.abs(err[name][sel]) <= 3 * result.sigma[name][sel]))
    out["t_span_s"] = [float(result.t[sel][0]), float(result.t[sel][-1])]
    return out
