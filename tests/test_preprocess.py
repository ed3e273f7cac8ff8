"""Preprocessor (estimator.preprocess): platform downlist → equivalent strapdown data.

Synthetic tests use analytic motion (tests/synthetic_imu.py): a 100° roll reversal at up
to ~6°/s, a pitch sweep through 90°, known specific force, 1 cm/s non-destructive
velocity quantization and 20″ + 12″ resolver errors. The acceptance tests on the real
JSBSim ``sts1_nominal`` truth are at the end of the file.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.integrate import simpson
from scipy.spatial.transform import Rotation, RotationSpline

from estimator.errors import InputError
from estimator.preprocess import (Corrections, PreprocessOptions, PreprocessWarning,
                                  preprocess, screen_platform)
from estimator.records import PlatformData
from sim.sensors.platform_imu import ERRORS_OFF
from synthetic_imu import Motion, make_platform, platform_to_body

MG = 9.80665e-3
DPS = np.pi / 180.0
NOISY = dict(velocity_quantum=0.01, angle_quantum_arcsec=20.0, angle_noise_arcsec=12.0)
QUIET = (20.0, 80.0)          # no manoeuvre
REVERSAL = (95.0, 135.0)      # the roll reversal starts at 100 s


def errors(result, syn, relative=True):
    sd = result.strapdown
    w, f = (syn.truth_relative if relative else syn.truth)(sd.t)
    return sd.t, (sd.w_body - w) / DPS, (sd.f_body - f) / MG


def window(t, span):
    return (t > span[0]) & (t < span[1])


def quiet(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", PreprocessWarning)
        return preprocess(**kw)


# ---------------------------------------------------------------- noise-free truncation

@pytest.mark.parametrize("path", ["rotation", "euler"])
def test_noise_free_truncation_only(path):
    syn = make_platform()
    t, ew, ef = errors(quiet(platforms=syn.platform, options=PreprocessOptions(attitude_path=path)), syn)
    q = window(t, QUIET)
    assert np.sqrt(np.mean(ew[q] ** 2)) < 1e-6 and np.sqrt(np.mean(ef[q] ** 2)) < 1e-4
    # during the reversal: spline truncation at 1 Hz only
    assert np.abs(ew).max() < 3e-3 and np.abs(ef).max() < 0.2
    assert np.sqrt(np.mean(ew ** 2)) < 2e-4 and np.sqrt(np.mean(ef ** 2)) < 0.02


@pytest.mark.parametrize("gap", [False, True])
def test_fast_rotation_evaluation_matches_scipy_api(gap):
    """The fast path (series branch; with a 20 s gap over the reversal, the closed-form
    branch) equals RotationSpline's public API and the velocity spline's derivative."""
    syn = make_platform(**NOISY)
    p = syn.platform
    valid = p.valid & ~((p.t > 100.0) & (p.t < 120.0) & gap)
    p = PlatformData(unit=2, t=p.t, v_m50=p.v_m50, q_body_platform=p.q_body_platform, valid=valid,
                     C_platform_m50=p.C_platform_m50)
    fit = preprocess(p).fits[2]
    assert fit._fast
    t = np.linspace(0.0, 300.0, 7777)
    w, f_p, to_body = fit._rotation_rates(t)
    spline = RotationSpline(fit.t_knots, fit.attitude.rotations)
    assert np.abs(w - spline(t, 1)).max() < 1e-12
    assert np.abs(f_p - fit.velocity(t, 1)).max() < 1e-12
    x = np.random.default_rng(1).normal(size=(len(t), 3))
    assert np.abs(to_body(x) - spline(t).apply(x, inverse=True)).max() < 1e-12


@pytest.mark.parametrize("spacing", ["uniform", "irregular"])
def test_compiled_rotation_spline_is_scipys(spacing):
    """rotation_spline (the knot rates by the compiled port) against scipy's RotationSpline of
    the same knots: attitude, rate and acceleration to round-off, noisy 1 Hz resolver data
    (uniform) and a sequence with spacings from 0.5 to 1.5 s and large steps (irregular)."""
    from estimator.preprocess import rotation_spline
    syn = make_platform(**NOISY)
    p = syn.platform
    t = np.asarray(p.t, float)
    r = Rotation.from_quat(p.q_body_platform, scalar_first=True).inv()
    if spacing == "irregular":
        rng = np.random.default_rng(4)
        t = np.cumsum(rng.uniform(0.5, 1.5, 200))
        r = Rotation.from_rotvec(np.cumsum(0.2 * rng.standard_normal((200, 3)), axis=0))
    ours, ref = rotation_spline(t, r), RotationSpline(t, r)
    tt = np.linspace(t[0], t[-1], 4999)
    assert np.max((ours(tt).inv() * ref(tt)).magnitude()) < 1e-12
    assert np.abs(ours(tt, 1) - ref(tt, 1)).max() < 1e-12
    assert np.abs(ours(tt, 2) - ref(tt, 2)).max() < 1e-10
    assert np.abs(ours(tt, 1)).max() > 1e-3                # a real signal, not two zeros


def test_integral_of_accelerations_reproduces_truth_velocity_at_every_knot():
    """The derived accelerations, taken to platform axes with the TRUTH attitude and
    integrated (Simpson, 50 Hz), against the truth's: ∫C_P'_b·(f − f_true) dt at the knots.
    Noise-free: the splines' truncation; with 1 cm/s counts: about one count."""
    for kwargs, bound in (({}, 3.2e-4), (NOISY, 0.03)):
        syn = make_platform(**kwargs)
        sd = preprocess(syn.platform, PreprocessOptions(rate_hz=50.0)).strapdown
        d = platform_to_body(syn, sd.t).inv().apply(sd.f_body - syn.truth(sd.t)[1])
        per = 50                                        # 50 Hz grid aligned with the 1 Hz knots
        k = np.arange(0, len(sd.t) - 1, per)
        err = np.abs(np.cumsum([simpson(d[a:a + per + 1], x=sd.t[a:a + per + 1], axis=0) for a in k],
                               axis=0)).max()
        print(f"\n{'noisy' if kwargs else 'noise-free'}: max |∫C_P'_b(f − f_true) dt| at the knots {err:.2e} m/s")
        assert bound / 4 <= err <= bound


# ---------------------------------------------------------------- paper-level errors, smoothing

def test_quantization_errors_interpolating_and_adaptive():
    """Fig. 7 levels (~1 mg, ~0.01 °/s); adaptive smoothing ≥ 2× lower, not worse in reversals."""
    syn = make_platform(**NOISY, seed=3)
    t, ew, ef = errors(preprocess(syn.platform), syn)
    ts, ews, efs = errors(preprocess(syn.platform, PreprocessOptions(smoothing="adaptive")), syn)
    q = window(t, QUIET)
    rms_w, rms_f = np.sqrt(np.mean(ew[q] ** 2, axis=0)), np.sqrt(np.mean(ef[q] ** 2, axis=0))
    assert np.all((rms_f > 0.3) & (rms_f < 0.7)), rms_f
    assert np.all((rms_w > 0.003) & (rms_w < 0.01)), rms_w
    assert np.all(np.abs(ef[q].mean(axis=0)) < 0.3 * rms_f)
    assert np.all(np.abs(ew[q].mean(axis=0)) < 0.3 * rms_w)
    rms_ws, rms_fs = np.sqrt(np.mean(ews[q] ** 2, axis=0)), np.sqrt(np.mean(efs[q] ** 2, axis=0))
    assert np.all(rms_fs < rms_f / 2) and np.all(rms_ws < rms_w / 2)
    r = window(t, REVERSAL)
    assert np.abs(ews[r]).max() <= 1.5 * np.abs(ew[r]).max()
    assert np.abs(efs[r]).max() <= 1.5 * np.abs(ef[r]).max()


def test_gcv_smoothing_runs_and_lowers_noise():
    syn = make_platform(**NOISY, t_end=150.0)
    t, ew, ef = errors(preprocess(syn.platform), syn)
    _, ewg, efg = errors(preprocess(syn.platform, PreprocessOptions(smoothing="gcv")), syn)
    assert np.sqrt(np.mean(efg ** 2)) < 0.8 * np.sqrt(np.mean(ef ** 2))
    assert np.sqrt(np.mean(ewg ** 2)) < 0.8 * np.sqrt(np.mean(ew ** 2))


# ---------------------------------------------------------------- misalignment independence

@pytest.mark.parametrize("smoothing", ["interpolate", "adaptive"])
def test_rotation_path_independent_of_misalignment(smoothing):
    opts = PreprocessOptions(smoothing=smoothing)
    ref = preprocess(make_platform(t_end=200.0).platform, opts).strapdown
    rng = np.random.default_rng(7)
    for eps in (0.01, 0.1, 1.0, 10.0):
        syn = make_platform(t_end=200.0, eps0_deg=eps, eps_axis=rng.normal(size=3))
        sd = preprocess(syn.platform, opts).strapdown
        assert np.abs(sd.f_body - ref.f_body).max() / MG < 1e-6, eps
        assert np.abs(sd.w_body - ref.w_body).max() / DPS < 1e-9, eps


def test_noise_level_independent_of_misalignment():
    def rms(eps):
        syn = make_platform(**NOISY, eps0_deg=eps, seed=11)
        _, ew, ef = errors(preprocess(syn.platform), syn)
        return np.sqrt(np.mean(ew ** 2)), np.sqrt(np.mean(ef ** 2))
    w0, f0 = rms(0.0)
    w10, f10 = rms(10.0)
    assert abs(w10 / w0 - 1) < 0.1 and abs(f10 / f0 - 1) < 0.1


# ---------------------------------------------------------------- corrections (eqs. 4–5)

def test_a_priori_corrections_in_platform_axes():
    err = dict(drift_dph=(5.0, -3.0, 2.0), accel_bias_ug=(300.0, -200.0, 500.0),
               accel_scale_ppm=(800.0, -400.0, 300.0))
    syn = make_platform(t_end=200.0, eps0_deg=1.0, **err)
    raw = preprocess(syn.platform).strapdown
    w, f = syn.truth(raw.t)
    assert np.abs(raw.f_body - f).max() / MG > 0.3           # the errors are visible
    assert np.abs(raw.w_body - w).max() / DPS > 1e-3
    opts = PreprocessOptions(platform_drift_dph=err["drift_dph"], accel_bias_ug=err["accel_bias_ug"],
                             accel_scale_ppm=err["accel_scale_ppm"])
    for res in (preprocess(syn.platform, opts),
                preprocess(syn.platform, corrections=opts.corrections()),
                preprocess(syn.platform, corrections={2: opts.corrections()})):
        _, ew, ef = errors(res, syn, relative=False)
        r = ~window(res.strapdown.t, REVERSAL) & window(res.strapdown.t, (3.0, 197.0))
        assert np.abs(ef[r]).max() < 1e-3 and np.abs(ew[r]).max() < 1e-5


def test_corrections_validate():
    with pytest.raises(InputError, match="accel_bias"):
        Corrections(accel_bias=[1.0, 2.0])


# ---------------------------------------------------------------- gaps

def test_gap_is_bridged_and_contained():
    """Fig. 8: a 7 s gap during the reversal changes the derived data only near the gap."""
    syn = make_platform(**NOISY, seed=5)
    ref = preprocess(syn.platform)
    p = syn.platform
    valid = p.valid.copy()
    valid[(p.t > 105.0) & (p.t < 112.0)] = False
    gapped = PlatformData(unit=2, t=p.t, v_m50=p.v_m50, q_body_platform=p.q_body_platform,
                          valid=valid, C_platform_m50=p.C_platform_m50)
    res = quiet(platforms=gapped)
    sd = res.strapdown
    assert res.samples[2].gaps.tolist() == [[105.0, 112.0]]
    assert np.array_equal(sd.in_gap, (sd.t > 105.0) & (sd.t < 112.0))
    _, ew, ef = errors(ref, syn)
    outside = ~window(sd.t, (100.0, 117.0))
    dw = np.abs(sd.w_body - ref.strapdown.w_body)[outside] / DPS
    df = np.abs(sd.f_body - ref.strapdown.f_body)[outside] / MG
    assert dw.max() < 0.1 * np.sqrt(np.mean(ew ** 2))
    assert df.max() < 0.1 * np.sqrt(np.mean(ef ** 2))
    # the bridged accelerations integrate to the velocity at the gap's far end
    fit = res.fits[2]
    tt = np.linspace(105.0, 112.0, 701)
    f_p = fit.attitude_at(tt).apply(fit.evaluate(tt).f_body)
    v_p = p.v_m50 @ p.C_platform_m50.T
    dv = simpson(f_p, x=tt, axis=0)
    assert np.abs(dv - (v_p[112] - v_p[105])).max() < 1e-6


# ---------------------------------------------------------------- the Euler singularity

def test_pitch_through_90_rotation_at_noise_level_euler_warns():
    syn = make_platform(t_end=100.0, motion=Motion(kind="sweep"), angle_noise_arcsec=13.3,
                        attitude_noise="rotvec", velocity_quantum=0.01,
                        C_nominal=np.eye(3))
    res = quiet(platforms=syn.platform)
    t, ew, _ = errors(res, syn)
    inner = window(t, (5.0, 95.0))
    assert np.sqrt(np.mean(ew[inner] ** 2)) < 0.01
    with pytest.warns(PreprocessWarning, match="Euler pitch"):
        res_e = preprocess(syn.platform, PreprocessOptions(attitude_path="euler"))
    assert res_e.euler_max_pitch_deg[2] > 89.0
    _, ew_e, _ = errors(res_e, syn)
    assert np.abs(ew_e[inner]).max() > 10 * np.abs(ew[inner]).max()


# ---------------------------------------------------------------- bad samples

def test_bad_samples_rejected_and_reported():
    syn = make_platform(**NOISY)
    p = syn.platform
    t, v, q = p.t.copy(), p.v_m50.copy(), p.q_body_platform.copy()
    v[40, 1] = np.nan
    q[60] *= 1.05                                   # non-unit quaternion
    t[80] = t[79]                                   # duplicate time tag
    t[150] = 12.0                                   # out of order
    v[200] += [30.0, 0.0, 0.0]                      # absurd velocity jump
    q[250] = (Rotation.from_quat(q[250], scalar_first=True) * Rotation.from_rotvec([0, 0.09, 0])
              ).as_quat(scalar_first=True)          # 5.2° attitude spike
    bad = PlatformData(unit=2, t=t, v_m50=v, q_body_platform=q, valid=p.valid, C_platform_m50=p.C_platform_m50)
    with pytest.warns(PreprocessWarning, match="rejected"):
        res = preprocess(bad)
    rep = res.samples[2]
    got = dict(zip(rep.rejected_index.tolist(), rep.rejected_reason))
    assert sorted(got) == [40, 60, 80, 150, 200, 250]
    assert "velocity not finite" in got[40] and "quaternion norm" in got[60]
    assert "duplicate" in got[80] and "out of order" in got[150]
    assert "velocity jump" in got[200] and "attitude jump" in got[250]
    assert "#40" in rep.describe()
    # the rest is used: same as the data with those samples marked not received
    valid = p.valid.copy()
    valid[[40, 60, 80, 150, 200, 250]] = False
    clean = preprocess(PlatformData(unit=2, t=p.t, v_m50=p.v_m50, q_body_platform=p.q_body_platform,
                                    valid=valid, C_platform_m50=p.C_platform_m50))
    assert np.array_equal(res.strapdown.f_body, clean.strapdown.f_body)
    assert np.array_equal(res.strapdown.in_gap, clean.strapdown.in_gap)


def test_clean_data_rejects_nothing():
    syn = make_platform(**NOISY, motion=Motion(reversal_s=16.0))     # ~9.5°/s peak
    rep = screen_platform(syn.platform, PreprocessOptions())
    assert rep.n_rejected == 0 and rep.used.all()


def test_time_glitch_forward_does_not_drop_the_rest():
    syn = make_platform(t_end=60.0)
    p = syn.platform
    t = p.t.copy()
    t[10] = 1e6
    rep = screen_platform(PlatformData(unit=1, t=t, v_m50=p.v_m50, q_body_platform=p.q_body_platform,
                                       valid=p.valid, C_platform_m50=p.C_platform_m50), PreprocessOptions())
    assert rep.rejected_index.tolist() == [10]


# ---------------------------------------------------------------- grid, options, errors

def test_output_grid_options_and_explicit_times():
    syn = make_platform(t_end=100.0)
    sd = preprocess(syn.platform, PreprocessOptions(rate_hz=10.0, t_start_s=20.05, t_end_s=30.0)).strapdown
    assert np.allclose(sd.t, np.arange(201, 301) / 10.0)
    assert np.all(sd.unit == 2) and not sd.in_gap.any()
    t = np.array([3.3, 7.77, 50.0])
    sd2 = preprocess(syn.platform, t=t).strapdown
    w, f = syn.truth_relative(t)
    assert np.abs(sd2.f_body - f).max() < 1e-4
    with pytest.raises(InputError, match="outside the data span"):
        preprocess(syn.platform, t=np.array([150.0]))


def test_options_schema():
    with pytest.raises(ValidationError):
        PreprocessOptions(smothing="adaptive")
    with pytest.raises(ValidationError):
        PreprocessOptions(rate_hz=0)
    opts = PreprocessOptions()
    with pytest.raises(ValidationError):
        opts.rate_hz = 10.0
    assert opts.attitude_path == "rotation" and opts.smoothing == "auto" and opts.lever_arm == "apply"


def test_unusable_input_raises_one_line():
    syn = make_platform(t_end=20.0)
    p = syn.platform
    valid = np.zeros(len(p.t), bool)
    valid[:3] = True
    with pytest.raises(InputError, match="usable samples"):
        preprocess(PlatformData(unit=1, t=p.t, v_m50=p.v_m50, q_body_platform=p.q_body_platform,
                                valid=valid, C_platform_m50=p.C_platform_m50))
    with pytest.raises(InputError, match="preprocess.unit"):
        preprocess(p, PreprocessOptions(unit=3))
    with pytest.raises(InputError, match="C_platform_m50"):
        preprocess(PlatformData(unit=1, t=p.t, v_m50=p.v_m50, q_body_platform=p.q_body_platform,
                                valid=p.valid, C_platform_m50=2 * np.eye(3)))


def test_deterministic():
    syn = make_platform(**NOISY, t_end=120.0)
    a = preprocess(syn.platform, PreprocessOptions(smoothing="adaptive")).strapdown
    b = preprocess(syn.platform, PreprocessOptions(smoothing="adaptive")).strapdown
    assert np.array_equal(a.w_body, b.w_body) and np.array_equal(a.f_body, b.f_body)


# ================================================================ acceptance on sts1_nominal
# Real JSBSim truth (session fixture) observed by the real platform IMU simulator.

REVERSALS = (710.0, 1300.0, 1590.0, 1780.0, 1895.0)
AT_CG = dict(lever_arm_m=[0.0, 0.0, 0.0])       # the method's own truncation, no lever-arm transfer
ALL_OFF = ERRORS_OFF
STS1_QUIET = (460.0, 490.0)        # the paper's Fig. 7 stretch: 10–40 s after the start, high altitude


def _imu(truth, seed=1, **settings):
    from sim.sensors.platform_imu import PlatformImuSettings, simulate
    return simulate(PlatformImuSettings(**settings), truth, None, np.random.SeedSequence(seed))[0]


def _grid(truth, records):
    """Truth sample times (20 Hz) inside the data span: no interpolation of the truth."""
    t = truth.t[::6]
    lo = max(r.t[r.valid][0] for r in records)
    hi = min(r.t[r.valid][-1] for r in records)
    return t[(t >= lo) & (t <= hi)]


def _err(truth, sd):
    k = np.searchsorted(truth.t, sd.t)
    assert np.allclose(truth.t[k], sd.t, atol=1e-9, rtol=0)
    return (sd.w_body - truth.w_body[k]) / DPS, (sd.f_body - truth.f_body[k]) / MG


def _manoeuvre(t):
    return np.any([(t > r - 5.0) & (t < r + 45.0) for r in REVERSALS], axis=0)


@pytest.fixture(scope="module")
def sts1(sts1_truth):
    _, truth = sts1_truth
    off = _imu(truth, **ALL_OFF)
    table1 = _imu(truth)
    return truth, off, table1, _imu(truth, **ALL_OFF, **AT_CG)


def test_sts1_errors_off_truncation(sts1):
    """The method's truncation (platforms at the CG): rms and max over the whole entry and
    away from the rolls (the FCS shapes its commands, so the truth has no angular-
    acceleration step a 1 Hz downlist could not follow — but it starts with one at 450 s)."""
    truth, _, _, off = sts1
    t = _grid(truth, off)
    res = quiet(platforms=off, options=PreprocessOptions(selection="fixed"), t=t)
    ew, ef = _err(truth, res.strapdown)
    calm = ~_manoeuvre(t)
    rms = lambda x, m=slice(None): float(np.sqrt(np.mean(x[m] ** 2)))
    print(f"\nerrors off, entry: rate rms {rms(ew):.2e} max {np.abs(ew).max():.3f} °/s, "
          f"accel rms {rms(ef):.3f} max {np.abs(ef).max():.2f} mg; outside the roll manoeuvres: "
          f"rate rms {rms(ew, calm):.2e} max {np.abs(ew[calm]).max():.2e} °/s, "
          f"accel rms {rms(ef, calm):.2e} max {np.abs(ef[calm]).max():.3f} mg")
    assert rms(ew) <= 1e-3 and rms(ef) <= 0.028
    assert np.abs(ew).max() <= 0.11 and np.abs(ef).max() <= 1.5
    assert rms(ew, calm) <= 1e-3 and rms(ef, calm) <= 0.028


def test_sts1_integral_reproduces_truth_velocity_at_every_knot(sts1):
    """∫C_M50_b·(f − f_true) dt over the knot intervals (truth attitude, Simpson on the 20 Hz
    truth samples), summed to each knot: at the CG the splines' truncation; at the
    navigation base also the lever-arm transfer, whose ω error at the first knot (the
    truth's initial ω̇ step) leaves a constant offset."""
    truth, off_nav, _, off = sts1
    figures = {}
    for name, rec in (("CG", off[1]), ("navigation base", off_nav[1])):
        t = _grid(truth, [rec])
        sd = quiet(platforms=rec, options=PreprocessOptions(selection="fixed"), t=t).strapdown
        k = np.searchsorted(truth.t, t)
        d = Rotation.from_quat(truth.q_m50_body[k], scalar_first=True).apply(sd.f_body - truth.f_body[k])
        n = (len(t) - 1) // 20
        assert np.allclose(np.diff(t[: 20 * n + 1: 20]), 1.0)
        dv = np.cumsum(simpson(np.stack([d[20 * i: 20 * i + 21] for i in range(n)]), dx=0.05, axis=1), axis=0)
        figures[name] = (np.abs(dv).max(), np.abs(dv[5:] - dv[4]).max())
        print(f"\n{name}: max |∫C(f − f_true) dt| at the knots {figures[name][0]:.2e} m/s, "
              f"from 455 s on {figures[name][1]:.2e} m/s")
    assert figures["CG"][0] <= 6.5e-4
    assert figures["navigation base"][0] <= 0.034 and figures["navigation base"][1] <= 3.2e-3


def test_sts1_euler_path_misalignment_changes_truncation(sts1):
    """The paper's Euler path is not misalignment-invariant: on the real entry (pitch in
    the platform to 83°) a 10° misalignment changes its rates by ~0.007 °/s (0.027 °/s on the standard-atmosphere
    trajectory before issue 19; the rotation
    path: < 1e-9 °/s, test_sts1_misalignment_independence)."""
    truth, *_ = sts1
    opts = PreprocessOptions(selection="fixed", unit=1, attitude_path="euler")
    rec = lambda eps: _imu(truth, units=1, **dict(ALL_OFF, **AT_CG, fixed={
        "misalignment_arcsec": list(eps * 3600.0 * np.array([0.6, -0.64, 0.48]))}))[0]
    ref = rec(0.0)
    t = _grid(truth, [ref])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PreprocessWarning)       # the pitch warning, expected
        a = preprocess(ref, opts, t=t).strapdown
        b = preprocess(rec(10.0), opts, t=t).strapdown
    dw = np.abs(b.w_body - a.w_body).max() / DPS
    df = np.abs(b.f_body - a.f_body).max() / MG
    print(f"\nEuler path, ε0 = 10° vs 0: max difference {dw:.4f} °/s, {df:.3f} mg")
    assert 0.0034 <= dw <= 0.0136 and 0.012 <= df <= 0.048     # measured 0.0068 °/s, 0.024 mg


def test_sts1_table1_interpolating_and_adaptive(sts1):
    """Fig. 7 levels in the quiescent stretch. At 460–490 s the specific force is ~0 and
    the counts barely change, so the quantization error there is not white: its level per
    axis depends on the staircase (at the navigation base body y drops to ~0.2 mg with the
    transfer, 0.01 mg without it) — hence the 3-axis rms."""
    truth, _, table1, _ = sts1
    t = _grid(truth, table1)
    interp = preprocess(table1, PreprocessOptions(), t=t)
    smooth = preprocess(table1, PreprocessOptions(smoothing="adaptive"), t=t)
    assert interp.selection.excluded_from_s == {} and smooth.selection.excluded_from_s == {}
    ew, ef = _err(truth, interp.strapdown)
    ews, efs = _err(truth, smooth.strapdown)
    q = window(t, STS1_QUIET)
    rw, rf = np.sqrt(np.mean(ew[q] ** 2, axis=0)), np.sqrt(np.mean(ef[q] ** 2, axis=0))
    rws, rfs = np.sqrt(np.mean(ews[q] ** 2, axis=0)), np.sqrt(np.mean(efs[q] ** 2, axis=0))
    print(f"\nquiescent {STS1_QUIET}: interpolating rate rms {rw.round(4)} °/s mean {ew[q].mean(0).round(4)}, "
          f"accel rms {rf.round(3)} mg mean {ef[q].mean(0).round(3)}; adaptive rate rms {rws.round(5)}, "
          f"accel rms {rfs.round(4)}")
    rf3 = float(np.sqrt(np.mean(rf ** 2)))
    assert 0.25 <= rf3 <= 0.7 and np.all(rf <= 0.7) and np.all((rw >= 0.003) & (rw <= 0.01))
    assert np.all(np.abs(ef[q].mean(axis=0)) < 0.3 * rf) and np.all(np.abs(ew[q].mean(axis=0)) < 0.3 * rw)
    assert np.all(rfs <= rf / 2) and np.all(rws <= rw / 2)
    for r in REVERSALS:
        m = window(t, (r - 10.0, r + 45.0))
        mi, ms = (np.abs(ew[m]).max(), np.abs(ef[m]).max()), (np.abs(ews[m]).max(), np.abs(efs[m]).max())
        print(f"reversal {r:.0f} s max: interpolating {mi[0]:.3f} °/s {mi[1]:.2f} mg, "
              f"adaptive {ms[0]:.3f} °/s {ms[1]:.2f} mg")
        assert ms[0] <= 1.5 * mi[0] and ms[1] <= 1.5 * mi[1]


def test_sts1_misalignment_independence(sts1):
    truth, off, *_ = sts1
    t = _grid(truth, off)[::4]
    opts = PreprocessOptions(selection="fixed", unit=1)
    ref = preprocess(off[0], opts, t=t).strapdown
    rng = np.random.default_rng(2024)
    for eps in (0.01, 0.1, 1.0, 10.0):
        axis = rng.normal(size=3)
        eps_arcsec = list(eps * 3600.0 * axis / np.linalg.norm(axis))
        rec = _imu(truth, units=1, **dict(ALL_OFF, fixed={"misalignment_arcsec": eps_arcsec}))[0]
        sd = preprocess(rec, opts, t=t).strapdown
        df = np.abs(sd.f_body - ref.f_body).max() / MG
        dw = np.abs(sd.w_body - ref.w_body).max() / DPS
        print(f"\nε0 = {eps}°: max |misaligned − aligned| {df:.1e} mg, {dw:.1e} °/s")
        assert df <= 1e-6 and dw <= 1e-9
    # all errors on: rms against truth at ε0 = 10° within 10 % of ε0 = 0
    def rms(eps_arcsec):
        rec = _imu(truth, units=1, fixed={"misalignment_arcsec": eps_arcsec})[0]
        ew, ef = _err(truth, preprocess(rec, opts, t=t).strapdown)
        return np.sqrt(np.mean(ew ** 2)), np.sqrt(np.mean(ef ** 2))
    w0, f0 = rms([0.0, 0.0, 0.0])
    w10, f10 = rms(list(36000.0 * np.array([0.6, -0.64, 0.48])))
    print(f"all errors on: rms ε0=0: {w0:.4f} °/s {f0:.3f} mg; ε0=10°: {w10:.4f} °/s {f10:.3f} mg")
    assert abs(w10 / w0 - 1) <= 0.1 and abs(f10 / f0 - 1) <= 0.1


def test_sts1_gap_during_first_reversal(sts1):
    """Fig. 8: a 7 s downlist gap from 1305 s; outside [1300, 1317] s the change is < 10 %
    of the no-gap error's rms."""
    truth, _, table1, _ = sts1
    gapped = _imu(truth, gaps=[{"start_s": 1305.0, "length_s": 7.0}])
    t = _grid(truth, table1)
    ref = preprocess(table1, PreprocessOptions(), t=t).strapdown
    res = preprocess(gapped, PreprocessOptions(), t=t)
    sd = res.strapdown
    assert res.samples[2].gaps.tolist() == [[1304.0, 1312.0]]
    assert np.array_equal(sd.in_gap, (t > 1304.0) & (t < 1312.0))
    ew, ef = _err(truth, ref)
    out = ~window(t, (1300.0, 1317.0))
    dw = np.abs(sd.w_body - ref.w_body)[out].max() / DPS
    df = np.abs(sd.f_body - ref.f_body)[out].max() / MG
    inside = window(t, (1304.0, 1312.0))
    print(f"\ngap: max difference outside [1300, 1317] s {dw:.2e} °/s, {df:.3f} mg (no-gap error rms "
          f"{np.sqrt(np.mean(ew ** 2)):.4f} °/s, {np.sqrt(np.mean(ef ** 2)):.3f} mg); inside the gap "
          f"{np.abs(sd.w_body - ref.w_body)[inside].max() / DPS:.2f} °/s, "
          f"{np.abs(sd.f_body - ref.f_body)[inside].max() / MG:.1f} mg")
    assert dw < 0.1 * np.sqrt(np.mean(ew ** 2)) and df < 0.1 * np.sqrt(np.mean(ef ** 2))


def test_sts1_failed_unit_excluded_within_10_s(sts1):
    truth, *_ = sts1
    t_fail = 1000.0
    records = _imu(truth, failures=[{"unit": 2, "term": "accel_bias_ug", "time_s": t_fail,
                                     "value": [2500.0, 0.0, 0.0]}])
    with pytest.warns(PreprocessWarning, match="imu 2 failed"):
        res = preprocess(records, PreprocessOptions())
    t_excl = res.selection.excluded_from_s[2]
    print(f"\nimu 2 bias step at {t_fail} s: excluded from {t_excl:.2f} s; {res.selection.describe()}")
    assert set(res.selection.excluded_from_s) == {2} and abs(t_excl - t_fail) <= 10.0
    sd = res.strapdown
    assert np.all(sd.unit[sd.t >= t_excl] != 2) and np.all(sd.unit[sd.t < t_excl] == 2)


# ================================================================ bet preprocess

def test_cli_preprocess_roundtrip(tmp_path, capsys):
    import h5py
    from estimator.h5store import atomic_h5
    from estimator.records import StrapdownData
    from sim.cli import main
    syn = [make_platform(**NOISY, t_end=120.0, unit=u, seed=u, eps0_deg=0.2 * u) for u in (1, 2, 3)]
    sensors = tmp_path / "sensors.h5"
    with atomic_h5(sensors) as f:
        f.attrs["epoch_utc"] = "1981-04-14T17:42:30"
        for s in syn:
            s.platform.to_h5(f)
    out = tmp_path / "strapdown.h5"
    assert main(["preprocess", str(sensors), "-o", str(out), "--rate", "25", "--smoothing", "adaptive",
                 "--unit", "3", "--option", "accel_bias_ug=[1, 2, 3]"]) == 0
    assert "imu 3" in capsys.readouterr().out
    with h5py.File(out) as f:
        assert f.attrs["epoch_utc"] == "1981-04-14T17:42:30"
        got = StrapdownData.from_h5(f)
        assert "rejected_reason" in f["preprocess/imu/2"]
    opts = PreprocessOptions(rate_hz=25.0, smoothing="adaptive", unit=3, accel_bias_ug=(1.0, 2.0, 3.0))
    ref = preprocess([s.platform for s in syn], opts).strapdown
    assert np.array_equal(got.t, ref.t) and np.array_equal(got.f_body, ref.f_body)
    assert np.array_equal(got.w_body, ref.w_body) and np.all(got.unit == 3)
    # bad input: one line, exit status 2, nothing written
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    assert main(["preprocess", str(bad), "-o", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.h5" in err and not (tmp_path / "x.h5").exists()
    assert main(["preprocess", str(sensors), "-o", str(tmp_path / "x.h5"), "--option", "rate=5"]) == 2
    assert "preprocess.rate: unknown field" in capsys.readouterr().err
