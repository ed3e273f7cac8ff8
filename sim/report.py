"""The paper's Figs. 3–8, reproduced from a results file, each with truth overlaid.

Fig. 3  rates and body accelerations over the entry
Fig. 4  first roll reversal close-up (60 s)
Fig. 5  ACIP (thinned to 50 Hz) over the same window
Fig. 6  IMU − ACIP differences with μ and σ printed
Fig. 7  quantization in a quiescent stretch (t = 10–40 s)
Fig. 8  differences caused by a 7 s gap during the first reversal

and, for every formulation ``F`` under ``/estimate/`` in the file,

bet_errors_F.png  BET (smoothed) and forward-filter errors against truth, ±3σ
residuals_F.png   the post-fit tracking residuals per kind and station, rejected rows marked

and, for a Monte Carlo results file (``bet montecarlo``, root attribute ``format`` =
``bet-montecarlo-1``) instead of all of the above,

mc_envelopes.png  Monte Carlo rms error and rms formal σ per state group, BET and filter
mc_nees.png       average 9-state NEES against its two-sided 95 % band, BET and filter

Every PNG is written to a temporary sibling and renamed into place when complete.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

G0 = 9.80665
DPS = 180.0 / np.pi
RATE_LABELS = ("Roll rate P, deg/s", "Pitch rate Q, deg/s", "Yaw rate R, deg/s")
ACCEL_LABELS = ("X-body accel, g", "Y-body accel, g", "Z-body accel, g")


@dataclass
class Series:
    """A labelled time series of body rates (rad/s) and specific force (m/s²)."""

    label: str
    t: np.ndarray
    w_body: np.ndarray
    f_body: np.ndarray
    style: dict


def _window(s: Series, t0: float, t1: float) -> Series:
    m = (s.t >= t0) & (s.t <= t1)
    return Series(s.label, s.t[m], s.w_body[m], s.f_body[m], s.style)


def _plot_axes(axes, series: list[Series], channels: list[tuple[str, int]]):
    for ax, (quantity, i) in zip(axes, channels):
        for s in series:
            y = s.w_body[:, i] * DPS if quantity == "w" else s.f_body[:, i] / G0
            ax.plot(s.t, y, label=s.label, **s.style)
        ax.set_ylabel(RATE_LABELS[i] if quantity == "w" else ACCEL_LABELS[i])
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("Time, s (from 63750 s past midnight UTC)" )
    axes[0].legend(loc="best", fontsize=8)


def figure_channels(path: Path, title: str, series: list[Series],
                    channels: list[tuple[str, int]], stats: list[str] | None = None) -> Path:
    """One figure, one panel per channel (``("w", i)`` rate or ``("f", i)`` acceleration)."""
    fig, axes = plt.subplots(len(channels), 1, figsize=(8, 2.2 * len(channels) + 0.6),
                             sharex=True, squeeze=False)
    axes = axes[:, 0]
    _plot_axes(axes, series, channels)
    if stats:
        for ax, text in zip(axes, stats):
            ax.text(0.98, 0.95, text, transform=ax.transAxes, ha="right", va="top", fontsize=8,
                    bbox=dict(boxstyle="round", fc="white", alpha=0.8))
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG at ``path`` through a temporary sibling renamed into place on
    success (creating the folder), and close it; nothing half-written is left behind."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path


def mu_sigma_text(diff: np.ndarray, scale: float, unit: str) -> str:
    """The paper's Fig. 6 annotation: mean difference μ and standard deviation σ."""
    d = diff * scale
    return f"μ = {np.mean(d):.4g} {unit}\nσ = {np.std(d):.4g} {unit}"


def _read_results(path: Path):
    import yaml

    from estimator.h5store import open_h5
    from estimator.preprocess import PreprocessOptions
    from estimator.records import AcipData, PlatformData, StrapdownData
    from sim.truth import Truth
    with open_h5(path) as f:
        truth = Truth.from_h5(f)
        strapdown = StrapdownData.from_h5(f)
        acip = AcipData.from_h5(f) if "acip" in f else None
        imu = {n: PlatformData.from_h5(f, n) for n in PlatformData.units_in(f)}
        scenario = yaml.safe_load(f.attrs["scenario_yaml"])
        options = (PreprocessOptions.model_validate_json(f["preprocess"].attrs["options_json"])
                   if "preprocess" in f else PreprocessOptions())
    return truth, strapdown, acip, imu, scenario, options


def make_figures(results: str | Path, outdir: str | Path, gap_s: tuple[float, float] | None = None,
                 window_s: tuple[float, float] | None = None) -> list[Path]:
    """Write fig3.png … fig8.png for a results file from ``bet run``, then for every
    formulation under ``/estimate/`` bet_errors_<formulation>.png and
    residuals_<formulation>.png (:func:`estimate_figures`); return their paths.

    ``window_s``: the reversal close-up (default: 10 s before to 50 s after the first
    scheduled reversal); ``gap_s``: the Fig. 8 gap (default 1305–1312 s, the paper's).
    Figs. 3–8 need ``/truth``: a file with ``/estimate`` but no ``/truth`` (flight data)
    gets the estimate figures only. A file without ``/estimate`` gets Figs. 3–8 only.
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
    out = []
    if has_truth or not formulations:
        out += paper_figures(results, outdir, gap_s, window_s)
    if formulations:
        out += estimate_figures(results, outdir)
    return out


def paper_figures(results: str | Path, outdir: str | Path, gap_s: tuple[float, float] | None = None,
                  window_s: tuple[float, float] | None = None) -> list[Path]:
    """Write fig3.png … fig8.png (arguments as :func:`make_figures`); return their paths."""
    from estimator.acip import difference, thin
    from estimator.preprocess import preprocess
    from estimator.records import PlatformData

    results, outdir = Path(results), Path(outdir)
    truth, strapdown, acip, imu, scenario, options = _read_results(results)
    reversals = scenario["truth"]["bank"].get("reversal_times_s") or [float(truth.t[len(truth.t) // 2])]
    window_s = window_s or (reversals[0] - 10.0, reversals[0] + 50.0)
    gap_s = gap_s or (1305.0, 1312.0)
    unit = options.unit or (2 if 2 in imu else min(imu))
    truth_s = Series("truth (JSBSim)", truth.t, truth.w_body, truth.f_body,
                     dict(color="k", lw=0.8, ls="--"))
    imu_s = Series(f"IMU-derived ({options.smoothing})", strapdown.t, strapdown.w_body,
                   strapdown.f_body, dict(color="tab:blue", lw=1.0))
    all6 = [("w", 0), ("w", 1), ("w", 2), ("f", 0), ("f", 1), ("f", 2)]
    out = [figure_channels(outdir / "fig3.png", "Fig. 3  Dynamic data over the entry",
                           [imu_s, truth_s], all6)]
    w = lambda s: _window(s, *window_s)  # noqa: E731
    out.append(figure_channels(outdir / "fig4.png", "Fig. 4  IMU-derived data, first roll reversal",
                               [w(imu_s), w(truth_s)], [("w", 0), ("f", 0)]))
    if acip is not None:
        acip50 = thin(acip, 50.0)
        acip_s = Series("ACIP, thinned 50 Hz", acip50.t, acip50.w_body, acip50.f_body,
                        dict(color="tab:orange", lw=0.7))
        out.append(figure_channels(outdir / "fig5.png", "Fig. 5  ACIP data, first roll reversal",
                                   [w(acip_s), w(truth_s)], [("w", 0), ("f", 0)]))
        d = difference(strapdown, acip, window=window_s)
        diff_s = Series("IMU − ACIP", d.t, d.dw, d.df, dict(color="tab:red", lw=0.7))
        out.append(figure_channels(
            outdir / "fig6.png", "Fig. 6  IMU minus ACIP, first roll reversal", [diff_s],
            [("w", 0), ("f", 0)],
            stats=[mu_sigma_text(d.dw[:, 0], DPS, "deg/s"), mu_sigma_text(d.df[:, 0], 1 / G0, "g")]))
    t0 = truth.t[0]
    q = lambda s: _window(s, t0 + 10.0, t0 + 40.0)  # noqa: E731
    out.append(figure_channels(outdir / "fig7.png", "Fig. 7  Quantization in quiescent flight",
                               [q(imu_s), q(truth_s)], [("w", 2), ("f", 0)]))
    # Fig. 8: the same unit with and without a gap, everything else equal
    base = imu[unit]
    gapped = PlatformData(unit=base.unit, t=base.t, v_m50=base.v_m50, q_body_platform=base.q_body_platform,
                          valid=base.valid & ~((base.t > gap_s[0]) & (base.t < gap_s[1])),
                          C_platform_m50=base.C_platform_m50)
    fixed = options.model_copy(update={"selection": "fixed", "unit": unit})
    grid = strapdown.t[(strapdown.t >= window_s[0]) & (strapdown.t <= window_s[1])]
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with_gap = preprocess([gapped], fixed, t=grid).strapdown
        no_gap = preprocess([base], fixed, t=grid).strapdown
    delta = Series(f"with gap − without (IMU {unit})", grid, with_gap.w_body - no_gap.w_body,
                   with_gap.f_body - no_gap.f_body, dict(color="tab:purple", lw=1.0))
    fig8 = figure_channels(outdir / "fig8.png",
                           f"Fig. 8  Differences from a {gap_s[1] - gap_s[0]:.0f} s gap "
                           f"({gap_s[0]:.0f}–{gap_s[1]:.0f} s)", [delta], [("w", 0), ("f", 0)])
    out.append(fig8)
    return out


# --- estimate figures -----------------------------------------------------------------

ARCSEC = 180.0 / np.pi * 3600.0
ERROR_ROWS = (("pos", "Position error", "m", 1.0), ("vel", "Velocity error", "m/s", 1.0),
              ("att", "Attitude error", "arcsec", ARCSEC))
"""State group → (panel label, plotted unit, SI → unit factor)."""
RESIDUAL_KINDS = {"range": ("Range", "m", 1.0), "azimuth": ("Azimuth", "mrad", 1e3),
                  "elevation": ("Elevation", "mrad", 1e3), "range_rate": ("Range rate", "m/s", 1.0)}
"""Tracking kind → (panel label, plotted unit, SI → unit factor), in panel order."""
BET_STYLE = dict(color="tab:blue", lw=1.0)
FILTER_STYLE = dict(color="tab:orange", lw=0.8)
TRACKED_STYLE = dict(color="tab:green", alpha=0.08)


def _time_label(epoch_utc: str | None) -> str:
    return f"Time, s past epoch ({epoch_utc} UTC)" if epoch_utc else "Time, s past epoch"


def _shade_tracked(ax, span):
    if span is not None:
        ax.axvspan(*span, **TRACKED_STYLE)


def bet_errors_figure(estimate, truth=None, epoch_utc: str | None = None):
    """The error figure of one estimate (a matplotlib Figure, not saved).

    Rows: position (m), velocity (m/s), attitude (arcsec); columns: the M50 X, Y, Z axes
    (per axis, not magnitude, so each error meets the per-axis ±3σ of
    :meth:`StateHistory.sigma`). Errors are true minus estimated
    (:func:`sim.score.estimate_errors`; attitude δθ with C_true = exp([δθ×])·C_est), for
    the BET (smoothed, blue, ±3σ shaded) and the forward filter (orange, ±3σ dashed).
    A row whose filter errors or σ exceed the BET's by more than 30× uses a symlog
    y-scale (linear up to about the BET's median 3σ, logarithmic beyond). The tracked arc
    (first to last accepted residual) is shaded green. Without ``truth`` the panels show
    the BET's own 3σ only (log scale), and the title says so.
    """
    t = estimate.t
    span = estimate.residuals.accepted_span()
    errors = {}
    if truth is not None:
        from sim.score import estimate_errors
        errors = {"bet": estimate_errors(estimate.smoothed, t, truth),
                  "filter": estimate_errors(estimate.filtered, t, truth)}
    arc = (np.zeros(len(t), bool) if span is None else (t >= span[0]) & (t <= span[1]))
    fig, axes = plt.subplots(3, 3, figsize=(15, 9.5), sharex=True, sharey="row")
    for row, (group, label, unit, scale) in enumerate(ERROR_ROWS):
        s3_bet = 3.0 * estimate.smoothed.sigma(group) * scale
        s3_filter = 3.0 * estimate.filtered.sigma(group) * scale
        for col, axis in enumerate("XYZ"):
            ax = axes[row, col]
            _shade_tracked(ax, span)
            if truth is None:
                ax.plot(t, s3_bet[:, col], label="BET (smoothed) 3σ", **BET_STYLE)
                if np.min(s3_bet) > 0 and np.max(s3_bet) > 20.0 * np.min(s3_bet):
                    ax.set_yscale("log")
            else:
                e_bet = errors["bet"][group][:, col] * scale
                e_filter = errors["filter"][group][:, col] * scale
                ax.plot(t, s3_filter[:, col], ls="--", label="filter ±3σ", **FILTER_STYLE)
                ax.plot(t, -s3_filter[:, col], ls="--", **FILTER_STYLE)
                ax.plot(t, e_filter, label="filter (forward) error", **FILTER_STYLE)
                ax.fill_between(t, -s3_bet[:, col], s3_bet[:, col], color="tab:blue", alpha=0.2,
                                lw=0, label="BET ±3σ")
                ax.plot(t, e_bet, label="BET (smoothed) error", **BET_STYLE)
                ax.axhline(0.0, color="k", lw=0.5)
                if arc.any():
                    rms = lambda e: float(np.sqrt(np.mean(e[arc] ** 2)))  # noqa: E731
                    ax.text(0.02, 0.96, f"tracked-arc rms\nBET {rms(e_bet):.3g} {unit}\n"
                            f"filter {rms(e_filter):.3g} {unit}", transform=ax.transAxes,
                            ha="left", va="top", fontsize=7.5,
                            bbox=dict(boxstyle="round", fc="white", alpha=0.85))
            if col == 0:
                ax.set_ylabel(f"{label if truth is not None else label.replace('error', '3σ')}, {unit}")
            if row == 0:
                ax.set_title(f"M50 {axis}", fontsize=10)
            ax.grid(True, alpha=0.3)
        if truth is not None:
            bet_size = float(np.median(s3_bet))
            filter_size = max(float(np.max(np.abs(errors["filter"][group] * scale))),
                              float(np.max(s3_filter)))
            if bet_size > 0 and filter_size > 30.0 * bet_size:
                linthresh = 10.0 ** np.floor(np.log10(bet_size))
                for ax in axes[row]:
                    ax.set_yscale("symlog", linthresh=linthresh, linscale=1.0)
                axes[row, 0].set_ylabel(f"{label}, {unit}\n(symlog, linear within ±{linthresh:g})")
    for ax in axes[-1]:
        ax.set_xlabel(_time_label(epoch_utc))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if span is not None:
        from matplotlib.patches import Patch
        handles.append(Patch(**TRACKED_STYLE | {"alpha": 0.25}))
        labels.append(f"tracked arc {span[0]:.0f}–{span[1]:.0f} s")
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9, frameon=False)
    state = f"{estimate.iterations} iterations" + ("" if estimate.converged else ", NOT converged")
    if truth is None:
        fig.suptitle(f"BET 3σ, formulation '{estimate.formulation}' ({state}) — no /truth in the "
                     f"file: the BET's own σ only, no errors (per M50 axis)")
    else:
        fig.suptitle(f"BET and filter errors against truth, formulation '{estimate.formulation}' "
                     f"({state}); true − estimated per M50 axis, ±3σ from the estimate's covariance")
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return fig


def residuals_figure(estimate, station_names: list[str] | None = None, epoch_utc: str | None = None):
    """The residual figure of one estimate (a matplotlib Figure, not saved).

    One panel per tracking kind present (range m, azimuth and elevation mrad, range rate
    m/s): post-fit residuals z − h(BET) of the accepted rows against time, one colour per
    station; rejected rows as red ×, plotted by their innovation (the forward filter's
    prior residual), those beyond the axis drawn at its edge and counted in the panel's
    note; ±3σ of the measurement σ dashed. Each panel's rejected markers carry the gid
    ``rejected:<kind>``.
    """
    res = estimate.residuals
    kinds = [k for k in RESIDUAL_KINDS if np.any(res.kind == k)]
    kinds += sorted(set(res.kind) - set(kinds))
    n_station = int(max(res.station.max() + 1 if len(res.station) else 0, len(station_names or [])))
    names = list(station_names or []) + [f"station {i}" for i in range(len(station_names or []), n_station)]
    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(max(len(kinds), 1), 1, figsize=(14, 2.7 * max(len(kinds), 1) + 1.3),
                             sharex=True, squeeze=False)
    axes = axes[:, 0]
    span = res.accepted_span()
    for ax, kind in zip(axes, kinds):
        label, unit, scale = RESIDUAL_KINDS.get(kind, (kind, "SI", 1.0))
        m = res.kind == kind
        acc, rej = m & res.accepted, m & ~res.accepted
        _shade_tracked(ax, span)
        for s in np.unique(res.station[m]):
            ms = acc & (res.station == s)
            ax.scatter(res.t[ms], res.postfit[ms] * scale, s=4, color=colours(s % 10), lw=0,
                       label=f"{names[s]} ({int(ms.sum())} accepted)")
        sigmas = np.unique(res.sigma[m])
        if len(sigmas) == 1:
            for sign in (1, -1):
                ax.axhline(sign * 3 * sigmas[0] * scale, color="k", ls="--", lw=0.8,
                           label=f"±3σ (σ = {sigmas[0] * scale:g} {unit})" if sign > 0 else None)
        else:  # σ differs between rows: each station's median σ in its colour
            for s in np.unique(res.station[m]):
                sig = float(np.median(res.sigma[m & (res.station == s)])) * scale
                for sign in (1, -1):
                    ax.axhline(sign * 3 * sig, color=colours(s % 10), ls="--", lw=0.8)
        top = 3.0 * float(res.sigma[m].max()) * scale
        if acc.any():
            top = max(top, float(np.max(np.abs(res.postfit[acc]))) * scale)
        lim = 1.2 * top if top > 0 else 1.0
        edge = 0.97 * lim
        y = res.innovation[rej] * scale
        outside = int(np.sum(~(np.abs(y) <= edge)))
        ax.scatter(res.t[rej], np.clip(np.nan_to_num(y, nan=edge), -edge, edge), marker="x", s=22,
                   color="red", lw=1.0, zorder=5, gid=f"rejected:{kind}",
                   label=f"rejected ({int(rej.sum())}), at innovation")
        ax.set_ylim(-lim, lim)
        reasons = ", ".join(f"{r} {int(np.sum(res.reason[rej] == r))}" for r in sorted(set(res.reason[rej])))
        rms = float(np.sqrt(np.mean(res.postfit[acc] ** 2))) * scale if acc.any() else float("nan")
        note = (f"{int(acc.sum())} accepted, post-fit rms {rms:.3g} {unit}\n"
                f"{int(rej.sum())} rejected{' (' + reasons + ')' if reasons else ''}"
                + (f"; {outside} beyond the axis, drawn at its edge" if outside else ""))
        ax.text(0.01, 0.96, note, transform=ax.transAxes, ha="left", va="top", fontsize=8,
                bbox=dict(boxstyle="round", fc="white", alpha=0.85), gid=f"note:{kind}")
        ax.set_ylabel(f"{label} residual, {unit}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, markerscale=2.0,
                  frameon=False)
    if not kinds:
        axes[0].text(0.5, 0.5, "no tracking residuals", transform=axes[0].transAxes, ha="center")
    axes[-1].set_xlabel(_time_label(epoch_utc))
    n_rej = int(np.sum(~res.accepted))
    fig.suptitle(f"Tracking residuals, formulation '{estimate.formulation}': post-fit z − h(BET), "
                 f"{int(res.accepted.sum())} of {len(res.t)} accepted, {n_rej} rejected"
                 + (f"; tracked arc {span[0]:.0f}–{span[1]:.0f} s shaded" if span else ""))
    fig.tight_layout()
    return fig


def estimate_figures(results: str | Path, outdir: str | Path) -> list[Path]:
    """Write bet_errors_<F>.png and residuals_<F>.png for every formulation F under
    ``/estimate/`` of ``results``; return their paths (none without ``/estimate``)."""
    from estimator.estimate import Estimate
    from estimator.h5store import open_h5
    from sim.truth import Truth
    outdir = Path(outdir)
    with open_h5(results) as f:
        estimates = [Estimate.from_h5(f, name) for name in Estimate.formulations_in(f)]
        truth = Truth.from_h5(f) if "truth" in f else None
        names = ([v.decode() if isinstance(v, bytes) else str(v) for v in f["tracking/stations/name"][()]]
                 if "tracking/stations/name" in f else None)
        epoch = f.attrs.get("epoch_utc")
    epoch = epoch.decode() if isinstance(epoch, bytes) else epoch
    out = []
    for est in estimates:
        out.append(save_figure(bet_errors_figure(est, truth, epoch), outdir / f"bet_errors_{est.formulation}.png"))
        out.append(save_figure(residuals_figure(est, names, epoch), outdir / f"residuals_{est.formulation}.png"))
    return out


# --- Monte Carlo figures --------------------------------------------------------------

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
        return MonteCarloResults(n_runs=n, t=t, arrays=arrays, statistics=stats, runs=runs,
                                 scenario=text(f.attrs.get("scenario")),
                                 epoch_utc=text(f.attrs.get("epoch_utc")))


def _positive(y: np.ndarray) -> np.ndarray:
    """``y`` with non-positive and non-finite values masked (NaN) for a log axis."""
    y = np.asarray(y, float)
    return np.where(np.isfinite(y) & (y > 0), y, np.nan)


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
            ax.plot(run["t"], _positive(mag), label=("BET error, individual runs" if i == 0 else None),
                    gid=f"run:{run['k']}:{group}", **RUN_STYLE)
        for name, style, title in (("bet", BET_STYLE, "BET (smoothed)"),
                                   ("filter", FILTER_STYLE, "filter (forward)")):
            err = mc.arrays[f"{name}_rms_error_{group}"] * scale
            sig = mc.arrays[f"{name}_rms_sigma_{group}"] * scale
            ax.plot(mc.t, _positive(err), label=f"{title} rms error", gid=f"{name}:rms_error:{group}",
                    **style | {"lw": 1.4})
            ax.plot(mc.t, _positive(sig), ls="--", label=f"{title} rms formal σ",
                    gid=f"{name}:rms_sigma:{group}", **style | {"lw": 1.2})
        ax.set_yscale("log")
        ax.set_ylabel(f"{label} (3-axis), {unit}")
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.1)
        ratio = lambda key: (stats.get(key) or {}).get(group)  # noqa: E731
        fmt = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
        ax.text(0.01, 0.04, f"σ-ratio (rms error / rms σ)\nBET {fmt(ratio('sigma_ratio'))}   "
                f"filter {fmt(ratio('filter_sigma_ratio'))}", transform=ax.transAxes, ha="left",
                va="bottom", fontsize=9, bbox=dict(boxstyle="round", fc="white", alpha=0.85),
                gid=f"sigma_ratio:{group}")
    axes[-1].set_xlabel(_time_label(mc.epoch_utc))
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
    9 dotted, and the fraction of epochs in band printed. A panel whose NEES spans more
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
        frac_text = "n/a" if frac is None else f"{100.0 * frac:.1f} %"
        ax.text(0.01, 0.96, f"{title}: {frac_text} of {len(nees)} epochs in the band\n"
                f"band [{lo:.3g}, {hi:.3g}]", transform=ax.transAxes, ha="left", va="top",
                fontsize=9, bbox=dict(boxstyle="round", fc="white", alpha=0.85), gid=f"in_band:{name}")
        ax.set_ylabel(f"{title}\naverage NEES (9 states), 1")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel(_time_label(mc.epoch_utc))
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
