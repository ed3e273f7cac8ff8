"""Monte Carlo statistics accumulated run by run: the parent holds per-epoch sums, never
the runs (issue 20: memory flat in N).

:class:`RunningStatistics` gives what :func:`sim.montecarlo.statistics` computes over all
the runs at once (σ-ratios, NEES per epoch against χ²(9N)/N, the per-arc pools of
:func:`sim.montecarlo.arc_statistics`, the mean/p50/p95 of every ``bet`` / ``filter`` key
and the ``aero`` block), from sums per absolute 1 Hz epoch:

- Σ e² and Σ σ² per state group, Σ NEES, per epoch (all runs, and per arc with its count
  of runs), so a σ-ratio is √(Σ e² / Σ σ²) and a mean NEES Σ NEES / n. These are means of
  squares, not variances, so the plain running sum is exact to rounding (Welford's
  update is for a centred second moment, which none of these is).
- Each run contributes on its own integer epochs ``[⌈t₀⌉, ⌊t₁⌋]`` exactly the values the
  direct computation picks on the common grid (``searchsorted``), and the common grid
  ``[max t₀, min t₁]`` is known only at the end, so the sums span the union of the runs'
  epochs and the result is cut to the common grid.
- Percentiles are not sums: each ``bet`` / ``filter`` / ``aero`` scalar of each run is kept
  in a float64 column (8 bytes per key per run, ~1 kB per run for ~120 keys), never the
  run's arrays or its summary dict.

Runs must be folded in a fixed order (the study folds them by run index) so that the sums,
rounded in that order, are the same however the runs finished or resumed.
"""

from __future__ import annotations

import json
import math

import numpy as np
from scipy.stats import chi2

GROUPS = {"pos": slice(0, 3), "vel": slice(3, 6), "att": slice(6, 9)}
AERO_KEYS = ("cl_rel_rms", "cd_rel_rms", "ld_rel_rms", "alpha_rms_deg", "beta_rms_deg", "mach_rel_rms",
             "qbar_rel_rms", "rho_rel_rms", "within_3sigma_fraction")
"""The per-run ``aero`` summary keys whose distribution the Monte Carlo reports."""
NAMES = ("bet", "filter")
ARCS = ("tracked", "untracked")


class _Epochs:
    """Sums over runs per absolute integer epoch, grown to the union of the runs' epochs."""

    def __init__(self):
        self.origin: int | None = None
        self.sums: dict[str, np.ndarray] = {}

    def add(self, first: int, values: dict[str, np.ndarray]) -> None:
        n = len(next(iter(values.values())))
        if self.origin is None:
            self.origin = first
            self.sums = {k: np.zeros((0, *v.shape[1:])) for k, v in values.items()}
        lo = min(self.origin, first)
        size = max(self.origin + len(next(iter(self.sums.values()))), first + n) - lo
        for k, s in self.sums.items():
            if lo != self.origin or size != len(s):
                grown = np.zeros((size, *s.shape[1:]))
                grown[self.origin - lo:self.origin - lo + len(s)] = s
                self.sums[k] = grown
        self.origin = lo
        i = first - lo
        for k, v in values.items():
            self.sums[k][i:i + n] += v

    def on(self, grid: np.ndarray, key: str) -> np.ndarray:
        return self.sums[key][grid.astype(np.int64) - self.origin]


class _Column:
    """A growing float64 column (amortized doubling): one scalar per run."""

    def __init__(self):
        self.data = np.empty(16)
        self.n = 0

    def append(self, value) -> None:
        if self.n == len(self.data):
            self.data = np.concatenate([self.data, np.empty(len(self.data))])
        self.data[self.n] = np.nan if value is None else float(value)
        self.n += 1

    def values(self) -> np.ndarray:
        return self.data[:self.n]


def _percentiles(a: np.ndarray) -> dict:
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return {"mean": None, "p50": None, "p95": None}
    return {"mean": float(a.mean()), "p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95))}


class RunningStatistics:
    """The Monte Carlo statistics of the runs folded so far (module docstring)."""

    def __init__(self, aero_keys: tuple[str, ...]):
        self.aero_keys = aero_keys
        self.n = 0
        self.t0 = -math.inf
        self.t1 = math.inf
        self.epochs = _Epochs()
        self.keys: dict[str, list[str]] = {}
        self.columns: dict[str, _Column] = {}
        self.aero_ok = True
        self.aero_first: dict | None = None
        self.timing: dict[str, float] = {}
        self.timing_keys: list[str] | None = None
        self.arc_runs: dict[str, tuple[_Column, _Column]] = {}
        self.converged = 0

    def fold(self, record: dict) -> None:
        """Add one run (a record of :func:`sim.montecarlo.simulate_run`)."""
        t = np.asarray(record["t"])
        self.n += 1
        self.t0, self.t1 = max(self.t0, float(t[0])), min(self.t1, float(t[-1]))
        own, idx, tracked = own_epochs(record)
        values: dict[str, np.ndarray] = {}
        for name in NAMES:
            e = np.asarray(record[f"{name}_error"], float)[idx]        # float64 sums of the stored values
            s = np.asarray(record[f"{name}_sigma"], float)[idx]
            nees = np.asarray(record[f"{name}_nees"], float)[idx]
            e2 = np.stack([np.sum(e[:, sl] ** 2, axis=-1) for sl in GROUPS.values()], axis=1)  # (E, 3)
            s2 = np.stack([np.sum(s[:, sl] ** 2, axis=-1) for sl in GROUPS.values()], axis=1)
            values[f"{name}_e2"], values[f"{name}_s2"], values[f"{name}_nees"] = e2, s2, nees
            for arc, mask in zip(ARCS, (tracked, ~tracked)):
                values[f"{name}_{arc}_e2"] = np.where(mask[:, None], e2, 0.0)
                values[f"{name}_{arc}_s2"] = np.where(mask[:, None], s2, 0.0)
                values[f"{name}_{arc}_nees"] = np.where(mask, nees, 0.0)
                values[f"{name}_{arc}_count"] = mask.astype(float)
                sums, counts = self.arc_runs.setdefault(f"{name}_{arc}", (_Column(), _Column()))
                sums.append(float(nees[mask].sum()))
                counts.append(float(mask.sum()))
        self.epochs.add(int(own[0]), values)
        summary = json.loads(record["summary_json"])
        self.converged += summary.get("converged") is True
        self._column("iterations").append(_number(summary.get("iterations")))
        for name in NAMES:
            if name not in self.keys:
                self.keys[name] = [k for k, v in summary[name].items() if isinstance(v, (int, float)) or v is None]
            for k in self.keys[name]:
                self._column(f"{name}/{k}").append(_number(summary[name].get(k)))
        block = summary.get("aero")
        if self.aero_ok and block and block.get("samples"):
            if self.aero_first is None:
                self.aero_first = {"atmosphere": block["atmosphere"], "qbar_min_pa": block["qbar_min_pa"]}
            for k in (*self.aero_keys, "cd_sigma_rel_rms", "rho_sigma_rel_rms"):
                self._column(f"aero/{k}").append(_number(block[k]))
        else:
            self.aero_ok = False
        timing = json.loads(record["timing_json"])
        if self.timing_keys is None:
            self.timing_keys = list(timing)
        for k in self.timing_keys:
            self.timing[k] = self.timing.get(k, 0.0) + float(timing.get(k, 0.0))

    def _column(self, name: str) -> _Column:
        if name not in self.columns:
            self.columns[name] = _Column()
        return self.columns[name]

    def per_run_timing(self) -> dict:
        """Mean stage times of the runs (s)."""
        return {k: round(self.timing[k] / self.n, 3) for k in self.timing_keys or ()}

    def result(self) -> dict:
        """``{"json": …, "arrays": …}`` as :func:`sim.montecarlo.statistics` returns them."""
        n = self.n
        grid = np.arange(math.ceil(self.t0 - 1e-6), math.floor(self.t1 + 1e-6) + 1.0)
        ep = self.epochs
        out_json: dict = {"runs": n, "converged_runs": self.converged,
                          "iterations": _percentiles(self._column("iterations").values())}
        arrays: dict = {"t": (grid, "s", "common 1 Hz grid")}
        lo, hi = chi2.ppf([0.025, 0.975], 9 * n) / n
        for name in NAMES:
            e2, s2 = ep.on(grid, f"{name}_e2"), ep.on(grid, f"{name}_s2")        # (E, 3) sums over runs
            nees = ep.on(grid, f"{name}_nees") / n
            ratio = {}
            for j, group in enumerate(GROUPS):
                ratio[group] = float(np.sqrt((e2[:, j].sum() / (n * len(grid))) / (s2[:, j].sum() / (n * len(grid)))))
                arrays[f"{name}_rms_error_{group}"] = (np.sqrt(e2[:, j] / n), "m, m/s or rad",
                                                       "Monte Carlo rms of the 3-axis error per epoch")
                arrays[f"{name}_rms_sigma_{group}"] = (np.sqrt(s2[:, j] / n), "m, m/s or rad",
                                                       "rms over runs of the RSS formal 1σ per epoch")
            arrays[f"{name}_nees_mean"] = (nees, "1", "average 9-state NEES over the runs per epoch")
            key = "" if name == "bet" else "filter_"
            out_json[f"{key}sigma_ratio"] = ratio
            out_json[f"{key}nees_in_band_fraction"] = float(np.mean((nees >= lo) & (nees <= hi)))
            out_json["arcs" if name == "bet" else "filter_arcs"] = {
                arc: self._arc(grid, f"{name}_{arc}") for arc in ARCS}
            out_json[name] = {k: _percentiles(self.columns[f"{name}/{k}"].values()) for k in self.keys[name]}
        if self.aero_ok and self.aero_first is not None:
            col = {k: self.columns[f"aero/{k}"].values()
                   for k in (*self.aero_keys, "cd_sigma_rel_rms", "rho_sigma_rel_rms")}
            aero = dict(self.aero_first)
            aero |= {k: _percentiles(col[k]) for k in self.aero_keys}
            aero["sigma_ratio"] = {m: float(np.sqrt(np.mean(col[f"{m}_rel_rms"] ** 2)
                                                    / np.mean(col[f"{m}_sigma_rel_rms"] ** 2)))
                                   for m in ("cd", "rho")}
            out_json["aero"] = aero
        out_json["nees_band"] = [float(lo), float(hi)]
        out_json["epochs"] = int(len(grid))
        return {"json": out_json, "arrays": arrays}

    def _arc(self, grid: np.ndarray, prefix: str) -> dict:
        """One arc's pool, as :func:`sim.montecarlo.arc_statistics` defines it."""
        ep = self.epochs
        count = ep.on(grid, f"{prefix}_count")
        if not count.any():
            return {"sigma_ratio": {g: None for g in GROUPS}, "nees_in_band_fraction": None,
                    "nees_mean": None, "nees_mean_se": None, "nees_mean_z": None, "epochs": 0, "run_epochs": 0}
        e2, s2 = ep.on(grid, f"{prefix}_e2"), ep.on(grid, f"{prefix}_s2")
        ratio = {g: float(np.sqrt(e2[:, j].sum() / s2[:, j].sum())) for j, g in enumerate(GROUPS)}
        nees = ep.on(grid, f"{prefix}_nees")
        used = count > 0
        c = count[used]
        mean = nees[used] / c
        lo = chi2.ppf(0.025, 9 * c) / c
        hi = chi2.ppf(0.975, 9 * c) / c
        sums, counts = self.arc_runs[prefix]
        return {"sigma_ratio": ratio, "nees_in_band_fraction": float(np.mean((mean >= lo) & (mean <= hi))),
                "nees_mean": float(nees.sum() / count.sum()),
                **nees_mean_test(sums.values(), counts.values()),
                "epochs": int(used.sum()), "run_epochs": int(count.sum())}


def own_epochs(record: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A run's own integer epochs [⌈t₀⌉, ⌊t₁⌋], their indices in ``record["t"]`` and the
    mask of its tracked arc (``tracked_s``; none when absent)."""
    t = np.asarray(record["t"])
    own = np.arange(math.ceil(t[0] - 1e-6), math.floor(t[-1] + 1e-6) + 1.0)
    a, b = np.asarray(record.get("tracked_s", (np.nan, np.nan)), float)
    return own, np.searchsorted(t, own), (own >= a) & (own <= b)


def nees_mean_test(run_sums, run_counts, dof: int = 9) -> dict:
    """The arc's mean NEES tested with the runs as the independent samples, not the epochs
    (an arc's epochs share one draw of every constant error: the 95 % band per epoch, and
    the fraction of epochs inside it, swing together; on the default world's untracked arc
    a run's arc-mean NEES varies as ~1.6 independent χ²₉ samples would). Ratio estimator
    R = ΣS_k / Σn_k over the runs k (S_k that run's NEES summed over its arc epochs, n_k
    their count), its standard error from the runs' spread (Cochran, *Sampling Techniques*,
    1977, §6.4): se² = N/(N−1)·Σ(S_k − R·n_k)² / (Σn_k)²; ``nees_mean_z`` = (R − 9)/se,
    |z| < 2 for a consistent estimator in 95 % of studies."""
    S, n = np.asarray(run_sums, float), np.asarray(run_counts, float)
    keep = n > 0
    S, n = S[keep], n[keep]
    if len(S) < 2:
        return {"nees_mean_se": None, "nees_mean_z": None}
    R = S.sum() / n.sum()
    se = math.sqrt(len(S) / (len(S) - 1) * np.sum((S - R * n) ** 2)) / n.sum()
    return {"nees_mean_se": float(se), "nees_mean_z": float((R - dof) / se) if se > 0 else None}


def _number(v):
    """A summary value as a float (None and non-numbers: NaN, left out of the percentiles)."""
    if v is None or not isinstance(v, (int, float)):
        return None
    return v
