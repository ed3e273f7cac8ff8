"""Benchmark: strapdown mechanization over the whole sts1_nominal entry at 50 Hz (errors-off
/strapdown data from the real platform simulator and preprocessor), against pyins'
``pyins.strapdown.Integrator`` (python-ins) on the same data, plus the transition cost.

    .venv/bin/python tests/benchmarks/bench_strapdown.py [--repeat 7]

Prints µs per sample (best of N after compilation) side by side, the ratio, and each
one's end-of-entry position error against the truth (goal: ours ≤ pyins at ≤ 1 cm).
pyins integrates in a local-level NED frame with its own Earth model (WGS-84 normal
gravity along the vertical with a linear height correction, Earth rate) from angle and
velocity increments (coning/sculling, Savage 1998); our truth has J2 gravitation, so its
closure error is mostly its gravity model at entry altitudes, not its scheme.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from estimator.frames import EarthFrames, enu_from_ecef_matrix, geodetic_to_ecef
from estimator.preprocess import PreprocessOptions, preprocess
from estimator.strapdown import integrate, transition
from sim.sensors.platform_imu import ERRORS_OFF

ROOT = Path(__file__).resolve().parents[2]
OFF = ERRORS_OFF


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def pyins_run(sd, truth, k0, frames):
    """pyins on the same data: initial PVA from the truth at sd.t[0], NED/body conventions."""
    import pyins.strapdown
    import pyins.transform
    from pyins.util import ACCEL_COLS, GYRO_COLS, TRAJECTORY_COLS

    t0 = sd.t[0]
    lat, lon, alt = truth.lat[k0], truth.lon[k0], truth.alt[k0]
    r_e, v_e = frames.m50_to_ecef(t0, truth.r_m50[k0], truth.v_m50[k0])
    C_enu_e = enu_from_ecef_matrix(lat, lon)
    C_ned_e = np.array([C_enu_e[1], C_enu_e[0], -C_enu_e[2]])
    v_ned = C_ned_e @ v_e
    C_n_b = C_ned_e @ frames.C_m50_ecef(t0).inv().as_matrix() @ Rotation.from_quat(
        truth.q_m50_body[k0], scalar_first=True).as_matrix()
    rph = pyins.transform.mat_to_rph(C_n_b)
    pva = pd.Series(np.concatenate([[np.degrees(lat), np.degrees(lon), alt], v_ned, rph]),
                    index=TRAJECTORY_COLS)
    imu = pd.DataFrame(np.hstack([sd.w_body, sd.f_body]), index=sd.t, columns=GYRO_COLS + ACCEL_COLS)
    return pva, imu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    from sim.scenario import load_scenario
    from sim.sensors.platform_imu import simulate
    from sim.truth import fly
    import pyins.strapdown

    scenario = load_scenario(ROOT / "scenarios" / "sts1_nominal.yaml")
    truth = fly(scenario)
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    records = simulate(scenario.sensors.platform_imu.model_copy(update=OFF), truth, None,
                       np.random.SeedSequence(1))[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sd = preprocess(records, PreprocessOptions(rate_hz=50.0, selection="fixed")).strapdown
    n = len(sd.t)
    k0 = int(np.searchsorted(truth.t, sd.t[0] - 1e-9))
    k1 = int(np.searchsorted(truth.t, sd.t[-1] - 1e-9))
    assert abs(truth.t[k0] - sd.t[0]) < 1e-9 and abs(truth.t[k1] - sd.t[-1]) < 1e-9
    r_end = truth.r_m50[k1]

    # ours
    run = lambda: integrate(sd.t, sd.w_body, sd.f_body, truth.r_m50[k0], truth.v_m50[k0],
                            truth.q_m50_body[k0], frames)
    run()
    t_ours, nom = best(run, args.repeat)
    e_ours = np.linalg.norm(nom.r[-1] - r_end)

    # pyins: increments (coning/sculling), then the Integrator
    pva, imu = pyins_run(sd, truth, k0, frames)
    inc = pyins.strapdown.compute_increments_from_imu(imu, "rate")
    pyins.strapdown.Integrator(pva).integrate(inc.iloc[:10])                 # compile
    t_inc, _ = best(lambda: pyins.strapdown.compute_increments_from_imu(imu, "rate"), args.repeat)
    t_py, traj = best(lambda: pyins.strapdown.Integrator(pva).integrate(inc), args.repeat)
    last = traj.iloc[-1]
    r_e = geodetic_to_ecef(np.radians(last["lat"]), np.radians(last["lon"]), last["alt"])
    e_py = np.linalg.norm(frames.ecef_to_m50(sd.t[-1], r_e) - r_end)

    us = lambda s, m: 1e6 * s / m
    print(f"sts1_nominal errors-off /strapdown, 50 Hz, {n} samples ({sd.t[0]:.0f}–{sd.t[-1]:.0f} s), "
          f"best of {args.repeat}")
    print(f"{'':28s}{'µs/sample':>10s}{'end |Δr| (m)':>15s}")
    print(f"{'ours (RK4, M50, J2)':28s}{us(t_ours, n):10.3f}{e_ours:15.4f}")
    print(f"{'pyins Integrator.integrate':28s}{us(t_py, n - 1):10.3f}{e_py:15.1f}")
    print(f"{'  + compute_increments':28s}{us(t_py + t_inc, n - 1):10.3f}")
    print(f"ratio ours / pyins: {t_ours / n / (t_py / (n - 1)):.2f} "
          f"(with its increments: {t_ours / n / ((t_py + t_inc) / (n - 1)):.2f})")

    # transition at 1 Hz epochs along the 50 Hz nominal (0.1 s sub-steps)
    C_mp = Rotation.from_quat(truth.q_m50_body[k0], scalar_first=True).as_matrix()
    epochs = np.arange(0, n, 50)
    transition(nom, C_mp, epochs[:3], frames)
    t_tr, _ = best(lambda: transition(nom, C_mp, epochs, frames), args.repeat)
    print(f"transition: {len(epochs)} epochs at 1 Hz, max_step 0.1 s: {us(t_tr, len(epochs) - 1):.1f} µs/epoch "
          f"({1e3 * t_tr:.1f} ms in all)")


if __name__ == "__main__":
    main()
