"""The cost of each of the world's tracking effects (issue 17): one `bet run` per case.

    python tests/benchmarks/study_effect_costs.py [--seed 1] [--scenario scenarios/sts1_nominal.yaml]

Each row runs ``python -m sim.cli run SCENARIO --set KEY=VALUE ... --json`` (a fresh process,
the command anyone can rerun) and prints the BET's tracked and whole-entry rms errors, the
tracked formal σ and the rows accepted, as a Markdown table. One realization per row: a row
can come out below the default by chance; the Monte Carlo is the statistic.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from checkout_path import ROOT  # this checkout first on sys.path; the runs use its sim too
from sim.sensors.tracking import EFFECTS_OFF

OFF = [f"sensors.tracking.{key}={str(value).lower()}" for key, value in EFFECTS_OFF.items()]

CASES = [
    ("every one", "off (every `sensors.tracking` effect switch off)", OFF),
    ("every one", "**on, modelled / estimated (the default)**", []),
    ("every one", "on, station parameters considered", ["estimate.station_parameters=consider"]),
    ("light time", "off", ["sensors.tracking.light_time=false"]),
    ("light time", "on, ignored", ["estimate.light_time=ignore"]),
    ("troposphere", "off", ["sensors.tracking.troposphere=false"]),
    ("troposphere", "on, ignored", ["estimate.troposphere=ignore"]),
    ("station survey 2 m", "off", ["sensors.tracking.station_survey_sigma_m=0"]),
    ("station survey 2 m", "on, ignored", ["estimate.station_survey_sigma_m=0"]),
    ("station clocks 0.1 ms", "off", ["sensors.tracking.clock_offset_sigma_ms=0"]),
    ("station clocks 0.1 ms", "on, ignored", ["estimate.clock_offset_sigma_ms=0"]),
    ("angle biases 0.02 mrad", "off", ["sensors.tracking.angle_bias_sigma_mrad=0"]),
    ("angle biases 0.02 mrad", "on, ignored", ["estimate.angle_bias_sigma_mrad=0"]),
]


def run_case(scenario: str, seed: int, sets: list[str], workdir: Path) -> dict:
    out = workdir / "run.h5"
    cmd = [sys.executable, "-m", "sim.cli", "run", scenario, "-o", str(out), "--json",
           "--set", f"seed={seed}"] + [a for s in sets for a in ("--set", s)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {done.returncode}: {done.stderr.strip().splitlines()[-1:]}")
    out.unlink(missing_ok=True)
    return json.loads(done.stdout)


def row(effect: str, case: str, sets: list[str], s: dict) -> str:
    b = s["bet"]
    r = s["residuals"]
    sets_text = "`EFFECTS_OFF`" if sets is OFF else " ".join(f"`{x}`" for x in sets)
    flag = "" if s["converged"] else ", not converged"
    return (f"| {effect} | {case}{f' ({sets_text})' if sets_text else ''} | "
            f"{b['tracked_pos_rms_m']:.2f} m (σ {b['tracked_sigma_pos_rms_m']:.2f}) | "
            f"{100 * b['tracked_vel_rms_mps']:.2f} cm/s | {b['tracked_att_rms_arcsec']:.1f}″ | "
            f"{b['pos_rms_m']:.1f} m | {100 * b['vel_rms_mps']:.2f} cm/s | {b['att_rms_arcsec']:.1f}″ | "
            f"{r['accepted']} / {r['offered']}{flag} |")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--scenario", default="scenarios/sts1_nominal.yaml")
    a = p.parse_args(argv)
    scenario = str(Path(a.scenario).resolve())       # as given, from the caller's folder
    print("| effect | case (`--set`) | tracked pos (formal σ) | vel | att | whole pos | vel | att | rows accepted |")
    print("|---|---|---|---|---|---|---|---|---|")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for effect, case, sets in CASES:
            print(row(effect, case, sets, run_case(scenario, a.seed, sets, Path(tmp))), flush=True)
    print(f"\n{len(CASES)} runs, {time.perf_counter() - start:.0f} s wall")


if __name__ == "__main__":
    main()
