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
from scipy.integrate import cumulative_simpson
from scipy.spatial.transform import Rotation

from estimator.errors import InputError
from sim.scenario import load_scenario
from sim.sensors import SensorData, acip, platform_imu as pim
from sim.sensors.platform_imu import G0, PlatformImuSettings
from conftest import STS1_NOMINAL
from synthetic_truth import AnalyticMotion
from test_acip import OFF as ACIP_OFF, synthetic_truth
from test_platform_imu import OFF, sensed_velocity_m50
from words import within_words, word_spacing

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
    for name, r in (("platform", R_NAV), ("ACIP", np.array(acip.LEVER_ARM_M))):
        mg = np.linalg.norm(np.cross(wd, r) + np.cross(w[:-1], np.cross(w[:-1], r)), axis=1) / G0 * 1e3
        print(f"  sensed-force difference at the {name} point {r.tolist()} m vs the CG: "
              f"rms {np.sqrt(np.mean(mg ** 2)):.3f} mg, max {mg.max():.2f} mg")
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
    # both outputs are float32 words (records.SAMPLE_WORD): each within half a word of the
    # model's value, whose own error is below 1e-12 m/s²
    words = word_spacing(np.maximum(np.abs(data.f_body), np.abs(base.f_body)))
    assert np.abs(ref).max() > 1e-2 and within_words((data.f_body - base.f_body)[inner], ref[inner],
                                                     words[inner] + 1e-12)
    np.testing.assert_array_equal(data.w_body, base.w_body)
    np.testing.assert_array_equal(data.lever_arm_m, r)


# --- bad input ---------------------------------------------------------------------------

@pytest.mark.parametrize("override,needle", [
    ("sensors.platform_imu.lever_arm_m=[1.0, 2.0]", "sensors.platform_imu.lever_arm_m"),
    ("sensors.platform_imu.lever_arm_m=[[16, 0, -1], [16, 0, -1]]", "lever_arm_m: 2 values for 3 units"),
    ("sensors.platform_imu.lever_arm_m=[.nan, 0.0, 0.0]", "sensors.platform_imu.lever_arm_m"),
    ("sensors.acip.lever_arm_m=[0.5, .inf, 0.0]", "sensors.acip.lever_arm_m"),
    ("sensors.platform_imu.velocity_latency_ms=-5", "sensors.platform_imu.velocity_latency_ms"),
    ("sensors.platform_imu.velocity_latency_ms=[20, 20]", "velocity_latency_ms: 2 values for 3 units"),
    ("sensors.platform_imu.velocity_latency_ms=.nan", "sensors.platform_imu.velocity_latency_ms"),
    ("sensors.platform_imu.time_tag_jitter_ms=-0.1", "sensors.platform_imu.time_tag_jitter_ms"),
    ("sensors.platform_imu.time_tag_jitter_ms=[0.1, 0.1, 0.1, 0.1]", "time_tag_jitter_ms: 4 values for 3 units"),
    ("sensors.acip.clock_offset_ms=.nan", "sensors.acip.clock_offset_ms"),
    ("sensors.acip.clock_offset_ms=5000", "sensors.acip.clock_offset_ms"),
])
def test_bad_settings_one_line_naming_the_field(override, needle):
    with pytest.raises(InputError) as exc:
        load_scenario(STS1_NOMINAL, [override])
    text = str(exc.value)
    assert needle in text and "\n" not in text, text


def test_latency_longer_than_the_flight_is_an_input_error():
    truth = MOTION.truth(0.5, 20.0)          # one downlist tag (t = 0): any latency leaves none
    with pytest.raises(InputError, match=r"^sensors.platform_imu.velocity_latency_ms: 100 ms leaves no downlist"):
        pim.simulate(off(velocity_latency_ms=100.0), truth, None, SEED)


# --- 2. time tags ----------------------------------------------------------------------------

def sensed_velocity_at(truth, t):
    """∫ C_M50_b·f_b dt (numpy trapezoid over the truth samples) at any times ``t``: the
    trapezoid's own interpolant (f linear) between samples."""
    f = Rotation.from_quat(truth.q_m50_body, scalar_first=True).apply(truth.f_body)
    V = np.vstack([np.zeros(3), np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(truth.t)[:, None], axis=0)])
    i = np.clip(np.searchsorted(truth.t, t, side="right") - 1, 0, len(truth.t) - 2)
    h, step = t - truth.t[i], np.diff(truth.t)[i]
    return V[i] + f[i] * h[:, None] + (f[i + 1] - f[i]) * (h ** 2 / (2 * step))[:, None]


def test_velocity_latency_known_and_written():
    truth = MOTION.truth(300.0, 20.0)
    rec, err = pim.simulate_unit(off(velocity_latency_ms=20.0), truth, 1, SEED)
    assert rec.velocity_latency_s == 0.02 and err["1/velocity_latency_s"][0] == 0.02
    assert np.array_equal(rec.t, np.arange(1.0, 301.0))       # t0 − 20 ms is before the flight
    np.testing.assert_allclose(rec.v_m50, sensed_velocity_at(truth, rec.t - 0.02), atol=1e-9, rtol=0)
    att = (MOTION.C_m50_body(rec.t).inv() * Rotation.from_matrix(rec.C_platform_m50).inv()
           * Rotation.from_quat(rec.q_body_platform, scalar_first=True).inv()).magnitude()
    assert att.max() <= 1e-9                                  # the attitude sample is at its tag
    # one per unit, and into the file
    recs, _ = pim.simulate(off(velocity_latency_ms=[20.0, 0.0, 35.0]), truth, None, SEED)
    assert [r.velocity_latency_s for r in recs] == [0.02, 0.0, 0.035]
    assert recs[1].t[0] == 0.0


def test_time_tag_jitter_sigma_and_instants():
    """δ ~ N(0, σ²) per tag: its σ within 2 % over 20 000 tags; both samples of a unit are
    taken at tag + δ (velocity also − latency): checked against the closed-form attitude
    and the trapezoid interpolant at those instants."""
    truth = MOTION.truth(20000.0, 10.0)
    rec, err = pim.simulate_unit(off(time_tag_jitter_ms=0.1, velocity_latency_ms=20.0), truth, 2, SEED)
    d = err["2/time_tag_error_s"][0]
    assert len(d) == len(rec.t) > 19_000
    print(f"jitter σ {d.std() * 1e3:.5f} ms (0.1 set), mean {d.mean() * 1e6:.3f} µs")
    assert abs(d.std() / 1e-4 - 1) < 0.02 and abs(d.mean()) < 3e-6
    np.testing.assert_allclose(rec.v_m50, sensed_velocity_at(truth, rec.t - 0.02 + d), atol=1e-8, rtol=0)
    C_true = MOTION.C_m50_body(rec.t + d)
    C_rec = Rotation.from_matrix(rec.C_platform_m50).inv() * Rotation.from_quat(rec.q_body_platform, scalar_first=True).inv()
    assert (C_true.inv() * C_rec).magnitude().max() <= 1e-9
    # and it matters: the attitude at the tag itself is off by |ω|·δ
    off_tag = (MOTION.C_m50_body(rec.t).inv() * C_rec).magnitude()
    np.testing.assert_allclose(off_tag, np.linalg.norm(MOTION.w_body) * np.abs(d), rtol=1e-3, atol=1e-12)
    # other units draw their own δ
    _, err3 = pim.simulate_unit(off(time_tag_jitter_ms=0.1), truth, 3, SEED)
    assert abs(np.corrcoef(d, err3["3/time_tag_error_s"][0][:len(d)])[0, 1]) < 0.03


def test_acip_clock_offset_tags_and_truth_in_errors(tmp_path):
    truth = synthetic_truth(60.0)
    base, _ = acip.simulate(acip.AcipSettings(**ACIP_OFF), truth, None, SEED)
    data, err = acip.simulate(acip.AcipSettings(**{**ACIP_OFF, "clock_offset_ms": 37.0}), truth, None, SEED)
    assert err["clock_offset_s"][0] == 0.037
    np.testing.assert_allclose(data.t - base.t, 0.037, atol=1e-12, rtol=0)
    w_true = np.radians(3.0) * np.sin(2 * np.pi * (data.t - 0.037) / 60.0)    # sampled at tag − offset
    assert within_words(data.w_body[:, 0], w_true, 1e-9)
    with h5py.File(tmp_path / "a.h5", "w") as f:
        data.to_h5(f)
        assert "clock_offset" not in " ".join(f["acip"].attrs)    # unknown to the processor
    assert acip.AcipSettings().clock_offset_ms == 37.0


# --- 3. accumulator phase, resolver digitization --------------------------------------------

def test_accumulator_phase_unbiased_over_units_and_seeds():
    """Mean quantization error of the downlisted totals over 9 units × 40 seeds: ~0 (a
    counter started empty, floor(V/q)·q, gives −q/2 on the same velocities)."""
    truth = MOTION.truth(100.0, 20.0)
    q = 0.01
    s = off(units=9, velocity_quantum_cm_s=1.0)
    errs, old, phases = [], [], []
    for k in range(40):
        recs, err = pim.simulate(s, truth, None, np.random.SeedSequence(k))
        for r in recs:
            V = sensed_velocity_m50(truth, r.t) @ r.C_platform_m50.T
            e = r.v_m50 @ r.C_platform_m50.T - V
            assert np.all(e[0] == 0.0)                        # reads 0 at t0 …
            errs.append(e[1:])
            old.append(np.floor(V[1:] / q) * q - V[1:])
            phases.append(err[f"{r.unit}/accumulator_phase_m_s"][0])
    errs, old, phases = np.array(errs), np.array(old), np.array(phases)
    print(f"mean quantization error {errs.mean() * 1e3:+.4f} mm/s (empty counter {old.mean() * 1e3:+.4f})")
    assert abs(errs.mean()) < 0.05 * q and abs(old.mean() + q / 2) < 0.05 * q
    assert abs(errs.std() / (q / np.sqrt(6)) - 1) < 0.05       # U(φ−q, φ] with φ ~ U[0, q)
    assert phases.min() >= 0.0 and phases.max() < q and abs(phases.mean() / (q / 2) - 1) < 0.1
    # … and a unit's error stays within (φ − q, φ] on each axis (non-destructive counter)
    e = errs - phases[:, None, :]
    assert e.max() <= 1e-9 and e.min() > -q - 1e-9


def test_resolver_noise_digitized_sigma_matches_monte_carlo():
    """Noise 12″ then 20″ digitization: the gimbals' error σ (from the misalignment of the
    rebuilt attitude, 4 gimbals) vs numpy's round((x + n)/q)·q − x with x ~ U(0, q)."""
    truth = MOTION.truth(20000.0, 10.0)
    ARCSEC = np.pi / 180 / 3600
    rec, _ = pim.simulate_unit(off(resolver_noise_arcsec=12.0, resolver_quantum_arcsec=20.0), truth, 1, SEED)
    C = Rotation.from_matrix(rec.C_platform_m50) * MOTION.C_m50_body(rec.t) * \
        Rotation.from_quat(rec.q_body_platform, scalar_first=True)
    got = np.sqrt(np.mean(np.sum(C.as_rotvec() ** 2, axis=1)) / 4) / ARCSEC
    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 20.0, 2_000_000)
    ref = (np.round((x + 12.0 * rng.standard_normal(x.size)) / 20.0) * 20.0 - x).std()
    print(f"digitized resolver error σ {got:.3f}″, Monte Carlo {ref:.3f}″, √(σ²+q²/12) {np.hypot(12, 20 / np.sqrt(12)):.3f}″")
    assert abs(got / ref - 1) < 0.03
