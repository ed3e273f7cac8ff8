"""The tri-redundant IMU comparison of a single-run file (imu_redundancy.png): each unit
preprocessed alone, the pairwise differences against the unit selection's thresholds."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.report.formatting import attr_text
from sim.report.plotting import DPS, G0, PAIR_COLOURS, plt, positive, time_label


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
            selection = attr_text(f["preprocess"].attrs.get("selection")) or ""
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
            ax.plot(t[::step], positive(mag[::step]), color=colour, lw=0.3, alpha=0.2)
            ax.plot(t, positive(mean), color=colour, lw=1.1, gid=f"pair:{a}-{b}:{name}",
                    label=f"imu {a} − imu {b}: rms {rms:.3g} {unit}"
                          + (f" ({'; '.join(mark)})" if mark else ""))
        ax.axhline(limit, color="k", ls="--", lw=0.9,
                   label=f"selection threshold {limit:g} {unit}, on the {opts.redundancy_window_s:g} s mean")
        ax.text(0.01, 0.97, f"bold: {opts.redundancy_window_s:g} s mean, what the threshold (dashed) "
                f"applies to;\nfaint: per sample, not compared with the threshold", transform=ax.transAxes,
                ha="left", va="top", fontsize=8, bbox=dict(boxstyle="round", fc="white", alpha=0.85),
                gid=f"threshold_note:{name}")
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
    ax.set_xlabel(time_label(epoch_utc))
    failed = "; ".join(f"imu {u} not usable: {m}" for u, m in data["failed"].items())
    title = ("Tri-redundant IMU comparison: pairwise differences of the derived body data "
             "(each unit preprocessed alone)")
    sub = data["selection"] or "no /preprocess selection in the file"
    fig.suptitle(f"{title}\nselection: {sub}" + (f"\n{failed}" if failed else ""), fontsize=10)
    fig.tight_layout()
    return fig
