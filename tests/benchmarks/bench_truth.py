"""Benchmark: ``sim.truth.fly`` on sts1_nominal against a bare JSBSim ``run()`` loop over the
same entry, side by side in one process (issue 2 goal: ratio ≤ 1.5).

The bare loop loads the same vehicle, sets the same initial conditions and writes the same
guidance commands at the same cycle (so it flies the same trajectory for the same number
of steps), but reads and records nothing. Runs alternate; the best of ``--repeat`` counts.

    .venv/bin/python tests/benchmarks/bench_truth.py [--repeat 3] [SCENARIO]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from sim.guidance import Guidance
from sim.scenario import load_scenario
from sim.truth import _new_fdm, _set_initial_conditions, fly

DEFAULT = Path(__file__).resolve().parents[2] / "scenarios" / "sts1_nominal.yaml"


def bare_run(scenario, n_steps: int) -> float:
    """Seconds for ``n_steps`` bare ``fdm.run()`` calls flying the scenario's guidance."""
    s = scenario.truth
    guidance = Guidance(s.alpha_schedule, s.bank)
    fdm = _new_fdm(s.step_s)
    fdm["fcs/bank-rate-limit-rad_sec"] = guidance.roll_rate_rad_s
    _set_initial_conditions(fdm, s.entry_interface, guidance.alpha(30.0))
    fdm.run_ic()
    alpha0 = guidance.alpha(fdm["velocities/mach"])
    _set_initial_conditions(fdm, s.entry_interface, alpha0)
    fdm.run_ic()
    node = fdm.get_property_manager().get_node
    set_alpha, set_bank = node("fcs/alpha-cmd-rad").set_double_value, node("fcs/bank-cmd-rad").set_double_value
    get_mach = node("velocities/mach").get_double_value
    set_alpha(guidance.alpha(get_mach()))
    set_bank(guidance.bank(s.entry_interface.time_s))
    fdm.run_ic()
    run = fdm.run
    cycle = max(1, round(s.guidance_period_s / s.step_s))
    t0 = s.entry_interface.time_s
    start = time.perf_counter()
    k = 0
    while k < n_steps:
        for _ in range(min(cycle, n_steps - k)):
            run()
        k += cycle
        set_alpha(guidance.alpha(get_mach()))
        set_bank(guidance.bank(t0 + k * s.step_s))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    t_fly, t_bare = math.inf, math.inf
    for _ in range(args.repeat):
        start = time.perf_counter()
        truth = fly(scenario)
        t_fly = min(t_fly, time.perf_counter() - start)
        n = len(truth.t) - 1
        t_bare = min(t_bare, bare_run(scenario, n))
    print(f"scenario {scenario.name}: {n} steps of {scenario.truth.step_s * 1e3:.4f} ms "
          f"({truth.t[-1] - truth.t[0]:.1f} s flown), best of {args.repeat}")
    print(f"  fly (record Truth)  {t_fly:7.3f} s   {t_fly / n * 1e6:6.2f} µs/step")
    print(f"  bare run() loop     {t_bare:7.3f} s   {t_bare / n * 1e6:6.2f} µs/step")
    print(f"  ratio fly / bare    {t_fly / t_bare:7.3f}   (goal ≤ 1.5)")


if __name__ == "__main__":
    main()
