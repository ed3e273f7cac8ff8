"""Benchmark: the Monte Carlo parent's memory and the file's bytes per run against N (issue 20).

A short scenario (``tests/benchmarks/mc_short.yaml``: three minutes of flight, one platform IMU,
no ACIP; or SCENARIO) is run N₁ times on the local dask cluster (``--workers``, default 2)
into a fresh output, then extended to N₂ runs (the same command with ``-n N₂``, which
resumes: the first N₁ runs are folded again from the file, the rest run). Each study runs
in its own child process, so its peak resident memory (``getrusage(RUSAGE_SELF)``, the
parent only: the dask workers are other processes) is the parent's alone. ``--rss-every K``
adds the parent's current RSS every K runs and the late slope (the trace's second half):
the scheduler keeps bounded logs (events, transitions: ``distributed.admin.low-level-log-length``
= 1000 entries each), which fill over the first ~1,000 runs, so the slope between two small
N overstates the growth after them. Printed per N:
parent max RSS, file bytes per run, the wall time and the final step (``timing.finish_s``:
statistics written, the partial file renamed into place). Goal: max RSS flat in N
(≤ 1 GB at any N), ≤ 0.3 MB per run (sts1_nominal's 1,825 epochs; a short run stores
fewer).

    python tests/benchmarks/bench_montecarlo_scale.py [--n 200 2000] [--workers 2] [--rss-every K] [SCENARIO]
    python tests/benchmarks/bench_montecarlo_scale.py --parent-only MC.h5 SCENARIO_OF_MC   # no dask

Not in the default test run (pyproject: --ignore=tests/benchmarks). 2,000 runs of the
short scenario take ~35 min on an idle 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))          # this checkout's sim, as the child processes use

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from sim.runfiles import MAX_RUNS  # noqa: E402
DEFAULT = HERE / "mc_short.yaml"

CHILD = """
import json, resource, sys
from pathlib import Path
import psutil
from sim.montecarlo import montecarlo
from sim import montecarlo_store
from sim.scenario import load_scenario
every = int(sys.argv[6])
if every > 0:          # the parent's current RSS every `every` runs committed (stderr)
    commit, done, me = montecarlo_store.AppendStore.commit, [0], psutil.Process()
    def traced(self, record):
        commit(self, record)
        done[0] += 1
        if done[0] % every == 0:
            print(f"rss {done[0]} {me.memory_info().rss}", file=sys.stderr, flush=True)
    montecarlo_store.AppendStore.commit = traced
stats = montecarlo(load_scenario(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]),
                   workers=int(sys.argv[4]), progress=False)
print(json.dumps({"max_rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "timing": stats["timing"], "runs": stats["runs"]}))
"""

PARENT_ONLY = """
import json, resource, sys, time
from pathlib import Path
import h5py
from sim.run_store import read_record
from sim.montecarlo_store import AppendStore, write_statistics
from sim.scenario import load_scenario
scenario, n, out, source = load_scenario(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]), sys.argv[5]
with h5py.File(source, "r") as f:
    record = read_record(f["montecarlo/runs/0"], source)
store = AppendStore(out, scenario.to_yaml(), True)
store.begin(scenario, [str(k) for k in range(n)])
for k in range(n):
    store.commit(dict(record, key=str(k), k=k))
start = time.perf_counter()
store.finish(lambda f, stats: write_statistics(f, n, stats))
print(json.dumps({"max_rss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "runs": n,
                  "timing": {"wall_s": 0.0, "resumed_runs": 0, "finish_s": time.perf_counter() - start}}))
"""


def study(scenario: Path, n: int, out: Path, workers: int, parent_only: Path | None = None,
          rss_every: int = 0) -> dict:
    """One ``montecarlo`` call in a child process (cwd = the repository root); with
    ``parent_only`` (a Monte Carlo file), the parent's side alone: N commits of its run 0
    through the run store and the running statistics, no dask, no simulation. With
    ``rss_every`` > 0 the row's ``rss_trace`` holds (runs committed, parent's current RSS
    in bytes) every ``rss_every`` runs of this call."""
    code = CHILD if parent_only is None else PARENT_ONLY
    proc = subprocess.run([sys.executable, "-c", code, str(scenario), str(n), str(out), str(workers),
                           str(parent_only), str(rss_every)], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(proc.stderr)
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["bytes"] = out.stat().st_size
    row["rss_trace"] = [(int(w[1]), int(w[2])) for w in (line.split() for line in proc.stderr.splitlines())
                        if len(w) == 3 and w[0] == "rss"]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--n", type=int, nargs="+", default=[200, 2000], help="study sizes, increasing")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", type=Path, default=None, help="write the study here (kept)")
    parser.add_argument("--parent-only", type=Path, default=None, metavar="MC_FILE",
                        help="the parent's side alone: N commits of MC_FILE's run 0 (its scenario: give it)")
    parser.add_argument("--rss-every", type=int, default=0, metavar="K",
                        help="also print the parent's current RSS every K runs of each study (dask studies)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-mc-scale-") as tmp:
        out = args.keep or Path(tmp) / "mc.h5"
        rows = []
        for n in sorted(args.n):
            row = study(args.scenario, n, out, args.workers, args.parent_only, args.rss_every)
            rows.append((n, row))
            for runs, rss in row["rss_trace"]:
                print(f"  {runs:6d} runs committed by this call: parent RSS {rss / 2 ** 20:8.1f} MB", flush=True)
            t = row["timing"]
            print(f"N = {n:6d}: parent max RSS {row['max_rss_kb'] / 1024:8.1f} MB   "
                  f"{row['bytes'] / n / 1e6:6.3f} MB per run ({row['bytes'] / 1e6:.1f} MB)   "
                  f"wall {t['wall_s']:8.1f} s (resumed {t['resumed_runs']})   final step {t['finish_s']:.3f} s",
                  flush=True)
    (n0, a), (n1, b) = rows[0], rows[-1]
    trace = b["rss_trace"]
    if len(trace) >= 4:
        # the late slope: the second half of the largest study's trace, after the scheduler's
        # bounded logs (events and transitions, distributed.admin.low-level-log-length
        # entries each) have filled — what the parent grows by per run from then on
        (r0, m0), (r1, m1) = trace[len(trace) // 2], trace[-1]
        late = (m1 - m0) / 2 ** 20 / (r1 - r0)
        at_max = b["max_rss_kb"] / 1024 + max(late, 0.0) * (MAX_RUNS - n1)
        print(f"late slope (commits {r0}–{r1} of the N = {n1} call): {late * 1e3:+.1f} MB per 1,000 runs, "
              f"{at_max:.0f} MB at N = {MAX_RUNS:,} (goal ≤ 1 GB at any N: {'met' if at_max <= 1024 else 'NOT met'})")
    if n1 == n0:
        return
    slope = (b["max_rss_kb"] - a["max_rss_kb"]) / 1024 / (n1 - n0)          # MB per run
    at_max = b["max_rss_kb"] / 1024 + max(slope, 0.0) * (MAX_RUNS - n1)
    print(f"summary: parent max RSS {a['max_rss_kb'] / 1024:.0f} MB at N = {n0}, {b['max_rss_kb'] / 1024:.0f} MB "
          f"at N = {n1} ({slope * 1e3:+.1f} MB per 1,000 runs, {at_max:.0f} MB at N = {MAX_RUNS:,}; goal flat, "
          f"≤ 1 GB at any N: {'met' if at_max <= 1024 else 'NOT met'})   {b['bytes'] / n1 / 1e6:.3f} MB per run")


if __name__ == "__main__":
    main()
