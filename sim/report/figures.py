"""``make_figures``: the PNG figures of a results file (``bet figures``), by its kind."""

from __future__ import annotations

from pathlib import Path

from sim.report.aero import aero_figures
from sim.report.estimate import estimate_figures
from sim.report.montecarlo import is_montecarlo, montecarlo_figures
from sim.report.paper import paper_figures


def make_figures(results: str | Path, outdir: str | Path, gap_s: tuple[float, float] | None = None,
                 window_s: tuple[float, float] | None = None) -> list[Path]:
    """Write fig3.png … fig8.png for a results file from ``bet run``, then for every
    formulation under ``/estimate/`` bet_errors_<formulation>.png and
    residuals_<formulation>.png (:func:`estimate_figures`), and for every ``/aero/<formulation>``
    the aerodynamicist's figures (:func:`sim.report.aero.aero_figures`); return their paths.

    ``window_s``, ``gap_s``: as :func:`paper_figures` (default: from the file).
    Figs. 3–8 need the platform data ``/imu/N`` (the truth is overlaid when the file has
    ``/truth``): a file with ``/estimate`` but neither gets the estimate figures only. A file without ``/estimate`` gets Figs. 3–8 only.
    A Monte Carlo results file gets mc_envelopes.png and mc_nees.png only
    (:func:`montecarlo_figures`).
    """
    from estimator.estimate import Estimate
    from estimator.h5store import open_h5
    results, outdir = Path(results), Path(outdir)
    with open_h5(results) as f:
        if is_montecarlo(f):
            return montecarlo_figures(results, outdir)
        formulations = Estimate.formulations_in(f)
        has_truth = "truth" in f
        has_imu = "imu" in f
    out = []
    if has_truth or not formulations or has_imu:
        out += paper_figures(results, outdir, gap_s, window_s)
    if formulations:
        out += estimate_figures(results, outdir)
        out += aero_figures(results, outdir)
    return out
