"""Benchmark: ``estimator.filter.estimate`` (all iterations: integrate, Φ, filter, smoother) on
sts1_nominal against a bare JSBSim ``run()`` loop over the same entry, side by side in one
process (goal, issue 20: ratio ≤ 0.4×), printed with its goal and "met / NOT met".

Flies the scenario once, senses it, preprocesses the platform data and builds the options
and the initial state as ``sim.runner.run`` does; then alternates the two timed runs, the
best of ``--repeat`` counting. The bare loop is ``bench_truth.bare_run`` (the same vehicle,
initial conditions and guidance, nothing recorded) for the truth's number of steps.

The breakdown per part comes from extra runs (the fastest of ``--repeat``) with wall-clock
timers wrapped (here, not in ``estimator/filter.py``) around the functions ``estimate``
calls (looked up where they are called: ``estimator.filter``'s names, the forward pass in
``estimator.iteration``) and ``KalmanFilter.rts_smoother``; wall and process time per part
(the process time is the one to trust on a shared machine); "other" is the rest (input
checks, row selection, the priors, the line search's cost, the per-iteration corrections).
The last line is the floor under any iteration count: the result's own filterpy pass (the
last forward filter and RTS smoother, on every epoch) against the same bare loop.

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

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from bench_truth import bare_run  # noqa: E402

import estimator.filter as filt  # noqa: E402
from estimator.frames import EarthFrames  # noqa: E402
from estimator.preprocess import preprocess  # noqa: E402
from sim.estimation import estimator_options, initial_state  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.sensors import sense  # noqa: E402
from sim.truth import fly  # noqa: E402

DEFAULT = HERE.parents[1] / "scenarios" / "sts1_nominal.yaml"

import estimator.iteration as iteration  # noqa: E402
from filterpy.kalman import KalmanFilter  # noqa: E402

GOAL = 0.4
"""Issue 20: the whole estimate, converged, at most 0.4× the bare JSBSim loop."""

PARTS = [(filt, "integrate", "integrate (nominal)"),
         (filt, "transition", "transition (Φ_nn, Φ_ne)"),
         (filt, "_full_transitions", "building Φ (active states)"),
         (filt, "_process_noise", "building Q"),
         (filt, "linearize_rows", "linearizing rows (y, H)"),
         (iteration, "forward_pass", "forward filter"),
         (KalmanFilter, "rts_smoother", "RTS smoother"),
         (filt, "_result", "result")]


def breakdown(call) -> tuple[float, float, dict[str, tuple[float, float, int]]]:
    """One run of ``call`` with timers around each part: (wall total, process total,
    {part: (wall s, process s, calls)})."""
    acc = {name: [0.0, 0.0, 0, 0.0, ()] for _, name, _ in PARTS}

    def timed(name, fn):
        @functools.wraps(fn)
        def wrapper(*a, **k):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*a, **k)
            finally:
                acc[name][3] = time.perf_counter() - t0          # the last call's wall time
                acc[name][4] = next((x.shape for x in a if hasattr(x, "shape")), ())   # and its first array
                acc[name][0] += acc[name][3]
                acc[name][1] += time.process_time() - c0
                acc[name][2] += 1
        return wrapper

    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in PARTS]
    for owner, name, fn in saved:
        if fn is None:
            raise SystemExit(f"bench_estimate: {owner.__name__}.{name} is gone (update PARTS)")
        setattr(owner, name, timed(name, fn))
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        call()
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    return total, cpu, {k: tuple(v) for k, v in acc.items()}


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def estimate_inputs(path: Path):
    """What ``estimator.filter.estimate`` takes for the scenario at ``path``, built as
    ``sim.runner.run`` builds it: (scenario, truth, sensors, strapdown data, options,
    initial state, frames)."""
    scenario = load_scenario(path)
    truth = fly(scenario)
    sensors = sense(scenario, truth)
    sd = preprocess(sensors.imu, scenario.preprocess).strapdown
    options = estimator_options(scenario)
    initial = initial_state(truth, float(sd.t[0]), options, scenario.seed)
    return scenario, truth, sensors, sd, options, initial, EarthFrames(scenario.epoch_utc, scenario.dut1_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario, truth, sensors, sd, options, initial, frames = estimate_inputs(args.scenario)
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
    total, cpu, parts = min((breakdown(run_estimate) for _ in range(args.repeat)), key=lambda tp: tp[1])

    E = len(est.t)
    ratio = t_est / t_bare
    print(f"scenario {scenario.name}: {len(sd.t)} strapdown samples, {E} epochs, "
          f"{len(est.residuals.t)} tracking rows, {est.iterations} iterations "
          f"({'converged' if est.converged else 'NOT converged'}), best of {args.repeat}")
    print(f"  estimate (all iterations)  {t_est:7.3f} s   {t_est / est.iterations * 1e3:7.1f} ms/iteration")
    print(f"  bare run() loop            {t_bare:7.3f} s   ({n_steps} JSBSim steps)")
    print(f"  ratio estimate / bare      {ratio:7.3f}×  (goal ≤ {GOAL}×: {verdict(ratio <= GOAL)})")
    print(f"breakdown (timed run, the lowest process time of {args.repeat}: {total:.3f} s wall, "
          f"{cpu:.3f} s process):")
    print(f"  {'part':30s} {'wall':>9s} {'process':>9s} {'share':>7s}")
    rest, rest_cpu = total, cpu
    for _, name, label in PARTS:
        sec, sec_cpu, calls = parts[name][:3]
        rest -= sec
        rest_cpu -= sec_cpu
        print(f"  {label:30s} {sec:7.3f} s {sec_cpu:7.3f} s {100 * sec_cpu / cpu:5.1f} %   ({calls} calls)")
    print(f"  {'other':30s} {rest:7.3f} s {rest_cpu:7.3f} s {100 * rest_cpu / cpu:5.1f} %")
    # the result's own pass: the last forward filter and RTS smoother, on every epoch
    floor = parts["forward_pass"][3] + parts["rts_smoother"][3]
    epochs, states = parts["rts_smoother"][4][:2]           # Xs: (E, n, 1)
    print(f"floor: the result's filterpy pass alone (its forward filter + RTS smoother on {epochs} epochs, "
          f"{states} states) {floor:.3f} s = "
          f"{floor / t_bare:.3f}× bare (goal {GOAL}× {'above' if floor / t_bare < GOAL else 'below'} it)")


if __name__ == "__main__":
    main()
