"""The Monte Carlo figures of a ``bet montecarlo`` results file (root attribute ``format`` =
``bet-montecarlo-1``):

mc_envelopes.png  Monte Carlo rms error and rms formal σ per state group, BET and filter
mc_nees.png       average 9-state NEES against its two-sided 95 % band, BET and filter"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.report.plotting import BET_STYLE, ERROR_ROWS, FILTER_STYLE, plt, positive, save_figure, time_label


MC_FORMAT = "bet-montecarlo-1"
"""The root ``format`` attribute of a Monte Carlo results file (``sim.montecarlo.FORMAT``)."""
MC_RUN_LINES = 100
"""At most this many individual runs are drawn as grey lines in the envelope figure."""
RUN_STYLE = dict(color="0.6", lw=0.4, alpha=0.5)
GROUP_SLICES = {"pos": slice(0, 3), "vel": slice(3, 6), "att": slice(6, 9)}
"""State group → its columns in a run's (E, 9) ``bet_error`` (as ``sim.montecarlo.GROUPS``)."""


def is_montecarlo(f) -> bool:
    """True for an open HDF5 file written by ``bet montecarlo`` (root ``format`` attribute)."""
    fmt = f.attrs.get("format")
    return (fmt.decode() if isinstance(fmt, bytes) else fmt) == MC_FORMAT


@dataclass
class MonteCarloResults:
    """What the Monte Carlo figures need from a ``bet-montecarlo-1`` file.

    ``arrays``: the ``/montecarlo/statistics`` datasets by name (SI: m, m/s, rad) on the
    common grid ``t``; ``statistics``: the ``statistics_json`` object; ``runs``: per drawn
    run (at most :data:`MC_RUN_LINES`) its own ``t`` and ``bet_error`` (E, 9)."""

    n_runs: int
    t: np.ndarray
    arrays: dict
    statistics: dict
    runs: list
    scenario: str | None = None
    epoch_utc: str | None = None


def read_montecarlo(path: str | Path, max_runs: int = MC_RUN_LINES) -> MonteCarloResults:
    """Read a Monte Carlo results file (InputError, one line, if it is not a complete one)."""
    import json

    from estimator.errors import InputError
    from estimator.h5store import open_h5
    text = lambda v: v.decode() if isinstance(v, bytes) else (None if v is None else str(v))  # noqa: E731
    with open_h5(path) as f:
        if not is_montecarlo(f):
            raise InputError(f"{path}: not a Monte Carlo results file (format != {MC_FORMAT!r})")
        try:
            g = f["montecarlo"]
            stats = json.loads(text(g.attrs["statistics_json"]))
            arrays = {name: g["statistics"][name][()] for name in g["statistics"]}
            t = arrays.pop("t")
            keys = sorted(g["runs"], key=int) if "runs" in g else []
            runs = [{"k": int(k), "t": g["runs"][k]["t"][()], "bet_error": g["runs"][k]["bet_error"][()]}
                    for k in keys[:max_runs]]
        except (KeyError, ValueError, OSError) as exc:
            raise InputError(f"{path}: damaged Monte Carlo results file "
                             f"({exc.__class__.__name__}: {exc})") from None
        n = int(f.attrs.get("runs", stats.get("runs", len(keys))))
        from sim.runfiles import check_statistics
        check_statistics(path, n, stats, arrays)
        return MonteCarloResults(n_runs=n, t=t, arrays=arrays, statistics=stats, runs=runs,
                                 scenario=text(f.attrs.get("scenario")),
                                 epoch_utc=text(f.attrs.get("epoch_utc")))


def mc_envelopes_figure(mc: MonteCarloResults):
    """The Monte Carlo envelope figure (a matplotlib Figure, not saved).

    Rows: position (m), velocity (m/s), attitude (arcsec), log y. Per row the Monte
    Carlo rms of the 3-axis error (solid) and the rms over runs of the RSS formal 1σ
    (dashed), for the BET (smoothed, blue) and the forward filter (orange); behind them
    the individual runs' BET 3-axis error magnitudes as thin grey lines (at most
    :data:`MC_RUN_LINES` runs). Each panel prints the group's σ-ratio (Monte Carlo rms
    error / rms formal σ over all epochs; 1 for a consistent estimator) of both.
    The curves carry gids ``<bet|filter>:<rms_error|rms_sigma>:<group>``.
    """
    stats = mc.statistics
    fig, axes = plt.subplots(3, 1, figsize=(12, 10), sharex=True)
    for ax, (group, label, unit, scale) in zip(axes, ERROR_ROWS):
        label = label.replace(" error", "")
        for i, run in enumerate(mc.runs):
            mag = np.linalg.norm(run["bet_error"][:, GROUP_SLICES[group]], axis=1) * scale
            ax.plot(run["t"], positive(mag), label=("BET error, individual runs" if i == 0 else None),
                    gid=f"run:{run['k']}:{group}", **RUN_STYLE)
        for name, style, title in (("bet", BET_STYLE, "BET (smoothed)"),
                                   ("filter", FILTER_STYLE, "filter (forward)")):
            err = mc.arrays[f"{name}_rms_error_{group}"] * scale
            sig = mc.arrays[f"{name}_rms_sigma_{group}"] * scale
            ax.plot(mc.t, positive(err), label=f"{title} rms error", gid=f"{name}:rms_error:{group}",
                    **style | {"lw": 1.4})
            ax.plot(mc.t, positive(sig), ls="--", label=f"{title} rms formal σ",
                    gid=f"{name}:rms_sigma:{group}", **style | {"lw": 1.2})
        ax.set_yscale("log")
        ax.set_ylabel(f"{label} (3-axis), {unit}")
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.1)
        ratio = lambda key: (stats.get(key) or {}).get(group)  # noqa: E731
        fmt = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
        arc = lambda key, a: ((stats.get(key) or {}).get(a) or {}).get("sigma_ratio", {}).get(group)  # noqa: E731
        ax.text(0.01, 0.04, f"σ-ratio (rms error / rms σ)\nBET {fmt(ratio('sigma_ratio'))}   "
                f"filter {fmt(ratio('filter_sigma_ratio'))}\n"
                f"tracked arc: BET {fmt(arc('arcs', 'tracked'))}   filter {fmt(arc('filter_arcs', 'tracked'))}\n"
                f"untracked: BET {fmt(arc('arcs', 'untracked'))}   filter {fmt(arc('filter_arcs', 'untracked'))}",
                transform=ax.transAxes, ha="left",
                va="bottom", fontsize=9, bbox=dict(boxstyle="round", fc="white", alpha=0.85),
                gid=f"sigma_ratio:{group}")
    axes[-1].set_xlabel(time_label(mc.epoch_utc))
    handles, labels = axes[0].get_legend_handles_labels()
    if mc.runs and len(mc.runs) < mc.n_runs:
        labels[0] = f"BET error, individual runs (first {len(mc.runs)} of {mc.n_runs})"
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=9, frameon=False)
    name = f" '{mc.scenario}'" if mc.scenario else ""
    fig.suptitle(f"Monte Carlo{name}, N = {mc.n_runs} runs: rms error and rms formal 1σ "
                 f"(3-axis) of the BET and the filter")
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return fig


def mc_nees_figure(mc: MonteCarloResults):
    """The Monte Carlo NEES figure (a matplotlib Figure, not saved).

    Two panels, BET (smoothed) above and filter (forward) below: the average 9-state NEES
    over the N runs per epoch, the two-sided 95 % band χ²(9N)/N shaded between its limits
    (lines with gids ``nees_band_lo:<name>`` / ``nees_band_hi:<name>``), the expected value
    9 dotted, and the fraction of epochs in band printed (whole entry, and per arc with each
    arc's own band). A panel whose NEES spans more
    than two decades uses a log y-axis (the filter's typically, when it diverges).
    """
    stats = mc.statistics
    lo, hi = (float(v) for v in stats["nees_band"])
    fig, axes = plt.subplots(2, 1, figsize=(12, 8), sharex=True)
    for ax, (name, style, title, key) in zip(axes, (
            ("bet", BET_STYLE, "BET (smoothed)", "nees_in_band_fraction"),
            ("filter", FILTER_STYLE, "filter (forward)", "filter_nees_in_band_fraction"))):
        nees = np.asarray(mc.arrays[f"{name}_nees_mean"], float)
        ax.axhspan(lo, hi, color="tab:green", alpha=0.15, lw=0, label="95 % band", gid=f"nees_band:{name}")
        ax.axhline(lo, color="tab:green", lw=0.8, gid=f"nees_band_lo:{name}")
        ax.axhline(hi, color="tab:green", lw=0.8, gid=f"nees_band_hi:{name}")
        ax.axhline(9.0, color="k", ls=":", lw=0.8, label="expected 9")
        ax.plot(mc.t, nees, label=f"{title} average NEES", gid=f"nees:{name}", **style)
        good = nees[np.isfinite(nees) & (nees > 0)]
        if len(good) and good.max() > 100.0 * good.min():
            ax.set_yscale("log")
        frac = stats.get(key)
        pct = lambda v: "n/a" if v is None else f"{100.0 * v:.1f} %"  # noqa: E731
        arcs = stats.get("arcs" if name == "bet" else "filter_arcs") or {}
        per_arc = "; ".join(f"{a} {pct((arcs.get(a) or {}).get('nees_in_band_fraction'))}"
                            for a in ("tracked", "untracked"))
        ax.text(0.01, 0.96, f"{title}: {pct(frac)} of {len(nees)} epochs in the band ({per_arc})\n"
                f"band [{lo:.3g}, {hi:.3g}]", transform=ax.transAxes, ha="left", va="top",
                fontsize=9, bbox=dict(boxstyle="round", fc="white", alpha=0.85), gid=f"in_band:{name}")
        ax.set_ylabel(f"{title}\naverage NEES (9 states), 1")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel(time_label(mc.epoch_utc))
    name = f" '{mc.scenario}'" if mc.scenario else ""
    fig.suptitle(f"Monte Carlo{name}, N = {mc.n_runs} runs: average 9-state NEES per epoch; "
                 f"two-sided 95 % band χ²(9N)/N = [{lo:.3g}, {hi:.3g}]")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return fig


def montecarlo_figures(results: str | Path, outdir: str | Path) -> list[Path]:
    """Write mc_envelopes.png and mc_nees.png for a Monte Carlo results file; return their paths."""
    mc = read_montecarlo(results)
    outdir = Path(outdir)
    return [save_figure(mc_envelopes_figure(mc), outdir / "mc_envelopes.png"),
            save_figure(mc_nees_figure(mc), outdir / "mc_nees.png")]
