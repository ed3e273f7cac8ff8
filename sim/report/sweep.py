"""The sweep figure of a ``bet sweep`` results file: BET rms against the swept value, per
formulation (sweep_rms.png)."""

from __future__ import annotations

import numpy as np

from sim.report.formatting import fmt
from sim.report.plotting import FORMULATION_COLOURS, PAIR_COLOURS, plt, positive


SWEEP_FORMAT = "bet-sweep-1"
"""The root ``format`` attribute of a sweep results file (``sim.sweep.FORMAT``)."""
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
        drawn = []
        for i, f in enumerate(forms):
            colour = FORMULATION_COLOURS.get(f, PAIR_COLOURS[i % len(PAIR_COLOURS)])
            # earlier formulations drawn wider and hollow, so identical curves stay visible
            size, width = max(4.0, 10.0 - 3.0 * i), max(1.2, 3.2 - 1.0 * i)
            for k, ls, what in ((whole, "-", "whole entry"), (tracked, "--", "tracked arc")):
                y = np.array([np.nan if (p.get(f) or {}).get(k) is None else float(p[f][k])
                              for p in sw["points"]], float)
                drawn += list(y[np.isfinite(y) & (y > 0)])
                ax.plot(xs, positive(y), ls=ls, marker=markers[i % len(markers)], color=colour,
                        ms=size, lw=width, alpha=0.85, mfc="none" if i < len(forms) - 1 else colour,
                        mew=1.5, label=f"{f}, {what}", gid=f"sweep:{f}:{k}")
        if drawn:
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
            axes[-1].set_xticks(sorted(set(xs)), [fmt(x) for x in sorted(set(xs))])
    axes[-1].set_xlabel(xlabel + note)
    runs = int(sw.get("runs", 1))
    fig.suptitle(f"Sweep of {key}: BET rms against truth (3-axis), "
                 + ("one run per point" if runs == 1 else f"mean over {runs} runs per point"), fontsize=10)
    fig.tight_layout()
    return fig
