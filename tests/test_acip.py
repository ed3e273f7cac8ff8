"""ACIP strapdown package: each error term alone, recovered from the output against truth;
structural modes in the spectrum; thinning; calibration; IMU-minus-ACIP (issue 3 item 2,
issue 4 item 5)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.interpolate import CubicSpline
from scipy.signal import welch
from scipy.spatial.transform import Rotation

from estimator.acip import AcipCalibration, TriadCalibration, correct, difference, thin
from estimator.errors import InputError
from estimator.records import AcipData, StrapdownData, sample_words
from sim.sensors import SensorSettings
from sim.sensors.acip import G0, AcipSettings, StructuralMode, calibration_from_errors, draw_calibration, simulate
from sim.truth import Truth
from words import within_words, word_spacing

OFF = dict(rate_bias_sigma_pct_fs=0.0, accel_bias_sigma_pct_fs=0.0, rate_scale_factor_sigma_ppm=0.0,
           accel_scale_factor_sigma_ppm=0.0, rate_misalignment_sigma_arcsec=0.0,
           accel_misalignment_sigma_arcsec=0.0, rate_noise_sigma_dps=0.0, accel_noise_sigma_mg=0.0,
           modes=[], lever_arm_m=(0.0, 0.0, 0.0), clock_offset_ms=0.0)


def run(*args):
    """simulate() with the error dict's (value, units) pairs reduced to values."""
    data, err = simulate(*args)
    return data, {k: v[0] for k, v in err.items()}


def synthetic_truth(duration_s=600.0, rate_hz=120.0) -> Truth:
    """Smooth entry-like body rates and specific force at the JSBSim step (120 Hz)."""
    t = np.arange(int(duration_s * rate_hz) + 1) / rate_hz
    w = np.stack([np.radians(3.0) * np.sin(2 * np.pi * t / 60.0),
                  np.radians(1.0) * np.cos(2 * np.pi * t / 45.0) + np.radians(0.2),
                  np.radians(2.0) * np.sin(2 * np.pi * t / 80.0 + 0.3)], axis=1)
    f = np.stack([-0.3 * G0 + 0.1 * G0 * np.sin(2 * np.pi * t / 100.0),
                  0.05 * G0 * np.sin(2 * np.pi * t / 37.0),
                  -1.2 * G0 + 0.5 * G0 * np.cos(2 * np.pi * t / 150.0)], axis=1)
    n = len(t)
    z1, z3 = np.zeros(n), np.zeros((n, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return Truth(t=t, r_m50=z3, v_m50=z3, q_m50_body=q, w_body=w, f_body=f, lat=z1, lon=z1, alt=z1,
                 mach=z1, qbar=z1, alpha=z1, beta=z1, bank=z1)


@pytest.fixture(scope="module")
def truth():
    return synthetic_truth()


def seed(n=7):
    return np.random.SeedSequence(n)


def truth_at(truth, t):
    return (CubicSpline(truth.t, truth.w_body, axis=0)(t), CubicSpline(truth.t, truth.f_body, axis=0)(t))


def test_all_terms_zero_reproduces_truth(truth):
    data, err = run(AcipSettings(**OFF), truth, None, seed())
    assert np.allclose(np.diff(data.t), 1 / 170.0, rtol=0, atol=1e-12)
    w, f = truth_at(truth, data.t)
    # the output words (records.SAMPLE_WORD) of the interpolated truth
    assert np.array_equal(data.w_body, sample_words(w)) and np.array_equal(data.f_body, sample_words(f))
    # every 0.1 s the 170 Hz and 120 Hz clocks meet: there the output is the truth sample
    i_acip = np.arange(0, len(data.t), 17)
    i_truth = np.arange(0, len(truth.t), 12)[:len(i_acip)]
    assert np.allclose(data.t[i_acip], truth.t[i_truth], atol=1e-9)
    assert within_words(data.w_body[i_acip], truth.w_body[i_truth], 1e-15)
    assert within_words(data.f_body[i_acip], truth.f_body[i_truth], 1e-13)
    assert err["saturated_samples"] == 0


def test_bias_alone_recovered_and_sized_by_full_scale(truth):
    s = AcipSettings(**{**OFF, "rate_bias_sigma_pct_fs": 1.0, "accel_bias_sigma_pct_fs": 1.0})
    data, err = run(s, truth, None, seed())
    w, f = truth_at(truth, data.t)
    assert within_words(data.w_body, w + err["rate_bias"], 1e-15)       # sample by sample
    assert within_words(data.f_body, f + err["accel_bias"], 1e-12)
    assert np.all(np.abs(err["rate_bias"]) > 0) and np.all(np.abs(err["accel_bias"]) > 0)
    # the 1σ is 1 % of each axis' full scale: check over many draws (within 5 %)
    rng = np.random.default_rng(1)
    draws = [draw_calibration(s, rng) for _ in range(3000)]
    rb = np.array([d.rate.bias for d in draws]) / np.radians(s.rate_full_scale_dps)
    ab = np.array([d.accel.bias for d in draws]) / (np.asarray(s.accel_full_scale_g) * G0)
    for x in (rb, ab):
        assert np.all(np.abs(x.std(axis=0) / 0.01 - 1) < 0.05)
        assert np.all(np.abs(x.mean(axis=0)) < 0.01 * 4 / np.sqrt(3000))


def test_scale_factor_alone_recovered(truth):
    s = AcipSettings(**{**OFF, "rate_scale_factor_sigma_ppm": 2000.0, "accel_scale_factor_sigma_ppm": 500.0})
    data, err = run(s, truth, None, seed())
    w, f = truth_at(truth, data.t)
    k_w = np.sum(w * (data.w_body - w), axis=0) / np.sum(w * w, axis=0)
    k_f = np.sum(f * (data.f_body - f), axis=0) / np.sum(f * f, axis=0)
    # the words' rounding (6e-8 of a sample) moves the fitted k by up to 6e-10 (measured)
    assert np.allclose(k_w, err["rate_scale_factor"], rtol=0, atol=1e-9)
    assert np.allclose(k_f, err["accel_scale_factor"], rtol=0, atol=1e-9)
    assert within_words(data.w_body, (1.0 + err["rate_scale_factor"]) * w, 1e-15)   # sample by sample
    assert within_words(data.f_body, (1.0 + err["accel_scale_factor"]) * f, 1e-13)
    assert np.all(np.abs(err["rate_scale_factor"]) > 1e-6)


def test_misalignment_alone_recovered(truth):
    s = AcipSettings(**{**OFF, "rate_misalignment_sigma_arcsec": 100.0, "accel_misalignment_sigma_arcsec": 300.0})
    data, err = run(s, truth, None, seed())
    w, f = truth_at(truth, data.t)
    R_w, _ = Rotation.align_vectors(data.w_body, w)
    R_f, _ = Rotation.align_vectors(data.f_body, f)
    assert np.allclose(R_w.as_rotvec(), err["rate_misalignment"], atol=1e-12)
    assert np.allclose(R_f.as_rotvec(), err["accel_misalignment"], atol=1e-12)
    arcsec = np.degrees(np.abs(err["accel_misalignment"])) * 3600
    assert np.all(arcsec > 1) and np.all(arcsec < 5 * 300)


def test_noise_sigma_matches_configuration(truth):
    s = AcipSettings(**{**OFF, "rate_noise_sigma_dps": 0.02, "accel_noise_sigma_mg": 1.5})
    data, _ = run(s, truth, None, seed())
    w, f = truth_at(truth, data.t)
    sw = np.degrees((data.w_body - w).std(axis=0))
    sf = (data.f_body - f).std(axis=0) / G0 * 1e3
    assert np.all(np.abs(sw / 0.02 - 1) < 0.05), sw
    assert np.all(np.abs(sf / 1.5 - 1) < 0.05), sf
    # white: lag-1 autocorrelation ~ 0
    e = data.f_body[:, 0] - f[:, 0]
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 0.02


def test_structural_mode_frequency_and_rms(truth):
    mode = StructuralMode(frequency_hz=8.8, damping_ratio=0.05, rate_rms_dps=(0.0, 0.0, 0.05),
                          accel_rms_mg=(0.0, 3.0, 0.0))
    data, _ = run(AcipSettings(**{**OFF, "modes": [mode]}), truth, None, seed())
    w, f = truth_at(truth, data.t)
    ey = (data.f_body - f)[:, 1] / G0 * 1e3
    ez = np.degrees(data.w_body - w)[:, 2]
    assert abs(ey.std() / 3.0 - 1) < 0.06, ey.std()
    assert abs(ez.std() / 0.05 - 1) < 0.06, ez.std()
    freq, psd = welch(ey, fs=170.0, nperseg=8192)
    peak = freq[np.argmax(psd)]
    assert abs(peak - 8.8) < 0.1, peak
    # the untouched channels stay clean
    assert np.array_equal(data.f_body[:, 0], sample_words(f[:, 0]))


def test_default_package_modes_in_spectrum_and_noisier_than_imu(truth):
    s = AcipSettings(thin_to_hz=50.0)
    data, err = run(s, truth, None, seed())
    assert np.allclose(np.diff(data.t), 0.02, atol=1e-9)
    w, f = truth_at(truth, data.t)
    err_f = (data.f_body - f) / G0 * 1e3
    err_w = np.degrees(data.w_body - w)
    for channels, amp in ((err_f, "accel_rms_mg"), (err_w, "rate_rms_dps")):
        freq, psd = welch(channels - channels.mean(axis=0), fs=50.0, nperseg=4096, axis=0)
        for axis in range(3):
            floor = np.median(psd[:, axis])
            for m in s.modes:
                if getattr(m, amp)[axis] == 0:
                    continue
                near = np.abs(freq - m.frequency_hz) < 1.0        # the strongest line within ±1 Hz
                peak = freq[near][np.argmax(psd[near, axis])]
                tol = m.damping_ratio * m.frequency_hz + 2 * (freq[1] - freq[0])  # half the half-power band
                assert abs(peak - m.frequency_hz) < tol, (amp, axis, m.frequency_hz, peak)
                assert psd[near, axis].max() > 10 * floor, (amp, axis, m.frequency_hz)
    # noisier than the IMU-derived data (DESIGN: 0.0057 °/s, 0.46 mg rms) by far
    rate_rms = np.degrees((data.w_body - w - err["rate_bias"]).std(axis=0))
    accel_rms = ((data.f_body - f).std(axis=0)) / G0 * 1e3
    assert np.all(rate_rms > 3 * 0.0057) and np.all(accel_rms > 3 * 0.46)


def test_same_seed_identical_different_seed_differs(truth):
    a, ea = run(AcipSettings(), truth, None, seed(3))
    b, eb = run(AcipSettings(), truth, None, seed(3))
    c, ec = run(AcipSettings(), truth, None, seed(4))
    assert np.array_equal(a.w_body, b.w_body) and np.array_equal(a.f_body, b.f_body)
    assert np.array_equal(ea["accel_bias"], eb["accel_bias"])
    assert not np.array_equal(ea["accel_bias"], ec["accel_bias"])
    assert not np.allclose(a.f_body, c.f_body)


def test_saturation_clips_at_full_scale(truth):
    s = AcipSettings(**{**OFF, "accel_full_scale_g": (1.0, 0.5, 1.0)})
    data, err = run(s, truth, None, seed())
    assert np.max(np.abs(data.f_body[:, 2])) == sample_words(1.0 * G0)
    assert err["saturated_samples"] > 0
    _, err = run(s.model_copy(update={"saturate": False}), truth, None, seed())
    assert err["saturated_samples"] == 0


def test_known_calibration_removes_constant_errors(truth):
    s = AcipSettings(rate_noise_sigma_dps=0.0, accel_noise_sigma_mg=0.0, modes=[],
                     rate_misalignment_sigma_arcsec=1000.0, lever_arm_m=(0.0, 0.0, 0.0),
                     clock_offset_ms=0.0)
    data, err = run(s, truth, None, seed())
    fixed = correct(data, calibration_from_errors(err))
    w, f = truth_at(truth, data.t)
    # up to the words: the output's and the input's (mixed across axes by the 1000″ rotation)
    assert within_words(fixed.w_body, w, word_spacing(np.abs(w).max(axis=1, keepdims=True)) + 1e-15)
    assert within_words(fixed.f_body, f, word_spacing(np.abs(f).max(axis=1, keepdims=True)) + 1e-13)
    assert np.max(np.abs(data.f_body - f)) > 1e-3        # it was wrong before


def test_thinning_anti_alias():
    t = np.arange(170 * 120) / 170.0
    slow = np.sin(2 * np.pi * 0.5 * t)
    fast = np.sin(2 * np.pi * 40.0 * t)                  # above the 25 Hz output Nyquist
    x = np.stack([slow, fast, slow + fast], axis=1)
    acip = AcipData(t=t, w_body=x, f_body=x.copy())
    out = thin(acip, 50.0)
    assert np.allclose(np.diff(out.t), 0.02, atol=1e-12) and out.t[0] == 0.0
    inner = (out.t > 2) & (out.t < out.t[-1] - 2)
    assert np.max(np.abs(out.w_body[inner, 0] - np.sin(2 * np.pi * 0.5 * out.t[inner]))) < 2e-3
    assert np.max(np.abs(out.w_body[inner, 1])) < 0.01               # ≥ 40 dB down
    near = thin(acip, 50.0, method="nearest")
    assert np.max(np.abs(near.w_body[:, 1])) > 0.5                   # plain decimation aliases
    with pytest.raises(InputError, match="off the uniform"):
        thin(AcipData(t=np.delete(t, 500), w_body=np.delete(x, 500, 0), f_body=np.delete(x, 500, 0)), 50.0)
    bad = x.copy()
    bad[10, 1] = np.nan
    with pytest.raises(InputError, match="w_body is not finite at sample 10"):
        thin(AcipData(t=t, w_body=bad, f_body=x), 50.0)


def _strapdown_from_truth(truth, rate_hz=25.0):
    t = np.arange(truth.t[0], truth.t[-1], 1 / rate_hz)
    w, f = truth_at(truth, t)
    n = len(t)
    return StrapdownData(t=t, w_body=w, f_body=f, in_gap=np.zeros(n, bool), unit=np.full(n, 2))


def test_imu_minus_acip_statistics(truth):
    imu = _strapdown_from_truth(truth)
    s = AcipSettings(**{**OFF, "accel_bias_sigma_pct_fs": 1.0, "rate_bias_sigma_pct_fs": 1.0,
                        "accel_noise_sigma_mg": 2.0})
    data, err = run(s, truth, None, seed())
    d = difference(imu, data, window=(100.0, 500.0))
    assert d.t[0] >= 100.0 and d.t[-1] <= 500.0 and np.allclose(np.diff(d.t), 0.02, atol=1e-9)
    assert np.allclose(d.mean_w, -err["rate_bias"], atol=1e-7)
    assert np.allclose(d.mean_f, -err["accel_bias"], atol=3e-4)
    # white noise through the 25 Hz anti-alias filter keeps about 50/170 of its variance
    expect = 2.0e-3 * G0 * np.sqrt(50.0 / 170.0)
    assert np.all(np.abs(d.std_f / expect - 1) < 0.05), d.std_f / expect
    # with the known calibration the bias is gone from μ
    d2 = difference(imu, data, window=(100.0, 500.0), calibration=calibration_from_errors(err))
    assert np.all(np.abs(d2.mean_f) < 3e-4) and np.all(np.abs(d2.mean_w) < 1e-7)


def test_calibration_record_h5_roundtrip(tmp_path, truth):
    import h5py
    cal = AcipCalibration(rate=TriadCalibration([1e-4, 2e-4, 3e-4], [1e-3, 0, 0], [1e-5, 0, 2e-5]),
                          accel=TriadCalibration([0.1, 0.05, 0.2], [0, 2e-3, 0], [0, 3e-5, 0]))
    with h5py.File(tmp_path / "c.h5", "w") as fh:
        cal.to_h5(fh)
    with h5py.File(tmp_path / "c.h5", "r") as fh:
        back = AcipCalibration.from_h5(fh)
        assert fh["acip/calibration/accel_bias"].attrs["units"] == "m/s^2"
    assert np.array_equal(back.accel.bias, cal.accel.bias)
    assert np.array_equal(back.rate.misalignment, cal.rate.misalignment)


def test_bad_input_names_the_field():
    with pytest.raises(ValidationError, match="rate_noise_sigma_dps"):
        AcipSettings(rate_noise_sigma_dps=-0.1)
    with pytest.raises(ValidationError, match="modes.0.damping_ratio"):
        SensorSettings.model_validate({"acip": {"modes": [{"frequency_hz": 5.0, "damping_ratio": 1.5}]}})
    with pytest.raises(ValidationError, match="accel_full_scale_g.1"):
        AcipSettings(accel_full_scale_g=(1.0, 0.0, 3.0))
    with pytest.raises(ValidationError, match="bias_ug"):
        SensorSettings.model_validate({"acip": {"bias_ug": 3.0}})
    with pytest.raises(ValidationError, match="accel_noise_sigma_mg"):
        AcipSettings(accel_noise_sigma_mg=float("nan"))
    with pytest.raises(ValidationError, match="thin_to_hz"):
        AcipSettings(thin_to_hz=200.0)
    with pytest.raises(ValidationError, match="modes.0.frequency_hz"):
        AcipSettings(modes=[StructuralMode(frequency_hz=90.0, damping_ratio=0.02)])


def test_sts1_nominal_acip_within_full_scale_and_noisy(sts1_truth):
    """Default package over the real entry: the assumed ranges hold the flight; 50 Hz data noisy."""
    from sim.sensors import seeds

    scenario, truth = sts1_truth
    s = scenario.sensors.acip.model_copy(update={"thin_to_hz": 50.0})
    data, err = run(s, truth, None, seeds(scenario.seed)["acip"])
    assert err["saturated_samples"] == 0
    peak_w = np.degrees(np.abs(truth.w_body).max(axis=0))
    peak_f = np.abs(truth.f_body).max(axis=0) / G0
    assert np.all(peak_w < 0.8 * np.asarray(s.rate_full_scale_dps)), peak_w
    assert np.all(peak_f < 0.8 * np.asarray(s.accel_full_scale_g)), peak_f
    w, f = truth_at(truth, data.t - err["clock_offset_s"])     # the package's clock is off
    rate_rms = np.degrees((data.w_body - w).std(axis=0))
    accel_rms = (data.f_body - f).std(axis=0) / G0 * 1e3
    assert np.all(rate_rms > 3 * 0.0057) and np.all(accel_rms > 3 * 0.46)
