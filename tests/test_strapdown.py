"""Strapdown mechanization and error-state transition (estimator.strapdown).

References are independent of the implementation: the JSBSim ``sts1_nominal`` truth
(its own recorded rates and specific force, and the real platform simulator plus
preprocessor), closed-form motion, and finite differences of ``integrate`` for the
transition matrix.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import gravity
from estimator.errors import InputError
from estimator.frames import EarthFrames
from estimator.strapdown import (N_NAV, N_TERMS, ErrorTerms, Nominal, integrate,
                                 transition)

G0 = 9.80665
DPH = np.pi / 180.0 / 3600.0          # rad/s per °/h


def rot(q) -> Rotation:
    return Rotation.from_quat(np.asarray(q), scalar_first=True)


def errors_vs(nom: Nominal, r, v, q):
    """|Δr| (m), |Δv| (m/s), attitude error angle (rad) per sample."""
    dr = np.linalg.norm(nom.r - r, axis=1)
    dv = np.linalg.norm(nom.v - v, axis=1)
    dth = (rot(nom.q) * rot(q).inv()).magnitude()
    return dr, dv, dth


@pytest.fixture(scope="module")
def sts1(sts1_truth):
    scenario, truth = sts1_truth
    return scenario, truth, EarthFrames(scenario.epoch_utc, scenario.dut1_s)


# ------------------------------------------------------------------ gravity kernel

@pytest.mark.parametrize("degree", [2, 3, 4])
def test_numba_gravity_matches_numpy(sts1, degree):
    _, truth, frames = sts1
    rng = np.random.default_rng(3)
    u = rng.standard_normal((200, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    r = np.concatenate([u * rng.uniform(6.36e6, 6.6e6, (200, 1)), truth.r_m50[::5000]])
    ref = gravity.gravitation_m50(r, frames, degree)
    C = frames.C_m50_jsb.as_matrix()
    got = np.array([gravity.gravitation_m50_scalar(*ri, C, degree) for ri in r])
    rel = np.abs(got - ref).max() / np.abs(ref).max()
    print(f"\nnumba vs numpy gravity, degree {degree}: max relative difference {rel:.1e}")
    assert rel <= 1e-12
    # gradient: central difference of the numpy field with a different step
    G = np.empty((3, 3))
    for ri in r[::20]:
        gravity.gravity_gradient_m50_scalar(*ri, C, degree, G)
        h = 50.0
        G_ref = np.stack([(gravity.gravitation_m50(ri + h * e, frames, degree)
                           - gravity.gravitation_m50(ri - h * e, frames, degree)) / (2 * h)
                          for e in np.eye(3)], axis=1)
        assert np.abs(G - G_ref).max() <= 1e-7 * np.abs(G_ref).max()


# ------------------------------------------------------------------ against the truth

def test_reproduces_jsbsim_truth_from_its_own_rates_and_specific_force(sts1):
    _, truth, frames = sts1
    nom = integrate(truth.t, truth.w_body, truth.f_body, truth.r_m50[0], truth.v_m50[0],
                    truth.q_m50_body[0], frames)
    dr, dv, dth = errors_vs(nom, truth.r_m50, truth.v_m50, truth.q_m50_body)
    print(f"\ntruth 120 Hz, whole entry ({truth.t[-1] - truth.t[0]:.0f} s): max |Δr| {dr.max():.3f} m, "
          f"|Δv| {dv.max() * 1e3:.3f} mm/s, attitude {dth.max():.2e} rad")
    assert dr.max() <= 1.0 and dv.max() <= 1e-3 and dth.max() <= 1e-6
    # The residual is JSBSim's own discretization (AB3 translation, 2nd-order Buss attitude
    # on piecewise-linear rates), not ours: it is the same at 60 Hz input.
    assert dr.max() <= 0.8 and dth.max() <= 4e-7


def _errors_off_strapdown(scenario, truth):
    from sim.sensors.platform_imu import simulate
    from estimator.preprocess import PreprocessOptions, PreprocessWarning, preprocess

    from sim.sensors.platform_imu import ERRORS_OFF
    settings = scenario.sensors.platform_imu.model_copy(update=ERRORS_OFF)   # lever arm, latency on
    records = simulate(settings, truth, None, np.random.SeedSequence(1))[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", PreprocessWarning)
        return preprocess(records, PreprocessOptions(rate_hz=50.0, selection="fixed")).strapdown


def test_errors_off_preprocessor_output_at_50_hz(sts1):
    scenario, truth, frames = sts1
    sd = _errors_off_strapdown(scenario, truth)
    k0 = int(np.searchsorted(truth.t, sd.t[0] - 1e-9))
    assert abs(truth.t[k0] - sd.t[0]) < 1e-9
    nom = integrate(sd.t, sd.w_body, sd.f_body, truth.r_m50[k0], truth.v_m50[k0],
                    truth.q_m50_body[k0], frames)
    # compare where the 50 Hz grid meets the 120 Hz truth (every 0.1 s)
    k = np.searchsorted(truth.t, sd.t - 1e-9)
    k = np.minimum(k, len(truth.t) - 1)
    on = np.abs(truth.t[k] - sd.t) < 1e-9
    assert on.sum() > 0.4 * len(sd.t) / 5
    dr, dv, dth = errors_vs(Nominal(nom.t[on], nom.r[on], nom.v[on], nom.q[on], None, None),
                            truth.r_m50[k[on]], truth.v_m50[k[on]], truth.q_m50_body[k[on]])
    knot = np.abs(nom.t[on] - np.round(nom.t[on])) < 1e-9          # the 1 Hz downlist knots
    print(f"\nerrors-off /strapdown 50 Hz ({sd.t[0]:.0f}–{sd.t[-1]:.0f} s): final |Δr| {dr[-1] * 1e3:.2f} mm, "
          f"max {dr.max() * 1e3:.2f} mm; final |Δv| {dv[-1] * 1e3:.3f} mm/s, max {dv.max() * 1e3:.3f} mm/s "
          f"(at the knots {dv[knot].max() * 1e3:.3f}); attitude final {dth[-1]:.1e}, max {dth.max():.1e} rad "
          f"(at the knots {dth[knot].max():.1e}) — between knots the spline's own truncation")
    assert dr[-1] <= 0.005 and dr.max() <= 0.005       # measured 2.4 mm (lever arm 16 m, 20 ms latency on)


# ------------------------------------------------------------------ order of the scheme

def _coning_case(t, frames):
    """Closed form: C_M50_X = Rz(αt)·Rx(βt) (coning), r(t) = r0 + v0 t + ½ c t² + d sin λt."""
    al, be, lam = 0.35, 0.6, 0.5
    r0 = np.array([6.5e6, 1.0e5, -2.0e5])
    v0 = np.array([-100.0, 7000.0, 500.0])
    c = np.array([3.0, -5.0, 8.0])
    d = np.array([80.0, -50.0, 120.0])
    C = Rotation.from_euler("z", al * t[:, None]) * Rotation.from_euler("x", be * t[:, None])
    w = Rotation.from_euler("x", be * t[:, None]).inv().apply(np.array([0.0, 0.0, al])) + np.array([be, 0.0, 0.0])
    s, co = np.sin(lam * t)[:, None], np.cos(lam * t)[:, None]
    tt = t[:, None]
    r = r0 + v0 * tt + 0.5 * c * tt**2 + d * s
    v = v0 + c * tt + d * lam * co
    acc = c - d * lam**2 * s
    f = C.inv().apply(acc - gravity.gravitation_m50(r, frames))
    return w, f, r, v, C.as_quat(scalar_first=True)


def test_fourth_order_on_closed_form_coning_nonuniform(sts1):
    _, _, frames = sts1
    rng = np.random.default_rng(7)
    h = 0.4
    t = np.concatenate([[0.0], np.cumsum(h * rng.uniform(0.6, 1.4, 150))])   # non-uniform
    errs = []
    for level in range(3):
        w, f, r, v, q = _coning_case(t, frames)
        nom = integrate(t, w, f, r[0], v[0], q[0], frames)
        dr, dv, dth = errors_vs(nom, r, v, q)
        errs.append((dr.max(), dv.max(), dth.max()))
        t = np.sort(np.concatenate([t, 0.5 * (t[1:] + t[:-1])]))        # halve every step
    errs = np.array(errs)
    ratios = errs[:-1] / errs[1:]
    print("\nclosed-form coning, non-uniform steps ~0.4/0.2/0.1 s: max errors "
          + "; ".join(f"|Δr| {e[0]:.2e} m |Δv| {e[1]:.2e} m/s θ {e[2]:.2e} rad" for e in errs)
          + f"; halving ratios {np.round(ratios, 1).tolist()}")
    assert np.all(ratios >= 12.0)


# ------------------------------------------------------------------ error terms (eqs. 4–5)

TERMS = ErrorTerms(gyro_bias=np.array([0.3, -0.2, 0.5]) * DPH,
                   accel_bias=np.array([80.0, -50.0, 30.0]) * 1e-6 * G0,
                   accel_scale=np.array([300.0, -200.0, 150.0]) * 1e-6,
                   gyro_g_sensitive=np.array([0.5, -0.4, 0.3]) * DPH / G0,
                   gyro_g2_sensitive=np.array([-0.3, 0.5, 0.4]) * DPH / G0**2)


def _refsmmat(truth):
    """An actual platform rotated well away from the body axes."""
    return (Rotation.from_rotvec([0.4, -0.7, 1.1]) * rot(truth.q_m50_body[0])).as_matrix()


def test_error_terms_removed_hybrid_body_data(sts1):
    """Body data corrupted through the platform axes as eqs. 4–5 model them."""
    _, truth, frames = sts1
    C_mp = _refsmmat(truth)
    C_mb = rot(truth.q_m50_body)
    C_bp = C_mb.inv() * Rotation.from_matrix(C_mp)
    f_p = C_bp.inv().apply(truth.f_body)
    f_p_meas = (1.0 + TERMS.accel_scale) * f_p + TERMS.accel_bias
    d = TERMS.gyro_bias + TERMS.gyro_g_sensitive * f_p_meas + TERMS.gyro_g2_sensitive * f_p_meas**2
    w_meas = truth.w_body - C_bp.apply(d)                      # rate relative to a drifting platform
    f_meas = C_bp.apply(f_p_meas)
    args = (truth.r_m50[0], truth.v_m50[0], truth.q_m50_body[0], frames)
    nom = integrate(truth.t, w_meas, f_meas, *args, C_m50_platform=C_mp, terms=TERMS)
    raw = integrate(truth.t, w_meas, f_meas, *args, C_m50_platform=C_mp)
    clean = integrate(truth.t, truth.w_body, truth.f_body, *args, C_m50_platform=C_mp)
    to_clean = np.abs(nom.r - clean.r).max()
    dr, dv, dth = errors_vs(nom, truth.r_m50, truth.v_m50, truth.q_m50_body)
    rr, rv, rth = errors_vs(raw, truth.r_m50, truth.v_m50, truth.q_m50_body)
    fp_err = np.abs(nom.f_platform - f_p).max()
    print(f"\nhybrid, terms removed: max |Δr| {dr.max():.3f} m |Δv| {dv.max() * 1e3:.3f} mm/s "
          f"θ {dth.max():.2e} rad, f_platform {fp_err:.1e} m/s² (uncorrected: {rr.max():.0f} m, "
          f"{rv.max():.2f} m/s, {rth.max():.1e} rad); vs the clean-data integration {to_clean:.1e} m")
    assert to_clean <= 1e-3
    assert dr.max() <= 1.0 and dv.max() <= 1e-3 and dth.max() <= 1e-6
    assert fp_err <= 5e-6                                      # = attitude error × |f|
    assert rr.max() > 1000.0 and rth.max() > 1e-4


@pytest.mark.parametrize("case", ["drift", "accelerometer"])
def test_error_terms_removed_classical_platform_data(sts1, case):
    """X = platform: zero rates, specific force in the actual (drifting) platform axes.

    Drift and accelerometer errors are taken one at a time: with both, the data put b and
    k on the drifting axes while eqs. 4–5 remove them on the constant C_M50_P axes, a
    second-order difference θ(t)×(b + k∘f) that this test is not about."""
    _, truth, frames = sts1
    if case == "drift":
        terms = ErrorTerms(gyro_bias=TERMS.gyro_bias)
    else:
        terms = ErrorTerms(accel_bias=TERMS.accel_bias, accel_scale=TERMS.accel_scale)
    C_mp = _refsmmat(truth)
    C_mpp = Rotation.from_matrix(C_mp) * Rotation.from_rotvec(np.outer(truth.t - truth.t[0], terms.gyro_bias))
    f_m50 = rot(truth.q_m50_body).apply(truth.f_body)
    f_meas = (1.0 + terms.accel_scale) * C_mpp.inv().apply(f_m50) + terms.accel_bias
    q0 = Rotation.from_matrix(C_mp).as_quat(scalar_first=True)
    nom = integrate(truth.t, np.zeros_like(f_meas), f_meas, truth.r_m50[0], truth.v_m50[0], q0,
                    frames, terms=terms)
    raw = integrate(truth.t, np.zeros_like(f_meas), f_meas, truth.r_m50[0], truth.v_m50[0], q0, frames)
    q_pp = C_mpp.as_quat(scalar_first=True)
    dr, dv, dth = errors_vs(nom, truth.r_m50, truth.v_m50, q_pp)
    rr, rv, _ = errors_vs(raw, truth.r_m50, truth.v_m50, q_pp)
    print(f"\nclassical, {case} removed: max |Δr| {dr.max():.3f} m |Δv| {dv.max() * 1e3:.3f} mm/s "
          f"platform attitude {dth.max():.2e} rad (uncorrected: {rr.max():.0f} m, {rv.max():.2f} m/s)")
    assert dr.max() <= 1.0 and dv.max() <= 1e-3 and dth.max() <= 1e-9
    assert rr.max() > 1000.0


def test_error_terms_vector_round_trip_and_validation():
    v = TERMS.as_vector()
    assert v.shape == (N_TERMS,)
    assert np.array_equal(ErrorTerms.from_vector(v).as_vector(), v)
    assert np.array_equal(ErrorTerms.zeros().as_vector(), np.zeros(N_TERMS))
    assert np.array_equal(v[3:6], TERMS.accel_bias) and np.array_equal(v[12:], TERMS.gyro_g2_sensitive)
    with pytest.raises(InputError, match="accel_bias"):
        ErrorTerms(accel_bias=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(InputError, match="gyro_bias"):
        ErrorTerms(gyro_bias=np.zeros(4))


# ------------------------------------------------------------------ transition matrix

def _central_difference(run, e, h):
    """(E, 9) central difference of ``run``'s (r, v, C) at the epochs for the perturbation ``e``
    (24+ error-state components: δr, δv, δθ, then the terms) of size ``h``."""
    plus = run(e[0:3], e[3:6], e[6:9], e[9:])
    minus = run(-e[0:3], -e[3:6], -e[6:9], -e[9:])
    return np.concatenate([(plus[0] - minus[0]) / (2 * h), (plus[1] - minus[1]) / (2 * h),
                           (plus[2] * minus[2].inv()).as_rotvec() / (2 * h)], axis=1)


def _worst_relative(column, fd, name) -> float:
    """Largest relative difference of a transition column (E, 9) from ``fd`` over the δr, δv,
    δθ blocks; a block the difference leaves at zero must be exactly zero in Φ too."""
    rel = 0.0
    for b in range(3):
        ref = np.linalg.norm(fd[:, 3 * b: 3 * b + 3], axis=1).max()
        diff = np.linalg.norm(column[:, 3 * b: 3 * b + 3] - fd[:, 3 * b: 3 * b + 3], axis=1).max()
        if ref == 0.0:
            assert diff == 0.0, (name, b)
        else:
            rel = max(rel, diff / ref)
    return rel


def test_transition_matches_finite_differences_of_integrate(sts1):
    _, truth, frames = sts1
    sel = (truth.t >= 1500.0) & (truth.t <= 1800.0 + 1e-9)
    idx = np.flatnonzero(sel)[::12]                                         # 10 Hz
    t, w, f = truth.t[idx], truth.w_body[idx], truth.f_body[idx]
    r0, v0, q0 = truth.r_m50[idx[0]], truth.v_m50[idx[0]], truth.q_m50_body[idx[0]]
    C_mp = _refsmmat(truth)
    est = ErrorTerms(gyro_bias=np.full(3, 0.02 * DPH), accel_bias=np.full(3, 10e-6 * G0),
                     accel_scale=np.full(3, 100e-6))                     # linearize about non-zero terms
    x_est = est.as_vector()
    epochs = np.arange(0, len(t), 10)                                       # 1 Hz epochs
    kw = dict(C_m50_platform=C_mp)

    def run(dr=np.zeros(3), dv=np.zeros(3), dth=np.zeros(3), dterms=np.zeros(N_TERMS)):
        q = (Rotation.from_rotvec(dth) * rot(q0)).as_quat(scalar_first=True)
        n = integrate(t, w, f, r0 + dr, v0 + dv, q, frames, terms=ErrorTerms.from_vector(x_est + dterms), **kw)
        return n.r[epochs], n.v[epochs], rot(n.q[epochs])

    nom = integrate(t, w, f, r0, v0, q0, frames, terms=est, **kw)
    Phi_nn, Phi_ne = transition(nom, C_mp, epochs, frames)
    assert Phi_nn.shape == (len(epochs), N_NAV, N_NAV) and Phi_ne.shape == (len(epochs), N_NAV, N_TERMS)
    assert np.array_equal(Phi_nn[0], np.eye(9)) and not Phi_ne[0].any()
    cum_nn, cum_ne = np.empty_like(Phi_nn), np.empty_like(Phi_ne)            # epoch 0 → e
    cum_nn[0], cum_ne[0] = Phi_nn[0], Phi_ne[0]
    for e in range(1, len(epochs)):
        cum_nn[e] = Phi_nn[e] @ cum_nn[e - 1]
        cum_ne[e] = Phi_nn[e] @ cum_ne[e - 1] + Phi_ne[e]
    Phi = np.concatenate([cum_nn, cum_ne], axis=2)                          # (E, 9, 24)

    steps = [10.0] * 3 + [1e-2] * 3 + [1e-5] * 3 + [1e-7] * 3 + [1e-4] * 3 + [1e-4] * 3 + [1e-8] * 3 + [1e-9] * 3
    names = ([f"r{i}" for i in "xyz"] + [f"v{i}" for i in "xyz"] + [f"θ{i}" for i in "xyz"]
             + [f"{n}{i}" for n in ("d0", "b", "k", "k1", "k2") for i in "xyz"])
    worst = []
    for j, h in enumerate(steps):
        e = np.zeros(24)
        e[j] = h
        fd = _central_difference(run, e, h)
        worst.append(_worst_relative(Phi[:, :, j], fd, names[j]))
    print("\ntransition vs central differences of integrate (300 s, 10 Hz, 1 Hz epochs), "
          "worst relative per column: " + ", ".join(f"{n} {x:.1e}" for n, x in zip(names, worst)))
    assert max(worst) <= 1e-3
    assert max(worst) <= 5e-4        # measured 2.2e-4; b, k columns 1.0e-4 = k (F uses C_MP, not C_MP/(1+k))


# ------------------------------------------------------------------ bad input

def test_bad_input_names_field_and_sample(sts1):
    _, truth, frames = sts1
    t, w, f = truth.t[:50].copy(), truth.w_body[:50].copy(), truth.f_body[:50].copy()
    args = (truth.r_m50[0], truth.v_m50[0], truth.q_m50_body[0], frames)
    f[17, 1] = np.nan
    with pytest.raises(InputError, match=r"^f_x: sample 17 "):
        integrate(t, w, f, *args)
    w[5, 0] = np.inf
    with pytest.raises(InputError, match=r"^w_x: sample 5 "):
        integrate(t, w, truth.f_body[:50], *args)
    t[9] = t[8]
    with pytest.raises(InputError, match=r"^t: sample 9 .*not after sample 8"):
        integrate(t, truth.w_body[:50], truth.f_body[:50], *args)
    with pytest.raises(InputError, match=r"^f_x: shape"):
        integrate(truth.t[:50], truth.w_body[:50], truth.f_body[:49], *args)
    with pytest.raises(InputError, match=r"^t: 1 samples"):
        integrate(truth.t[:1], truth.w_body[:1], truth.f_body[:1], *args)
    nom = integrate(truth.t[:50], truth.w_body[:50], truth.f_body[:50], *args)
    with pytest.raises(InputError, match=r"^epoch_index: entry 2"):
        transition(nom, np.eye(3), np.array([0, 10, 10]), frames)
    with pytest.raises(InputError, match=r"^C_m50_platform"):
        transition(nom, 2 * np.eye(3), np.array([0, 10]), frames)


# ------------------------------------------------------------------ per-unit error terms

UNIT_TERMS = (ErrorTerms(gyro_bias=np.array([1.5, -1.0, 2.5]) * DPH,          # ~5× TERMS
                         accel_bias=np.array([400.0, -250.0, 150.0]) * 1e-6 * G0,
                         accel_scale=np.array([1500.0, -1000.0, 750.0]) * 1e-6,
                         gyro_g_sensitive=np.array([2.5, -2.0, 1.5]) * DPH / G0,
                         gyro_g2_sensitive=np.array([-1.5, 2.5, 2.0]) * DPH / G0**2),
              ErrorTerms(gyro_bias=np.array([-2.0, 3.0, -1.0]) * DPH,         # other signs, sizes
                         accel_bias=np.array([-300.0, 500.0, -200.0]) * 1e-6 * G0,
                         accel_scale=np.array([-800.0, 1200.0, 2000.0]) * 1e-6,
                         gyro_g_sensitive=np.array([-1.0, 3.0, 2.0]) * DPH / G0,
                         gyro_g2_sensitive=np.array([2.0, -1.0, -3.0]) * DPH / G0**2))


def _unit_platforms(truth):
    """Two actual platforms, rotated well away from the body axes and from each other."""
    return np.stack([_refsmmat(truth),
                     (Rotation.from_rotvec([-0.9, 1.3, 0.2]) * rot(truth.q_m50_body[0])).as_matrix()])


def _unit_data(truth, C_mp, terms):
    """Hybrid body data as one unit measures them (eqs. 4–5 on its own platform axes).

    Returns w_meas, f_meas and the true platform-axis specific force f_P, each (N, 3)."""
    C_bp = rot(truth.q_m50_body).inv() * Rotation.from_matrix(C_mp)
    f_p = C_bp.inv().apply(truth.f_body)
    f_p_meas = (1.0 + terms.accel_scale) * f_p + terms.accel_bias
    d = terms.gyro_bias + terms.gyro_g_sensitive * f_p_meas + terms.gyro_g2_sensitive * f_p_meas**2
    return truth.w_body - C_bp.apply(d), C_bp.apply(f_p_meas), f_p


def test_per_unit_terms_removed_across_a_unit_switch(sts1):
    """Two units, own platform and own (5×) terms; sample k measured by unit[k], switch at 1400 s.

    Samples of the other unit enter three intervals at the switch (the end sample of the
    last unit-0 interval, the 4-point stencils of intervals ks−2 … ks) corrected with the
    interval's unit: a one-off attitude step ≤ h·|Δω| (sum of those weights 2h/3), Δω the
    difference of the two units' rate data there. Checked: before the switch the result is
    unit 0's single-unit integration bit for bit; after it, unit 1's single-unit
    integration restarted from the nominal state; the step obeys the bound; over the
    flight the truth is met as in the single-unit test except |Δv|, to which the step
    (×|f|×time) adds ≈ 0.7 mm/s on JSBSim's own 0.98 mm/s."""
    _, truth, frames = sts1
    C_u = _unit_platforms(truth)
    ks = int(np.searchsorted(truth.t, 1400.0))
    unit = (np.arange(len(truth.t)) >= ks).astype(np.int64)
    data = [_unit_data(truth, C, tu) for C, tu in zip(C_u, UNIT_TERMS)]
    w_meas, f_meas, f_p = (np.where((unit == 0)[:, None], d0, d1) for d0, d1 in zip(*data))
    args = (truth.r_m50[0], truth.v_m50[0], truth.q_m50_body[0], frames)
    nom = integrate(truth.t, w_meas, f_meas, *args, C_m50_platform=C_u, terms=list(UNIT_TERMS),
                    unit_index=unit)
    clean = integrate(truth.t, truth.w_body, truth.f_body, *args)
    k1 = ks + 1                                           # the first sample after the mixed intervals
    restart = integrate(truth.t[k1:], data[1][0][k1:], data[1][1][k1:], nom.r[k1], nom.v[k1],
                        nom.q[k1], frames, C_m50_platform=C_u[1], terms=UNIT_TERMS[1])
    one = integrate(truth.t, w_meas, f_meas, *args, C_m50_platform=C_u[0], terms=UNIT_TERMS[0])
    dr, dv, dth = errors_vs(nom, truth.r_m50, truth.v_m50, truth.q_m50_body)
    orr, orv, orth = errors_vs(one, truth.r_m50, truth.v_m50, truth.q_m50_body)
    cr, cv, cth = errors_vs(nom, clean.r, clean.v, clean.q)
    before = all(np.array_equal(getattr(nom, x)[:ks - 1], getattr(one, x)[:ks - 1])
                 for x in ("r", "v", "q", "a_sf", "f_platform"))   # ≤ ks−2: only unit-0 data used
    after = np.abs(nom.r[k1:] - restart.r).max()
    after_v = np.abs(nom.v[k1:] - restart.v).max()
    after_th = (rot(nom.q[k1:]) * rot(restart.q).inv()).magnitude().max()
    step = cth[k1] - cth[ks - 2]
    h = truth.t[ks] - truth.t[ks - 1]
    d_w = np.linalg.norm(data[0][0] - data[1][0], axis=1)[ks - 1: ks + 2].max()
    fp_err = np.abs(nom.f_platform - f_p).max()
    a_err = np.abs(nom.a_sf - clean.a_sf).max()
    print(f"\ntwo units, switch at sample {ks} (t = {truth.t[ks]:.1f} s), per-unit terms removed: "
          f"vs truth max |Δr| {dr.max():.3f} m |Δv| {dv.max() * 1e3:.3f} mm/s θ {dth.max():.2e} rad; "
          f"before the switch = unit 0 alone: {before}; after it vs unit 1 alone restarted from the "
          f"nominal {after:.1e} m, {after_v:.1e} m/s, {after_th:.1e} rad; vs clean data {cr.max():.1e} m; "
          f"attitude step at the switch {step:.2e} rad (bound h·|Δω| {h * d_w:.2e}); f_platform "
          f"{fp_err:.1e} m/s², a_sf vs clean {a_err:.1e} m/s²; one set of terms (unit 0's, no "
          f"unit_index): {orr.max():.0f} m, {orv.max():.2f} m/s, {orth.max():.1e} rad "
          f"(before the switch {orr[:ks - 1].max():.3f} m)")
    assert before
    assert after <= 1e-4 and after_v <= 1e-7 and after_th <= 1e-12
    assert 0.0 < step <= h * d_w
    assert dr.max() <= 1.0 and dth.max() <= 1e-6 and dv.max() <= 2e-3
    assert fp_err <= 5e-6 and a_err <= 5e-6
    assert orr[:ks - 1].max() <= 1.0                      # unit 0's data: right
    assert orr.max() > 1000.0 and orth.max() > 1e-4       # unit 1's: wrong


def test_per_unit_transition_matches_finite_differences_of_integrate(sts1):
    _, truth, frames = sts1
    sel = (truth.t >= 1500.0) & (truth.t <= 1800.0 + 1e-9)
    idx = np.flatnonzero(sel)[::12]                                         # 10 Hz
    t, w, f = truth.t[idx], truth.w_body[idx], truth.f_body[idx]
    r0, v0, q0 = truth.r_m50[idx[0]], truth.v_m50[idx[0]], truth.q_m50_body[idx[0]]
    C_u = _unit_platforms(truth)
    ks = 1503                            # t = 1650.3 s: inside an epoch and inside a 0.5 s sub-step
    unit = (np.arange(len(t)) >= ks).astype(np.int64)
    est = [ErrorTerms(gyro_bias=np.full(3, 0.02 * DPH), accel_bias=np.full(3, 10e-6 * G0),
                      accel_scale=np.full(3, 100e-6)),
           ErrorTerms(gyro_bias=np.full(3, -0.03 * DPH), accel_bias=np.full(3, -20e-6 * G0),
                      accel_scale=np.full(3, -50e-6), gyro_g_sensitive=np.full(3, 0.1 * DPH / G0))]
    x_est = np.concatenate([e.as_vector() for e in est])                    # (30,)
    epochs = np.arange(0, len(t), 10)                                       # 1 Hz epochs
    kw = dict(C_m50_platform=C_u, unit_index=unit)

    def run(dr=np.zeros(3), dv=np.zeros(3), dth=np.zeros(3), dterms=np.zeros(2 * N_TERMS)):
        q = (Rotation.from_rotvec(dth) * rot(q0)).as_quat(scalar_first=True)
        x = x_est + dterms
        n = integrate(t, w, f, r0 + dr, v0 + dv, q, frames,
                      terms=[ErrorTerms.from_vector(x[:15]), ErrorTerms.from_vector(x[15:])], **kw)
        return n.r[epochs], n.v[epochs], rot(n.q[epochs])

    nom = integrate(t, w, f, r0, v0, q0, frames, terms=est, **kw)
    Phi_nn, Phi_ne = transition(nom, C_u, epochs, frames, max_step_s=0.5, unit_index=unit)
    assert Phi_nn.shape == (len(epochs), N_NAV, N_NAV) and Phi_ne.shape == (len(epochs), N_NAV, 2 * N_TERMS)
    cum_nn, cum_ne = np.empty_like(Phi_nn), np.empty_like(Phi_ne)            # epoch 0 → e
    cum_nn[0], cum_ne[0] = Phi_nn[0], Phi_ne[0]
    for e in range(1, len(epochs)):
        cum_nn[e] = Phi_nn[e] @ cum_nn[e - 1]
        cum_ne[e] = Phi_nn[e] @ cum_ne[e - 1] + Phi_ne[e]
    before = epochs <= ks
    assert not cum_ne[before][:, :, 15:].any()                 # unit 1 not yet flown: exactly 0
    assert np.all(np.abs(cum_ne[~before][:, 3:6, 18:21]).max(axis=(1, 2)) > 0.0)
    Phi = np.concatenate([cum_nn, cum_ne], axis=2)                          # (E, 9, 39)

    term_steps = [1e-7] * 3 + [1e-4] * 3 + [1e-4] * 3 + [1e-8] * 3 + [1e-9] * 3
    steps = [10.0] * 3 + [1e-2] * 3 + [1e-5] * 3 + term_steps * 2
    names = ([f"r{i}" for i in "xyz"] + [f"v{i}" for i in "xyz"] + [f"θ{i}" for i in "xyz"]
             + [f"u{u}.{n}{i}" for u in (0, 1) for n in ("d0", "b", "k", "k1", "k2") for i in "xyz"])
    worst = []
    for j, h in enumerate(steps):
        e = np.zeros(39)
        e[j] = h
        fd = _central_difference(run, e, h)
        if j >= 24:
            assert not fd[before].any(), names[j]              # integrate agrees: no effect before
        worst.append(_worst_relative(Phi[:, :, j], fd, names[j]))
    print(f"\nper-unit transition vs central differences (300 s, 10 Hz, 1 Hz epochs, 0.5 s sub-steps, "
          f"switch at t = {t[ks]:.1f} s), worst relative per column: "
          + ", ".join(f"{n} {x:.1e}" for n, x in zip(names, worst)))
    assert max(worst) <= 1e-3


def test_unit_index_none_is_one_unit_bit_identical(sts1):
    _, truth, frames = sts1
    sl = slice(60000, 96000)                                                # 300 s at 120 Hz
    t, w, f = truth.t[sl], truth.w_body[sl], truth.f_body[sl]
    args = (truth.r_m50[sl][0], truth.v_m50[sl][0], truth.q_m50_body[sl][0], frames)
    C_mp = _refsmmat(truth)
    zeros = np.zeros(len(t), int)
    epochs = np.arange(0, len(t), 120)
    for terms in (None, UNIT_TERMS[1]):
        a = integrate(t, w, f, *args, C_m50_platform=C_mp, terms=terms)
        b = integrate(t, w, f, *args, C_m50_platform=C_mp[None], terms=[terms], unit_index=zeros)
        for name in ("r", "v", "q", "a_sf", "f_platform"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        for step in (0.1, 0.5):
            pa = transition(a, C_mp, epochs, frames, max_step_s=step)
            pb = transition(b, C_mp[None], epochs, frames, max_step_s=step, unit_index=zeros)
            assert pa[1].shape == pb[1].shape == (len(epochs), N_NAV, N_TERMS)
            assert np.array_equal(pa[0], pb[0]) and np.array_equal(pa[1], pb[1])
    # default platform (C_M50_X at t0) for every unit when C_m50_platform is omitted
    a = integrate(t, w, f, *args, terms=UNIT_TERMS[0])
    b = integrate(t, w, f, *args, terms=[UNIT_TERMS[0], UNIT_TERMS[1]], unit_index=zeros)
    assert np.array_equal(a.r, b.r) and np.array_equal(a.f_platform, b.f_platform)


def test_unit_index_bad_input_names_field(sts1):
    _, truth, frames = sts1
    t, w, f = truth.t[:50], truth.w_body[:50], truth.f_body[:50]
    args = (truth.r_m50[0], truth.v_m50[0], truth.q_m50_body[0], frames)
    C2 = np.stack([np.eye(3), np.eye(3)])
    u = np.zeros(50, int)
    u[30:] = 1
    kw = dict(C_m50_platform=C2, terms=[TERMS, TERMS])
    integrate(t, w, f, *args, unit_index=u, **kw)
    with pytest.raises(InputError, match=r"^unit_index: 49 entries"):
        integrate(t, w, f, *args, unit_index=u[:49], **kw)
    with pytest.raises(InputError, match=r"^unit_index: expected a 1-D integer array"):
        integrate(t, w, f, *args, unit_index=u.astype(float), **kw)
    bad = u.copy()
    bad[40] = 2
    with pytest.raises(InputError, match=r"^unit_index: sample 40 \(2\)"):
        integrate(t, w, f, *args, unit_index=bad, **kw)
    bad[40] = -1
    with pytest.raises(InputError, match=r"^unit_index: sample 40 \(-1\)"):
        integrate(t, w, f, *args, unit_index=bad, **kw)
    with pytest.raises(InputError, match=r"^C_m50_platform: shape \(3, 3\)"):
        integrate(t, w, f, *args, unit_index=u, C_m50_platform=np.eye(3), terms=[TERMS, TERMS])
    with pytest.raises(InputError, match=r"^C_m50_platform\[1\]: not a rotation"):
        integrate(t, w, f, *args, unit_index=u, C_m50_platform=np.stack([np.eye(3), 2 * np.eye(3)]))
    with pytest.raises(InputError, match=r"^terms: 1 entries"):
        integrate(t, w, f, *args, unit_index=u, C_m50_platform=C2, terms=[TERMS])
    with pytest.raises(InputError, match=r"^terms: ErrorTerms, expected a sequence"):
        integrate(t, w, f, *args, unit_index=u, C_m50_platform=C2, terms=TERMS)
    with pytest.raises(InputError, match=r"^terms\[1\]: ndarray"):
        integrate(t, w, f, *args, unit_index=u, C_m50_platform=C2, terms=[TERMS, np.zeros(15)])
    nom = integrate(t, w, f, *args, unit_index=u, **kw)
    ep = np.array([0, 20, 40])
    assert transition(nom, C2, ep, frames, unit_index=u)[1].shape == (3, N_NAV, 2 * N_TERMS)
    with pytest.raises(InputError, match=r"^unit_index: sample 30 \(1\)"):
        transition(nom, C2[:1], ep, frames, unit_index=u)
    with pytest.raises(InputError, match=r"^C_m50_platform: shape \(3, 3\)"):
        transition(nom, np.eye(3), ep, frames, unit_index=u)
    with pytest.raises(InputError, match=r"^unit_index: 49 entries"):
        transition(nom, C2, ep, frames, unit_index=u[:49])
