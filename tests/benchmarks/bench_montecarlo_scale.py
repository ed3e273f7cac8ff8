"""Benchmark: the Monte Carlo parent's memory and the file's bytes per run against N (issue 20).

A short scenario (``tests/benchmarks/mc_short.yaml``: three minutes of flight, one platform IMU,
no ACIP; or SCENARIO) is run N₁ times on the local dask cluster (``--workers``, default 2)
into a fresh output, then extended to N₂ runs (the same command with ``-n N₂``, which
resumes: the first N₁ runs are folded again from the file, the rest run). Each study runs
in its own child process, so its peak resident memory (``getrusage(RUSAGE_SELF)``, the
parent only: the dask workers are other processes) is the parent's alone. Printed per N:
parent max RSS, file bytes per run, the wall time and the final step (``timing.finish_s``:
statistics written, the partial file renamed into place). Goal: max RSS flat in N
(≤ 1 GB at any N), ≤ 0.3 MB per run (sts1_nominal's 1,825 epochs; a short run stores
fewer).

    python tests/benchmarks/bench_montecarlo_scale.py [--n 200 2000] [--workers 2] [SCENARIO]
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
from sim.montecarlo import montecarlo
from sim.scenario import load_scenario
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


def study(scenario: Path, n: int, out: Path, workers: int, parent_only: Path | None = None) -> dict:
    """One ``montecarlo`` call in a child process (cwd = the repository root); with
    ``parent_only`` (a Monte Carlo file), the parent's side alone: N commits of its run 0
    through the run store and the running statistics, no dask, no simulation."""
    code = CHILD if parent_only is None else PARENT_ONLY
    proc = subprocess.run([sys.executable, "-c", code, str(scenario), str(n), str(out), str(workers),
                           str(parent_only)], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(proc.stderr)
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["bytes"] = out.stat().st_size
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--n", type=int, nargs="+", default=[200, 2000], help="study sizes, increasing")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", type=Path, default=None, help="write the study here (kept)")
    parser.add_argument("--parent-only", type=Path, default=None, metavar="MC_FILE",
                        help="the parent's side alone: N commits of MC_FILE's run 0 (its scenario: give it)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-mc-scale-") as tmp:
        out = args.keep or Path(tmp) / "mc.h5"
        rows = []
        for n in sorted(args.n):
            row = study(args.scenario, n, out, args.workers, args.parent_only)
            rows.append((n, row))
            t = row["timing"]
            print(f"N = {n:6d}: parent max RSS {row['max_rss_kb'] / 1024:8.1f} MB   "
                  f"{row['bytes'] / n / 1e6:6.3f} MB per run ({row['bytes'] / 1e6:.1f} MB)   "
                  f"wall {t['wall_s']:8.1f} s (resumed {t['resumed_runs']})   final step {t['finish_s']:.3f} s",
                  flush=True)
    (n0, a), (n1, b) = rows[0], rows[-1]
    if n1 == n0:
        return
    slope = (b["max_rss_kb"] - a["max_rss_kb"]) / 1024 / (n1 - n0)          # MB per run
    at_max = b["max_rss_kb"] / 1024 + max(slope, 0.0) * (MAX_RUNS - n1)
    print(f"summary: parent max RSS {a['max_rss_kb'] / 1024:.0f} MB at N = {n0}, {b['max_rss_kb'] / 1024:.0f} MB "
          f"at N = {n1} ({slope * 1e3:+.1f} MB per 1,000 runs, {at_max:.0f} MB at N = {MAX_RUNS:,}; goal flat, "
          f"≤ 1 GB at any N: {'met' if at_max <= 1024 else 'NOT met'})   {b['bytes'] / n1 / 1e6:.3f} MB per run")


if __name__ == "__main__":
    main()
