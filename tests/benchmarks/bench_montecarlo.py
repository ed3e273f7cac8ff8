"""Benchmark: the Monte Carlo costs, side by side in one process, each as a ratio to its goal.

(a) one Monte Carlo run with a shared truth — ``sim.runner.execute(run_scenario(scenario,
    k), truth)``, what a worker does per run — against ``bench_truth.bare_run`` (a bare
    JSBSim ``run()`` loop over the same entry); goal ≤ 0.5× (issue 20). Best of ``--repeat`` after a
    warm-up run (numba caches, imports), alternating with the bare loop; the per-stage split
    is the best run's ``summary["timing"]``.
(b) Monte Carlo throughput, ``sim.montecarlo.montecarlo(scenario, --runs, …)`` with 2
    workers over 1 worker (fresh output files in a temporary directory; wall time of the
    call, cluster start-up and the shared truth flight included), in runs per minute; goal
    ≥ 1.85×. The same ratio without the truth flight (``timing["truth_s"]``) is shown too.
(c) the preprocessor (as ``bench_preprocess.py`` runs it: unit 2 of three platforms with
    seed 1, 50 Hz grid; and the three units with selection, the default) against the floor
    of scipy CubicSpline fit-and-evaluate of the same arrays; goals ≤ 3× and ≤ 8×.

    .venv/bin/python tests/benchmarks/bench_montecarlo.py [--repeat 3] [--runs 6] [SCENARIO]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path


HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from bench_preprocess import CASES, GOALS, measure  # noqa: E402
from bench_truth import bare_run  # noqa: E402

from sim.montecarlo import montecarlo, run_scenario  # noqa: E402
from sim.runner import execute  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.truth import fly  # noqa: E402

DEFAULT = HERE.parents[1] / "scenarios" / "sts1_nominal.yaml"


def one_run(scenario, truth, repeat: int):
    """(best execute seconds, its timing split, best bare-loop seconds, steps)."""
    n_steps = len(truth.t) - 1
    execute(run_scenario(scenario, 0), truth)                       # warm-up
    t_run, split, t_bare = math.inf, {}, math.inf
    for k in range(1, repeat + 1):
        sc = run_scenario(scenario, k)
        start = time.perf_counter()
        result = execute(sc, truth)
        sec = time.perf_counter() - start
        if sec < t_run:
            t_run, split = sec, dict(result.summary["timing"])
        t_bare = min(t_bare, bare_run(scenario, n_steps))
    return t_run, split, t_bare, n_steps


def throughput(scenario, runs: int, workers: int, tmp: Path) -> tuple[float, dict]:
    """(wall seconds, timing) of a fresh Monte Carlo of ``runs`` runs on ``workers`` workers."""
    out = tmp / f"mc-{workers}w.h5"
    start = time.perf_counter()
    stats = montecarlo(scenario, runs, out, workers=workers, force=True, progress=False)
    return time.perf_counter() - start, stats["timing"]


def preprocess_vs_floor(truth, scenario, repeat: int):
    """Rows (label, seconds) exactly as bench_preprocess.py measures them (floor first)."""
    return measure(truth, scenario, repeat, cases=CASES[::2])[0]


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--repeat", type=int, default=3, help="best of N for (a) and (c)")
    parser.add_argument("--runs", type=int, default=6, help="Monte Carlo runs for (b)")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    truth = fly(scenario)

    t_run, split, t_bare, n_steps = one_run(scenario, truth, args.repeat)
    with tempfile.TemporaryDirectory(prefix="bench-mc-") as tmp:
        wall = {k: throughput(scenario, args.runs, k, Path(tmp)) for k in (1, 2)}
    rows = preprocess_vs_floor(truth, scenario, args.repeat)

    print(f"scenario {scenario.name}: {n_steps} truth steps ({truth.t[-1] - truth.t[0]:.1f} s flown)")
    print(f"(a) one Monte Carlo run, shared truth (best of {args.repeat} after a warm-up)")
    print(f"      execute (sensors → score)   {t_run:7.3f} s   "
          + ", ".join(f"{k} {v:.3f}" for k, v in split.items()))
    print(f"      bare JSBSim run() loop      {t_bare:7.3f} s")
    other = t_run - sum(split.values())
    print(f"      (other: initial state, scoring  {other:7.3f} s)")
    ratio_a = t_run / t_bare
    print(f"      ratio run / bare            {ratio_a:7.3f}   (goal ≤ 0.5×: {verdict(ratio_a <= 0.5)})")

    print(f"(b) Monte Carlo throughput, {args.runs} runs, fresh output (wall incl. cluster start and truth)")
    rpm = {}
    for k, (sec, timing) in wall.items():
        rpm[k] = args.runs / sec * 60.0
        per = timing.get("per_run_s", {})
        print(f"      {k} worker{'s' if k > 1 else ' '}  {sec:7.2f} s   {rpm[k]:6.2f} runs/min   "
              f"truth {timing.get('truth_s', 0.0):.2f} s, per run "
              + ", ".join(f"{n} {v:.2f}" for n, v in per.items()))
    ratio_b = rpm[2] / rpm[1]
    ex = [(wall[k][0] - wall[k][1].get("truth_s", 0.0)) for k in (1, 2)]
    print(f"      ratio 2 / 1 workers         {ratio_b:7.3f}   (goal ≥ 1.85×: {verdict(ratio_b >= 1.85)}; "
          f"without the truth flight {ex[0] / ex[1]:.3f})")

    print(f"(c) preprocessor against its CubicSpline floor (best of {args.repeat})")
    base = rows[0][1]
    for label, sec in rows:
        print(f"      {label:42s} {sec * 1e3:8.1f} ms   {sec / base:5.2f}× floor")
    ratio_c = rows[1][1] / base
    print(f"      ratio 1 unit / floor        {ratio_c:7.3f}   (goal ≤ {GOALS[CASES[0]]:g}×: "
          f"{verdict(ratio_c <= GOALS[CASES[0]])})")
    ratio_c3 = rows[2][1] / base
    print(f"      ratio 3 units / floor       {ratio_c3:7.3f}   (goal ≤ {GOALS[CASES[2]]:g}×: "
          f"{verdict(ratio_c3 <= GOALS[CASES[2]])})")
    print(f"summary: (a) {ratio_a:.2f}× bare   (b) {ratio_b:.2f}× with 2 workers   (c) {ratio_c:.2f}× floor")


if __name__ == "__main__":
    main()
