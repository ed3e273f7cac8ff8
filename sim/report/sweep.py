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
    """The plotted x of each swept value and the axis label. A scalar as is; a vector whose
    components are equal in size (``[36, 36, 36]``: the same value on every axis) by that
    per-axis value, any other vector by its magnitude; an ``_arcsec`` value in degrees (the
    unit the study is read in). None where a value is not numeric."""
    leaf = key.rsplit(".", 1)[-1]
    suffix, unit = next(((s, u) for s, u in UNIT_SUFFIXES if leaf.endswith(s)), ("", None))
    name = leaf.removesuffix(suffix) if suffix else leaf
    scale = 1.0 / 3600.0 if suffix == "_arcsec" else 1.0
    unit = "deg" if suffix == "_arcsec" else unit
    xs, axis_values, vector = [], [], False
    for v in values:
        try:
            if isinstance(v, bool):
                raise TypeError
            if isinstance(v, (list, tuple)):
                vector = True
                a = np.abs(np.asarray(v, float))
                axis_values.append(float(a.flat[0]) * scale if a.size and np.all(a == a.flat[0]) else None)
                x = float(np.linalg.norm(a))
            else:
                axis_values.append(None)
                x = float(v)
            xs.append(x * scale if np.isfinite(x) else None)
        except (TypeError, ValueError):
            xs.append(None)
            axis_values.append(None)
    per_axis = vector and all(x is not None for x in axis_values)
    if per_axis:                             # every vector the same size on each axis
        xs = axis_values
        label = f"{name} per axis"
    elif vector:
        label = f"|{name}| (vector magnitude)"
    else:
        label = name
    return xs, label + (f", {unit}" if unit else "")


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


def _fit_x(ax, xs: list[float], pad: float = 0.04) -> None:
    """x limits from the first to the last point plus ``pad`` of the span in the axis's own
    (log / symlog) coordinates: matplotlib's autoscale would reach far into the negative
    side of a symlog axis, leaving the part left of a first point at 0 empty."""
    transform = ax.xaxis.get_transform()
    lo, hi = transform.transform(np.array([min(xs), max(xs)], float))
    span = (hi - lo) or 1.0
    ax.set_xlim(*transform.inverted().transform(np.array([lo - pad * span, hi + pad * span])))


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
            ("att_rms_arcsec", "tracked_att_rms_arcsec", "BET attitude rms, arcsec"))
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
        _fit_x(axes[-1], xs)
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
