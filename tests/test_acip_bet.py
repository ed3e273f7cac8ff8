"""The ACIP BET's pieces (estimator/acip_bet.py): the anti-alias filter against its stated
bands, each error term's effect against the closed-form linear error equations (Φ), the
mechanization on errors-off ACIP data against the truth, the calibration's recovery of the
biases, the modes' noise model against the simulator's spectrum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.signal import freqz
from scipy.spatial.transform import Rotation, Slerp

from estimator import acip_bet as ab
from estimator.filter import EstimatorOptions
from estimator.frames import EarthFrames
from estimator.preprocess import preprocess
from estimator.strapdown import integrate

OPTIONS = EstimatorOptions(dynamic_data="acip").resolve()


def _acip(sts1_truth, **update):
    """The scenario's ACIP with ``update`` (errors off by default: every term zero)."""
    from sim.sensors import acip as acip_sim
    from sim.sensors import seeds
    scenario, truth = sts1_truth
    off = {"rate_bias_sigma_pct_fs": 0.0, "accel_bias_sigma_pct_fs": 0.0, "rate_scale_factor_sigma_ppm": 0.0,
           "accel_scale_factor_sigma_ppm": 0.0, "rate_misalignment_sigma_arcsec": 0.0,
           "accel_misalignment_sigma_arcsec": 0.0, "rate_noise_sigma_dps": 0.0, "accel_noise_sigma_mg": 0.0,
           "modes": [], "saturate": False}
    settings = scenario.sensors.acip.model_copy(update={**off, **update})
    return acip_sim.simulate(settings, truth, None, seeds(scenario.seed)["acip"])


@pytest.fixture(scope="module")
def strapdown(sts1_truth):
    from sim.sensors import platform_imu, sense
    scenario, truth = sts1_truth
    imu = scenario.sensors.platform_imu.model_copy(update=platform_imu.ERRORS_OFF)
    sensors = sense(scenario.model_copy(update={"sensors": scenario.sensors.model_copy(
        update={"platform_imu": imu})}), truth)
    return preprocess(sensors.imu, scenario.preprocess).strapdown


@pytest.fixture(scope="module")
def acip_off(sts1_truth, strapdown):
    """``(data, errors, inputs)``: the errors-off ACIP and its mechanization inputs, made once
    for the tests that only read them."""
    data, errors = _acip(sts1_truth)
    return data, errors, ab.acip_inputs(data, strapdown, OPTIONS)


def _truth_nav(truth, t):
    r = CubicSpline(truth.t, truth.r_m50, axis=0)(t)
    v = CubicSpline(truth.t, truth.v_m50, axis=0)(t)
    R = Slerp(truth.t, Rotation.from_quat(truth.q_m50_body, scalar_first=True))(t)
    return r, v, R


def test_anti_alias_filter_bands():
    """Passband ripple and stopband attenuation of the FIR as stated (2 Hz / 4.5 Hz / 60 dB),
    every structural mode (5.2, 8.8, 13.5 Hz) in the stopband; freqz, not our formula."""
    taps, down = ab.anti_alias_filter(170.0, OPTIONS)
    assert down == 17
    f, h = freqz(taps, worN=np.linspace(0.0, 85.0, 8501), fs=170.0)
    g = np.abs(h)
    ripple = np.max(np.abs(g[f <= 2.0] - 1.0))
    stop = 20 * np.log10(np.max(g[f >= 4.5]))
    modes = [20 * np.log10(np.abs(freqz(taps, worN=[fm], fs=170.0)[1][0])) for fm in (5.2, 8.8, 13.5)]
    print(f"\nFIR {len(taps)} taps: passband ripple {ripple:.2e}, stopband max {stop:.1f} dB, "
          f"modes {', '.join(f'{m:.0f}' for m in modes)} dB")
    assert ripple < 2e-3            # a 60 dB Kaiser design: δ = 1e-3
    assert -65.0 < stop < -58.0
    assert max(modes) < -58.0


@pytest.mark.parametrize("block", range(6))
def test_term_effect_matches_linear_error_equations(sts1_truth, acip_off, block):
    """Each term alone (rate/accel bias, scale factor, misalignment): the mechanization's
    response to it over 450–1000 s against the closed-form error equations of the module
    docstring (δθ̇ = C δω, δv̇ = G δr − [a×]δθ + C δf) as Φ integrates them."""
    scenario, truth = sts1_truth
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    inp = acip_off[2]
    keep = inp.t <= 1000.0
    inp = ab.AcipInputs(inp.t[keep], inp.w_m[keep], inp.f_m[keep], inp.lever_arm_m, inp.clock_offset_s,
                        inp.in_gap[keep])
    r0, v0, R0 = _truth_nav(truth, inp.t[0])
    size = (1e-5, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3)[block]      # rad/s, 1, rad, m/s², 1, rad
    dx = np.zeros(18)
    dx[3 * block:3 * block + 3] = size * np.array([1.0, -0.7, 0.4])

    def nominal(terms):
        w, f = ab.corrected(inp, terms)
        return integrate(inp.t, w, f, r0, v0, R0.as_quat(scalar_first=True), frames), w, f

    n0, w, f = nominal(np.zeros(18))
    n1 = nominal(dx)[0]
    epochs = np.unique(np.r_[np.arange(0, len(inp.t), 10), len(inp.t) - 1])
    Pnn, Pne = ab.transition(n0, w, f, epochs, frames)
    lin = np.zeros(9)
    for e in range(1, len(epochs)):
        lin = Pnn[e] @ lin + Pne[e] @ dx
    # a term δ (true − nominal) moves the truth; the nominal with δ removed differs by −lin
    resp = np.r_[n1.r[-1] - n0.r[-1], n1.v[-1] - n0.v[-1],
                 (Rotation.from_quat(n1.q[-1], scalar_first=True)
                  * Rotation.from_quat(n0.q[-1], scalar_first=True).inv()).as_rotvec()]
    for k, name in ((0, "position"), (3, "velocity"), (6, "attitude")):
        a, b = resp[k:k + 3], lin[k:k + 3]
        if np.linalg.norm(b) == 0.0:
            assert np.linalg.norm(a) < 1e-12
            continue
        rel = np.linalg.norm(a - b) / np.linalg.norm(b)
        print(f"\n{ab.ACIP_TERMS[block]} {name}: |Δ| {np.linalg.norm(b):.3e}, relative difference {rel:.2e}")
        assert rel < 5e-3                 # measured ≤ 2.4e-3 (second order in the 1e-5 rad/s bias)


def test_errors_off_acip_reproduces_truth(sts1_truth, acip_off):
    """The mechanization fed the ACIP's errors-off data (lever arm and clock kept) closes on
    the truth; the closure is set by the anti-alias filter's 2 Hz passband (the rigid-body
    content above it, at the roll reversals) and the estimated clock offset."""
    scenario, truth = sts1_truth
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    _, errors, inp = acip_off
    w, f = ab.corrected(inp, np.zeros(18))
    r0, v0, R0 = _truth_nav(truth, inp.t[0])
    nom = integrate(inp.t, w, f, r0, v0, R0.as_quat(scalar_first=True), frames)
    r, v, R = _truth_nav(truth, inp.t)
    dr = np.linalg.norm(nom.r - r, axis=1).max()
    dv = np.linalg.norm(nom.v - v, axis=1).max()
    att = np.linalg.norm((R * Rotation.from_quat(nom.q, scalar_first=True).inv()).as_rotvec(), axis=1).max()
    clock = inp.clock_offset_s - float(errors["clock_offset_s"][0])
    print(f"\nerrors-off ACIP over {inp.t[0]:.0f}–{inp.t[-1]:.0f} s: max |δr| {dr:.3f} m, |δv| {dv:.4f} m/s, "
          f"|δθ| {math.degrees(att) * 3600:.2f} arcsec; clock offset error {clock * 1e3:.3f} ms")
    assert abs(clock) < 1e-3
    assert dr < 1.3 and dv < 0.006 and math.degrees(att) * 3600 < 1.0     # measured 0.64 m, 2.8 mm/s, 0.46″


def test_errors_off_closure_is_the_fir_passband_ripple(sts1_truth, strapdown):
    """Why the ACIP path closes to decimetres where the IMU's closes to mm: not the 2 Hz
    cut, the grid, the clock or the lever arm (all off or exact here), but the Kaiser FIR's
    passband ripple at the entry's own frequencies (|H| − 1 ≈ 2.6e-5 below 0.1 Hz at 60 dB,
    a gain error on the slowly varying rates and forces). With a 120 dB design (ripple
    1.4e-7) the closure falls to that of the unfiltered truth samples integrated at
    170 Hz — the floor of integrating body rates at all (the IMU's attitude is read, not
    integrated)."""
    scenario, truth = sts1_truth
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    data, _ = _acip(sts1_truth, lever_arm_m=(0.0, 0.0, 0.0), clock_offset_ms=0.0)

    def closure(t, w, f):
        r0, v0, R0 = _truth_nav(truth, t[0])
        nom = integrate(t, w, f, r0, v0, R0.as_quat(scalar_first=True), frames)
        return float(np.linalg.norm(nom.r - _truth_nav(truth, t)[0], axis=1).max())

    out = {}
    for db in (60.0, 120.0):
        inp = ab.acip_inputs(data, strapdown, OPTIONS.model_copy(update={"acip_clock_offset_s": 0.0,
                                                                          "acip_stopband_db": db}))
        out[db] = closure(inp.t, *ab.corrected(inp, np.zeros(18)))
    ts = inp.t[0] + np.arange(int((inp.t[-1] - inp.t[0]) * 170.0) + 1) / 170.0
    y = CubicSpline(truth.t, np.c_[truth.w_body, truth.f_body], axis=0)(ts)
    floor = closure(ts, np.ascontiguousarray(y[:, :3]), np.ascontiguousarray(y[:, 3:]))
    print(f"\nerrors-off closure (max |δr|): FIR 60 dB {out[60.0]:.3f} m, 120 dB {out[120.0]:.3f} m; "
          f"unfiltered truth samples at 170 Hz {floor:.3f} m")
    assert out[60.0] > 3.0 * out[120.0]            # measured 0.740 / 0.163 m (4.5×)
    assert out[120.0] < 1.2 * floor                # measured 0.163 / 0.166 m (0.98×)


def test_gap_bridge_error_within_its_measured_covariance(sts1_truth, strapdown):
    """The paper's 7 s gap at 1305 s (mid-reversal) in the ACIP record: the straight-line
    bridge's error after the gap (the mechanization of the bridged data against that of
    the real data, both from the truth) lies within 3σ of the covariance the estimator
    measures on the record's own neighbouring windows (:func:`bridge_covariance`), and the
    σ is not vastly larger than the error (attitude about body x and z)."""
    from sim.sensors.acip import AcipGap
    scenario, truth = sts1_truth
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    gap = [AcipGap(start_s=1305.0, length_s=7.0)]
    options = OPTIONS.model_copy(update={"acip_clock_offset_s": 0.037})
    real, _ = _acip(sts1_truth)
    guessed, _ = _acip(sts1_truth, gaps=gap)
    a, b = ab.acip_inputs(real, strapdown, options), ab.acip_inputs(guessed, strapdown, options)
    (wa, fa), (wb, fb) = ab.corrected(a, np.zeros(18)), ab.corrected(b, np.zeros(18))
    r0, v0, R0 = _truth_nav(truth, b.t[0])
    nominal = integrate(b.t, wb, fb, r0, v0, R0.as_quat(scalar_first=True), frames)
    [(t_end, Q)] = ab.bridge_covariance(guessed, 0.037, options, nominal)
    i0, i1 = int(np.searchsorted(b.t, 1300.0)), int(np.searchsorted(b.t, t_end))
    r0, v0, R0 = _truth_nav(truth, b.t[i0])
    q0 = R0.as_quat(scalar_first=True)
    na = integrate(b.t[i0:i1 + 1], wa[i0:i1 + 1], fa[i0:i1 + 1], r0, v0, q0, frames)
    nb = integrate(b.t[i0:i1 + 1], wb[i0:i1 + 1], fb[i0:i1 + 1], r0, v0, q0, frames)
    Ra = Rotation.from_quat(na.q[-1], scalar_first=True)
    dth = (Ra * Rotation.from_quat(nb.q[-1], scalar_first=True).inv()).as_rotvec()   # real − guessed
    x = np.r_[Ra.inv().apply(na.r[-1] - nb.r[-1]), Ra.inv().apply(na.v[-1] - nb.v[-1]), Ra.inv().apply(dth)]
    z = x / np.sqrt(np.diag(Q))
    print(f"\ngap 1305–1312 s: bridge error after it (body axes) δθ {np.degrees(x[6:]) * 3600} arcsec, "
          f"|δv| {np.linalg.norm(x[3:6]):.2f} m/s; z r {z[:3]}, v {z[3:6]}, θ {z[6:]}")
    assert np.all(np.abs(z) < 3.0)                 # measured ≤ 2.8 (velocity x, z)
    assert abs(z[6]) > 0.5 and abs(z[8]) > 0.5     # measured 1.3, 1.3 (roll and yaw)


def test_calibration_recovers_biases_alone(sts1_truth, strapdown):
    """Rate and acceleration biases alone (1 % of full scale), no noise: the IMU-window
    calibration returns the drawn values within 3σ of its own covariance, which is far
    below the stated σ."""
    data, errors = _acip(sts1_truth, rate_bias_sigma_pct_fs=1.0, accel_bias_sigma_pct_fs=1.0)
    inp = ab.acip_inputs(data, strapdown, OPTIONS)
    cal = ab.calibrate(inp, strapdown, OPTIONS)
    sd = np.sqrt(np.diag(cal.covariance))
    for off, key in ((0, "rate_bias"), (9, "accel_bias")):
        true = np.asarray(errors[key][0], float)
        z = (cal.mean[off:off + 3] - true) / sd[off:off + 3]
        print(f"\n{key}: true {true}, estimate {cal.mean[off:off + 3]}, z {z}")
        assert np.all(np.abs(z) < 3.0)
        assert np.all(sd[off:off + 3] < 0.05 * ab.stated_sigmas(OPTIONS)[off:off + 3])


def test_calibration_carries_the_imu_accelerometer_bias(sts1_truth):
    """The IMU-derived body data carry the platform's accelerometer bias b_P: the window
    calibration cannot tell it from the ACIP's, so its accel-bias estimate errs by −C_b_P b_P
    (the closed form: body axes through the gimbals, b_P drawn at 3σ), and its covariance,
    with the bias as a consider term at the told σ (10 µg), grows by σ_b² per axis (an
    isotropic σ_b²I seen in any axes)."""
    import dataclasses

    from sim.sensors import platform_imu, sense
    scenario, truth = sts1_truth
    b_ug = np.array([30.0, -30.0, 30.0])
    imu = scenario.sensors.platform_imu.model_copy(update={**platform_imu.ERRORS_OFF, "fixed": (
        scenario.sensors.platform_imu.fixed.model_copy(update={"accel_bias_ug": tuple(b_ug)}))})
    sensors = sense(scenario.model_copy(update={"sensors": scenario.sensors.model_copy(
        update={"platform_imu": imu})}), truth)
    strapdown = preprocess(sensors.imu, scenario.preprocess).strapdown
    data, errors = _acip(sts1_truth, accel_bias_sigma_pct_fs=1.0)
    options = OPTIONS.model_copy(update={"prior_accel_scale_ppm": 0.0, "prior_gyro_bias_deg_h": 0.0})
    inp = ab.acip_inputs(data, strapdown, options)
    new = ab.calibrate(inp, strapdown, options)
    old = ab.calibrate(inp, dataclasses.replace(strapdown, q_platform_body=None), options)
    window = ab.quiet_window(strapdown)
    t = strapdown.t[(strapdown.t >= window[0]) & (strapdown.t < window[1])]
    _, _, R = _truth_nav(truth, t)
    C_P_m50 = np.asarray(strapdown.C_platform_m50)
    seen = -np.mean([Ri.as_matrix().T @ C_P_m50.T for Ri in R], axis=0) @ (b_ug * 1e-6 * ab.G0)
    err = new.mean[9:12] - np.asarray(errors["accel_bias"][0], float)
    var_new, var_old = np.diag(new.covariance)[9:12], np.diag(old.covariance)[9:12]
    grow = (var_new - var_old) / (10e-6 * ab.G0) ** 2
    print(f"\naccel-bias error {err / 9.80665e-6} ug, closed form {seen / 9.80665e-6} ug; "
          f"sd {np.sqrt(var_old) / 9.80665e-6} -> {np.sqrt(var_new) / 9.80665e-6} ug, growth / sigma_b^2 {grow}")
    assert np.all(np.abs(err - seen) < 2.5e-6 * ab.G0)       # measured ≤ 1.4 µg (x)
    assert np.all((grow > 0.95) & (grow < 1.05))               # measured 0.99–1.02


@pytest.mark.parametrize("frequency_hz, damping", [(5.2, 0.02), (8.8, 0.02), (13.5, 0.03)])
def test_mode_noise_model_matches_simulated_modes(frequency_hz, damping):
    """Each mode's low-frequency PSD 4ζa²/ω (the filter's model) against the variance growth
    of the simulator's own mode (sim.sensors.acip._unit_mode, 170 Hz, unit rms) integrated
    over 10 s blocks, 20 entries' worth (1830 s each): the mean ratio has σ ≈ 2.5 %."""
    from sim.sensors.acip import StructuralMode, _unit_mode
    mode = StructuralMode(frequency_hz=frequency_hz, damping_ratio=damping)
    dt, T = 1.0 / 170.0, 10.0
    m = int(T / dt)
    options = OPTIONS.model_copy(update={"acip_rate_noise_dps": 0.0, "acip_modes": [
        {"frequency_hz": frequency_hz, "damping_ratio": damping, "rate_rms_dps": [math.degrees(1.0), 0, 0],
         "accel_rms_mg": [0, 0, 0]}]})
    predicted = ab.noise_psd(options)[0, 0]
    ratios = []
    for seed in range(20):
        y = _unit_mode(mode, dt, int(1830.0 / dt), np.random.default_rng(seed))
        k = len(y) // m
        ratios.append((y[:k * m].reshape(k, m).sum(axis=1) * dt).var() / T / predicted)
    print(f"\nmode {frequency_hz} Hz: simulated / model {np.mean(ratios):.3f} ± {np.std(ratios) / np.sqrt(20):.3f}")
    assert abs(np.mean(ratios) - 1.0) < 0.1


def test_uncorrected_acip_loses_the_attitude_before_tracking(sts1_truth, strapdown):
    """The ACIP as drawn for sts1 (seed 1: every error of the scenario's sensors.acip)
    integrated with nothing solved, from the true initial state: its 1 %-of-full-scale
    roll bias turns the attitude by tens of degrees before the first roll and about 180°
    by the time tracking starts (1367 s) — beyond any linearization."""
    scenario, truth = sts1_truth
    from sim.sensors import acip as acip_sim
    from sim.sensors import seeds
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    data, errors = acip_sim.simulate(scenario.sensors.acip, truth, None, seeds(scenario.seed)["acip"])
    inp = ab.acip_inputs(data, strapdown, OPTIONS)
    w, f = ab.corrected(inp, np.zeros(18))
    r0, v0, R0 = _truth_nav(truth, inp.t[0])
    nom = integrate(inp.t, w, f, r0, v0, R0.as_quat(scalar_first=True), frames)
    out = {}
    for t in (700.0, 1000.0, 1367.0):
        i = int(np.searchsorted(inp.t, t))
        R = _truth_nav(truth, inp.t[i])[2]
        out[t] = math.degrees(np.linalg.norm((R * Rotation.from_quat(nom.q[i], scalar_first=True).inv()).as_rotvec()))
    print(f"\nroll bias drawn {math.degrees(errors['rate_bias'][0][0]):.4f} °/s; attitude error "
          + ", ".join(f"{t:.0f} s {a:.1f}°" for t, a in out.items()))
    assert out[700.0] > 30.0 and out[1367.0] > 90.0        # measured 65°, 176°
