"""The single-run estimate figures, for every formulation ``F`` under ``/estimate/``:

bet_errors_F.png  BET (smoothed) and forward-filter errors against truth, ±3σ
residuals_F.png   the post-fit tracking residuals per kind and station, rejected rows marked"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.report.plotting import BET_STYLE, ERROR_ROWS, FILTER_STYLE, plt, save_figure, time_label


RESIDUAL_KINDS = {"range": ("Range", "m", 1.0), "azimuth": ("Azimuth", "mrad", 1e3),
                  "elevation": ("Elevation", "mrad", 1e3), "range_rate": ("Range rate", "m/s", 1.0)}
"""Tracking kind → (panel label, plotted unit, SI → unit factor), in panel order."""
TRACKED_STYLE = dict(color="tab:green", alpha=0.08)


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
        ax.set_xlabel(time_label(epoch_utc))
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
    axes[-1].set_xlabel(time_label(epoch_utc))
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
