"""Sensor realism (issue 10, items 1, 2, 4, sensor side): lever arms, time tags, accumulator
phase, resolver digitization.

References are independent of the model code: a dense quadrature of the sensed force at
the lever-arm point (analytic motion), a per-step trapezoid of ω̇×r + ω×(ω×r) with the
truth's own Euler ω̇ (JSBSim), analytic derivatives of the synthetic ACIP rates, numpy
Monte Carlo of the resolver digitization.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from pydantic import ValidationError
from scipy.integrate import cumulative_simpson
from scipy.spatial.transform import Rotation

from estimator.errors import InputError
from sim.scenario import load_scenario
from sim.sensors import SensorData, acip, platform_imu as pim
from sim.sensors.platform_imu import G0, PlatformImuSettings
from conftest import STS1_NOMINAL
from synthetic_truth import AnalyticMotion
from test_acip import OFF as ACIP_OFF, synthetic_truth
from test_platform_imu import OFF, sensed_velocity_m50, truth_attitude

MOTION = AnalyticMotion()
SEED = np.random.SeedSequence(20240601)
R_NAV = np.array(pim.LEVER_ARM_M)


def off(**kw) -> PlatformImuSettings:
    """Every platform error, the lever arm and the time-tag terms off, except those given."""
    return PlatformImuSettings(**{**OFF, **kw})


def lever_velocity_m50(truth, t, r):
    """C_M50_b·(ω×r) at truth times ``t`` minus its value at the first sample (numpy)."""
    idx = np.searchsorted(truth.t, t)
    C = Rotation.from_quat(truth.q_m50_body, scalar_first=True)
    D = C.apply(np.cross(truth.w_body, r))
    return D[idx] - D[0]


def euler_wdot(truth) -> np.ndarray:
    """The truth's ω̇ per JSBSim step: (ω_{k+1} − ω_k)/Δt (rectangular Euler, sim/truth.py)."""
    return np.diff(truth.w_body, axis=0) / np.diff(truth.t)[:, None]


# --- 1. lever arms ---------------------------------------------------------------------------

def test_lever_arm_default_and_metadata(tmp_path):
    s = PlatformImuSettings()
    assert s.lever_arm_m == (16.0, 0.0, -1.0) and np.array_equal(s.lever_arm(2), R_NAV)
    per = PlatformImuSettings(lever_arm_m=[[16.0, -0.4, -1.0], [16.0, 0.0, -1.0], [16.0, 0.4, -1.0]])
    assert list(per.lever_arm(3)) == [16.0, 0.4, -1.0]
    assert acip.AcipSettings().lever_arm_m == acip.LEVER_ARM_M
    truth = MOTION.truth(30.0, 20.0)
    recs, err = pim.simulate(per, truth, None, SEED)
    data, aerr = acip.simulate(acip.AcipSettings(), synthetic_truth(30.0), None, SEED)
    for r in recs:
        np.testing.assert_array_equal(r.lever_arm_m, per.lever_arm(r.unit))
        np.testing.assert_array_equal(err[f"{r.unit}/lever_arm_m"][0], per.lever_arm(r.unit))
    np.testing.assert_array_equal(aerr["lever_arm_m"][0], acip.LEVER_ARM_M)
    with h5py.File(tmp_path / "s.h5", "w") as f:
        SensorData(imu=recs, acip=data, tracking=None, errors={"platform_imu": err, "acip": aerr}).to_h5(f)
    with h5py.File(tmp_path / "s.h5") as f:
        assert list(f["imu/3"].attrs["lever_arm_m"]) == [16.0, 0.4, -1.0]
        assert list(f["acip"].attrs["lever_arm_m"]) == list(acip.LEVER_ARM_M)
        back = SensorData.from_h5(f)
    np.testing.assert_array_equal(back.imu[0].lever_arm_m, [16.0, -0.4, -1.0])
    np.testing.assert_array_equal(back.errors["platform_imu"]["2/lever_arm_m"], [16.0, 0.0, -1.0])


def test_platform_lever_arm_equals_quadrature_of_sensed_force():
    """Analytic motion (constant ω): the lever-arm point senses f + ω×(ω×r); its integral
    by Simpson's rule at 1 kHz on the closed-form attitude vs the downlist difference."""
    truth = MOTION.truth(300.0, 20.0)
    r = np.array([16.0, -2.0, -1.0])
    base, _ = pim.simulate_unit(off(), truth, 1, SEED)
    rec, err = pim.simulate_unit(off(lever_arm_m=tuple(r)), truth, 1, SEED)
    t = np.linspace(0.0, 300.0, 300_001)
    w = np.asarray(MOTION.w_body)
    f_lever = MOTION.C_m50_body(t).apply(np.cross(w, np.cross(w, r)))
    ref = cumulative_simpson(f_lever, x=t, axis=0, initial=0.0)[np.searchsorted(t, rec.t)]
    got = rec.v_m50 - base.v_m50
    diff = np.abs(got - ref).max()
    print(f"lever arm vs quadrature: max {diff:.2e} m/s of |ΔV| up to {np.abs(ref).max():.3f} m/s")
    assert np.abs(ref).max() > 0.04 and diff <= 3e-11
    assert np.abs(err["1/velocity_error_m_s"][0]).max() <= 1e-9    # the ideal is at the point


def test_platform_lever_arm_on_jsbsim_entry(sts1_truth):
    """Errors off on the real entry: downlist(r) − downlist(0) equals C(ω×r) − C₀(ω₀×r) and
    a per-step trapezoid of C·(ω̇×r + ω×(ω×r)) with the truth's Euler ω̇."""
    _, truth = sts1_truth
    base, _ = pim.simulate_unit(off(), truth, 1, SEED)
    rec, _ = pim.simulate_unit(off(lever_arm_m=tuple(R_NAV)), truth, 1, SEED)
    got = rec.v_m50 - base.v_m50
    closed = lever_velocity_m50(truth, rec.t, R_NAV)
    np.testing.assert_allclose(got, closed, atol=1e-9, rtol=0)
    C = Rotation.from_quat(truth.q_m50_body, scalar_first=True)
    wd = euler_wdot(truth)
    w = truth.w_body
    a0 = C[:-1].apply(np.cross(wd, R_NAV) + np.cross(w[:-1], np.cross(w[:-1], R_NAV)))
    a1 = C[1:].apply(np.cross(wd, R_NAV) + np.cross(w[1:], np.cross(w[1:], R_NAV)))
    V = np.vstack([np.zeros(3), np.cumsum(0.5 * (a0 + a1) * np.diff(truth.t)[:, None], axis=0)])
    trap = V[np.searchsorted(truth.t, rec.t)]
    diff = np.abs(got - trap).max()
    print(f"sts1 lever arm: |C(ω×r)| up to {np.abs(closed).max():.3f} m/s; vs trapezoid {diff:.2e} m/s")
    assert np.abs(closed).max() > 0.5 and diff <= 1e-6
    # the rest of the errors-off record is still the CG's truth
    np.testing.assert_allclose(rec.v_m50 - closed, sensed_velocity_m50(truth, rec.t), atol=1e-6, rtol=0)


def test_acip_lever_arm_against_analytic_rates():
    """Errors off: ACIP(r) − ACIP(0) = ω̇×r + ω×(ω×r) with ω, ω̇ of the synthetic rates in
    closed form (the truth is sampled at 120 Hz, the package at 170 Hz)."""
    truth = synthetic_truth(300.0)
    r = np.array([0.5, 0.0, -0.5]) * 4
    base, _ = acip.simulate(acip.AcipSettings(**ACIP_OFF), truth, None, SEED)
    data, _ = acip.simulate(acip.AcipSettings(**{**ACIP_OFF, "lever_arm_m": tuple(r)}), truth, None, SEED)
    t = data.t
    p = 2 * np.pi
    w = np.stack([np.radians(3.0) * np.sin(p * t / 60.0), np.radians(1.0) * np.cos(p * t / 45.0) + np.radians(0.2),
                  np.radians(2.0) * np.sin(p * t / 80.0 + 0.3)], axis=1)
    wd = np.stack([np.radians(3.0) * p / 60.0 * np.cos(p * t / 60.0), -np.radians(1.0) * p / 45.0 * np.sin(p * t / 45.0),
                   np.radians(2.0) * p / 80.0 * np.cos(p * t / 80.0 + 0.3)], axis=1)
    ref = np.cross(wd, r) + np.cross(w, np.cross(w, r))
    inner = (t > 1.0) & (t < t[-1] - 1.0)             # away from the spline's end conditions
    diff = np.abs(data.f_body - base.f_body - ref)[inner].max()
    print(f"ACIP lever arm: |term| up to {np.abs(ref).max() / G0 * 1e3:.2f} mg, vs analytic {diff:.2e} m/s²")
    assert np.abs(ref).max() > 1e-2 and diff <= 1e-12
    np.testing.assert_array_equal(data.w_body, base.w_body)
    np.testing.assert_array_equal(data.lever_arm_m, r)


# --- bad input ---------------------------------------------------------------------------

@pytest.mark.parametrize("override,needle", [
    ("sensors.platform_imu.lever_arm_m=[1.0, 2.0]", "sensors.platform_imu.lever_arm_m"),
    ("sensors.platform_imu.lever_arm_m=[[16, 0, -1], [16, 0, -1]]", "lever_arm_m: 2 vectors for 3 units"),
    ("sensors.platform_imu.lever_arm_m=[.nan, 0.0, 0.0]", "sensors.platform_imu.lever_arm_m"),
    ("sensors.acip.lever_arm_m=[0.5, .inf, 0.0]", "sensors.acip.lever_arm_m"),
])
def test_bad_settings_one_line_naming_the_field(override, needle):
    with pytest.raises(InputError) as exc:
        load_scenario(STS1_NOMINAL, [override])
    text = str(exc.value)
    assert needle in text and "\n" not in text, text
