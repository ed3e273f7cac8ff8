"""The key-number tables of the report page: single run, Monte Carlo, sweep."""

from __future__ import annotations

from sim.report.formatting import cell, esc, fmt, get_dotted
from sim.report.sweep import sweep_axis


RUN_ROWS = (
    # label, unit, whole-entry key, tracked-arc key
    ("position rms", "m", "pos_rms_m", "tracked_pos_rms_m"),
    ("position max", "m", "pos_max_m", None),
    ("velocity rms", "m/s", "vel_rms_mps", "tracked_vel_rms_mps"),
    ("velocity max", "m/s", "vel_max_mps", None),
    ("attitude rms", "arcsec", "att_rms_arcsec", "tracked_att_rms_arcsec"),
    ("attitude max", "arcsec", "att_max_arcsec", None),
    ("formal σ position (rms of RSS 1σ)", "m", "sigma_pos_rms_m", "tracked_sigma_pos_rms_m"),
    ("formal σ velocity (rms of RSS 1σ)", "m/s", "sigma_vel_rms_mps", "tracked_sigma_vel_rms_mps"),
    ("formal σ attitude (rms of RSS 1σ)", "arcsec", "sigma_att_rms_arcsec", "tracked_sigma_att_rms_arcsec"),
    ("within 3σ fraction (pos, vel, att)", "1", "within_3sigma_fraction", None),
    ("within 3σ, position", "1", "within_3sigma_pos", None),
    ("within 3σ, velocity", "1", "within_3sigma_vel", None),
    ("within 3σ, attitude", "1", "within_3sigma_att", None),
)


def run_tables(summary: dict) -> str:
    sd = summary.get("strapdown") or {}
    html = ['<h2>Key numbers</h2>']
    if sd or "formulation" not in summary:           # bet estimate without /truth: no strapdown score
        html += [
            '<table class="keys" id="strapdown-table"><caption>Derived strapdown data against truth '
            '(3-axis magnitude of the error vector, over the entry)</caption>',
            '<tr><th>quantity</th><th>unit</th><th>rms</th><th>max</th></tr>',
            f'<tr><td>body rate</td><td>deg/s</td>{cell("strapdown.rate_rms_dps", sd.get("rate_rms_dps"))}'
            f'{cell("strapdown.rate_max_dps", sd.get("rate_max_dps"))}</tr>',
            f'<tr><td>body acceleration</td><td>mg</td>{cell("strapdown.accel_rms_mg", sd.get("accel_rms_mg"))}'
            f'{cell("strapdown.accel_max_mg", sd.get("accel_max_mg"))}</tr>',
            f'<tr><td>samples (in gaps)</td><td>1</td>{cell("strapdown.samples", sd.get("samples"))}'
            f'{cell("strapdown.samples_in_gap", sd.get("samples_in_gap"))}</tr>',
            '</table>']
    if "formulation" in summary:
        conv = summary.get("converged")
    if "bet" in summary:
        html += [f'<table class="keys" id="estimate-table"><caption>Estimate, formulation '
                 f'<b>{esc(summary.get("formulation"))}</b>, against truth (3-axis; tracked arc = first to '
                 f'last accepted radar sample)</caption>',
                 '<tr><th>quantity</th><th>unit</th><th>BET whole entry</th><th>BET tracked arc</th>'
                 '<th>filter whole entry</th><th>filter tracked arc</th></tr>']
        for label, unit, whole, tracked in RUN_ROWS:
            cells = ""
            for name in ("bet", "filter"):
                block = summary.get(name) or {}
                cells += cell(f"{name}.{whole}", block.get(whole))
                cells += cell(f"{name}.{tracked}", block.get(tracked)) if tracked else '<td class="na">–</td>'
            html.append(f"<tr><td>{esc(label)}</td><td>{esc(unit)}</td>{cells}</tr>")
        html.append("</table>")
    if "formulation" in summary:
        if "bet" not in summary:
            html.append(f'<p class="note">Estimate, formulation <b>{esc(summary.get("formulation"))}</b>: '
                        'no /truth in the file, so no error against truth (flight data); the figures show '
                        'the formal σ and the residuals.</p>')
        init = summary.get("initial_state") or {}
        res = summary.get("residuals") or {}
        rejected = ", ".join(f"{k} {v}" for k, v in (res.get("rejected") or {}).items()) or "none"
        html += ['<table class="keys" id="run-table"><caption>Iterations and tracking</caption>',
                 f'<tr><td>iterations</td>{cell("iterations", summary.get("iterations"))}</tr>',
                 f'<tr><td>converged</td><td class="{"ok" if conv else "bad"}">{fmt(conv)}</td></tr>',
                 f'<tr><td>tracking rows accepted / offered</td><td class="num">'
                 f'{fmt(res.get("accepted"))} / {fmt(res.get("offered"))}</td></tr>',
                 f'<tr><td>rejected</td><td>{esc(rejected)}</td></tr>',
                 f'<tr><td>unit selection</td><td>{esc(summary.get("selection"))}</td></tr>',
                 f'<tr><td>initial state</td><td>{esc(init.get("source", "–"))}</td></tr>',
                 '</table>']
        terms = summary.get("terms") or {}
        if terms:
            html += ['<details><summary>Estimated error terms against the values the sensors drew '
                     '(YAML units)</summary><table class="keys" id="terms-table">',
                     '<tr><th>term</th><th>estimate</th><th>σ</th><th>true</th><th>z</th></tr>']
            for name, t in terms.items():
                row = "".join(f"<td class='num'>{', '.join(fmt(x, 3) for x in (t.get(k) or []))}</td>"
                              for k in ("estimate", "sigma", "true", "z"))
                html.append(f"<tr><td>{esc(name)}</td>{row}</tr>")
            html.append("</table></details>")
    else:
        html.append('<p class="note">No estimate in this file (no tracking): strapdown numbers only.</p>')
    return "\n".join(html)


MC_KEYS = (("tracked_pos_rms_m", "tracked-arc position rms", "m"), ("pos_rms_m", "position rms", "m"),
           ("tracked_vel_rms_mps", "tracked-arc velocity rms", "m/s"), ("vel_rms_mps", "velocity rms", "m/s"),
           ("tracked_att_rms_arcsec", "tracked-arc attitude rms", "arcsec"), ("att_rms_arcsec", "attitude rms", "arcsec"),
           ("within_3sigma_fraction", "within 3σ fraction", "1"))


def mc_tables(stats: dict) -> str:
    html = ['<h2>Key numbers</h2>',
            '<table class="keys" id="mc-consistency-table"><caption>Consistency over the '
            f'{fmt(stats.get("runs"))} runs (σ-ratio = Monte Carlo rms error / rms formal σ, 1 for a '
            'consistent estimator; NEES in-band = share of epochs whose average NEES lies in the '
            'two-sided 95 % band)</caption>',
            '<tr><th>quantity</th><th>BET (smoothed)</th><th>filter (forward)</th></tr>',
            f'<tr><td>runs</td>{cell("runs", stats.get("runs"))}<td class="na">–</td></tr>']
    for g, label in (("pos", "position"), ("vel", "velocity"), ("att", "attitude")):
        html.append(f"<tr><td>σ-ratio {label}</td>{cell(f'sigma_ratio.{g}', get_dotted(stats, f'sigma_ratio.{g}'))}"
                    f"{cell(f'filter_sigma_ratio.{g}', get_dotted(stats, f'filter_sigma_ratio.{g}'))}</tr>")
    band = stats.get("nees_band") or [None, None]
    html.append(f"<tr><td>NEES in-band fraction (band {fmt(band[0])}–{fmt(band[1])})</td>"
                f"{cell('nees_in_band_fraction', stats.get('nees_in_band_fraction'))}"
                f"{cell('filter_nees_in_band_fraction', stats.get('filter_nees_in_band_fraction'))}</tr>")
    for a in ("tracked", "untracked"):
        for g, label in (("pos", "position"), ("vel", "velocity"), ("att", "attitude")):
            html.append(f"<tr><td>{a} arc σ-ratio {label}</td>"
                        f"{cell(f'arcs.{a}.sigma_ratio.{g}', get_dotted(stats, f'arcs.{a}.sigma_ratio.{g}'))}"
                        f"{cell(f'filter_arcs.{a}.sigma_ratio.{g}', get_dotted(stats, f'filter_arcs.{a}.sigma_ratio.{g}'))}</tr>")
        html.append(f"<tr><td>{a} arc NEES in-band fraction</td>"
                    f"{cell(f'arcs.{a}.nees_in_band_fraction', get_dotted(stats, f'arcs.{a}.nees_in_band_fraction'))}"
                    f"{cell(f'filter_arcs.{a}.nees_in_band_fraction', get_dotted(stats, f'filter_arcs.{a}.nees_in_band_fraction'))}</tr>")
        html.append(f"<tr><td>{a} arc NEES mean − 9 in standard errors (runs as the samples)</td>"
                    f"{cell(f'arcs.{a}.nees_mean_z', get_dotted(stats, f'arcs.{a}.nees_mean_z'))}"
                    f"{cell(f'filter_arcs.{a}.nees_mean_z', get_dotted(stats, f'filter_arcs.{a}.nees_mean_z'))}</tr>")
    html.append("</table>")
    html += ['<table class="keys" id="mc-errors-table"><caption>Distribution over the runs of each '
             'run\'s error against truth (3-axis)</caption>',
             '<tr><th>quantity</th><th>unit</th><th>BET mean</th><th>BET p95</th>'
             '<th>filter mean</th><th>filter p95</th></tr>']
    for key, label, unit in MC_KEYS:
        cells = "".join(cell(f"{name}.{key}.{s}", get_dotted(stats, f"{name}.{key}.{s}"))
                        for name in ("bet", "filter") for s in ("mean", "p95"))
        html.append(f"<tr><td>{esc(label)}</td><td>{esc(unit)}</td>{cells}</tr>")
    html.append("</table>")
    return "\n".join(html)


SWEEP_COLUMNS = (("pos_rms_m", "pos rms, m"), ("tracked_pos_rms_m", "tracked pos rms, m"),
                 ("vel_rms_mps", "vel rms, m/s"), ("tracked_vel_rms_mps", "tracked vel rms, m/s"),
                 ("att_rms_arcsec", "att rms, arcsec"), ("tracked_att_rms_arcsec", "tracked att rms, arcsec"),
                 ("within_3sigma_fraction", "within 3σ"))


def sweep_table(sw: dict) -> str:
    import json
    xs, xlabel = sweep_axis(sw["param"], sw["values"])
    runs = int(sw.get("runs", 1))
    head = "".join(f"<th>{esc(label)}</th>" for _, label in SWEEP_COLUMNS)
    html = ['<h2>Key numbers</h2>', '<div class="scroll">',
            f'<table class="keys" id="sweep-table"><caption>Sweep points: <code>{esc(sw["param"])}</code>, '
            f'{len(sw["values"])} values × {len(sw["formulations"])} formulations, '
            + ("one run per point (the scenario's seed)" if runs == 1 else f"mean over {runs} runs") +
            '; BET (smoothed) against truth, 3-axis</caption>',
            f'<tr><th>value</th><th>{esc(xlabel)}</th><th>formulation</th>{head}'
            '<th>misalignment estimate / true, arcsec</th></tr>']
    for i, (p, x) in enumerate(zip(sw["points"], xs)):
        for j, f in enumerate(sw["formulations"]):
            block = p.get(f) or {}
            cells = "".join(cell(f"points.{i}.{f}.{k}", block.get(k)) for k, _ in SWEEP_COLUMNS)
            mis = block.get("misalignment") or {}
            vec = lambda v: "[" + ", ".join(f"{x:.0f}" if abs(x) >= 100 else fmt(x, 3)  # noqa: E731
                                            for x in (v or [])) + "]"
            mis_text = (f"{vec(mis['estimate'])} / {vec(mis.get('true'))}" if mis.get("estimate") else "–")
            first = (f'<td rowspan="{len(sw["formulations"])}"><code>{esc(json.dumps(p["value"]))}</code></td>'
                     f'<td rowspan="{len(sw["formulations"])}" class="num">{fmt(x)}</td>') if j == 0 else ""
            html.append(f'<tr class="{"first" if j == 0 else ""}">{first}<td>{esc(f)}</td>{cells}'
                        f'<td class="vec">{esc(mis_text)}</td></tr>')
    html.append("</table></div>")
    return "\n".join(html)
