"""Study (issue 10): preprocessing error against truth versus the reversal roll acceleration.

Flies sts1 with the jet-like roll law (``truth.attitude_control: rcs``) at stability-axis
roll accelerations of 0.5, 1, 1.5, 3 and 6 °/s² (and the shaped baseline, sts1_nominal),
observes each truth with the scenario's platform IMUs twice — all error terms off, and the
scenario's own (Table 1) errors — preprocesses with ``smoothing`` interpolate and adaptive,
and prints the 3-axis error magnitude against truth (rms and max; °/s and mg) over the
whole entry and in quiescent flight (outside [T − 5 s, T + 45 s] of every roll T), plus the
largest per-axis quiescent rms (the paper's ≤ 0.01 °/s, ≤ 1 mg check).

Everything but the swept parameter comes from the scenarios (sensor settings, preprocess
options, seed); "errors off" zeroes every error term of the platform IMU settings (the
fields in YAML error units: µg, ppm, arcsec, °/h…, cm/s), keeping its geometry. Errors are
taken on truth samples (every 6th JSBSim step, 20 Hz), so the truth is not interpolated.

    python tests/benchmarks/study_reversal_accel.py [--accels 0.5 1 1.5 3 6]

Not collected by pytest (not named test_*); a few minutes.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from estimator.frames import EarthFrames
from estimator.preprocess import preprocess
from sim.guidance import Guidance
from sim.scenario import load_scenario
from sim.score import DEG, G0_MPS2, strapdown_errors
from sim.sensors import seeds
from sim.sensors.platform_imu import ERRORS_OFF, simulate
from sim.truth import fly

ROOT = Path(__file__).resolve().parents[2]
NOMINAL = ROOT / "scenarios" / "sts1_nominal.yaml"
RCS = ROOT / "scenarios" / "sts1_rcs.yaml"
MANOEUVRE_S = (-5.0, 45.0)
MG = 1e-3 * G0_MPS2


def errors_off(imu_settings):
    """The scenario's platform IMU settings with every sensor error zeroed (the lever arm
    and the known latency stay: the preprocessor corrects them)."""
    return imu_settings.model_copy(update=ERRORS_OFF)


def quiescent(t: np.ndarray, scenario) -> np.ndarray:
    """Samples outside every roll manoeuvre window."""
    rolls = Guidance(scenario.truth.alpha_schedule, scenario.truth.bank).roll_times()
    return ~np.any([(t > T + MANOEUVRE_S[0]) & (t < T + MANOEUVRE_S[1]) for T in rolls], axis=0)


def stats(err: np.ndarray, scale: float) -> tuple[float, float]:
    mag = np.linalg.norm(err, axis=1) / scale
    return float(np.sqrt(np.mean(mag**2))), float(mag.max())


def case(scenario) -> list[dict]:
    """Rows (one per sensor setting × smoothing) for one flown scenario."""
    start = time.perf_counter()
    truth = fly(scenario)
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    rows = []
    for sensors, settings in (("errors off", errors_off(scenario.sensors.platform_imu)),
                              ("Table 1", scenario.sensors.platform_imu)):
        imu, _ = simulate(settings, truth, frames, seeds(scenario.seed)["platform_imu"])
        lo = max(r.t[r.valid][0] for r in imu)
        hi = min(r.t[r.valid][-1] for r in imu)
        t = truth.t[::6]
        t = t[(t >= lo) & (t <= hi)]
        calm = quiescent(t, scenario)
        for smoothing in ("interpolate", "adaptive"):
            options = scenario.preprocess.model_copy(update={"smoothing": smoothing})
            sd = preprocess(imu, options, t=t).strapdown
            dw, df = strapdown_errors(sd, truth)
            rows.append({
                "sensors": sensors, "smoothing": smoothing,
                "rate": stats(dw, DEG), "accel": stats(df, MG),
                "rate_q": stats(dw[calm], DEG), "accel_q": stats(df[calm], MG),
                "rate_q_axis": float(np.sqrt(np.mean((dw[calm] / DEG) ** 2, axis=0)).max()),
                "accel_q_axis": float(np.sqrt(np.mean((df[calm] / MG) ** 2, axis=0)).max())})
    print(f"  ({scenario.truth.attitude_control}: flown, sensed, preprocessed in "
          f"{time.perf_counter() - start:.0f} s)", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--accels", type=float, nargs="+", default=[0.5, 1.0, 1.5, 3.0, 6.0],
                        help="rcs roll acceleration limits, deg/s²")
    args = parser.parse_args()
    rcs = load_scenario(RCS)
    cases = [("shaped", load_scenario(NOMINAL))]
    for a in args.accels:
        truth = rcs.truth.model_copy(update={"rcs": rcs.truth.rcs.model_copy(
            update={"roll_accel_limit_deg_s2": a})})
        cases.append((f"rcs {a:g} °/s²", rcs.model_copy(update={"truth": truth})))
    results = [(label, case(scenario)) for label, scenario in cases]
    head = (f"{'truth':<15}{'sensors':<12}{'smoothing':<13}"
            f"{'rate rms':>9}{'max':>8}{'accel rms':>10}{'max':>7}"
            f"{'q rate rms':>11}{'max':>8}{'q acc rms':>10}{'max':>7}{'q axis °/s':>11}{'q axis mg':>10}")
    print("\nerrors against truth, 3-axis magnitude: whole entry, then quiescent (q: outside "
          f"[T{MANOEUVRE_S[0]:+g}, T+{MANOEUVRE_S[1]:g}] s of each roll); °/s and mg; "
          "q axis: largest per-axis quiescent rms\n")
    print(head)
    print("-" * len(head))
    for label, rows in results:
        for r in rows:
            print(f"{label:<15}{r['sensors']:<12}{r['smoothing']:<13}"
                  f"{r['rate'][0]:>9.5f}{r['rate'][1]:>8.4f}{r['accel'][0]:>10.4f}{r['accel'][1]:>7.2f}"
                  f"{r['rate_q'][0]:>11.5f}{r['rate_q'][1]:>8.4f}{r['accel_q'][0]:>10.4f}{r['accel_q'][1]:>7.2f}"
                  f"{r['rate_q_axis']:>11.5f}{r['accel_q_axis']:>10.4f}")


if __name__ == "__main__":
    main()
