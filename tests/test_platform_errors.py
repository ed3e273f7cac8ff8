"""The estimator's platform-error states (estimator.platform_errors): each term's linear
effect on the navigation error against the strapdown mechanization integrated with the term
applied to its input (the independent reference: estimator.strapdown's RK4 on the JSBSim
truth's body data), and the options' wiring (told σ, never the draws; model | consider |
ignore)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import platform_errors as pe
from estimator.filter import EstimatorOptions, build_layout, prior_covariance
from estimator.frames import EarthFrames
from estimator.strapdown import integrate, transition

ARCSEC = np.pi / 180 / 3600
DEG_H = np.pi / 180 / 3600
TAU = 300.0
BOUND = {"accel_nonorthogonality": {"position": 5e-4, "velocity": 5e-4},
         "accel_scale_asymmetry": {"position": 1.5e-4, "velocity": 1.5e-4},
         "gyro_markov_drift": {"position": 1e-4, "velocity": 1e-4, "attitude": 2e-6}}
"""Relative miss of the linear model (measured 2.3e-4 / 2.1e-4, 6.7e-5 / 6.5e-5, 3.0e-5 /
5.2e-5 / 9.3e-7: the trapezoid per 1-s epoch and second-order terms)."""


@pytest.fixture(scope="module")
def segment(sts1_truth):
    """600 s of the entry's deceleration (900–1500 s) at 10 Hz: body rates and specific force."""
    scenario, truth = sts1_truth
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    k = np.flatnonzero((truth.t >= 900.0) & (truth.t <= 1500.0))[::12]
    return frames, truth.t[k], truth.w_body[k], truth.f_body[k], truth.r_m50[k[0]], truth.v_m50[k[0]], \
        truth.q_m50_body[k[0]]


def _options(**kw):
    base = dict(prior_accel_nonorthogonality_arcsec=10.0, prior_accel_scale_asymmetry_ppm=20.0,
                gyro_markov_sigma_deg_h=0.01, gyro_markov_tau_s=TAU)
    return EstimatorOptions(**{**base, **kw}).resolve()


def _nav_error(a, b) -> np.ndarray:
    """(N, 9) b − a: δr, δv, δθ (C_b = exp([δθ×])·C_a, M50 axes)."""
    dth = (Rotation.from_quat(b.q, scalar_first=True) * Rotation.from_quat(a.q, scalar_first=True).inv()).as_rotvec()
    return np.hstack([b.r - a.r, b.v - a.v, dth])


def _data(segment, group, p):
    """The body data carrying the term p (the clean integration's attitude relates P and body)."""
    frames, t, w, f, r0, v0, q0 = segment
    C_mp = Rotation.from_quat(q0, scalar_first=True).as_matrix()
    clean = integrate(t, w, f, r0, v0, q0, frames, C_m50_platform=C_mp)
    C_pb = (Rotation.from_matrix(C_mp).inv() * Rotation.from_quat(clean.q, scalar_first=True))   # P ← body
    f_P = C_pb.apply(f)
    if group == "accel_nonorthogonality":
        N = np.zeros((3, 3))
        for (i, j), a in zip(pe.NONORTHOGONALITY, p[:6]):
            N[i, j] = a
        return w, f + C_pb.inv().apply(f_P @ N.T)                      # senses (I + N)·f
    if group == "accel_scale_asymmetry":
        return w, f + C_pb.inv().apply(p[6:9] * np.abs(f_P))
    m = p[9:12] * np.exp(-(t - t[0]) / TAU)[:, None]                  # the drift the data leave in
    return w - C_pb.inv().apply(m), f


def _case(segment, group):
    """The nominal from data carrying the term p, the truth from clean data, and p (12,)."""
    frames, t, w, f, r0, v0, q0 = segment
    C_mp = Rotation.from_quat(q0, scalar_first=True).as_matrix()        # the platform: body at t0
    clean = integrate(t, w, f, r0, v0, q0, frames, C_m50_platform=C_mp)
    p = np.zeros(pe.N_UNIT)
    if group == "accel_nonorthogonality":
        p[:6] = np.array([20.0, -15.0, 25.0, 10.0, -30.0, 18.0]) * ARCSEC
    elif group == "accel_scale_asymmetry":
        p[6:9] = np.array([60.0, -40.0, 80.0]) * 1e-6
    else:
        p[9:12] = np.array([0.05, -0.03, 0.04]) * DEG_H
    w_data, f_data = _data(segment, group, p)
    nominal = integrate(t, w_data, f_data, r0, v0, q0, frames, C_m50_platform=C_mp)
    truth_path = clean if group != "gyro_markov_drift" else integrate(t, w, f, r0, v0, q0, frames, C_m50_platform=C_mp)
    return frames, t, nominal, truth_path, C_mp, p


@pytest.mark.parametrize("group", list(pe.GROUPS))
def test_each_term_alone_against_the_integrated_mechanization(segment, group):
    """S(e)·p (the filter's linear effect of the term: estimator.platform_errors.sensitivity of
    the Φ that transitions gives)
    against truth − nominal, the nominal integrated (RK4) from data that carry the term.
    Sign convention: δ = true − nominal; a drift the data leave in makes the nominal turn
    against the truth (w_data = w − C_b_P·m), an accelerometer error adds to f_data."""
    frames, t, nominal, truth_path, C_mp, p = _case(segment, group)
    epochs = np.arange(0, len(t), 10)                                   # 1 Hz epochs
    Phi_nn, _ = transition(nominal, C_mp, epochs, frames)
    options = _options()
    layout = build_layout(options, 1, [], (1,), [], [], platform=True)
    Phi = np.tile(np.eye(layout.n), (len(epochs), 1, 1))
    Phi[:, :9, :9] = Phi_nn
    Phi = pe.transitions(Phi, Phi_nn, nominal, C_mp[None], epochs, np.zeros(len(t), int), layout, options)
    predicted = pe.sensitivity(Phi, layout) @ p[[layout.full_index[k] - layout.extra_offset
                                                for k in range(layout.n) if layout.full_index[k] >= layout.extra_offset]]
    actual = _nav_error(nominal, truth_path)[epochs]
    for name, sl, floor in (("position", slice(0, 3), 1e-3), ("velocity", slice(3, 6), 1e-6),
                            ("attitude", slice(6, 9), 1e-12)):
        size = np.abs(actual[:, sl]).max()
        miss = np.abs(actual[:, sl] - predicted[:, sl]).max()
        print(f"\n{group} {name}: effect max {size:.3e}, linear model misses {miss:.1e} ({miss / max(size, floor):.1e})")
        if group != "gyro_markov_drift" and name == "attitude":
            assert size < 1e-12 and np.abs(predicted[:, sl]).max() < 1e-15
            continue
        assert size > 100 * floor
        assert miss < BOUND[group][name] * size


CORRECTED_BOUND = {"accel_nonorthogonality": 5e-4, "accel_scale_asymmetry": 1.5e-4, "gyro_markov_drift": 1e-6}
"""Relative miss of the nominal integrated from the corrected data (measured 2.3e-4 / 2.1e-4,
7.0e-5 / 6.1e-5, 0: second order in the terms — the correction reads f_P from the data
that carry them)."""


@pytest.mark.parametrize("group", list(pe.GROUPS))
def test_corrected_inputs_put_the_nominal_back_on_the_truth(segment, group):
    """The data carrying the term, corrected by its value (estimator.platform_errors
    .corrected_inputs, what the iteration's nominal is integrated from), integrated again:
    the nominal lands on the clean integration (the truth path), not S·p away from it."""
    frames, t, nominal, truth_path, C_mp, p = _case(segment, group)
    options = _options()
    layout = build_layout(options, 1, [], (1,), [], [], platform=True)
    bias = np.zeros(layout.full_n - layout.bias_offset)
    start = layout.extra_offset - layout.bias_offset
    bias[start:start + pe.N_UNIT] = p
    w_data, f_data = _data(segment, group, p)
    w_c, f_c = pe.corrected_inputs(w_data, f_data, t, nominal.q, C_mp[None], np.zeros(len(t), int), layout,
                                   bias, options)
    _, _, _, _, r0, v0, q0 = segment
    corrected = integrate(t, w_c, f_c, r0, v0, q0, frames, C_m50_platform=C_mp)
    before = np.abs(_nav_error(nominal, truth_path)).max(0)
    after = np.abs(_nav_error(corrected, truth_path)).max(0)
    print(f"\n{group}: truth − nominal max pos {before[:3].max():.3e} m, vel {before[3:6].max():.3e} m/s, "
          f"att {before[6:].max():.3e} rad; after the correction {after[:3].max():.1e} / {after[3:6].max():.1e} / "
          f"{after[6:].max():.1e}")
    assert before[:3].max() > 1.0
    assert after[:3].max() < CORRECTED_BOUND[group] * before[:3].max()
    assert after[3:6].max() < CORRECTED_BOUND[group] * before[3:6].max()


def test_told_sigma_and_switches():
    """The prior is the told σ (never a draw); consider keeps the states in P as consider
    parameters; ignore drops them; σ 0 (the flight-data default) is no state."""
    options = _options(accel_scale_asymmetry="consider", gyro_markov_drift="ignore")
    layout = build_layout(options, 1, [], (1,), [], [], platform=True)
    names = [n for n in layout.names if n.startswith(("accel_non", "accel_scale_asym", "gyro_markov"))]
    assert names == list(pe.NAMES[:9])
    assert [layout.names[i] for i in layout.consider] == list(pe.NAMES[6:9])
    P0 = np.diag(prior_covariance(options, layout))
    pos = [layout.names.index(n) for n in names]
    np.testing.assert_allclose(np.sqrt(P0[pos]), [10.0 * ARCSEC] * 6 + [20e-6] * 3, rtol=1e-12)
    assert not any(n.startswith("accel_non") for n in build_layout(EstimatorOptions().resolve(), 1, [], (1,),
                                                                   [], [], platform=True).names)


def test_markov_process_noise_keeps_the_stationary_variance(segment):
    """Φ = exp(−Δt/τ), Q = σ²(1 − φ²): the propagated variance stays σ² (closed form)."""
    options = _options()
    layout = build_layout(options, 1, [], (1,), [], [], platform=True)
    t_e = np.arange(0.0, 100.0, 1.0)
    Q = pe.add_process_noise(np.zeros((len(t_e), layout.n, layout.n)), t_e, layout, options)
    k = layout.names.index("gyro_markov_x")
    phi = pe.decay(t_e, options)[:, 9]
    var = (0.01 * DEG_H) ** 2
    for e in range(1, len(t_e)):
        assert abs(phi[e] ** 2 * var + Q[e, k, k] - var) < 1e-12 * var
    assert abs(phi[1] - np.exp(-1.0 / TAU)) < 1e-15
