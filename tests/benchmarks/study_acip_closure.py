"""Study: the errors-off closure budget of the ACIP path (issue 16) — why the mechanization
fed the ACIP's errors-off data closes on the truth to decimetres where the IMU's closes to
mm. sts1_nominal's truth, every ACIP error off (no biases, scale factors, misalignments,
noise, modes); each row integrated from the truth at the first strapdown sample; max over
the entry of |δr|, |δv|, |δθ|.

    python tests/benchmarks/study_acip_closure.py        (from the repository root)

Rows: the truth's own w, f samples (no filter) on the 10 Hz grid, at 170 Hz, and on the
truth grid rotated with the truth attitude; the IMU's errors-off strapdown data; the FIR
(passband / stopband / attenuation) at 10 and 34 Hz; then the clock (known / estimated)
and the lever arm.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import freqz
from scipy.spatial.transform import Rotation, Slerp

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from estimator import acip_bet as ab  # noqa: E402
from estimator.filter import EstimatorOptions  # noqa: E402
from estimator.frames import EarthFrames  # noqa: E402
from estimator.preprocess import preprocess  # noqa: E402
from estimator.strapdown import integrate  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.sensors import acip as acip_sim  # noqa: E402
from sim.sensors import platform_imu, seeds, sense  # noqa: E402
from sim.truth import fly  # noqa: E402

OFF = {"rate_bias_sigma_pct_fs": 0.0, "accel_bias_sigma_pct_fs": 0.0, "rate_scale_factor_sigma_ppm": 0.0,
       "accel_scale_factor_sigma_ppm": 0.0, "rate_misalignment_sigma_arcsec": 0.0,
       "accel_misalignment_sigma_arcsec": 0.0, "rate_noise_sigma_dps": 0.0, "accel_noise_sigma_mg": 0.0,
       "modes": [], "saturate": False}


def main() -> None:
    warnings.simplefilter("ignore")
    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios/sts1_nominal.yaml")
    truth = fly(scenario)
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    imu = scenario.sensors.platform_imu.model_copy(update=platform_imu.ERRORS_OFF)
    sensors = sense(scenario.model_copy(update={"sensors": scenario.sensors.model_copy(
        update={"platform_imu": imu})}), truth)
    strap = preprocess(sensors.imu, scenario.preprocess).strapdown
    base = EstimatorOptions(dynamic_data="acip").resolve()
    R_truth = Rotation.from_quat(truth.q_m50_body, scalar_first=True)
    spl_r = CubicSpline(truth.t, truth.r_m50, axis=0)
    spl_v = CubicSpline(truth.t, truth.v_m50, axis=0)
    slerp = Slerp(truth.t, R_truth)

    def row(name, t, w, f, m50=False):
        """One table row; ``m50``: f already in M50 axes, no attitude integrated (q = 1)."""
        q0 = np.array([1.0, 0.0, 0.0, 0.0]) if m50 else slerp([t[0]])[0].as_quat(scalar_first=True)
        nom = integrate(t, np.ascontiguousarray(w), np.ascontiguousarray(f), spl_r(t[0]), spl_v(t[0]), q0, frames)
        dr = np.linalg.norm(nom.r - spl_r(t), axis=1).max()
        dv = np.linalg.norm(nom.v - spl_v(t), axis=1).max()
        att = "—" if m50 else f"{math.degrees(np.linalg.norm((slerp(t) * Rotation.from_quat(nom.q, scalar_first=True).inv()).as_rotvec(), axis=1).max()) * 3600:.3f}"
        print(f"| {name} | {dr:.4f} | {dv * 1e3:.3f} | {att} |", flush=True)

    def acip(**update):
        settings = scenario.sensors.acip.model_copy(update={**OFF, **update})
        return acip_sim.simulate(settings, truth, None, seeds(scenario.seed)["acip"])

    print("| input | max |δr| m | max |δv| mm/s | max |δθ| ″ |\n|---|---|---|---|")
    t10 = ab.acip_inputs(acip(lever_arm_m=(0, 0, 0), clock_offset_ms=0.0)[0], strap,
                         base.model_copy(update={"acip_clock_offset_s": 0.0})).t
    spl = CubicSpline(truth.t, np.c_[truth.w_body, truth.f_body], axis=0)
    y = spl(t10)
    row("truth w, f samples, 10 Hz grid, no filter", t10, y[:, :3], y[:, 3:])
    t170 = t10[0] + np.arange(int((t10[-1] - t10[0]) * 170.0) + 1) / 170.0
    y = spl(t170)
    row("truth w, f samples, 170 Hz, no filter", t170, y[:, :3], y[:, 3:])
    k = (truth.t >= t10[0]) & (truth.t <= t10[-1])
    row("truth C·f on the truth grid (attitude not integrated)", truth.t[k], np.zeros((k.sum(), 3)),
        R_truth[k].apply(truth.f_body[k]), m50=True)
    row("IMU strapdown data, errors off (50 Hz)", strap.t, strap.w_body, strap.f_body)
    data0 = acip(lever_arm_m=(0, 0, 0), clock_offset_ms=0.0)[0]
    for pb, sb, db, rate in ((2.0, 4.5, 60.0, 10.0), (3.0, 4.5, 60.0, 10.0), (4.0, 4.5, 60.0, 10.0),
                             (3.0, 4.5, 60.0, 34.0), (8.0, 12.0, 60.0, 34.0), (2.0, 4.5, 80.0, 10.0),
                             (2.0, 4.5, 100.0, 10.0), (2.0, 4.5, 120.0, 10.0)):
        o = base.model_copy(update={"acip_clock_offset_s": 0.0, "acip_passband_hz": pb, "acip_stopband_hz": sb,
                                    "acip_stopband_db": db, "acip_rate_hz": rate})
        taps, _ = ab.anti_alias_filter(170.0, o)
        g = np.abs(np.abs(freqz(taps, worN=np.linspace(0.0, 0.1, 201), fs=170.0)[1]) - 1.0).max()
        inp = ab.acip_inputs(data0, strap, o)
        row(f"FIR {pb:g}/{sb:g} Hz {db:g} dB ({len(taps)} taps, max ||H|−1| below 0.1 Hz {g:.1e}), "
            f"{rate:g} Hz grid", inp.t, *ab.corrected(inp, np.zeros(18)))
    for name, update, known in (("+ clock 37 ms, known", {"lever_arm_m": (0, 0, 0)}, True),
                                ("+ clock 37 ms, estimated", {"lever_arm_m": (0, 0, 0)}, False),
                                ("+ lever arm, clock known", {}, True),
                                ("+ lever arm, clock estimated (test_acip_bet's errors-off case)", {}, False)):
        data, errors = acip(**update)
        o = base.model_copy(update={"acip_clock_offset_s": float(errors["clock_offset_s"][0])}) if known else base
        inp = ab.acip_inputs(data, strap, o)
        row(f"FIR 2/4.5 Hz 60 dB, 10 Hz {name}", inp.t, *ab.corrected(inp, np.zeros(18)))


if __name__ == "__main__":
    main()
