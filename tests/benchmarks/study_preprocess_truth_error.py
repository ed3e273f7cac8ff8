"""Study: the preprocessor's deterministic error on one truth (issue 17's shared-truth lead).

In a Monte Carlo with the truth shared every run's preprocessor sees the same trajectory,
so whatever error the spline fitting makes on that trajectory's dynamics is common to the
runs. This flies the scenario, senses it with every platform error off (``ERRORS_OFF``:
Table 1 terms, noise, quantization, jitter), preprocesses it as the run does, and prints
the derived body acceleration's error against the truth's specific force at the CG (rms
per body axis) and its integral in M50 from each of a few times to the first radar
acquisition — the velocity and position it would leave on the untracked arc of the BET
propagated back from the tracked arc::

    python tests/benchmarks/study_preprocess_truth_error.py [SCENARIO] [--acquisition-s 1368]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from estimator.preprocess import preprocess
from sim.scenario import load_scenario
from sim.sensors import platform_imu, sense
from sim.truth import fly

ROOT = Path(__file__).resolve().parents[2]
MG = 9.80665e-3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "sts1_nominal.yaml"))
    ap.add_argument("--acquisition-s", type=float, default=1368.0)
    args = ap.parse_args()
    scenario = load_scenario(args.scenario)
    truth = fly(scenario)
    imu = scenario.sensors.platform_imu.model_copy(update=platform_imu.ERRORS_OFF)
    clean = scenario.model_copy(update={"sensors": scenario.sensors.model_copy(update={"platform_imu": imu})})
    strapdown = preprocess(sense(clean, truth).imu, scenario.preprocess).strapdown
    t = np.asarray(strapdown.t)
    f_true = CubicSpline(truth.t, truth.f_body, axis=0)(t)
    C_m50_b = Rotation.from_quat(CubicSpline(truth.t, truth.q_m50_body, axis=0)(t), scalar_first=True)
    df_body = np.asarray(strapdown.f_body) - f_true
    df_m50 = C_m50_b.apply(df_body)
    dt = np.gradient(t)
    print(f"{len(t)} samples, {t[0]:.0f}–{t[-1]:.0f} s; derived − true specific force, rms per body axis: "
          + " ".join(f"{v:.4f}" for v in np.sqrt((df_body ** 2).mean(axis=0)) / MG) + " mg")
    for t0 in (t[0], 600.0, 900.0, 1200.0):
        s = (t >= t0) & (t <= args.acquisition_s)
        dv = (df_m50[s] * dt[s, None]).sum(axis=0)
        dr = (df_m50[s] * dt[s, None] * (t[s, None] - t0)).sum(axis=0)
        print(f"  from {t0:.0f} s to {args.acquisition_s:.0f} s: ∫δf dt = {np.round(dv * 100, 3)} cm/s, "
              f"∫(t − t0)δf dt = {np.round(dr, 3)} m (M50)")


if __name__ == "__main__":
    main()
