"""``bet score``: score a file made step by step against a truth file (the summary of ``bet run``)."""

from __future__ import annotations

from pathlib import Path

from estimator.errors import InputError
from sim.commands.common import dumps


def handle(args) -> int:
    from sim.runner import summary_table
    summary = score_file(args.file, args.truth, args.formulation)
    print(dumps(summary) if args.json else summary_table(summary))
    return 0


def score_file(path: Path, truth_path: Path, formulation: str | None = None) -> dict:
    """The run summary of ``bet run`` (sim.runner.execute's keys) for a file made step by
    step: ``/strapdown`` (bet preprocess) scored against ``truth_path``'s ``/truth``, and
    ``/estimate/<formulation>`` (bet estimate) when present. ``terms`` only when the file
    holds ``/sensor_errors`` and ``scenario_yaml`` (a bet run file); ``timing`` is the
    scoring time."""
    import json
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
        truth_attrs = dict(f.attrs)
        truth = Truth.from_h5(f)
    with open_h5(path) as f:
        if "strapdown" not in f:
            raise InputError(f"{path}: no /strapdown group (make it with bet preprocess)")
        epoch = f.attrs.get("epoch_utc")
        if epoch is not None and truth_epoch is not None and str(epoch) != str(truth_epoch):
            raise InputError(f"{path}: epoch_utc {epoch!s} differs from {truth_path}'s {truth_epoch!s}")
        from sim.provenance import check_same_flight
        check_same_flight(path, f.attrs, truth_path, truth_attrs)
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
            if f"aero/{formulation}" in f and truth.cl is not None:      # bet run's (or bet aero's) stage
                from estimator.aero import AeroResult
                from sim.aero_score import aero_summary
                aero = AeroResult.from_h5(f, formulation)
                summary["aero"] = aero_summary(aero, truth, json.loads(str(aero.attrs["options_json"]))["qbar_min_pa"])
    summary["timing"] = {"score_s": round(time.perf_counter() - start, 3)}
    summary["output"] = str(path)
    return summary


def register(subparsers) -> None:
    p = subparsers.add_parser("score", help="score a file made step by step (bet preprocess [→ bet estimate]) "
                              "against a truth file: the summary of bet run")
    p.add_argument("file", type=Path, help="HDF5 file with /strapdown (and /estimate/<formulation>)")
    p.add_argument("--truth", type=Path, required=True, help="HDF5 file with /truth (from bet truth)")
    p.add_argument("--formulation", choices=["hybrid", "classical", "classical_no_misalignment"],
                   help="which /estimate to score (default: the only one, else hybrid)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    p.set_defaults(func=handle)
