"""Benchmark: preprocess the whole sts1_nominal entry to a 50 Hz grid, against the floor of
scipy CubicSpline fit-and-evaluate (values and first derivative) of the same arrays.

    .venv/bin/python tests/benchmarks/bench_preprocess.py [--repeat 7]

Prints the best-of-N wall times side by side, each as a ratio to the floor, with its goal
and "met / NOT met" where the issue sets one (issue 20: one unit ≤ 3×, three units with
selection, the default, ≤ 8×). Flies JSBSim once (a few seconds) and simulates the three
platform IMUs with Table 1 errors.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from estimator.preprocess import PreprocessOptions, output_grid, preprocess

ROOT = Path(__file__).resolve().parents[2]


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


CASES = ("preprocess 1 unit, rotation, interpolate", "preprocess 1 unit, euler, interpolate",
         "preprocess 3 units, select", "preprocess 1 unit, adaptive smoothing")
GOALS = {CASES[0]: 3.0, CASES[2]: 8.0}
"""Issue 20's goals: ratio to the floor (the other rows are shown for information)."""


def verdict(ratio: float, label: str) -> str:
    """``(goal ≤ G×: met)`` / ``NOT met`` for a row with a goal, else ''."""
    goal = GOALS.get(label)
    if goal is None:
        return ""
    return f"(goal ≤ {goal:g}×: {'met' if ratio <= goal else 'NOT met'})"


def measure(truth, scenario, repeat: int, cases=CASES):
    """Rows (label, best seconds), the CubicSpline floor first, and the (knots, outputs)
    counts: the three platform IMUs of ``scenario`` on ``truth`` (Table 1 errors, seed 1)."""
    from sim.sensors.platform_imu import simulate
    records, _ = simulate(scenario.sensors.platform_imu, truth, None, np.random.SeedSequence(1))
    rec = records[1]
    opts = PreprocessOptions(rate_hz=50.0, selection="fixed")
    t_out = output_grid(rec.t[0], rec.t[-1], opts)
    y = np.column_stack([rec.v_m50, rec.q_body_platform])

    def floor():
        cs = CubicSpline(rec.t, y)
        cs(t_out)
        cs(t_out, 1)

    setups = {CASES[0]: (opts, rec),
              CASES[1]: (opts.model_copy(update={"attitude_path": "euler"}), rec),
              CASES[2]: (PreprocessOptions(rate_hz=50.0), records),
              CASES[3]: (opts.model_copy(update={"smoothing": "adaptive"}), rec)}
    preprocess(rec, opts)                                          # warm-up (numba, caches)
    rows = [("scipy CubicSpline fit+evaluate (floor)", best(floor, repeat))]
    for label in cases:
        o, recs = setups[label]
        rows.append((label, best(lambda: preprocess(recs, o), max(1, repeat if "adaptive" not in label else 2))))
    return rows, (len(rec.t), len(t_out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    from sim.scenario import load_scenario
    from sim.truth import fly
    scenario = load_scenario(ROOT / "scenarios" / "sts1_nominal.yaml")
    rows, (knots, outputs) = measure(fly(scenario), scenario, args.repeat)
    print(f"{knots} downlist samples → {outputs} output samples at 50 Hz")
    base = rows[0][1]
    for label, sec in rows:
        print(f"  {label:44s} {sec * 1e3:8.1f} ms   {sec / base:5.2f}× floor   {verdict(sec / base, label)}")


if __name__ == "__main__":
    main()
