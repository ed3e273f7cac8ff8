"""The report: the figures of a results file and an ``index.html`` a reviewer opens (the
command that produced the file, its key numbers, every figure with its caption). The
page's style sheet and image check are the package data files page.css and
image_check.js."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from sim.report.figures import make_figures
from sim.report.formatting import attr_text, esc
from sim.report.montecarlo import MC_FORMAT, montecarlo_figures, read_montecarlo
from sim.report.plotting import save_figure
from sim.report.redundancy import redundancy_data, redundancy_figure
from sim.report.sweep import SWEEP_FORMAT, sweep_figure
from sim.report.tables import mc_tables, run_tables, sweep_table


REPO_ROOT = Path(__file__).resolve().parents[2]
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
    arg, flags, note = scenario_command(attr_text(attrs.get("scenario")), attr_text(attrs.get("scenario_yaml")))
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


def page_asset(name: str) -> str:
    """The text of one of the page's package data files (page.css, image_check.js)."""
    return resources.files("sim.report").joinpath(name).read_text(encoding="utf-8")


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
    return (f'<figure id="{esc(png.stem)}"><a href="{esc(png.name)}"><img src="{esc(png.name)}" '
            f'alt="{esc(caption)}" loading="eager"></a><figcaption><b>{esc(png.name)}</b>: '
            f'{esc(caption)}</figcaption></figure>')


def _page(title: str, meta: list[tuple[str, str]], command: str, command_note: str, tables: str,
          figures: list[Path], notes: list[str]) -> str:
    import datetime
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    meta_html = " · ".join(f"{esc(k)} <code>{esc(v)}</code>" for k, v in meta if v not in (None, ""))
    nav = " ".join(f'<a href="#{esc(p.stem)}">{esc(p.stem)}</a>' for p in figures)
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(title)}</title>", f"<style>\n{page_asset('page.css')}</style>", "</head><body>",
        f"<h1>{esc(title)}</h1>", f'<p class="meta">{meta_html} · generated {now}</p>',
        "<h2>Command</h2>", f'<pre class="cmd" id="command">{esc(command)}</pre>',
        f'<p class="note">{esc(command_note)}</p>' if command_note else "",
        tables,
        *(f'<p class="note">{esc(n)}</p>' for n in notes),
        "<h2>Figures</h2>", f"<nav>{nav}</nav>" if figures else "<p>No figures.</p>",
        *(_figure_html(p) for p in figures),
        '<pre id="image-check" hidden>image-check: pending</pre>',   # for the browser test, not the reader
        f"<script>\n{page_asset('image_check.js')}</script>", "</body></html>", ""])


def _report_kind(f) -> str:
    fmt = attr_text(f.attrs.get("format"))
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
    epoch = attr_text(attrs.get("epoch_utc"))
    meta = [("file", str(results)), ("scenario", attr_text(attrs.get("scenario"))),
            ("seed", attr_text(attrs.get("seed"))), ("epoch", epoch)]
    notes: list[str] = []
    sw = None
    if kind == "montecarlo":
        figures = montecarlo_figures(results, out)
        mc = read_montecarlo(results, max_runs=0)
        tables = mc_tables(mc.statistics)
        title = f"Monte Carlo report: {mc.scenario or results.stem}, N = {mc.n_runs}"
        meta.append(("runs", str(mc.n_runs)))
    elif kind == "sweep":
        from sim.sweep import read_sweep
        try:
            sw = read_sweep(results)
        except (KeyError, ValueError) as exc:
            raise InputError(f"{results}: damaged sweep results file ({exc.__class__.__name__}: {exc})") from None
        figures = [save_figure(sweep_figure(sw, epoch), out / "sweep_rms.png")]
        tables = sweep_table(sw)
        title = f"Sweep report: {attr_text(attrs.get('scenario')) or results.stem}, {sw['param']}"
    else:
        if not ({"truth", "estimate", "strapdown", "imu"} & groups):
            raise InputError(f"{results}: not a results file of bet run, bet montecarlo or bet sweep "
                             f"(no /truth, /imu, /strapdown or /estimate)")
        figures = make_figures(results, out)
        if "truth" not in groups:
            notes.append("No /truth in this file (flight data): the figures show the data without a "
                         "truth overlay and the BET's 3σ instead of its errors; where a caption names "
                         "the truth, it is not drawn.")
        data = redundancy_data(results)
        if data is not None and len(data["units"]) >= 2:
            figures.append(save_figure(redundancy_figure(data, epoch), out / "imu_redundancy.png"))
        else:
            notes.append("No tri-redundant IMU comparison: fewer than two usable /imu/N units in the file.")
        text = attr_text(attrs.get("summary_json") or attrs.get("estimate_summary_json"))
        if text:
            tables = run_tables(json.loads(text))
        else:
            tables = '<h2>Key numbers</h2><p class="note">The file has no summary_json (not from bet run).</p>'
        title = f"Run report: {attr_text(attrs.get('scenario')) or results.stem}"
    command, note = _command_for(kind, attrs, results, sw)
    html = _page(title, meta, command, note, tables, figures, notes)
    index = out / "index.html"
    index.write_text(html, encoding="utf-8")
    return index


def make_report(results: str | Path, outdir: str | Path | None = None, force: bool = False) -> Path:
    """Write the figures and an ``index.html`` for a results file of ``bet run``, ``bet
    montecarlo`` or ``bet sweep`` into ``outdir`` (default ``results/report/<file stem>``);
    return the path of index.html.

    The report's files are built in a temporary folder and moved into ``outdir`` when
    complete (sim.output_safety: only the report's own files are written or replaced, a
    folder holding anything else is refused unless ``force``); on any error nothing of it
    is left behind and an existing report is kept. Single run: Figs. 3–8, the BET error and residual figures,
    the tri-redundant IMU comparison and the key numbers of ``summary_json``; Monte Carlo:
    the envelope and NEES figures and the ``statistics_json`` numbers; sweep: the BET rms
    against the swept value and a table of the points. The page shows the command that
    produced the file; its inline script writes ``images=N broken=M`` into
    ``<pre id="image-check" hidden>`` after the page has loaded (machinery for the browser
    test, never shown to the reader).
    """
    from estimator.errors import InputError
    from sim.output_safety import check_report_folder, write_report_folder
    results = Path(results)
    if not results.is_file():
        raise InputError(f"{results}: no such results file")
    out = Path(outdir) if outdir is not None else Path("results") / "report" / results.stem
    check_report_folder(out, force)
    write_report_folder(out, lambda tmp: _build_report(results, tmp), keep=[results])
    return out / "index.html"
