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
from dataclasses import dataclass, replace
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


def _plot_axes(axes, series: list[Series], channels: list[tuple[str, int]], xlabel: str = "Time, s past epoch"):
    for ax, (quantity, i) in zip(axes, channels):
        for s in series:
            y = s.w_body[:, i] * DPS if quantity == "w" else s.f_body[:, i] / G0
            ax.plot(s.t, y, label=s.label, **s.style)
        ax.set_ylabel(RATE_LABELS[i] if quantity == "w" else ACCEL_LABELS[i])
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel(xlabel)
    axes[0].legend(loc="best", fontsize=8)


def figure_channels(path: Path, title: str, series: list[Series],
                    channels: list[tuple[str, int]], stats: list[str] | None = None,
                    xlabel: str = "Time, s past epoch", shade: tuple[float, float] | None = None) -> Path:
    """One figure, one panel per channel (``("w", i)`` rate or ``("f", i)`` acceleration);
    ``shade``: a time interval drawn grey on every panel (Fig. 8's gap)."""
    fig, axes = plt.subplots(len(channels), 1, figsize=(8, 2.2 * len(channels) + 0.6),
                             sharex=True, squeeze=False)
    axes = axes[:, 0]
    _plot_axes(axes, series, channels, xlabel)
    if shade is not None:
        for ax in axes:
            ax.axvspan(*shade, color="0.85", zorder=0, label=None)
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

    ``window_s``, ``gap_s``: as :func:`paper_figures` (default: from the file).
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


REVERSAL_WINDOW_S = (-10.0, 50.0)
"""Figs. 4–6: the close-up around the first scheduled roll reversal inside the flight."""
QUIESCENT_S = (10.0, 40.0)
"""Fig. 7: the quiescent stretch, seconds after the first strapdown sample."""
PAPER_GAP_S = (5.0, 12.0)
"""Fig. 8 without a gap in the file: the paper's 7 s gap (1305–1312 s), placed from the
reversal time (1300 s); on a flight without a reversal window, at the middle of the data.
A gap is the knot interval the spline bridges: the samples strictly inside it are missing."""
GAP_WINDOW_S = (-15.0, 38.0)
"""Fig. 8's window: from this long before the gap's start to after its end (1290–1350 s)."""


class FigurePlan:
    """What Figs. 3–8 of one results file show, decided before any figure is drawn: the
    reversal window, the quiescent stretch and the gap (the file's own first gap of the
    preferred unit, else the paper's 7 s gap simulated), each None with the reason in
    ``skipped`` when the flight is too short for it."""

    def __init__(self, t: np.ndarray, imu: dict, unit: int, reversals: list[float],
                 window_s=None, gap_s=None):
        t_first, t_last = float(t[0]), float(t[-1])
        self.skipped: dict[str, str] = {}
        span = f"the flight's strapdown data {t_first:.1f}–{t_last:.1f} s"

        def inside(a, b):
            return t_first <= a < b <= t_last

        self.window = window_s
        if window_s is None:
            fits = [r for r in reversals if inside(r + REVERSAL_WINDOW_S[0], r + REVERSAL_WINDOW_S[1])]
            self.window = (fits[0] + REVERSAL_WINDOW_S[0], fits[0] + REVERSAL_WINDOW_S[1]) if fits else None
            why = (f"no roll reversal with its {REVERSAL_WINDOW_S[1] - REVERSAL_WINDOW_S[0]:.0f} s window "
                   f"inside {span} (scheduled: {', '.join(f'{r:g}' for r in reversals) or 'none'} s)")
        elif not inside(*window_s):
            self.window = None
            why = f"window {window_s[0]:g}–{window_s[1]:g} s is not inside {span}"
        if self.window is None:
            for name in ("fig4", "fig5", "fig6"):
                self.skipped[name] = why
        quiet = (t_first + QUIESCENT_S[0], t_first + QUIESCENT_S[1])
        self.quiet = quiet if inside(*quiet) else None
        if self.quiet is None:
            self.skipped["fig7"] = f"needs {QUIESCENT_S[1]:.0f} s of data after the start; {span}"
        self.gap, self.gap_in_file = gap_s, False
        if gap_s is None:
            self.gap = file_gap(imu[unit])
            self.gap_in_file = self.gap is not None
        if self.gap is None:
            centre = self.window[0] - REVERSAL_WINDOW_S[0] if self.window else None
            if centre is not None:
                self.gap = (centre + PAPER_GAP_S[0], centre + PAPER_GAP_S[1])
            else:
                mid = 0.5 * (t_first + t_last)
                half = 0.5 * (PAPER_GAP_S[1] - PAPER_GAP_S[0])
                self.gap = (mid - half, mid + half)
        g0, g1 = self.gap
        knots = imu[unit].t[imu[unit].valid]
        before, after = np.sum(knots < g0), np.sum(knots >= g1)
        self.gap_window = (max(t_first, g0 + GAP_WINDOW_S[0]), min(t_last, g1 + GAP_WINDOW_S[1]))
        if not (inside(g0, g1) and before >= 2 and after >= 2):
            self.skipped["fig8"] = (f"the gap {g0:g}–{g1:g} s needs 2 valid samples of imu {unit} on "
                                    f"each side inside {span}")
            self.gap = None


def file_gap(data) -> tuple[float, float] | None:
    """The first data gap of one unit (a run of ≥ 2 consecutive samples with /imu/N/valid
    False) as the knot interval the spline bridges: (the last valid sample before, the
    first valid sample after) in seconds."""
    bad = ~np.asarray(data.valid, bool)
    runs = np.flatnonzero(np.diff(np.r_[0, bad.astype(np.int8), 0]))
    for i0, i1 in zip(runs[::2], runs[1::2]):          # [i0, i1) invalid
        if i1 - i0 >= 2 and 0 < i0 and i1 < len(bad):
            return float(data.t[i0 - 1]), float(data.t[i1])
    return None


def _unit(data) -> int:
    """The preferred unit of Figs. 4 and 8: the preprocess option's, else 2, else the lowest."""
    options, imu = data[5], data[3]
    return options.unit if options.unit in imu else (2 if 2 in imu else min(imu))


def _plan(data, window_s=None, gap_s=None) -> FigurePlan:
    truth, strapdown, _, imu, scenario, _ = data
    reversals = scenario["truth"]["bank"].get("reversal_times_s") or [float(truth.t[len(truth.t) // 2])]
    return FigurePlan(strapdown.t, imu, _unit(data), sorted(reversals), window_s, gap_s)


def figure_plan(results: str | Path, window_s=None, gap_s=None) -> FigurePlan:
    """The :class:`FigurePlan` :func:`paper_figures` follows for a results file."""
    return _plan(_read_results(Path(results)), window_s, gap_s)


def paper_figures(results: str | Path, outdir: str | Path, gap_s: tuple[float, float] | None = None,
                  window_s: tuple[float, float] | None = None) -> list[Path]:
    """Write fig3.png … fig8.png; return their paths. A figure the flight is too short for
    is skipped with one warning naming it (:class:`FigurePlan`, decided before anything is
    written). The x axis is the file's time: seconds past its ``epoch_utc``.

    ``window_s``: the reversal close-up of Figs. 4–6 (default: 10 s before to 50 s after
    the first scheduled reversal inside the flight); ``gap_s``: the Fig. 8 gap (default:
    the preferred unit's first gap in the file, its invalid samples restored for the
    comparison; else the paper's 7 s gap, 5–12 s after that reversal: 1305–1312 s), the
    knot interval bridged, shaded."""
    import warnings

    from estimator.acip import difference, thin
    from estimator.preprocess import preprocess

    results, outdir = Path(results), Path(outdir)
    truth, strapdown, acip, imu, scenario, options = data = _read_results(results)
    xlabel = _time_label(scenario.get("epoch_utc"))
    plan, unit = _plan(data, window_s, gap_s), _unit(data)
    for name, why in plan.skipped.items():
        if name == "fig5" or name == "fig6":
            continue
        names = "fig4, fig5, fig6" if name == "fig4" else name
        warnings.warn(f"{names} not drawn: {why}", stacklevel=2)
    truth_s = Series("truth (JSBSim)", truth.t, truth.w_body, truth.f_body,
                     dict(color="k", lw=0.8, ls="--"))
    imu_s = Series(f"IMU-derived ({options.smoothing})", strapdown.t, strapdown.w_body,
                   strapdown.f_body, dict(color="tab:blue", lw=1.0))
    all6 = [("w", 0), ("w", 1), ("w", 2), ("f", 0), ("f", 1), ("f", 2)]
    out = [figure_channels(outdir / "fig3.png", "Fig. 3  Dynamic data over the entry",
                           [imu_s, truth_s], all6, xlabel=xlabel)]
    if plan.window is not None:
        w = lambda s: _window(s, *plan.window)  # noqa: E731
        out.append(figure_channels(outdir / "fig4.png", "Fig. 4  IMU-derived data, first roll reversal",
                                   [w(imu_s), w(truth_s)], [("w", 0), ("f", 0)], xlabel=xlabel))
        if acip is not None:
            acip50 = thin(acip, 50.0)
            acip_s = Series("ACIP, thinned 50 Hz", acip50.t, acip50.w_body, acip50.f_body,
                            dict(color="tab:orange", lw=0.7))
            out.append(figure_channels(outdir / "fig5.png", "Fig. 5  ACIP data, first roll reversal",
                                       [w(acip_s), w(truth_s)], [("w", 0), ("f", 0)], xlabel=xlabel))
            d = difference(strapdown, acip, window=plan.window)
            diff_s = Series("IMU − ACIP", d.t, d.dw, d.df, dict(color="tab:red", lw=0.7))
            out.append(figure_channels(
                outdir / "fig6.png", "Fig. 6  IMU minus ACIP, first roll reversal", [diff_s],
                [("w", 0), ("f", 0)], xlabel=xlabel,
                stats=[mu_sigma_text(d.dw[:, 0], DPS, "deg/s"), mu_sigma_text(d.df[:, 0], 1 / G0, "g")]))
    if plan.quiet is not None:
        q = lambda s: _window(s, *plan.quiet)  # noqa: E731
        out.append(figure_channels(outdir / "fig7.png", "Fig. 7  Quantization in quiescent flight",
                                   [q(imu_s), q(truth_s)], [("w", 2), ("f", 0)], xlabel=xlabel))
    if plan.gap is not None:
        # Fig. 8: the same unit with and without the gap, everything else equal
        g0, g1 = plan.gap
        base = imu[unit]
        in_gap = (base.t > g0 + 1e-9) & (base.t < g1 - 1e-9)      # the samples strictly inside
        held = (np.all(np.isfinite(base.v_m50[in_gap])) and np.all(np.isfinite(base.q_body_platform[in_gap])))
        whole = base.valid | in_gap if plan.gap_in_file and held else base.valid
        def variant(valid):      # the same record (its lever arm and latency too), other valid flags
            return replace(base, valid=valid)
        fixed = options.model_copy(update={"selection": "fixed", "unit": unit})
        grid = strapdown.t[(strapdown.t >= plan.gap_window[0]) & (strapdown.t <= plan.gap_window[1])]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with_gap = preprocess([variant(whole & ~in_gap)], fixed, t=grid).strapdown
            if plan.gap_in_file and not held:       # the lost samples are not in the file: truth instead
                from sim.score import truth_at
                no_gap = Series("", grid, truth_at(truth, "w_body", grid), truth_at(truth, "f_body", grid), {})
                label = f"with gap − truth (IMU {unit}; the lost samples are not in the file)"
            else:
                no_gap = preprocess([variant(whole)], fixed, t=grid).strapdown
                label = f"with gap − without (IMU {unit})"
        origin = "in the file" if plan.gap_in_file else "simulated"
        delta = Series(label, grid, with_gap.w_body - no_gap.w_body,
                       with_gap.f_body - no_gap.f_body, dict(color="tab:purple", lw=1.0))
        out.append(figure_channels(outdir / "fig8.png",
                                   f"Fig. 8  Differences from a {g1 - g0:.0f} s gap "
                                   f"({g0:.0f}–{g1:.0f} s, {origin})", [delta], [("w", 0), ("f", 0)],
                                   xlabel=xlabel, shade=plan.gap))
    drawn = {p.name for p in out}
    for name in (f"fig{i}.png" for i in range(3, 9)):   # one of an earlier file in this folder is not this file's
        if name not in drawn:
            (outdir / name).unlink(missing_ok=True)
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
    error / rms formal σ; 1 for a consistent estimator) of both, over all epochs and per
    arc (tracked, untracked).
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
        arc = lambda key, a: ((stats.get(key) or {}).get(a) or {}).get("sigma_ratio", {}).get(group)  # noqa: E731
        ax.text(0.01, 0.04, f"σ-ratio (rms error / rms σ)\nBET {fmt(ratio('sigma_ratio'))}   "
                f"filter {fmt(ratio('filter_sigma_ratio'))}\n"
                f"tracked arc: BET {fmt(arc('arcs', 'tracked'))}   filter {fmt(arc('filter_arcs', 'tracked'))}\n"
                f"untracked: BET {fmt(arc('arcs', 'untracked'))}   filter {fmt(arc('filter_arcs', 'untracked'))}",
                transform=ax.transAxes, ha="left",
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


# --- the report: figures and an index.html a reviewer opens ---------------------------

SWEEP_FORMAT = "bet-sweep-1"
"""The root ``format`` attribute of a sweep results file (``sim.sweep.FORMAT``)."""
REPO_ROOT = Path(__file__).resolve().parents[1]
PAIR_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
FORMULATION_COLOURS = {"hybrid": "tab:blue", "classical": "tab:orange",
                       "classical_no_misalignment": "tab:red"}

CAPTIONS = {
    "fig3.png": "Fig. 3: IMU-derived body rates (deg/s) and body accelerations (g) over the entry, "
                "truth (JSBSim) dashed.",
    "fig4.png": "Fig. 4: close-up of the first roll reversal: IMU-derived roll rate and X-body "
                "acceleration against truth.",
    "fig5.png": "Fig. 5: ACIP rate and acceleration (thinned to 50 Hz) over the same window, truth dashed.",
    "fig6.png": "Fig. 6: IMU − ACIP differences over the reversal window, mean μ and standard deviation σ printed.",
    "fig7.png": "Fig. 7: quantization in a quiescent stretch (10–40 s after the start), IMU-derived against truth.",
    "fig8.png": "Fig. 8: differences in the derived data caused by a data gap (shaded): the file's first gap "
                "of the preferred unit, else the paper's 7 s gap during the first reversal, simulated "
                "(same unit with and without the gap).",
    "imu_redundancy.png": "Tri-redundant IMU comparison: pairwise differences of the units' derived body "
                          "accelerations (mg) and rates (deg/s), each unit preprocessed alone "
                          "(selection fixed); faint: per-sample 3-axis magnitude, bold: the windowed "
                          "mean the unit selection tests, dashed: its threshold; bottom: the unit "
                          "that fed /strapdown. Excluded units are marked in red.",
    "mc_envelopes.png": "Monte Carlo rms error (solid) and rms formal 1σ (dashed), 3-axis, of the BET "
                        "(blue) and the forward filter (orange); individual runs' BET errors in grey.",
    "mc_nees.png": "Monte Carlo average 9-state NEES per epoch against its two-sided 95 % band "
                   "(green), BET above, filter below.",
    "sweep_rms.png": "BET (smoothed) position, velocity and attitude rms against the swept value, "
                     "per formulation: whole entry solid, tracked arc dashed.",
}


def _text(v):
    return v.decode() if isinstance(v, bytes) else (None if v is None else str(v))


def _esc(v) -> str:
    import html
    return html.escape("" if v is None else str(v), quote=True)


def _fmt(v, digits: int = 4) -> str:
    """A number for the page: ``digits`` significant figures (``n/a`` for None / NaN)."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    try:
        x = float(v)
    except (TypeError, ValueError):
        return _esc(v)
    if not np.isfinite(x):
        return "n/a"
    return f"{x:.{digits}g}"


def _cell(key: str, v) -> str:
    """A table cell with the exact value in ``data-value`` (for machines) and
    :func:`_fmt` as its text (for people)."""
    exact = "" if v is None else (repr(float(v)) if isinstance(v, float) else str(v))
    return f'<td class="num" data-key="{_esc(key)}" data-value="{_esc(exact)}">{_fmt(v)}</td>'


def _get(d, dotted: str):
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


# --- the command that produced a file -------------------------------------------------

def _leaf_differences(a, b, prefix: str = "") -> list[tuple[str, object]]:
    """``(dotted key, value in b)`` for every leaf where ``b`` differs from ``a``."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in b:
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in a:
                out.append((key, b[k]))
            else:
                out += _leaf_differences(a[k], b[k], key)
        return out
    return [] if a == b else [(prefix, b)]


def _shell(s: str) -> str:
    import shlex
    return shlex.quote(s)


def scenario_command(scenario_name: str | None, scenario_yaml: str | None) -> tuple[str, str, str]:
    """``(scenario argument, --set flags, note)`` that reproduce ``scenario_yaml``: the
    scenario file ``scenarios/<name>.yaml`` with a ``--set`` for every field the file's
    resolved scenario differs in (overrides or a changed scenario file)."""
    import json

    import yaml
    name = scenario_name or "SCENARIO"
    candidates = [Path("scenarios") / f"{name}.yaml", REPO_ROOT / "scenarios" / f"{name}.yaml"]
    found = next((p for p in candidates if p.is_file()), None)
    if found is None:
        return f"scenarios/{name}.yaml", "", f"scenario file scenarios/{name}.yaml not found here"
    arg = str(found.relative_to(Path.cwd()) if found.is_absolute() and found.is_relative_to(Path.cwd())
              else found)
    if not scenario_yaml:
        return arg, "", "the file does not store its resolved scenario"
    try:
        from sim.scenario import load_scenario
        current = load_scenario(found).model_dump(mode="json")
        stored = yaml.safe_load(scenario_yaml)
    except Exception as exc:  # noqa: BLE001 - a note on the page, never a failed report
        return arg, "", f"could not compare with {arg} ({exc.__class__.__name__})"
    diffs = [(k, v) for k, v in _leaf_differences(current, stored) if k not in ("sweep",)
             and not k.startswith("sweep.")]
    flags = " ".join(f"--set {_shell(f'{k}={json.dumps(v)}')}" for k, v in diffs)
    note = (f"{len(diffs)} field(s) differ from {arg} as it is now" if diffs else "")
    return arg, flags, note


def _command_for(kind: str, attrs: dict, results: Path, sweep_result: dict | None = None) -> tuple[str, str]:
    """The ``bet …`` command line that produced ``results`` and a note about it."""
    import json
    arg, flags, note = scenario_command(_text(attrs.get("scenario")), _text(attrs.get("scenario_yaml")))
    parts = []
    if kind == "run":
        parts = ["bet run", _shell(arg)]
    elif kind == "montecarlo":
        parts = ["bet montecarlo", _shell(arg), f"-n {int(attrs.get('runs', 0))}"]
    elif kind == "sweep":
        sw = sweep_result or {}
        param = f"{sw.get('param')}={json.dumps(sw.get('values'))}"
        parts = ["bet sweep", _shell(arg), f"--param {_shell(param)}"]
        if int(sw.get("runs", 1)) > 1:
            parts.append(f"-n {int(sw['runs'])}")
        forms = sw.get("formulations") or []
        from estimator.filter import FORMULATIONS
        if list(forms) != list(FORMULATIONS):
            extra = (f"formulations {', '.join(forms)} (not all three: set through the scenario's "
                     f"sweep section or sim.sweep.sweep(formulations=…); --param runs all three)")
            note = f"{note}; {extra}" if note else extra
    if flags:
        parts.append(flags)
    parts.append(f"-o {_shell(str(results))}")
    return " ".join(parts), note


# --- single run: the tri-redundant IMU comparison -------------------------------------

def redundancy_data(results: str | Path) -> dict | None:
    """Each unit of ``results`` preprocessed alone (``selection="fixed"``, the file's other
    preprocess options) on the ``/strapdown`` grid (NaN outside a unit's span), the
    exclusions and the selection of ``/preprocess``, and the unit that fed ``/strapdown``.
    None when the file has fewer than two ``/imu/N`` units."""
    import warnings

    from estimator.errors import InputError
    from estimator.h5store import open_h5
    from estimator.preprocess import PreprocessOptions, preprocess
    from estimator.records import PlatformData, StrapdownData
    with open_h5(results) as f:
        units = PlatformData.units_in(f)
        if len(units) < 2:
            return None
        imu = {n: PlatformData.from_h5(f, n) for n in units}
        strapdown = StrapdownData.from_h5(f) if "strapdown" in f else None
        options = (PreprocessOptions.model_validate_json(f["preprocess"].attrs["options_json"])
                   if "preprocess" in f else PreprocessOptions())
        excluded, selection = {}, ""
        if "preprocess" in f:
            selection = _text(f["preprocess"].attrs.get("selection")) or ""
            for n in units:
                g = f.get(f"preprocess/imu/{n}")
                if g is not None and "excluded_from_s" in g.attrs:
                    excluded[n] = float(g.attrs["excluded_from_s"])
    per_unit, failed = {}, {}
    for n, data in imu.items():
        fixed = options.model_copy(update={"selection": "fixed", "unit": n})
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                per_unit[n] = preprocess([data], fixed).strapdown
        except InputError as exc:
            failed[n] = str(exc)
    if strapdown is not None:
        t = strapdown.t
    elif per_unit:
        t = np.unique(np.concatenate([s.t for s in per_unit.values()]))
    else:
        t = np.zeros(0)

    def on_grid(s):
        out = {}
        inside = (t >= s.t[0]) & (t <= s.t[-1])
        for name in ("w_body", "f_body"):
            y = getattr(s, name)
            out[name] = np.stack([np.where(inside, np.interp(t, s.t, y[:, i]), np.nan)
                                  for i in range(3)], axis=1)
        gap = np.interp(t, s.t, s.in_gap.astype(float)) > 0 if len(s.t) else np.zeros(len(t), bool)
        out["in_gap"] = gap & inside
        out["available"] = inside
        return out

    return {"t": t, "units": {n: on_grid(s) for n, s in per_unit.items()}, "failed": failed,
            "excluded": excluded, "selection": selection, "options": options,
            "feeding": None if strapdown is None else np.asarray(strapdown.unit)}


def redundancy_figure(data: dict, epoch_utc: str | None = None):
    """The tri-redundant comparison figure (a matplotlib Figure, not saved): per unit pair
    the 3-axis magnitude of the body-acceleration (mg) and body-rate (deg/s) difference,
    faint per sample and bold as the windowed mean the unit selection tests (gaps
    excluded), with the selection's thresholds dashed; log y. An excluded unit's pairs are
    shaded red from its exclusion time; a bottom strip shows which unit fed /strapdown."""
    from itertools import combinations

    from estimator.redundancy import windowed_mean
    t, units, opts = data["t"], data["units"], data["options"]
    excluded = data["excluded"]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    width = max(3, int(round(opts.redundancy_window_s / dt)) | 1)
    fig, axes = plt.subplots(3, 1, figsize=(13, 9.5), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 1.1]})
    rows = (("f_body", 1e3 / G0, "mg", "Body-acceleration difference |Δf| (3-axis), mg",
             opts.redundancy_accel_mg),
            ("w_body", DPS, "deg/s", "Body-rate difference |Δω| (3-axis), deg/s", opts.redundancy_rate_dps))
    pairs = list(combinations(sorted(units), 2))
    step = max(1, len(t) // 20000)  # the faint per-sample line, thinned for the PNG
    for ax, (name, scale, unit, label, limit) in zip(axes[:2], rows):
        for c, (a, b) in enumerate(pairs):
            ua, ub = units[a], units[b]
            d = (ua[name] - ub[name]) * scale
            ok = ua["available"] & ub["available"] & ~ua["in_gap"] & ~ub["in_gap"]
            mag = np.linalg.norm(d, axis=1)
            mean = np.linalg.norm(windowed_mean(np.nan_to_num(d), ok, width), axis=1)
            colour = PAIR_COLOURS[c % len(PAIR_COLOURS)]
            rms = float(np.sqrt(np.nanmean(mag[ok] ** 2))) if ok.any() else float("nan")
            mark = [f"imu {u} excluded from {excluded[u]:.0f} s" for u in (a, b) if u in excluded]
            ax.plot(t[::step], _positive(mag[::step]), color=colour, lw=0.3, alpha=0.2)
            ax.plot(t, _positive(mean), color=colour, lw=1.1, gid=f"pair:{a}-{b}:{name}",
                    label=f"imu {a} − imu {b}: rms {rms:.3g} {unit}"
                          + (f" ({'; '.join(mark)})" if mark else ""))
        ax.axhline(limit, color="k", ls="--", lw=0.9,
                   label=f"selection threshold {limit:g} {unit} ({opts.redundancy_window_s:g} s mean)")
        for u, t0 in excluded.items():
            ax.axvspan(t0, t[-1] if len(t) else t0, color="red", alpha=0.08, lw=0)
            ax.axvline(t0, color="red", lw=1.2)
            ax.text(t0, 0.98, f" imu {u} excluded", color="red", transform=ax.get_xaxis_transform(),
                    ha="left", va="top", fontsize=9)
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.1)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    ax = axes[2]
    if data["feeding"] is not None and len(data["feeding"]) == len(t):
        ax.step(t, data["feeding"], where="post", color="k", lw=1.0)
    known = sorted(units) + sorted(data["failed"])
    ax.set_yticks([0] + known, ["blend"] + [f"imu {u}" for u in known])
    ax.set_ylim(-0.5, max(known) + 0.5)
    ax.set_ylabel("unit feeding\n/strapdown")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel(_time_label(epoch_utc))
    failed = "; ".join(f"imu {u} not usable: {m}" for u, m in data["failed"].items())
    title = ("Tri-redundant IMU comparison: pairwise differences of the derived body data "
             "(each unit preprocessed alone)")
    sub = data["selection"] or "no /preprocess selection in the file"
    fig.suptitle(f"{title}\nselection: {sub}" + (f"\n{failed}" if failed else ""), fontsize=10)
    fig.tight_layout()
    return fig


# --- single run: key numbers -----------------------------------------------------------

RUN_ROWS = (
    # label, unit, whole-entry key, tracked-arc key
    ("position rms", "m", "pos_rms_m", "tracked_pos_rms_m"),
    ("position max", "m", "pos_max_m", None),
    ("velocity rms", "m/s", "vel_rms_mps", "tracked_vel_rms_mps"),
    ("velocity max", "m/s", "vel_max_mps", None),
    ("attitude rms", "deg", "att_rms_deg", "tracked_att_rms_deg"),
    ("attitude max", "deg", "att_max_deg", None),
    ("formal σ position (rms of RSS 1σ)", "m", "sigma_pos_rms_m", "tracked_sigma_pos_rms_m"),
    ("formal σ velocity (rms of RSS 1σ)", "m/s", "sigma_vel_rms_mps", "tracked_sigma_vel_rms_mps"),
    ("formal σ attitude (rms of RSS 1σ)", "deg", "sigma_att_rms_deg", "tracked_sigma_att_rms_deg"),
    ("within 3σ fraction (pos, vel, att)", "1", "within_3sigma_fraction", None),
    ("within 3σ, position", "1", "within_3sigma_pos", None),
    ("within 3σ, velocity", "1", "within_3sigma_vel", None),
    ("within 3σ, attitude", "1", "within_3sigma_att", None),
)


def _run_tables(summary: dict) -> str:
    sd = summary.get("strapdown") or {}
    html = ['<h2>Key numbers</h2>',
            '<table class="keys" id="strapdown-table"><caption>Derived strapdown data against truth '
            '(3-axis magnitude of the error vector, over the entry)</caption>',
            '<tr><th>quantity</th><th>unit</th><th>rms</th><th>max</th></tr>',
            f'<tr><td>body rate</td><td>deg/s</td>{_cell("strapdown.rate_rms_dps", sd.get("rate_rms_dps"))}'
            f'{_cell("strapdown.rate_max_dps", sd.get("rate_max_dps"))}</tr>',
            f'<tr><td>body acceleration</td><td>mg</td>{_cell("strapdown.accel_rms_mg", sd.get("accel_rms_mg"))}'
            f'{_cell("strapdown.accel_max_mg", sd.get("accel_max_mg"))}</tr>',
            f'<tr><td>samples (in gaps)</td><td>1</td>{_cell("strapdown.samples", sd.get("samples"))}'
            f'{_cell("strapdown.samples_in_gap", sd.get("samples_in_gap"))}</tr>',
            '</table>']
    if "bet" in summary:
        conv = summary.get("converged")
        html += [f'<table class="keys" id="estimate-table"><caption>Estimate, formulation '
                 f'<b>{_esc(summary.get("formulation"))}</b>, against truth (3-axis; tracked arc = first to '
                 f'last accepted radar sample)</caption>',
                 '<tr><th>quantity</th><th>unit</th><th>BET whole entry</th><th>BET tracked arc</th>'
                 '<th>filter whole entry</th><th>filter tracked arc</th></tr>']
        for label, unit, whole, tracked in RUN_ROWS:
            cells = ""
            for name in ("bet", "filter"):
                block = summary.get(name) or {}
                cells += _cell(f"{name}.{whole}", block.get(whole))
                cells += _cell(f"{name}.{tracked}", block.get(tracked)) if tracked else '<td class="na">–</td>'
            html.append(f"<tr><td>{_esc(label)}</td><td>{_esc(unit)}</td>{cells}</tr>")
        html.append("</table>")
        res = summary.get("residuals") or {}
        rejected = ", ".join(f"{k} {v}" for k, v in (res.get("rejected") or {}).items()) or "none"
        html += ['<table class="keys" id="run-table"><caption>Iterations and tracking</caption>',
                 f'<tr><td>iterations</td>{_cell("iterations", summary.get("iterations"))}</tr>',
                 f'<tr><td>converged</td><td class="{"ok" if conv else "bad"}">{_fmt(conv)}</td></tr>',
                 f'<tr><td>tracking rows accepted / offered</td><td class="num">'
                 f'{_fmt(res.get("accepted"))} / {_fmt(res.get("offered"))}</td></tr>',
                 f'<tr><td>rejected</td><td>{_esc(rejected)}</td></tr>',
                 f'<tr><td>unit selection</td><td>{_esc(summary.get("selection"))}</td></tr>',
                 '</table>']
        terms = summary.get("terms") or {}
        if terms:
            html += ['<details><summary>Estimated error terms against the values the sensors drew '
                     '(YAML units)</summary><table class="keys" id="terms-table">',
                     '<tr><th>term</th><th>estimate</th><th>σ</th><th>true</th><th>z</th></tr>']
            for name, t in terms.items():
                row = "".join(f"<td class='num'>{', '.join(_fmt(x, 3) for x in (t.get(k) or []))}</td>"
                              for k in ("estimate", "sigma", "true", "z"))
                html.append(f"<tr><td>{_esc(name)}</td>{row}</tr>")
            html.append("</table></details>")
    else:
        html.append('<p class="note">No estimate in this file (no tracking): strapdown numbers only.</p>')
    return "\n".join(html)


# --- Monte Carlo: key numbers ----------------------------------------------------------

MC_KEYS = (("tracked_pos_rms_m", "tracked-arc position rms", "m"), ("pos_rms_m", "position rms", "m"),
           ("tracked_vel_rms_mps", "tracked-arc velocity rms", "m/s"), ("vel_rms_mps", "velocity rms", "m/s"),
           ("tracked_att_rms_deg", "tracked-arc attitude rms", "deg"), ("att_rms_deg", "attitude rms", "deg"),
           ("within_3sigma_fraction", "within 3σ fraction", "1"))


def _mc_tables(stats: dict) -> str:
    html = ['<h2>Key numbers</h2>',
            '<table class="keys" id="mc-consistency-table"><caption>Consistency over the '
            f'{_fmt(stats.get("runs"))} runs (σ-ratio = Monte Carlo rms error / rms formal σ, 1 for a '
            'consistent estimator; NEES in-band = share of epochs whose average NEES lies in the '
            'two-sided 95 % band)</caption>',
            '<tr><th>quantity</th><th>BET (smoothed)</th><th>filter (forward)</th></tr>',
            f'<tr><td>runs</td>{_cell("runs", stats.get("runs"))}<td class="na">–</td></tr>']
    for g, label in (("pos", "position"), ("vel", "velocity"), ("att", "attitude")):
        html.append(f"<tr><td>σ-ratio {label}</td>{_cell(f'sigma_ratio.{g}', _get(stats, f'sigma_ratio.{g}'))}"
                    f"{_cell(f'filter_sigma_ratio.{g}', _get(stats, f'filter_sigma_ratio.{g}'))}</tr>")
    band = stats.get("nees_band") or [None, None]
    html.append(f"<tr><td>NEES in-band fraction (band {_fmt(band[0])}–{_fmt(band[1])})</td>"
                f"{_cell('nees_in_band_fraction', stats.get('nees_in_band_fraction'))}"
                f"{_cell('filter_nees_in_band_fraction', stats.get('filter_nees_in_band_fraction'))}</tr>")
    for a in ("tracked", "untracked"):
        for g, label in (("pos", "position"), ("vel", "velocity"), ("att", "attitude")):
            html.append(f"<tr><td>{a} arc σ-ratio {label}</td>"
                        f"{_cell(f'arcs.{a}.sigma_ratio.{g}', _get(stats, f'arcs.{a}.sigma_ratio.{g}'))}"
                        f"{_cell(f'filter_arcs.{a}.sigma_ratio.{g}', _get(stats, f'filter_arcs.{a}.sigma_ratio.{g}'))}</tr>")
        html.append(f"<tr><td>{a} arc NEES in-band fraction</td>"
                    f"{_cell(f'arcs.{a}.nees_in_band_fraction', _get(stats, f'arcs.{a}.nees_in_band_fraction'))}"
                    f"{_cell(f'filter_arcs.{a}.nees_in_band_fraction', _get(stats, f'filter_arcs.{a}.nees_in_band_fraction'))}</tr>")
    html.append("</table>")
    html += ['<table class="keys" id="mc-errors-table"><caption>Distribution over the runs of each '
             'run\'s error against truth (3-axis)</caption>',
             '<tr><th>quantity</th><th>unit</th><th>BET mean</th><th>BET p95</th>'
             '<th>filter mean</th><th>filter p95</th></tr>']
    for key, label, unit in MC_KEYS:
        cells = "".join(_cell(f"{name}.{key}.{s}", _get(stats, f"{name}.{key}.{s}"))
                        for name in ("bet", "filter") for s in ("mean", "p95"))
        html.append(f"<tr><td>{_esc(label)}</td><td>{_esc(unit)}</td>{cells}</tr>")
    html.append("</table>")
    return "\n".join(html)


# --- sweep: figure and table -----------------------------------------------------------

UNIT_SUFFIXES = (("_arcsec", "arcsec"), ("_deg_s", "deg/s"), ("_dph", "deg/h"), ("_deg", "deg"),
                 ("_mps", "m/s"), ("_ug", "µg"), ("_ppm", "ppm"), ("_hz", "Hz"), ("_km", "km"),
                 ("_m", "m"), ("_s", "s"), ("_k", "K"))


def sweep_axis(key: str, values: list) -> tuple[list[float | None], str]:
    """The plotted x of each swept value and the axis label: a scalar as is, a vector by
    its magnitude (in degrees when the key ends in ``_arcsec``); None where a value is not
    numeric."""
    leaf = key.rsplit(".", 1)[-1]
    unit = next((u for suffix, u in UNIT_SUFFIXES if leaf.endswith(suffix)), None)
    vector = any(isinstance(v, (list, tuple)) for v in values)
    xs = []
    for v in values:
        try:
            if isinstance(v, bool):
                raise TypeError
            if isinstance(v, (list, tuple)):
                x = float(np.linalg.norm(np.asarray(v, float)))
                if leaf.endswith("_arcsec"):
                    x /= 3600.0
            else:
                x = float(v)
            xs.append(x if np.isfinite(x) else None)
        except (TypeError, ValueError):
            xs.append(None)
    if vector:
        unit = "deg" if leaf.endswith("_arcsec") else unit
        label = f"|{leaf}| (vector magnitude)" + (f", {unit}" if unit else "")
    else:
        label = leaf + (f", {unit}" if unit else "")
    return xs, label


def _set_x_scale(ax, xs: list[float]) -> str:
    """Log x for positive values; symlog (linear near zero) when a value is zero or negative;
    returns a note for the axis label."""
    pos = [x for x in xs if x > 0]
    if xs and all(x > 0 for x in xs):
        ax.set_xscale("log")
        return ""
    if pos:
        linthresh = 10.0 ** np.floor(np.log10(min(pos)))
        ax.set_xscale("symlog", linthresh=linthresh, linscale=0.5)
        return f" (symlog: linear within ±{linthresh:g}, so 0 is shown)"
    return " (linear: no positive value)"


def sweep_figure(sw: dict, epoch_utc: str | None = None):
    """BET (smoothed) position, velocity and attitude rms (whole entry solid, tracked arc
    dashed) against the swept value for each formulation; log axes (symlog x with a zero)."""
    key, values, forms = sw["param"], sw["values"], sw["formulations"]
    xs, xlabel = sweep_axis(key, values)
    categorical = any(x is None for x in xs)
    if categorical:
        xs = list(range(len(values)))
    fig, axes = plt.subplots(3, 1, figsize=(10, 10), sharex=True)
    rows = (("pos_rms_m", "tracked_pos_rms_m", "BET position rms, m"),
            ("vel_rms_mps", "tracked_vel_rms_mps", "BET velocity rms, m/s"),
            ("att_rms_deg", "tracked_att_rms_deg", "BET attitude rms, deg"))
    markers = "osD^v<>"
    for ax, (whole, tracked, label) in zip(axes, rows):
        positive = []
        for i, f in enumerate(forms):
            colour = FORMULATION_COLOURS.get(f, PAIR_COLOURS[i % len(PAIR_COLOURS)])
            # earlier formulations drawn wider and hollow, so identical curves stay visible
            size, width = max(4.0, 10.0 - 3.0 * i), max(1.2, 3.2 - 1.0 * i)
            for k, ls, what in ((whole, "-", "whole entry"), (tracked, "--", "tracked arc")):
                y = np.array([np.nan if (p.get(f) or {}).get(k) is None else float(p[f][k])
                              for p in sw["points"]], float)
                positive += list(y[np.isfinite(y) & (y > 0)])
                ax.plot(xs, _positive(y), ls=ls, marker=markers[i % len(markers)], color=colour,
                        ms=size, lw=width, alpha=0.85, mfc="none" if i < len(forms) - 1 else colour,
                        mew=1.5, label=f"{f}, {what}", gid=f"sweep:{f}:{k}")
        if positive:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.1)
    axes[0].legend(loc="best", fontsize=8, ncol=2)
    if categorical:
        import json
        axes[-1].set_xticks(xs, [json.dumps(v) for v in values], rotation=20)
        note = " (categorical)"
    else:
        note = _set_x_scale(axes[-1], xs)
        if len(set(xs)) <= 8:  # few values: tick exactly at them
            from matplotlib.ticker import NullFormatter, NullLocator
            axes[-1].xaxis.set_minor_locator(NullLocator())
            axes[-1].xaxis.set_minor_formatter(NullFormatter())
            axes[-1].set_xticks(sorted(set(xs)), [_fmt(x) for x in sorted(set(xs))])
    axes[-1].set_xlabel(xlabel + note)
    runs = int(sw.get("runs", 1))
    fig.suptitle(f"Sweep of {key}: BET rms against truth (3-axis), "
                 + ("one run per point" if runs == 1 else f"mean over {runs} runs per point"), fontsize=10)
    fig.tight_layout()
    return fig


SWEEP_COLUMNS = (("pos_rms_m", "pos rms, m"), ("tracked_pos_rms_m", "tracked pos rms, m"),
                 ("vel_rms_mps", "vel rms, m/s"), ("tracked_vel_rms_mps", "tracked vel rms, m/s"),
                 ("att_rms_deg", "att rms, deg"), ("tracked_att_rms_deg", "tracked att rms, deg"),
                 ("within_3sigma_fraction", "within 3σ"))


def _sweep_table(sw: dict) -> str:
    import json
    xs, xlabel = sweep_axis(sw["param"], sw["values"])
    runs = int(sw.get("runs", 1))
    head = "".join(f"<th>{_esc(label)}</th>" for _, label in SWEEP_COLUMNS)
    html = ['<h2>Key numbers</h2>', '<div class="scroll">',
            f'<table class="keys" id="sweep-table"><caption>Sweep points: <code>{_esc(sw["param"])}</code>, '
            f'{len(sw["values"])} values × {len(sw["formulations"])} formulations, '
            + ("one run per point (the scenario's seed)" if runs == 1 else f"mean over {runs} runs") +
            '; BET (smoothed) against truth, 3-axis</caption>',
            f'<tr><th>value</th><th>{_esc(xlabel)}</th><th>formulation</th>{head}'
            '<th>misalignment estimate / true, arcsec</th></tr>']
    for i, (p, x) in enumerate(zip(sw["points"], xs)):
        for j, f in enumerate(sw["formulations"]):
            block = p.get(f) or {}
            cells = "".join(_cell(f"points.{i}.{f}.{k}", block.get(k)) for k, _ in SWEEP_COLUMNS)
            mis = block.get("misalignment") or {}
            vec = lambda v: "[" + ", ".join(f"{x:.0f}" if abs(x) >= 100 else _fmt(x, 3)  # noqa: E731
                                            for x in (v or [])) + "]"
            mis_text = (f"{vec(mis['estimate'])} / {vec(mis.get('true'))}" if mis.get("estimate") else "–")
            first = (f'<td rowspan="{len(sw["formulations"])}"><code>{_esc(json.dumps(p["value"]))}</code></td>'
                     f'<td rowspan="{len(sw["formulations"])}" class="num">{_fmt(x)}</td>') if j == 0 else ""
            html.append(f'<tr class="{"first" if j == 0 else ""}">{first}<td>{_esc(f)}</td>{cells}'
                        f'<td class="vec">{_esc(mis_text)}</td></tr>')
    html.append("</table></div>")
    return "\n".join(html)


# --- the page ----------------------------------------------------------------------------

PAGE_CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1b1f24;
       margin: 0 auto; max-width: 1250px; padding: 1.2em 1.6em 3em; background: #fff; }
h1 { font-size: 1.5em; margin: 0 0 .2em; } h2 { font-size: 1.2em; margin: 1.6em 0 .5em;
     border-bottom: 1px solid #d0d7de; padding-bottom: .2em; }
.meta { color: #57606a; margin: 0 0 .8em; } .meta code { color: #1b1f24; }
pre.cmd { background: #f6f8fa; border: 1px solid #d0d7de; border-radius: 6px; padding: .7em 1em;
          white-space: pre-wrap; word-break: break-all; font-size: 13px; }
table.keys { border-collapse: collapse; margin: .6em 0 1.2em; font-size: 14px; }
table.keys caption { text-align: left; color: #57606a; padding-bottom: .3em; caption-side: top; }
table.keys th, table.keys td { border: 1px solid #d0d7de; padding: .25em .6em; vertical-align: top; }
table.keys th { background: #f6f8fa; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.vec { font-variant-numeric: tabular-nums; font-size: 13px; min-width: 14em; }
div.scroll { overflow-x: auto; }
td.na { color: #8c959f; text-align: center; } td.ok { color: #1a7f37; } td.bad { color: #cf222e; font-weight: bold; }
tr.first td { border-top: 2px solid #8c959f; }
figure { margin: 1.2em 0 2em; } figure img { max-width: 100%; height: auto; border: 1px solid #d0d7de; }
figcaption { color: #57606a; font-size: 14px; margin-top: .3em; } figcaption b { color: #1b1f24; }
.note { color: #9a6700; } nav a { margin-right: 1em; }
pre#image-check { color: #8c959f; font-size: 12px; }
"""

IMAGE_CHECK_JS = """
window.onload = function () {
  var imgs = document.images, broken = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (!imgs[i].complete || imgs[i].naturalWidth === 0) { broken++; }
  }
  document.getElementById("image-check").textContent =
    "image-check: images=" + imgs.length + " broken=" + broken;
};
"""


def _figure_html(png: Path) -> str:
    caption = CAPTIONS.get(png.name)
    if caption is None and png.name.startswith("bet_errors_"):
        f = png.stem[len("bet_errors_"):]
        caption = (f"BET (smoothed, blue, ±3σ shaded) and forward-filter (orange, ±3σ dashed) errors "
                   f"against truth per M50 axis, formulation {f}; tracked arc shaded green.")
    elif caption is None and png.name.startswith("residuals_"):
        f = png.stem[len("residuals_"):]
        caption = (f"Post-fit tracking residuals per kind and station, formulation {f}; rejected rows "
                   f"as red ×, ±3σ of the measurement σ dashed.")
    caption = caption or png.stem
    return (f'<figure id="{_esc(png.stem)}"><a href="{_esc(png.name)}"><img src="{_esc(png.name)}" '
            f'alt="{_esc(caption)}" loading="eager"></a><figcaption><b>{_esc(png.name)}</b>: '
            f'{_esc(caption)}</figcaption></figure>')


def _page(title: str, meta: list[tuple[str, str]], command: str, command_note: str, tables: str,
          figures: list[Path], notes: list[str]) -> str:
    import datetime
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    meta_html = " · ".join(f"{_esc(k)} <code>{_esc(v)}</code>" for k, v in meta if v not in (None, ""))
    nav = " ".join(f'<a href="#{_esc(p.stem)}">{_esc(p.stem)}</a>' for p in figures)
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_esc(title)}</title>", f"<style>{PAGE_CSS}</style>", "</head><body>",
        f"<h1>{_esc(title)}</h1>", f'<p class="meta">{meta_html} · generated {now}</p>',
        "<h2>Command</h2>", f'<pre class="cmd" id="command">{_esc(command)}</pre>',
        f'<p class="note">{_esc(command_note)}</p>' if command_note else "",
        tables,
        *(f'<p class="note">{_esc(n)}</p>' for n in notes),
        "<h2>Figures</h2>", f"<nav>{nav}</nav>" if figures else "<p>No figures.</p>",
        *(_figure_html(p) for p in figures),
        '<pre id="image-check">image-check: pending</pre>',
        f"<script>{IMAGE_CHECK_JS}</script>", "</body></html>", ""])


def _report_kind(f) -> str:
    fmt = _text(f.attrs.get("format"))
    if fmt == MC_FORMAT:
        return "montecarlo"
    if fmt == SWEEP_FORMAT:
        return "sweep"
    return "run"


def _build_report(results: Path, out: Path) -> Path:
    import json

    from estimator.errors import InputError
    from estimator.h5store import open_h5
    with open_h5(results) as f:
        kind = _report_kind(f)
        attrs = {k: f.attrs[k] for k in ("scenario", "scenario_yaml", "seed", "epoch_utc", "runs",
                                         "summary_json", "estimate_summary_json") if k in f.attrs}
        groups = set(f.keys())
    epoch = _text(attrs.get("epoch_utc"))
    meta = [("file", str(results)), ("scenario", _text(attrs.get("scenario"))),
            ("seed", _text(attrs.get("seed"))), ("epoch", epoch)]
    notes: list[str] = []
    sw = None
    if kind == "montecarlo":
        figures = montecarlo_figures(results, out)
        mc = read_montecarlo(results, max_runs=0)
        tables = _mc_tables(mc.statistics)
        title = f"Monte Carlo report: {mc.scenario or results.stem}, N = {mc.n_runs}"
        meta.append(("runs", str(mc.n_runs)))
    elif kind == "sweep":
        from sim.sweep import read_sweep
        try:
            sw = read_sweep(results)
        except (KeyError, ValueError) as exc:
            raise InputError(f"{results}: damaged sweep results file ({exc.__class__.__name__}: {exc})") from None
        figures = [save_figure(sweep_figure(sw, epoch), out / "sweep_rms.png")]
        tables = _sweep_table(sw)
        title = f"Sweep report: {_text(attrs.get('scenario')) or results.stem}, {sw['param']}"
    else:
        if not ({"truth", "estimate", "strapdown", "imu"} & groups):
            raise InputError(f"{results}: not a results file of bet run, bet montecarlo or bet sweep "
                             f"(no /truth, /imu, /strapdown or /estimate)")
        figures = make_figures(results, out)
        data = redundancy_data(results)
        if data is not None and len(data["units"]) >= 2:
            figures.append(save_figure(redundancy_figure(data, epoch), out / "imu_redundancy.png"))
        else:
            notes.append("No tri-redundant IMU comparison: fewer than two usable /imu/N units in the file.")
        text = _text(attrs.get("summary_json") or attrs.get("estimate_summary_json"))
        if text:
            tables = _run_tables(json.loads(text))
        else:
            tables = '<h2>Key numbers</h2><p class="note">The file has no summary_json (not from bet run).</p>'
        title = f"Run report: {_text(attrs.get('scenario')) or results.stem}"
    command, note = _command_for(kind, attrs, results, sw)
    html = _page(title, meta, command, note, tables, figures, notes)
    index = out / "index.html"
    index.write_text(html, encoding="utf-8")
    return index


def make_report(results: str | Path, outdir: str | Path | None = None) -> Path:
    """Write the figures and an ``index.html`` for a results file of ``bet run``, ``bet
    montecarlo`` or ``bet sweep`` into ``outdir`` (default ``results/report/<file stem>``);
    return the path of index.html.

    The folder is built as a temporary sibling and renamed into place when complete (an
    existing report there is replaced); on any error nothing of it is left behind and an
    existing report is kept. Single run: Figs. 3–8, the BET error and residual figures,
    the tri-redundant IMU comparison and the key numbers of ``summary_json``; Monte Carlo:
    the envelope and NEES figures and the ``statistics_json`` numbers; sweep: the BET rms
    against the swept value and a table of the points. The page shows the command that
    produced the file; its inline script writes ``images=N broken=M`` into
    ``<pre id="image-check">`` after the page has loaded.
    """
    import shutil

    from estimator.errors import InputError
    results = Path(results)
    if not results.is_file():
        raise InputError(f"{results}: no such results file")
    out = Path(outdir) if outdir is not None else Path("results") / "report" / results.stem
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    old = out.with_name(f".{out.name}.{os.getpid()}.old")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        _build_report(results, tmp)
        if out.exists():
            if not out.is_dir():
                raise InputError(f"{out}: exists and is not a folder")
            os.replace(out, old)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not out.exists():
            os.replace(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)
    return out / "index.html"
