"""One run of a scenario: truth → sensors → preprocess → estimate → score, into one results file."""

from __future__ import annotations

import json
import time

import numpy as np
from dataclasses import dataclass
from pathlib import Path

from estimator.errors import InputError
from estimator.estimate import Estimate
from estimator.bet import estimate as run_estimator
from estimator.frames import EarthFrames
from estimator.preprocess import Preprocessed, preprocess, write_report
from estimator.records import InitialState
from sim.results import results_file
from sim.scenario import Scenario
from sim.estimation import estimator_options, initial_state
from sim.score import estimate_summary, preferred_unit, score_strapdown
from sim.sensors import SensorData, sense
from sim.truth import Truth, fly


@dataclass
class RunResult:
    """What one run produced (also all written to its results file)."""

    truth: Truth
    sensors: SensorData
    preprocessed: Preprocessed
    estimate: Estimate | None
    initial: InitialState | None
    summary: dict
    aero: object = None
    """estimator.aero.AeroResult when there was an estimate."""


def default_output(scenario: Scenario) -> Path:
    """``results/<scenario>.h5``."""
    return Path("results") / f"{scenario.name}.h5"


def run(scenario: Scenario, output: str | Path | None = None, truth: Truth | None = None) -> RunResult:
    """Run every stage of ``scenario`` (:func:`execute`); write all groups and the summary
    atomically to ``output`` (default ``results/<scenario>.h5``)."""
    output = Path(output) if output is not None else default_output(scenario)
    result = execute(scenario, truth)
    result.summary["output"] = str(output)
    write(result, scenario, output)
    return result


def require_usable_units(strapdown, selection) -> None:
    """Refuse strapdown data with output samples no IMU unit covers (unit < 0, NaN): one
    line naming the span, the units and the selection instead of NaN scores and "imu -1"."""
    none = np.flatnonzero(np.asarray(strapdown.unit) < 0)
    if len(none) == 0:
        return
    t = strapdown.t[none]
    units = sorted({int(u) for u in np.unique(strapdown.unit) if u > 0})
    used = f"only imu {', '.join(map(str, units))} usable elsewhere" if units else "no unit usable at all"
    how = f"selection {selection.mode}, preferred imu {selection.preferred}" if selection else "selection"
    raise InputError(f"preprocess: no usable IMU unit at {len(none)} of {len(strapdown.t)} output samples, "
                     f"t = {t[0]:.2f}–{t[-1]:.2f} s ({how}; {used})")


def execute(scenario: Scenario, truth: Truth | None = None) -> RunResult:
    """Truth → sensors → preprocess → estimate → score, in memory (nothing written).

    ``truth``: an already flown truth of the same scenario (shared between runs whose
    dispersions do not touch it); flown here when None."""
    clock = {}
    start = time.perf_counter()
    if truth is None:
        truth = fly(scenario)
        clock["truth_s"] = time.perf_counter() - start
    start = time.perf_counter()
    sensors = sense(scenario, truth)
    clock["sensors_s"] = time.perf_counter() - start
    mark = time.perf_counter()
    preprocessed = preprocess(sensors.imu, scenario.preprocess)
    clock["preprocess_s"] = time.perf_counter() - mark
    require_usable_units(preprocessed.strapdown, preprocessed.selection)
    summary = {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "strapdown": score_strapdown(preprocessed.strapdown, truth),
        "selection": preprocessed.selection.describe() if preprocessed.selection else "",
        "rejected_samples": {str(u): r.n_rejected for u, r in preprocessed.samples.items()},
    }
    est, initial, aero = None, None, None
    if sensors.tracking is not None and len(sensors.tracking.t):
        mark = time.perf_counter()
        options = estimator_options(scenario)
        sd = preprocessed.strapdown
        initial = initial_state(truth, float(sd.t[0]), options, scenario.seed)
        est = run_estimator(sd, sensors.tracking, initial,
                            EarthFrames(scenario.epoch_utc, scenario.dut1_s), options, acip=sensors.acip)
        clock["estimate_s"] = time.perf_counter() - mark
        true_bias = sensors.errors["tracking"]["range_bias_m"][0]
        summary.update(estimate_summary(est, truth, sd, sensors.errors.get("platform_imu", {}), true_bias,
                                        sensors.errors.get("acip")))
        mark = time.perf_counter()
        from sim.aero_stage import run_stage
        aero, summary["aero"] = run_stage(scenario, truth, est, sd,
                                          EarthFrames(scenario.epoch_utc, scenario.dut1_s))
        clock["aero_s"] = time.perf_counter() - mark
        unit = preferred_unit(sd)
        if scenario.feed_back_corrections and unit > 0:
            corrected = preprocess(sensors.imu, scenario.preprocess, corrections={unit: est.corrections()})
            summary["strapdown_corrected"] = score_strapdown(corrected.strapdown, truth)
    summary["timing"] = {k: round(v, 3) for k, v in clock.items()}
    return RunResult(truth, sensors, preprocessed, est, initial, summary, aero)


def write(result: RunResult, scenario: Scenario, output: str | Path) -> None:
    """Every group of one run into ``output``, atomically."""
    with results_file(output, scenario) as f:
        result.truth.to_h5(f)
        result.sensors.to_h5(f)
        result.preprocessed.strapdown.to_h5(f)
        write_report(f, result.preprocessed, scenario.preprocess)
        if result.estimate is not None:
            result.initial.to_h5(f)
            result.estimate.to_h5(f)
        if result.aero is not None:
            result.aero.to_h5(f)
        f.attrs["summary_json"] = json.dumps(result.summary)


def summary_table(summary: dict) -> str:
    """A human-readable table of a run summary."""
    s = summary["strapdown"]
    lines = [f"scenario {summary['scenario']}  seed {summary['seed']}  → {summary['output']}",
             "",
             f"{'derived strapdown vs truth (3-axis)':<40}{'rms':>12}{'max':>12}",
             f"{'  body rate, deg/s':<40}{s['rate_rms_dps']:>12.5f}{s['rate_max_dps']:>12.5f}",
             f"{'  body acceleration, mg':<40}{s['accel_rms_mg']:>12.4f}{s['accel_max_mg']:>12.4f}",
             f"{'  samples (in gaps)':<40}{s['samples']:>12d}{s['samples_in_gap']:>12d}",
             "",
             *_estimate_lines(summary),
             *_aero_lines(summary),
             f"unit selection: {summary['selection'] or '-'}",
             "timing: " + ", ".join(f"{k} {v:.2f}" for k, v in summary["timing"].items())]
    return "\n".join(lines)


def _aero_lines(summary: dict) -> list[str]:
    a = summary.get("aero")
    if not a or not a.get("samples"):
        return []
    return [f"aero (atmosphere {a['atmosphere']}) vs truth where q̄ ≥ {a['qbar_min_pa']:g} Pa: "
            f"C_L {a['cl_rel_rms']:.3%}, C_D {a['cd_rel_rms']:.3%}, L/D {a['ld_rel_rms']:.3%} rms; "
            f"α {a['alpha_rms_deg']:.4f}°, β {a['beta_rms_deg']:.4f}° rms; ρ from drag {a['rho_rel_rms']:.3%}; "
            f"within 3σ {a['within_3sigma_fraction']:.3f}", ""]


def _estimate_lines(summary: dict) -> list[str]:
    if "bet" not in summary:
        return ["estimate: not run (no tracking)", ""]
    lines = [f"estimate ({summary['formulation']}, {summary['iterations']} iterations"
             f"{'' if summary['converged'] else ', NOT converged'}) vs truth (3-axis)",
             f"{'':<26}{'pos rms m':>11}{'vel rms m/s':>13}{'att rms arcsec':>16}{'within 3σ':>11}"]
    for name in ("bet", "filter"):
        s = summary[name]
        for arc, prefix in (("whole entry", ""), ("tracked arc", "tracked_")):
            lines.append(f"  {name + ' ' + arc:<24}{s[prefix + 'pos_rms_m'] or float('nan'):>11.2f}"
                         f"{s[prefix + 'vel_rms_mps'] or float('nan'):>13.4f}"
                         f"{s[prefix + 'att_rms_arcsec'] or float('nan'):>16.2f}"
                         + (f"{s['within_3sigma_fraction']:>11.3f}" if not prefix else ""))
    r = summary["residuals"]
    lines.append(f"  tracking: {r['accepted']} of {r['offered']} accepted; rejected {r['rejected'] or 'none'}")
    lines.append("")
    return lines
