"""Benchmark: this checkout's ``estimator.iteration.iterate`` against a revision's, paired in one
process on the same sts1_nominal inputs (the iteration's own speed, free of the machine's drift
between processes).

Flies the scenario once, senses and preprocesses it (``bench_estimate.estimate_inputs``); loads
``estimator/iteration.py`` of REV (``git show REV:estimator/iteration.py``) as a module of its
own; then alternates ``estimator.filter.estimate`` with each ``iterate`` swapped in, ``--pairs``
times, and prints the process time of each, the per-pair ratio and its median, and whether the
two give the same BET (largest difference of the smoothed position and covariance).

    python tests/benchmarks/bench_iteration_paired.py [--rev HEAD~1] [--pairs 6] [SCENARIO]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)

import numpy as np  # noqa: E402

import estimator.filter as filt  # noqa: E402
from bench_estimate import DEFAULT, estimate_inputs  # noqa: E402


def revision_iterate(rev: str, folder: Path):
    """``iterate`` of ``estimator/iteration.py`` at git revision ``rev``, as its own module."""
    source = subprocess.run(["git", "show", f"{rev}:estimator/iteration.py"], cwd=HERE.parents[1],
                            capture_output=True, text=True)
    if source.returncode != 0:
        raise SystemExit(f"bench_iteration_paired: --rev {rev}: {source.stderr.strip()}")
    path = folder / "iteration_at_rev.py"
    path.write_text(source.stdout)
    spec = importlib.util.spec_from_file_location("iteration_at_rev", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module                 # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module.iterate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--rev", default="HEAD~1", help="the revision whose iteration is the reference")
    parser.add_argument("--pairs", type=int, default=6)
    args = parser.parse_args()
    _, _, sensors, sd, options, initial, frames = estimate_inputs(args.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        variants = {"this checkout": filt.iterate, f"at {args.rev}": revision_iterate(args.rev, Path(tmp))}

        def run(name):
            filt.iterate = variants[name]
            start = time.process_time()
            est = filt.estimate(sd, sensors.tracking, initial, frames, options)
            return time.process_time() - start, est

        try:
            for name in variants:                      # warm-up (numba, caches)
                run(name)
            times = {name: [] for name in variants}
            last = {}
            for _ in range(args.pairs):
                for name in variants:
                    t, last[name] = run(name)
                    times[name].append(t)
        finally:
            filt.iterate = variants["this checkout"]
    (a, ta), (b, tb) = times.items()
    ratio = np.array(ta) / np.array(tb)
    for name, ts in times.items():
        print(f"  {name:18s} median {np.median(ts):6.3f} s   min {min(ts):6.3f} s   (process time, {args.pairs} runs)")
    print(f"  ratio per pair      {' '.join(f'{r:.3f}' for r in ratio)}")
    ea, eb = last[a].smoothed, last[b].smoothed
    print(f"  same BET: smoothed position differs by {np.max(np.abs(ea.r_m50 - eb.r_m50)):.2e} m at most, "
          f"covariance by {np.max(np.abs(ea.P - eb.P)):.2e}; iterations {last[a].iterations} / {last[b].iterations}")
    print(f"summary: this checkout's iteration {np.median(ratio):.3f}× the one at {args.rev} (median of {args.pairs} pairs)")


if __name__ == "__main__":
    main()
