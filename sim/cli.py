"""The ``bet`` command line. Every command that takes a scenario accepts ``--set k=v``.

Bad input ends with one line on stderr naming the file and field, and exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from estimator.errors import InputError


def _scenario(args):
    from sim.scenario import load_scenario
    return load_scenario(args.scenario, args.set or ())


def _default_output(args, scenario, suffix: str = "") -> Path:
    """``results/<scenario><suffix>.h5``; with ``--set`` overrides that change the scenario
    ``results/<scenario>-<digest><suffix>.h5`` (sim.scenario.output_stem), so a study never
    overwrites the baseline's results. The hashed name is announced on stderr on success."""
    from sim.scenario import output_stem
    stem = output_stem(args.scenario, args.set or (), scenario)
    path = Path("results") / f"{stem}{suffix}.h5"
    if stem != scenario.name:
        args.notes.append(f"bet: output: {path} (default name for these --set overrides; -o names another)")
    return path


def _output(output, *inputs, flag: str = "-o", directory: bool = False) -> Path:
    """The checked output location (before any work): never an input, writable (h5store.check_output)."""
    from estimator.h5store import check_output
    return check_output(output, inputs, flag=flag, directory=directory)


def _finite_json(value):
    """``value`` with every NaN/±inf float replaced by None (JSON has no NaN: printed as null)."""
    import math
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_json(v) for v in value]
    return value


def _dumps(value) -> str:
    """One JSON object for stdout: strict JSON (non-finite numbers as null)."""
    import json
    return json.dumps(_finite_json(value), allow_nan=False)


def cmd_validate(args) -> int:
    scenario = _scenario(args)
    if args.print:
        print(scenario.to_yaml(), end="")
    else:
        print(f"{args.scenario}: ok ({scenario.name})")
    return 0


def cmd_truth(args) -> int:
    from sim.results import results_file
    from sim.truth import fly
    scenario = _scenario(args)
    _output(args.output, args.scenario)
    truth = fly(scenario)
    with results_file(args.output, scenario) as f:
        truth.to_h5(f)
    print(f"wrote {args.output}: {len(truth.t)} samples, t = {truth.t[0]:.2f}…{truth.t[-1]:.2f} s")
    return 0


def cmd_sense(args) -> int:
    from estimator.h5store import open_h5
    from sim.results import results_file
    from sim.sensors import sense
    from sim.truth import Truth
    scenario = _scenario(args)
    _output(args.output, args.scenario, args.truth)
    with open_h5(args.truth) as f:
        epoch = f.attrs.get("epoch_utc")
        if epoch is not None and str(epoch) != scenario.epoch_utc:
            raise InputError(f"{args.scenario}: epoch_utc {scenario.epoch_utc} differs from "
                             f"{args.truth}'s {epoch!s}")
        truth = Truth.from_h5(f)
    sensors = sense(scenario, truth)
    with results_file(args.output, scenario) as f:
        sensors.to_h5(f)
    parts = [f"imu {r.unit}: {len(r.t)} samples ({int((~r.valid).sum())} invalid)" for r in sensors.imu]
    if sensors.acip is not None:
        parts.append(f"acip: {len(sensors.acip.t)} samples")
    if sensors.tracking is not None:
        parts.append(f"tracking: {len(sensors.tracking.t)} measurements")
    print(f"wrote {args.output}: " + "; ".join(parts))
    return 0


def cmd_preprocess(args) -> int:
    import yaml
    from estimator.preprocess import options_from, preprocess_file
    _output(args.output, args.sensors)
    fields = {}
    for assignment in args.option or ():
        if "=" not in assignment:
            raise InputError(f"--option {assignment!r}: expected key=value")
        key, text = assignment.split("=", 1)
        try:
            fields[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise InputError(f"--option {key.strip()}: the value {text!r} is not valid YAML") from None
    for key, value in (("rate_hz", args.rate), ("attitude_path", args.path),
                       ("smoothing", args.smoothing), ("unit", args.unit),
                       ("selection", args.selection), ("t_start_s", args.start),
                       ("t_end_s", args.end)):
        if value is not None:
            fields[key] = value
    options = options_from(fields)
    check_preprocess_grid(args.sensors, options)
    result = preprocess_file(args.sensors, args.output, options)
    sd = result.strapdown
    rejected = sum(r.n_rejected for r in result.samples.values())
    print(f"wrote {args.output}: /strapdown {len(sd.t)} samples, t = {sd.t[0]:.2f}…{sd.t[-1]:.2f} s, "
          f"{int(sd.in_gap.sum())} in gaps, {rejected} input samples rejected; "
          f"{result.selection.describe()}")
    return 0


def _time_span(path: Path) -> tuple[float, float] | None:
    """First and last finite time tag over every ``/imu/N/t`` of ``path``, or None when the
    file cannot be read that far (its reader then reports the defect)."""
    import numpy as np
    from estimator.h5store import open_h5
    from estimator.records import PlatformData
    try:
        with open_h5(path) as f:
            tags = [np.asarray(f[f"imu/{u}/t"][()], float).ravel() for u in PlatformData.units_in(f)]
    except (InputError, KeyError, TypeError, ValueError, OSError):
        return None
    tags = np.concatenate(tags) if tags else np.empty(0)
    tags = tags[np.isfinite(tags)]
    return (float(tags.min()), float(tags.max())) if len(tags) else None


def check_preprocess_grid(path: Path, options) -> None:
    """Refuse an output grid above sim.scenario.MAX_OUTPUT_SAMPLES before any work: over
    [t_start_s, t_end_s], the missing ends taken from the file's time tags."""
    from sim.scenario import check_output_samples
    t0, t1 = options.t_start_s, options.t_end_s
    if t0 is None or t1 is None:
        span = _time_span(path)
        if span is None:
            return
        t0 = span[0] if t0 is None else t0
        t1 = span[1] if t1 is None else t1
    start = "t_start_s" if options.t_start_s is not None else f"first /imu/N/t {t0:g} s"
    stop = "t_end_s" if options.t_end_s is not None else f"last /imu/N/t {t1:g} s"
    try:
        check_output_samples(t0, t1, options.rate_hz, f"preprocess: ({stop} − {start}) · rate_hz + 1")
    except ValueError as exc:
        from_file = options.t_start_s is None or options.t_end_s is None
        raise InputError(f"{path}: {exc}" if from_file else str(exc)) from None


def cmd_run(args) -> int:
    from sim.runner import run, summary_table
    scenario = _scenario(args)
    output = _output(args.output or _default_output(args, scenario), args.scenario)
    result = run(scenario, output)
    if args.json:
        print(_dumps(result.summary))
    else:
        print(summary_table(result.summary))
    return 0


def cmd_estimate(args) -> int:
    import json
    import time

    import h5py
    from estimator.filter import estimate, options_from, read_inputs
    from estimator.h5store import atomic_h5, open_h5
    source = args.file
    output = args.output or source.with_name(source.stem + ".bet.h5")
    _output(output, source, args.tracking)
    fields = {"formulation": args.formulation} if args.formulation else {}
    options = options_from(fields)
    strapdown, tracking, initial, frames = read_inputs(source, args.tracking)
    start = time.perf_counter()
    try:
        est = estimate(strapdown, tracking, initial, frames, options)
    except InputError as exc:
        blame = args.tracking if (args.tracking and str(exc).startswith("tracking")) else source
        raise InputError(f"{blame}: {exc}") from None
    elapsed = time.perf_counter() - start
    from sim.score import residual_counts
    summary = {"file": str(source), "formulation": est.formulation, "iterations": est.iterations,
               "converged": est.converged, "timing": {"estimate_s": round(elapsed, 3)},
               "residuals": residual_counts(est.residuals), "output": str(output)}
    with open_h5(source) as f:
        if "truth" in f:
            from sim.score import score_estimate
            from sim.truth import Truth
            summary.update(score_estimate(est, Truth.from_h5(f)))
    with atomic_h5(output) as out, h5py.File(source, "r") as f:
        for key, value in f.attrs.items():
            out.attrs[key] = value
        for name in f:
            if name != "estimate":
                f.copy(name, out)
        if "estimate" in f:
            for name in f["estimate"]:
                if name != est.formulation:
                    f.copy(f"estimate/{name}", out.require_group("estimate"))
        if args.tracking:
            if "tracking" in out:
                del out["tracking"]
            tracking.to_h5(out)
        est.to_h5(out)
        out.attrs["estimate_summary_json"] = json.dumps(summary)
    if args.json:
        print(_dumps(summary))
    else:
        print(f"wrote {output}: /estimate/{est.formulation}, {len(est.t)} epochs, "
              f"{est.iterations} iterations ({'converged' if est.converged else 'NOT converged'}), "
              f"{summary['residuals']['accepted']} of {summary['residuals']['offered']} measurements accepted")
        if "bet" in summary:
            b = summary["bet"]
            print(f"BET vs truth: pos {b['pos_rms_m']:.2f} m, vel {b['vel_rms_mps']:.4f} m/s, "
                  f"att {b['att_rms_deg']:.5f} deg rms; within 3σ {b['within_3sigma_fraction']:.3f}")
    return 0


def score_file(path: Path, truth_path: Path, formulation: str | None = None) -> dict:
    """The run summary of ``bet run`` (sim.runner.execute's keys) for a file made step by
    step: ``/strapdown`` (bet preprocess) scored against ``truth_path``'s ``/truth``, and
    ``/estimate/<formulation>`` (bet estimate) when present. ``terms`` only when the file
    holds ``/sensor_errors`` and ``scenario_yaml`` (a bet run file); ``timing`` is the
    scoring time."""
    import time

    import h5py
    import yaml
    from estimator.estimate import Estimate
    from estimator.h5store import open_h5
    from estimator.records import StrapdownData
    from sim.scenario import Scenario
    from sim.score import estimate_summary, score_strapdown
    from sim.sensors import SensorData
    from sim.truth import Truth
    start = time.perf_counter()
    with open_h5(truth_path) as f:
        if "truth" not in f:
            raise InputError(f"{truth_path}: no /truth group (make it with bet truth)")
        truth_epoch = f.attrs.get("epoch_utc")
        truth = Truth.from_h5(f)
    with open_h5(path) as f:
        if "strapdown" not in f:
            raise InputError(f"{path}: no /strapdown group (make it with bet preprocess)")
        epoch = f.attrs.get("epoch_utc")
        if epoch is not None and truth_epoch is not None and str(epoch) != str(truth_epoch):
            raise InputError(f"{path}: epoch_utc {epoch!s} differs from {truth_path}'s {truth_epoch!s}")
        sd = StrapdownData.from_h5(f)
        if sd.t[0] < truth.t[0] - 1e-9 or sd.t[-1] > truth.t[-1] + 1e-9:
            raise InputError(f"{path}: /strapdown spans {sd.t[0]:.2f}–{sd.t[-1]:.2f} s, outside "
                             f"{truth_path}'s /truth {truth.t[0]:.2f}–{truth.t[-1]:.2f} s")
        summary = {"scenario": str(f.attrs.get("scenario", path.stem)),
                   "seed": int(f.attrs["seed"]) if "seed" in f.attrs else None,
                   "strapdown": score_strapdown(sd, truth)}
        pre = f["preprocess"] if isinstance(f.get("preprocess"), h5py.Group) else None
        summary["selection"] = str(pre.attrs.get("selection", "")) if pre is not None else ""
        summary["rejected_samples"] = ({u: int(len(g["rejected_index"])) for u, g in pre["imu"].items()}
                                       if pre is not None and "imu" in pre else {})
        present = Estimate.formulations_in(f)
        if formulation is not None and formulation not in present:
            raise InputError(f"{path}: no /estimate/{formulation} (present: {', '.join(present) or 'none'})")
        if formulation is None and len(present) > 1:
            if "hybrid" not in present:
                raise InputError(f"{path}: estimates {', '.join(present)}: choose one with --formulation")
            formulation = "hybrid"
        formulation = formulation or (present[0] if present else None)
        if formulation is not None:
            est = Estimate.from_h5(f, formulation)
            errors = bias = None
            if "sensor_errors" in f and "scenario_yaml" in f.attrs:
                sensor_errors = SensorData.from_h5(f).errors
                errors = sensor_errors.get("platform_imu", {})
                bias = sensor_errors.get("tracking", {}).get("range_bias_m")
                if bias is None:           # a file written before the biases were drawn
                    scenario = Scenario.model_validate(yaml.safe_load(str(f.attrs["scenario_yaml"])))
                    bias = [st.range_bias_m for st in scenario.sensors.tracking.stations]
            summary.update(estimate_summary(est, truth, sd, errors, bias))
    summary["timing"] = {"score_s": round(time.perf_counter() - start, 3)}
    summary["output"] = str(path)
    return summary


def cmd_score(args) -> int:
    from sim.runner import summary_table
    summary = score_file(args.file, args.truth, args.formulation)
    print(_dumps(summary) if args.json else summary_table(summary))
    return 0


def cmd_montecarlo(args) -> int:
    from sim.montecarlo import montecarlo, run_scenario
    scenario = _scenario(args)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be at least 1")
    if args.run is not None:
        from sim.runner import run, summary_table
        if args.run < 0:
            raise InputError(f"--run {args.run}: run indices start at 0")
        one = run_scenario(scenario, args.run)
        output = _output(args.output or _default_output(args, scenario, f"_run{args.run}"), args.scenario)
        result = run(one, output)
        print(_dumps(result.summary) if args.json else summary_table(result.summary))
        return 0
    output = _output(args.output or _default_output(args, scenario, "_mc"), args.scenario)
    stats = montecarlo(scenario, args.n, output, workers=args.workers, scheduler=args.scheduler,
                       force=args.force, progress=not args.no_progress)
    if args.json:
        print(_dumps(stats))
    else:
        b = stats["bet"]
        print(f"wrote {output}: {stats['runs']} runs; σ-ratio (MC rms / formal) "
              + ", ".join(f"{g} {v:.3f}" for g, v in stats["sigma_ratio"].items())
              + f"; average NEES in its 95 % band at {stats['nees_in_band_fraction']:.1%} of the epochs")
        print(f"BET tracked-arc position rms: mean {b['tracked_pos_rms_m']['mean']:.2f} m, "
              f"p95 {b['tracked_pos_rms_m']['p95']:.2f} m; whole entry mean {b['pos_rms_m']['mean']:.1f} m")
    return 0


def cmd_sweep(args) -> int:
    import json
    from sim.sweep import parse_param, sweep
    scenario = _scenario(args)
    if args.param:
        key, values = parse_param(args.param)
        runs, formulations = args.n or 1, None
    elif scenario.sweep is not None:
        key, values = scenario.sweep.param, scenario.sweep.values
        runs, formulations = args.n or scenario.sweep.runs, scenario.sweep.formulations
    else:
        raise InputError("--param: required (the scenario has no sweep section)")
    output = _output(args.output or _default_output(args, scenario, "_sweep"), args.scenario)
    kwargs = {"formulations": formulations} if formulations else {}
    result = sweep(scenario, key, values, output, runs=runs, workers=args.workers,
                   scheduler=args.scheduler, force=args.force, progress=not args.no_progress, **kwargs)
    if args.json:
        print(_dumps(result))
    else:
        forms = result["formulations"]
        print(f"wrote {output}: {key} over {len(values)} values × {len(forms)} formulations × {runs} run(s)")
        print(f"{'value':>24}" + "".join(f"{f + ' pos/att':>36}" for f in forms))
        for p in result["points"]:
            print(f"{json.dumps(p['value']):>24}" + "".join(
                f"{p[f]['pos_rms_m']:>20.2f} m {p[f]['att_rms_deg']:>10.5f}°" for f in forms))
    return 0


def cmd_regress(args) -> int:
    from sim.regress import CASES, regress, side_by_side
    result = regress(args.names or None, update=args.update)
    if args.update:
        for name in result:
            print(f"updated results/reference/{name}.json")
        return 0
    changed = {n: bad for n, bad in result.items() if bad}
    if args.json:
        print(_dumps({n: [{"metric": k, "reference": a, "now": b, "rtol": t} for k, a, b, t in bad]
                          for n, bad in result.items()}))
    else:
        for name, bad in result.items():
            print(side_by_side(name, bad) if bad else f"{name}: unchanged ({len(CASES)} cases known)")
    return 1 if changed else 0


def cmd_report(args) -> int:
    from sim.report import make_report
    if args.outdir is not None:
        _output(args.outdir, args.results, flag="-o", directory=True)
    print(make_report(args.results, args.outdir))
    return 0


def cmd_figures(args) -> int:
    from sim.report import make_figures
    outdir = args.outdir if args.outdir is not None else Path("results/figures") / args.results.stem
    _output(outdir, args.results, flag="-o", directory=True)
    for path in make_figures(args.results, outdir):
        print(path)
    return 0


def _version() -> str:
    """The installed distribution's version (importlib.metadata), or "unknown" when not installed."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("bet-testbed")
    except PackageNotFoundError:
        return "unknown (not installed)"


PREPROCESS_FLAGS = {"rate_hz": "--rate", "attitude_path": "--path", "smoothing": "--smoothing",
                    "unit": "--unit", "selection": "--selection", "t_start_s": "--start", "t_end_s": "--end"}
"""PreprocessOptions fields that have their own flag (the others only ``--option KEY=VALUE``)."""


def _preprocess_epilog() -> str:
    """Every ``--option`` key with its default and description, from PreprocessOptions.model_fields."""
    import json
    import textwrap
    from estimator.preprocess import PreprocessOptions
    lines = ["--option keys (KEY=VALUE, value as YAML) with their defaults:"]
    for name, field in PreprocessOptions.model_fields.items():
        default = field.get_default(call_default_factory=True)
        default = list(default) if isinstance(default, tuple) else default
        flag = f" [{PREPROCESS_FLAGS[name]}]" if name in PREPROCESS_FLAGS else ""
        head = f"  {name}={json.dumps(default)}{flag}"
        text = f"{head:<44} {field.description or ''}".rstrip()
        lines += textwrap.wrap(text, 100, subsequent_indent=" " * 45) or [head]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from typing import get_args

    from estimator.preprocess import PreprocessOptions
    parser = argparse.ArgumentParser(prog="bet", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    def with_scenario(p):
        p.add_argument("scenario", type=Path, help="scenario YAML file")
        p.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a scenario field, e.g. --set truth.step_s=0.005 (repeatable)")
        return p

    p = with_scenario(sub.add_parser("validate", help="check a scenario file"))
    p.add_argument("--print", action="store_true",
                   help="print the resolved scenario (extends, --set and defaults applied) as YAML")
    p.set_defaults(func=cmd_validate)

    p = with_scenario(sub.add_parser("truth", help="fly the entry in JSBSim and write /truth"))
    p.add_argument("-o", "--output", type=Path, required=True, help="output HDF5 file")
    p.set_defaults(func=cmd_truth)

    p = with_scenario(sub.add_parser("sense", help="observe a truth file with the scenario's sensors"))
    p.add_argument("truth", type=Path, help="HDF5 file with /truth (from bet truth)")
    p.add_argument("-o", "--output", type=Path, required=True, help="output HDF5 file (sensors)")
    p.set_defaults(func=cmd_sense)

    p = sub.add_parser("preprocess", help="platform data (/imu/N) → equivalent strapdown data (/strapdown)",
                       epilog=_preprocess_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sensors", type=Path, help="HDF5 file with /imu/N groups (from bet sense, or flight data)")
    p.add_argument("-o", "--output", type=Path, required=True, help="output HDF5 file (/strapdown, /preprocess)")
    p.add_argument("--rate", type=float, help="output rate, Hz (default 50)")
    p.add_argument("--path", choices=["rotation", "euler"], help="attitude path (default rotation)")
    p.add_argument("--smoothing", choices=list(get_args(PreprocessOptions.model_fields["smoothing"].annotation)),
                   help="default auto (interpolating at ≤ 1 Hz downlist)")
    p.add_argument("--unit", type=int, help="preferred IMU unit (default 2 if present)")
    p.add_argument("--selection", choices=["select", "average", "fixed"], help="default select")
    p.add_argument("--start", type=float, help="first output time, s")
    p.add_argument("--end", type=float, help="last output time, s")
    p.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="any other preprocess option, e.g. --option accel_bias_ug=[10,0,-5] (repeatable)")
    p.set_defaults(func=cmd_preprocess)
    p = with_scenario(sub.add_parser("run", help="truth → sensors → preprocess → score, one results file"))
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="results HDF5 file (default results/<scenario>.h5; with --set "
                   "results/<scenario>-<8 hex digits of the change>.h5)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("estimate", help="strapdown data + tracking → BET (filter and smoother)")
    p.add_argument("file", type=Path, help="HDF5 file with /strapdown (or /imu/N), /initial_state, "
                   "/tracking and the root attribute epoch_utc")
    p.add_argument("--tracking", type=Path, help="HDF5 file with /tracking (default: FILE)")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="output HDF5 file: FILE's groups plus /estimate/<formulation> (default FILE.bet.h5)")
    p.add_argument("--formulation", choices=["hybrid", "classical", "classical_no_misalignment"],
                   help="default hybrid")
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    p.set_defaults(func=cmd_estimate)

    p = sub.add_parser("score", help="score a file made step by step (bet preprocess [→ bet estimate]) "
                       "against a truth file: the summary of bet run")
    p.add_argument("file", type=Path, help="HDF5 file with /strapdown (and /estimate/<formulation>)")
    p.add_argument("--truth", type=Path, required=True, help="HDF5 file with /truth (from bet truth)")
    p.add_argument("--formulation", choices=["hybrid", "classical", "classical_no_misalignment"],
                   help="which /estimate to score (default: the only one, else hybrid)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    p.set_defaults(func=cmd_score)

    p = with_scenario(sub.add_parser("montecarlo", help="N runs on dask; statistics; resumable"))
    p.add_argument("-n", type=int, default=100, help="number of runs (default 100)")
    grp = p.add_mutually_exclusive_group()
    grp.add_argument("--workers", type=int, help="LocalCluster worker processes (default 2)")
    grp.add_argument("--scheduler", help="address of an existing dask scheduler, e.g. tcp://host:8786")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="results HDF5 file (default results/<scenario>_mc.h5, -<digest> with --set)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--force", action="store_true", help="replace results of another scenario/seed/overrides")
    p.add_argument("--run", type=int, default=None, metavar="K",
                   help="run only run K, as bet run would (writes a single-run file)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_montecarlo)

    p = with_scenario(sub.add_parser("sweep", help="one field over values × the three formulations"))
    p.add_argument("--param", metavar="KEY=V1,V2,…", help="swept field and values (default: the scenario's sweep section)")
    p.add_argument("-n", type=int, default=None, help="runs per point (default 1: the scenario's own seed)")
    grp = p.add_mutually_exclusive_group()
    grp.add_argument("--workers", type=int, help="LocalCluster worker processes (default 2)")
    grp.add_argument("--scheduler", help="address of an existing dask scheduler")
    p.add_argument("-o", "--output", type=Path, default=None, help="default results/<scenario>_sweep.h5 (-<digest> with --set)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--force", action="store_true", help="replace results of another sweep")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("regress", help="re-run the scenario suite and compare with results/reference/*.json")
    p.add_argument("names", nargs="*", help="cases (default: all; the scenario names)")
    p.add_argument("--update", action="store_true", help="rewrite the references from this run, on purpose")
    p.add_argument("--json", action="store_true", help="print the changes as one JSON object")
    p.set_defaults(func=cmd_regress)

    p = sub.add_parser("report", help="figures and an index.html a reviewer opens (single run, Monte Carlo or sweep file)")
    p.add_argument("results", type=Path, help="results HDF5 file (bet run, bet montecarlo or bet sweep)")
    p.add_argument("-o", "--outdir", type=Path, default=None, help="output folder (default results/report/<file stem>)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("figures", help="PNG figures of a results file: Figs. 3–8 and the BET errors/residuals (bet run), or the Monte Carlo envelopes and NEES")
    p.add_argument("results", type=Path, help="results HDF5 file from bet run")
    p.add_argument("-o", "--outdir", type=Path, default=None,
                   help="output folder (default results/figures/<file stem>, as bet report)")
    p.set_defaults(func=cmd_figures)
    return parser


def _terminate(signum, frame):
    """SIGINT and SIGTERM: note it (an output being written is then never renamed into
    place) and raise KeyboardInterrupt — at once, or, while an HDF5 file is being written,
    when that write ends (raised inside h5py's code it could surface as another error)."""
    from estimator import h5store
    h5store.interrupted = True
    if h5store.writing:
        return
    raise KeyboardInterrupt


def _warning_line(prefix: str, lines: list[str]):
    """A ``warnings.showwarning`` that collects one line, ``bet: warning: [FILE: ]message``
    (no source line): rejected samples, failed units and the like are reported, not fatal.
    ``main`` prints them when the command succeeds (on an error only the error line)."""
    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        lines.append(f"bet: warning: {prefix}{text}")
    return show


def main(argv: list[str] | None = None) -> int:
    import signal
    import warnings
    from estimator import h5store
    args = build_parser().parse_args(argv)
    args.notes = []                                   # lines for stderr when the command succeeds
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):      # SIGTERM cleans up like Ctrl-C
        current = signal.getsignal(sig)
        if current in (signal.SIG_DFL, signal.default_int_handler):
            with contextlib.suppress(ValueError):    # not in the main thread: leave it
                signal.signal(sig, _terminate)
                previous[sig] = current
    source = getattr(args, "sensors", None) or getattr(args, "file", None) or getattr(args, "results", None)
    h5store.interrupted = False
    try:
        lines: list[str] = []
        with warnings.catch_warnings():
            warnings.showwarning = _warning_line(f"{source}: " if source is not None else "", lines)
            code = args.func(args)
        if h5store.interrupted:
            raise KeyboardInterrupt
        for line in lines + args.notes:
            print(line, file=sys.stderr)
        return code
    except InputError as exc:
        message = str(exc)
        source = getattr(args, "scenario", None)
        named = [str(getattr(args, a)) for a in ("scenario", "truth", "sensors", "file", "tracking",
                                                  "results", "output", "outdir") if getattr(args, a, None)]
        if source is not None and not any(message.startswith(n) for n in named):
            message = f"{source}: {message}"
        print(f"bet: error: {' '.join(message.split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bet: interrupted", file=sys.stderr)
        return 130
    finally:
        h5store.interrupted = False
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
