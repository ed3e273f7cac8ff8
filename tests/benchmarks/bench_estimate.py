"""Benchmark: ``estimator.filter.estimate`` (all iterations: integrate, Φ, filter, smoother) on
sts1_nominal against a bare JSBSim ``run()`` loop over the same entry, side by side in one
process (goal: ratio ≤ 1×).

Flies the scenario once, senses it, preprocesses the platform data and builds the options
and the initial state as ``sim.runner.run`` does; then alternates the two timed runs, the
best of ``--repeat`` counting. The bare loop is ``bench_truth.bare_run`` (the same vehicle,
initial conditions and guidance, nothing recorded) for the truth's number of steps.

The breakdown per part comes from extra runs (the fastest of ``--repeat``) with wall-clock
timers wrapped (here, not in ``estimator/filter.py``) around the functions ``estimate``
calls and ``KalmanFilter.rts_smoother``; "other" is the rest
(input checks, row selection, the priors, the per-iteration corrections).

    .venv/bin/python tests/benchmarks/bench_estimate.py [--repeat 3] [SCENARIO]
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_truth import bare_run  # noqa: E402

import estimator.filter as filt  # noqa: E402
from estimator.frames import EarthFrames  # noqa: E402
from estimator.preprocess import preprocess  # noqa: E402
from sim.estimation import estimator_options, initial_state  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.sensors import sense  # noqa: E402
from sim.truth import fly  # noqa: E402

DEFAULT = HERE.parents[1] / "scenarios" / "sts1_nominal.yaml"

PARTS = [("integrate", "integrate (nominal)"),
         ("transition", "transition (Φ_nn, Φ_ne)"),
         ("_full_transitions", "building Φ (active states)"),
         ("_process_noise", "building Q"),
         ("_linearize_rows", "linearizing rows (y, H)"),
         ("_forward", "forward filter"),
         ("rts_smoother", "RTS smoother"),
         ("_result", "result")]


def breakdown(call) -> tuple[float, dict[str, tuple[float, int]]]:
    """One run of ``call`` with timers around each part: (total, {part: (seconds, calls)})."""
    acc = {name: [0.0, 0] for name, _ in PARTS}

    def timed(name, fn):
        @functools.wraps(fn)
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[name][0] += time.perf_counter() - t0
                acc[name][1] += 1
        return wrapper

    saved = {}
    for name, _ in PARTS:
        if name == "rts_smoother":
            saved[name] = filt.KalmanFilter.rts_smoother
            filt.KalmanFilter.rts_smoother = timed(name, saved[name])
        else:
            saved[name] = getattr(filt, name)
            setattr(filt, name, timed(name, saved[name]))
    try:
        t0 = time.perf_counter()
        call()
        total = time.perf_counter() - t0
    finally:
        for name, fn in saved.items():
            if name == "rts_smoother":
                filt.KalmanFilter.rts_smoother = fn
            else:
                setattr(filt, name, fn)
    return total, {k: (v[0], v[1]) for k, v in acc.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    truth = fly(scenario)
    sensors = sense(scenario, truth)
    sd = preprocess(sensors.imu, scenario.preprocess).strapdown
    options = estimator_options(scenario)
    initial = initial_state(truth, float(sd.t[0]), options, scenario.seed)
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    n_steps = len(truth.t) - 1

    def run_estimate():
        return filt.estimate(sd, sensors.tracking, initial, frames, options)

    est = run_estimate()                       # warm-up (JIT compilation, caches)
    t_est, t_bare = math.inf, math.inf
    for _ in range(args.repeat):
        start = time.perf_counter()
        est = run_estimate()
        t_est = min(t_est, time.perf_counter() - start)
        t_bare = min(t_bare, bare_run(scenario, n_steps))
    total, parts = min((breakdown(run_estimate) for _ in range(args.repeat)), key=lambda tp: tp[0])

    E = len(est.t)
    print(f"scenario {scenario.name}: {len(sd.t)} strapdown samples, {E} epochs, "
          f"{len(est.residuals.t)} tracking rows, {est.iterations} iterations "
          f"({'converged' if est.converged else 'NOT converged'}), best of {args.repeat}")
    print(f"  estimate (all iterations)  {t_est:7.3f} s   {t_est / est.iterations * 1e3:7.1f} ms/iteration")
    print(f"  bare run() loop            {t_bare:7.3f} s   ({n_steps} JSBSim steps)")
    print(f"  ratio estimate / bare      {t_est / t_bare:7.3f}   (goal ≤ 1)")
    print(f"breakdown (timed run, the fastest of {args.repeat}: {total:.3f} s):")
    rest = total
    for name, label in PARTS:
        sec, calls = parts[name]
        rest -= sec
        print(f"  {label:30s} {sec:7.3f} s  {100 * sec / total:5.1f} %   ({calls} calls)")
    print(f"  {'other':30s} {rest:7.3f} s  {100 * rest / total:5.1f} %")


if __name__ == "__main__":
    main()
