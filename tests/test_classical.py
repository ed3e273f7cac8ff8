"""The classical formulation's own mechanization and transition (estimator.classical) on the
real JSBSim entry: the labelled accumulated velocity of an actual (misaligned, drifting)
platform integrated back to the truth, and Φ against central differences of the nonlinear
mechanization (the BET-level tests are in test_estimator.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from scipy.spatial.transform import Rotation

from estimator.classical import ClassicalInputs, drift_sensitivity, mechanize, transition
from estimator.frames import EarthFrames
from estimator.strapdown import N_NAV, N_TERMS, ErrorTerms

G0 = 9.80665
DPH = np.pi / 180.0 / 3600.0
TERMS = ErrorTerms(gyro_bias=np.array([0.3, -0.2, 0.5]) * DPH,
                   accel_bias=np.array([80.0, -50.0, 30.0]) * 1e-6 * G0,
                   accel_scale=np.array([300.0, -200.0, 150.0]) * 1e-6)


@pytest.fixture(scope="module")
def sts1(sts1_truth):
    scenario, truth = sts1_truth
    return truth, EarthFrames(scenario.epoch_utc, scenario.dut1_s)


def _platform_record(truth, idx, eps0_rotvec, terms: ErrorTerms):
    """What an actual platform P' = exp([ε0×])·REFSMMATᵀ, drifting at d (P' axes), with
    accelerometer bias b and scale k, accumulates (its Δv in P' axes, the accumulator's
    total by the trapezoid on the truth samples), and the REFSMMAT."""
    t = truth.t[idx]
    C_mp_nominal = Rotation.from_rotvec([0.4, -0.7, 1.1]) * Rotation.from_quat(truth.q_m50_body[idx[0]], scalar_first=True)
    C_mp_actual = Rotation.from_rotvec(eps0_rotvec) * C_mp_nominal
    C_mpp = C_mp_actual * Rotation.from_rotvec(np.outer(t - t[0], terms.gyro_bias))
    f_m50 = Rotation.from_quat(truth.q_m50_body[idx], scalar_first=True).apply(truth.f_body[idx])
    f_meas = (1.0 + terms.accel_scale) * C_mpp.inv().apply(f_m50) + terms.accel_bias
    V = cumulative_trapezoid(f_meas, t, axis=0, initial=0.0)
    R_P_b = Rotation.from_quat(truth.q_m50_body[idx], scalar_first=True)    # unused by the translation
    inputs = ClassicalInputs(t=t, V_P=V, f_P=f_meas, R_P_b=R_P_b, C_platform_m50=C_mp_nominal.inv().as_matrix(),
                             same_unit=np.ones(len(t), bool))
    return inputs, C_mp_actual, C_mpp


def test_labelled_velocity_integrates_back_to_the_truth(sts1):
    """A platform misaligned by 1° per axis, drifting 0.2–0.5 °/h, with 30–80 µg bias and
    150–300 ppm scale factor: its accumulated Δv, mechanized with the actual platform at t0
    and those terms removed, reproduce JSBSim's trajectory (and the platform attitude its
    drift); the same Δv taken at face value (nominal REFSMMAT, no terms) miss it by km."""
    truth, frames = sts1
    idx = np.arange(len(truth.t))
    inputs, C_mp_actual, C_mpp = _platform_record(truth, idx, np.radians([1.0, 1.0, 1.0]), TERMS)
    r0, v0 = truth.r_m50[0], truth.v_m50[0]
    nom = mechanize(inputs, r0, v0, C_mp_actual, TERMS.as_vector(), frames)
    raw = mechanize(inputs, r0, v0, Rotation.from_matrix(inputs.C_platform_m50.T), np.zeros(N_TERMS), frames)
    dr = np.linalg.norm(nom.r - truth.r_m50, axis=1)
    dv = np.linalg.norm(nom.v - truth.v_m50, axis=1)
    dth = (Rotation.from_quat(nom.q, scalar_first=True) * C_mpp.inv()).magnitude()
    rr = np.linalg.norm(raw.r - truth.r_m50, axis=1)
    print(f"\nclassical mechanization, terms removed: max |Δr| {dr.max():.2e} m, |Δv| {dv.max():.2e} m/s, "
          f"platform attitude {dth.max():.2e} rad; at face value {rr.max() / 1e3:.0f} km")
    # measured 3.4e-4 m, 6.4e-6 m/s, 8.5e-15 rad (the trapezoid accumulator at 120 Hz)
    assert dr.max() <= 7e-4 and dv.max() <= 1.2e-5 and dth.max() <= 2e-14
    assert rr.max() > 100e3         # measured 243 km


def test_transition_matches_finite_differences_of_mechanize(sts1):
    """Φ (and D(t), the drift terms' misalignment) against central differences of the
    nonlinear mechanization over 300 s at 10 Hz with 1 Hz epochs, about non-zero terms."""
    truth, frames = sts1
    sel = np.flatnonzero((truth.t >= 1500.0) & (truth.t <= 1800.0 + 1e-9))[::12]
    est = ErrorTerms(gyro_bias=np.full(3, 0.02 * DPH), accel_bias=np.full(3, 10e-6 * G0),
                     accel_scale=np.full(3, 100e-6))
    inputs, C_mp_actual, _ = _platform_record(truth, sel, np.zeros(3), est)
    x_est = est.as_vector()
    r0, v0 = truth.r_m50[sel[0]], truth.v_m50[sel[0]]
    epochs = np.arange(0, len(sel), 10)

    def run(dr, dv, de, dterms):
        n = mechanize(inputs, r0 + dr, v0 + dv, Rotation.from_rotvec(de) * C_mp_actual, x_est + dterms, frames)
        return n.r[epochs], n.v[epochs], Rotation.from_quat(n.q[epochs], scalar_first=True)

    nom = mechanize(inputs, r0, v0, C_mp_actual, x_est, frames)
    Phi_nn, Phi_ne = transition(nom, C_mp_actual.as_matrix(), epochs, frames)
    D = drift_sensitivity(nom, C_mp_actual.as_matrix())
    cum_nn, cum_ne = np.empty_like(Phi_nn), np.empty_like(Phi_ne)
    cum_nn[0], cum_ne[0] = Phi_nn[0], Phi_ne[0]
    for e in range(1, len(epochs)):
        cum_nn[e] = Phi_nn[e] @ cum_nn[e - 1]
        cum_ne[e] = Phi_nn[e] @ cum_ne[e - 1] + Phi_ne[e]
    Phi = np.concatenate([cum_nn, cum_ne], axis=2)                  # (E, 9, 24)
    # the misalignment at the epochs: δε = δe + D(t)·[δd0, δk1, δk2] (D is not in Φ: the
    # attitude is not a state)
    Phi[:, 6:9, N_NAV + 0:N_NAV + 3] = D[epochs][:, :, 0:3]
    Phi[:, 6:9, N_NAV + 9:N_NAV + 15] = D[epochs][:, :, 3:9]
    steps = [10.0] * 3 + [1e-2] * 3 + [1e-5] * 3 + [1e-7] * 3 + [1e-4] * 3 + [1e-4] * 3 + [1e-8] * 3 + [1e-9] * 3
    names = ([f"r{i}" for i in "xyz"] + [f"v{i}" for i in "xyz"] + [f"ε{i}" for i in "xyz"]
             + [f"{n}{i}" for n in ("d0", "b", "k", "k1", "k2") for i in "xyz"])
    worst = []
    for j, h in enumerate(steps):
        e = np.zeros(24)
        e[j] = h
        plus, minus = run(e[0:3], e[3:6], e[6:9], e[9:]), run(-e[0:3], -e[3:6], -e[6:9], -e[9:])
        fd = np.concatenate([(plus[0] - minus[0]) / (2 * h), (plus[1] - minus[1]) / (2 * h),
                             (plus[2] * minus[2].inv()).as_rotvec() / (2 * h)], axis=1)
        rel = 0.0
        for b in range(3):
            ref = np.linalg.norm(fd[:, 3 * b:3 * b + 3], axis=1).max()
            diff = np.linalg.norm(Phi[:, 3 * b:3 * b + 3, j] - fd[:, 3 * b:3 * b + 3], axis=1).max()
            if ref < 1e-12:
                assert diff < 1e-9, (names[j], b, diff)
            else:
                rel = max(rel, diff / ref)
        worst.append(rel)
    print("\nclassical transition vs central differences of mechanize (300 s, 10 Hz, 1 Hz epochs), "
          "worst relative per column: " + ", ".join(f"{n} {x:.1e}" for n, x in zip(names, worst)))
    assert max(worst) <= 5e-4        # measured 1.9e-4; b, k columns 1.0e-4 = k (F uses C_MP, not C_MP/(1+k))
