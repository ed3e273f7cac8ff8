"""The aerodynamicist's figures of a results file with ``/aero/<formulation>`` (issue 19):
C_L, C_D and L/D against Mach with the vehicle database and ±3σ; their errors against the
truth over time with ±3σ; the density reconstructed from the drag over the true density
against altitude. Samples with the estimated q̄ below the stage's ``qbar_min_pa`` are
left out (below it the coefficients are accelerometer noise)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def _selection(res) -> np.ndarray:
    qmin = json.loads(str(res.attrs.get("options_json", "{}"))).get("qbar_min_pa", 1000.0)
    return res.values["qbar"] >= qmin


def _true_coefficients(t, truth) -> dict:
    """The coefficients JSBSim applied, at the times ``t`` (linear in time)."""
    true = {"cl": np.interp(t, truth.t, truth.cl), "cd": np.interp(t, truth.t, truth.cd)}
    true["ld"] = true["cl"] / true["cd"]
    return true


def _finish(fig, axes, xlabel: str, title: str, legend_loc: str):
    axes[0].legend(fontsize=8, loc=legend_loc)
    axes[-1].set_xlabel(xlabel)
    axes[0].set_title(title)
    fig.tight_layout()
    return fig


def coefficients_figure(res, truth=None):
    import matplotlib.pyplot as plt
    sel = _selection(res)
    mach = res.values["mach"][sel]
    fig, axes = plt.subplots(3, 1, figsize=(9, 10), sharex=True)
    db = {"cl": res.database["CL"][sel], "cd": res.database["CD"][sel]}
    db["ld"] = db["cl"] / db["cd"]
    true = _true_coefficients(res.t[sel], truth) if truth is not None else None
    for ax, name, label in zip(axes, ("cl", "cd", "ld"), ("C_L", "C_D", "L/D")):
        v, s = res.values[name][sel], res.sigma[name][sel]
        ax.fill_between(mach, v - 3 * s, v + 3 * s, color="tab:blue", alpha=0.25, lw=0, label="±3σ")
        ax.plot(mach, v, color="tab:blue", lw=0.8, label=f"from the BET ({res.atmosphere} atmosphere)")
        ax.plot(mach, db[name], color="k", lw=0.8, ls="--", label="database at the estimated α, Mach")
        if truth is not None:
            ax.plot(mach, true[name], color="tab:red", lw=0.6, label="truth (JSBSim applied)")
        ax.set_ylabel(f"${label}$" if name != "ld" else "L/D")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xscale("log")
    return _finish(fig, axes, "Mach (estimated)",
                   f"Aerodynamic coefficients against Mach, /aero/{res.formulation}, q̄ ≥ qbar_min_pa", "best")


def errors_figure(res, truth):
    import matplotlib.pyplot as plt
    sel = _selection(res)
    t = res.t[sel]
    true = _true_coefficients(t, truth)
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for ax, name, label in zip(axes, ("cl", "cd", "ld"), ("C_L", "C_D", "L/D")):
        err = 100 * (res.values[name][sel] / true[name] - 1)
        s3 = 300 * res.sigma[name][sel] / true[name]
        ax.fill_between(t, -s3, s3, color="tab:blue", alpha=0.2, lw=0, label="±3σ")
        ax.plot(t, err, color="k", lw=0.6, label="estimate − truth")
        rms = np.sqrt(np.mean(err ** 2))
        ax.set_ylabel(f"{label} error, %")
        ax.text(0.01, 0.95, f"rms {rms:.3f} %", transform=ax.transAxes, va="top", fontsize=9,
                bbox=dict(boxstyle="round", fc="white", alpha=0.85))
        ax.grid(True, alpha=0.3)
    return _finish(fig, axes, "Time, s past epoch",
                   f"Coefficient errors against the truth ({res.atmosphere} atmosphere)", "upper right")


def density_figure(res, truth):
    import matplotlib.pyplot as plt
    sel = _selection(res)
    true = np.interp(res.t[sel], truth.t, truth.rho)
    ratio = res.values["rho"][sel] / true
    s3 = 3 * res.sigma["rho"][sel] / true
    alt = res.alt[sel] / 1e3
    fig, ax = plt.subplots(figsize=(7, 8))
    ax.fill_betweenx(alt, 1 - s3, 1 + s3, color="tab:blue", alpha=0.2, lw=0, label="1 ± 3σ")
    ax.plot(ratio, alt, color="k", lw=0.6, label="reconstructed from the drag / true")
    ax.axvline(1.0, color="tab:red", lw=0.6)
    ax.set_xlabel("ρ reconstructed / ρ true")
    ax.set_ylabel("Altitude, km (BET)")
    ax.set_title("Density from the drag with the database known")
    ax.legend(fontsize=8, loc="best")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def aero_figures(results: str | Path, outdir: str | Path) -> list[Path]:
    """aero_coefficients_<F>.png, and with /truth aero_errors_<F>.png and aero_density_<F>.png."""
    from estimator.aero import AeroResult
    from estimator.h5store import open_h5
    from sim.report.plotting import save_figure
    from sim.truth import Truth
    outdir = Path(outdir)
    with open_h5(results) as f:
        results_ = [AeroResult.from_h5(f, name) for name in sorted(f["aero"].keys())] if "aero" in f else []
        truth = Truth.from_h5(f) if "truth" in f else None
    truth = truth if truth is not None and truth.cl is not None else None
    out = []
    for res in results_:
        out.append(save_figure(coefficients_figure(res, truth), outdir / f"aero_coefficients_{res.formulation}.png"))
        if truth is not None:
            out.append(save_figure(errors_figure(res, truth), outdir / f"aero_errors_{res.formulation}.png"))
            out.append(save_figure(density_figure(res, truth), outdir / f"aero_density_{res.formulation}.png"))
    return out
