"""Consistency checks of the estimator against truth, with bands derived from the sample size.

Two checks, each a list of failures (empty = consistent), each shown to fail on a
mis-stated covariance or measurement σ (tests/test_consistency_power.py):

* :func:`innovation_failures` — one run: the mean normalized innovation squared of the
  accepted radar rows. Innovations of a consistent filter are white, so Σ NIS ~ χ²(R)
  and the mean lies in the two-sided band χ²(R)/R (Bar-Shalom, Li & Kirubarajan 2001,
  §5.4.2). A radar σ told the filter wrongly moves it by (σ_true/σ_told)².
* :func:`arc_failures` — a Monte Carlo of N runs (``bet montecarlo`` statistics, per
  arc): the NEES mean over the arc's (run, epoch) pairs and the σ-ratio per group. The
  bands assume nothing about the errors' correlation in time: an arc's errors fully
  correlated within a run give the widest spread, the mean NEES of N runs then
  χ²(9N)/N and the σ-ratio² of a 3-vector group χ²(3N)/(3N); any decorrelation only
  narrows them, so the bands are conservative. A reported covariance × k moves the NEES
  by 1/k and the σ-ratio by 1/√k.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

LEVEL = 0.99
"""Two-sided probability inside each band."""


def chi2_mean_band(dof: float, level: float = LEVEL) -> tuple[float, float]:
    """Band of χ²(dof)/dof holding ``level`` of its probability, two-sided."""
    lo, hi = chi2.ppf([(1.0 - level) / 2.0, (1.0 + level) / 2.0], dof)
    return float(lo / dof), float(hi / dof)


def innovation_failures(residuals, level: float = LEVEL) -> list[str]:
    """The mean NIS of the accepted rows against χ²(R)/R (module docstring)."""
    nis = np.asarray(residuals.nis, float)[np.asarray(residuals.accepted, bool)]
    if len(nis) == 0:
        return ["no accepted radar rows"]
    lo, hi = chi2_mean_band(len(nis), level)
    mean = float(nis.mean())
    return [] if lo <= mean <= hi else [f"mean NIS {mean:.3f} outside [{lo:.3f}, {hi:.3f}] ({len(nis)} rows)"]


def arc_failures(stats: dict, key: str = "arcs", level: float = LEVEL,
                 arcs: tuple[str, ...] = ("tracked", "untracked")) -> list[str]:
    """Per arc of ``stats[key]`` (``arcs`` for the BET, ``filter_arcs`` for the forward
    filter), NEES mean in 9·χ²(9N)/(9N) and each group's σ-ratio in √(χ²(3N)/(3N)),
    N = ``stats["runs"]`` (module docstring)."""
    n = int(stats["runs"])
    nees_lo, nees_hi = chi2_mean_band(9 * n, level)
    ratio_lo, ratio_hi = (float(np.sqrt(b)) for b in chi2_mean_band(3 * n, level))
    failures = []
    for arc in arcs:
        block = stats[key][arc]
        nees = block["nees_mean"]
        if nees is None or not 9 * nees_lo <= nees <= 9 * nees_hi:
            failures.append(f"{key}.{arc}: NEES mean {nees} outside [{9 * nees_lo:.2f}, {9 * nees_hi:.2f}] (N = {n})")
        for group, ratio in block["sigma_ratio"].items():
            if ratio is None or not ratio_lo <= ratio <= ratio_hi:
                failures.append(f"{key}.{arc}: σ-ratio {group} {ratio} outside [{ratio_lo:.3f}, {ratio_hi:.3f}] (N = {n})")
    return failures
