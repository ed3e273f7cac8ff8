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


SUMMARY_KEYS = ("cl_rel_rms", "cd_rel_rms", "ld_rel_rms", "alpha_rms_deg", "beta_rms_deg", "mach_rel_rms",
                "qbar_rel_rms", "rho_rel_rms", "within_3sigma_fraction")


def montecarlo_statistics(summaries: list[dict]) -> dict | None:
    """The Monte Carlo's ``aero`` block: mean/p50/p95 of each run's statistics and the
    σ-ratio of C_D and ρ, √(mean over runs of rms relative error²) / √(mean of rms relative σ²)
    (every run has the same epochs, so this is the ratio pooled over all samples). None
    when a run has no aero block."""
    from sim.montecarlo import _percentiles
    blocks = [s.get("aero") for s in summaries]
    if not blocks or not all(b and b.get("samples") for b in blocks):
        return None
    out = {"atmosphere": blocks[0]["atmosphere"], "qbar_min_pa": blocks[0]["qbar_min_pa"]}
    out |= {k: _percentiles([b[k] for b in blocks]) for k in SUMMARY_KEYS}
    out["sigma_ratio"] = {n: float(np.sqrt(np.mean([b[f"{n}_rel_rms"] ** 2 for b in blocks])
                                           / np.mean([b[f"{n}_sigma_rel_rms"] ** 2 for b in blocks])))
                          for n in ("cd", "rho")}
    return out
