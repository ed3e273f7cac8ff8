"""The paper's Figs. 3–8, reproduced from a results file, each with truth overlaid.

Fig. 3  rates and body accelerations over the entry
Fig. 4  first roll reversal close-up (60 s)
Fig. 5  ACIP (thinned to 50 Hz) over the same window
Fig. 6  IMU − ACIP differences with μ and σ printed
Fig. 7  quantization in a quiescent stretch (t = 10–40 s)
Fig. 8  differences caused by a 7 s gap during the first reversal

(sim.report.paper: the paper's figures; the others are in the modules beside it.)"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sim.report.plotting import DPS, G0, plt, save_figure, time_label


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
        truth = Truth.from_h5(f) if "truth" in f else None      # flight data: none
        acip = AcipData.from_h5(f) if "acip" in f else None
        imu = {n: PlatformData.from_h5(f, n) for n in PlatformData.units_in(f)}
        scenario = (yaml.safe_load(f.attrs["scenario_yaml"]) if "scenario_yaml" in f.attrs
                    else {"epoch_utc": str(f.attrs.get("epoch_utc", "")) or None})
        options = (PreprocessOptions.model_validate_json(f["preprocess"].attrs["options_json"])
                   if "preprocess" in f else PreprocessOptions())
        if "strapdown" in f or not imu:
            strapdown = StrapdownData.from_h5(f)
        else:                                  # e.g. bet import: preprocessed as bet estimate does
            from estimator.preprocess import preprocess
            strapdown = preprocess(list(imu.values()), options).strapdown
    return truth, strapdown, acip, imu, scenario, options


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
    reversals = scenario.get("truth", {}).get("bank", {}).get("reversal_times_s")
    if not reversals and truth is not None:
        reversals = [float(truth.t[len(truth.t) // 2])]
    if not reversals:                          # flight data: the first roll above half the largest rate
        roll = np.abs(strapdown.w_body[:, 0])
        reversals = [float(strapdown.t[np.argmax(roll > 0.5 * roll.max())])]
    return FigurePlan(strapdown.t, imu, _unit(data), sorted(reversals), window_s, gap_s)


def figure_plan(results: str | Path, window_s=None, gap_s=None) -> FigurePlan:
    """The :class:`FigurePlan` :func:`paper_figures` follows for a results file."""
    return _plan(_read_results(Path(results)), window_s, gap_s)


def _present(*series, f=lambda s: s) -> list:
    """The series that exist (no truth in flight data), each through ``f``."""
    return [f(s) for s in series if s is not None]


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
    xlabel = time_label(scenario.get("epoch_utc"))
    plan, unit = _plan(data, window_s, gap_s), _unit(data)
    for name, why in plan.skipped.items():
        if name == "fig5" or name == "fig6":
            continue
        names = "fig4, fig5, fig6" if name == "fig4" else name
        warnings.warn(f"{names} not drawn: {why}", stacklevel=2)
    truth_s = None if truth is None else Series("truth (JSBSim)", truth.t, truth.w_body, truth.f_body,
                                                 dict(color="k", lw=0.8, ls="--"))
    if truth is None and plan.gap is not None and plan.gap_in_file:
        warnings.warn("fig8 not drawn: the lost samples of the file's gap are not in the file and "
                      "there is no /truth to compare with", stacklevel=2)
        plan.gap = None
    imu_s = Series(f"IMU-derived, {options.smoothing} smoothing", strapdown.t, strapdown.w_body,
                   strapdown.f_body, dict(color="tab:blue", lw=1.0))
    all6 = [("w", 0), ("w", 1), ("w", 2), ("f", 0), ("f", 1), ("f", 2)]
    out = [figure_channels(outdir / "fig3.png", "Fig. 3  Dynamic data over the entry",
                           _present(imu_s, truth_s), all6, xlabel=xlabel)]
    if plan.window is not None:
        w = lambda s: _window(s, *plan.window)  # noqa: E731
        out.append(figure_channels(outdir / "fig4.png", "Fig. 4  IMU-derived data, first roll reversal",
                                   _present(imu_s, truth_s, f=w), [("w", 0), ("f", 0)], xlabel=xlabel))
        if acip is not None:
            acip50 = thin(acip, 50.0)
            acip_s = Series("ACIP, thinned 50 Hz", acip50.t, acip50.w_body, acip50.f_body,
                            dict(color="tab:orange", lw=0.7))
            out.append(figure_channels(outdir / "fig5.png", "Fig. 5  ACIP data, first roll reversal",
                                       _present(acip_s, truth_s, f=w), [("w", 0), ("f", 0)], xlabel=xlabel))
            d = difference(strapdown, acip, window=plan.window)
            diff_s = Series("IMU − ACIP", d.t, d.dw, d.df, dict(color="tab:red", lw=0.7))
            out.append(figure_channels(
                outdir / "fig6.png", "Fig. 6  IMU minus ACIP, first roll reversal", [diff_s],
                [("w", 0), ("f", 0)], xlabel=xlabel,
                stats=[mu_sigma_text(d.dw[:, 0], DPS, "deg/s"), mu_sigma_text(d.df[:, 0], 1 / G0, "g")]))
    if plan.quiet is not None:
        q = lambda s: _window(s, *plan.quiet)  # noqa: E731
        out.append(figure_channels(outdir / "fig7.png", "Fig. 7  Quantization in quiescent flight",
                                   _present(imu_s, truth_s, f=q), [("w", 2), ("f", 0)], xlabel=xlabel))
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
