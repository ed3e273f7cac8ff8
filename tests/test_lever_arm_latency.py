"""Preprocessor: lever-arm transfer to the CG and the known velocity latency (issue 10).

References independent of the preprocessor: the JSBSim truth (rates and specific force at
the CG) and records built here from it — a platform at r accumulates
V_r = V_cg + C_M50_b·(ω×r) (rigid body, ω the truth's inertial body rate), and a velocity
sample tagged t taken at t − L is the platform simulator run on the truth shifted by L.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, RotationSpline

from estimator.preprocess import PreprocessOptions, preprocess
from estimator.records import PlatformData
from synthetic_imu import make_platform
from test_preprocess import ALL_OFF, DPS, MG, _err, _grid, _imu, quiet

NAVBASE = np.array([16.0, 0.0, -1.0])       # forward navigation base, body axes from the CG, m
AT_CG = dict(lever_arm_m=[0.0, 0.0, 0.0])
ON_TIME = dict(velocity_latency_ms=0.0)          # for the records built here from the truth
START = 455.0                               # the truth starts with an ω̇ step (JSBSim trim → FCS)


def rms(x, m=slice(None)):
    return float(np.sqrt(np.mean(np.asarray(x)[m] ** 2)))


def at_lever_arm(truth, rec: PlatformData, r) -> PlatformData:
    """``rec`` (a platform at the CG) moved to r: the actual platform P' accumulates
    C_P'_b(ω×r) more (rigid body), labelled M50 through the nominal matrix like the rest;
    C_P'_b from the record's own (error-free) gimbal attitude, ω from the truth."""
    k = np.searchsorted(truth.t, rec.t)
    assert np.allclose(truth.t[k], rec.t, atol=1e-9, rtol=0)
    d_p = Rotation.from_quat(rec.q_body_platform, scalar_first=True).inv().apply(np.cross(truth.w_body[k], r))
    d = d_p @ np.asarray(rec.C_platform_m50)                       # C_P_M50ᵀ · d_P'
    return dataclasses.replace(rec, v_m50=rec.v_m50 + d - d[0], lever_arm_m=np.asarray(r, float))


def with_latency(truth, latency_s: float, **settings) -> list[PlatformData]:
    """Records whose velocity tagged t was taken at t − latency (attitude at t)."""
    base = _imu(truth, **settings)
    late = _imu(dataclasses.replace(truth, t=truth.t + latency_s), **settings)
    out = []
    for a, b in zip(base, late):
        ta, tb = np.round(a.t, 6), np.round(b.t, 6)
        ia, ib = np.flatnonzero(np.isin(ta, tb)), np.flatnonzero(np.isin(tb, ta))
        out.append(PlatformData(unit=a.unit, t=a.t[ia], v_m50=b.v_m50[ib], q_body_platform=a.q_body_platform[ia],
                                valid=a.valid[ia] & b.valid[ib], C_platform_m50=a.C_platform_m50,
                                velocity_latency_s=latency_s))
    return out


@pytest.fixture(scope="module")
def sts1(sts1_truth):
    """Unit 2 at the CG, errors off and Table 1; and the same from the sensor simulator at
    its default lever arm (the forward navigation base)."""
    _, truth = sts1_truth
    return (truth, _imu(truth, **ALL_OFF, **AT_CG)[1], _imu(truth, **AT_CG)[1],
            _imu(truth, **ALL_OFF)[1], _imu(truth)[1],
            _imu(truth, **ALL_OFF, **AT_CG, **ON_TIME)[1], _imu(truth, **AT_CG, **ON_TIME)[1])


def _run(truth, rec, t, **options):
    return _err(truth, quiet(platforms=rec, options=PreprocessOptions(selection="fixed", **options),
                             t=t).strapdown)


def test_sts1_lever_arm_transfer(sts1):
    """The sensors' default lever arm, transferred: errors-off and Table 1 figures against
    the same records at the CG; the records built here from the truth agree with the
    sensor simulator's."""
    truth, off, table1, off_nav, table1_nav, off0, table10 = sts1
    assert np.allclose(off_nav.lever_arm_m, NAVBASE)
    t = _grid(truth, [off, off0])
    late = t > START
    figures = {}
    for name, rec, nav, rec0 in (("errors off", off, off_nav, off0), ("Table 1", table1, table1_nav, table10)):
        ew0, ef0 = _run(truth, rec, t)
        ew, ef = _run(truth, nav, t)
        ewi, efi = _run(truth, nav, t, lever_arm="ignore")
        _, efb = _run(truth, at_lever_arm(truth, rec0, NAVBASE), t)
        figures[name] = (rms(ef0), rms(ef), rms(efi), rms(ef0, late), rms(ef, late))
        print(f"\n{name}: accel rms at the CG {rms(ef0):.4f} mg; at {NAVBASE} m apply {rms(ef):.4f} "
              f"(from {START:.0f} s: {rms(ef0, late):.4f} → {rms(ef, late):.4f}; records built here "
              f"{rms(efb):.4f}), ignore {rms(efi):.3f} mg max {np.abs(efi).max():.2f}; "
              f"rate rms {rms(ew0):.2e} °/s either way")
        assert np.array_equal(ew, ew0) and np.array_equal(ewi, ew0)     # the transfer touches f only
        assert 1.0 <= rms(efi) <= 2.4                                    # the lever-arm term, 1.2 mg
        assert abs(rms(efb, late) / rms(ef, late) - 1.0) <= 0.05      # built ones start at 450 s
    f0, f, fi, f0_late, f_late = figures["errors off"]
    # the transfer's own error: ω truncation at the knots (5e-4 °/s rms) × 16 m (and, for
    # data from 450 s, the truth's initial ω̇ step: 0.056 °/s at the first knot × 16 m)
    assert f <= 1.6 * f0 and f_late <= 1.6 * f0_late
    f0, f, *_ = figures["Table 1"]
    assert f <= 1.2 * f0


def test_sts1_lever_arm_velocity_against_truth(sts1):
    """The fit's C_P_b(ω×r) at the knots against the truth's, in platform axes."""
    truth, *_, off, _ = sts1
    fit = quiet(platforms=at_lever_arm(truth, off, NAVBASE), options=PreprocessOptions(selection="fixed")).fits[2]
    tk = fit.t_knots
    k = np.searchsorted(truth.t, tk)
    C_P_b = Rotation.from_matrix(off.C_platform_m50) * Rotation.from_quat(truth.q_m50_body[k], scalar_first=True)
    ref = C_P_b.apply(np.cross(truth.w_body[k], NAVBASE))
    err = fit.lever_arm_velocity(tk) - ref
    late = tk > START
    print(f"\nlever-arm velocity at the knots: rms {rms(err, late) * 1e3:.3f} mm/s from {START:.0f} s, "
          f"max {np.abs(err).max() * 1e3:.2f} mm/s (signal rms {rms(ref) * 1e3:.0f} mm/s)")
    assert rms(err, late) <= 1.5e-4 and np.abs(err).max() <= 0.02


def test_sts1_known_latency(sts1_truth):
    """The sensors' 20 ms velocity latency, corrected, against none; cross-checked with
    records built here (the simulator run on the truth shifted by 20 ms)."""
    _, truth = sts1_truth
    for name, settings in (("errors off", ALL_OFF), ("Table 1", {})):
        ref = _imu(truth, **settings, **AT_CG, **ON_TIME)[1]
        late = _imu(truth, **settings, **AT_CG)[1]
        built = with_latency(truth, 0.020, **settings, **AT_CG, **ON_TIME)[1]
        assert late.velocity_latency_s == 0.020
        t = _grid(truth, [ref, late, built])
        _, ef0 = _run(truth, ref, t)
        _, ef = _run(truth, late, t)
        _, efb = _run(truth, built, t)
        _, efi = _run(truth, late, t, velocity_latency="ignore")
        print(f"\n{name}: accel rms no latency {rms(ef0):.4f} mg, 20 ms corrected {rms(ef):.4f} (records "
              f"built here {rms(efb):.4f}), ignored {rms(efi):.3f} (max {np.abs(efi).max():.2f})")
        assert rms(ef) <= 1.2 * rms(ef0) and rms(efb) <= 1.2 * rms(ef0)
        if name == "errors off":
            assert 0.15 <= rms(efi) <= 0.5


def test_sts1_misalignment_independence_with_lever_arm_and_latency(sts1_truth):
    _, truth = sts1_truth

    def record(eps_arcsec):                  # the sensors' default lever arm and 20 ms latency
        rec = _imu(truth, **dict(ALL_OFF, units=1, fixed={"misalignment_arcsec": eps_arcsec}))[0]
        assert np.any(rec.lever_arm_m != 0.0) and rec.velocity_latency_s > 0.0
        return rec

    ref_rec = record([0.0, 0.0, 0.0])
    t = _grid(truth, [ref_rec])[::4]
    opts = PreprocessOptions(selection="fixed", unit=1)
    ref = preprocess(ref_rec, opts, t=t).strapdown
    for eps, axis in ((0.1, [0.6, -0.64, 0.48]), (10.0, [-0.2, 0.3, 0.93])):
        axis = np.asarray(axis) / np.linalg.norm(axis)
        sd = preprocess(record(list(eps * 3600.0 * axis)), opts, t=t).strapdown
        df = np.abs(sd.f_body - ref.f_body).max() / MG
        dw = np.abs(sd.w_body - ref.w_body).max() / DPS
        print(f"\nε0 = {eps}° with lever arm and 20 ms latency: max |misaligned − aligned| {df:.1e} mg, {dw:.1e} °/s")
        assert df <= 1e-6 and dw <= 1e-9


def test_latency_fast_path_matches_public_api():
    """With a latency the velocity spline has its own knots: the fast path's f_P and ω
    equal the velocity spline's derivative and RotationSpline's rate."""
    syn = make_platform(velocity_quantum=0.01, angle_quantum_arcsec=20.0, angle_noise_arcsec=12.0)
    p = dataclasses.replace(syn.platform, velocity_latency_s=0.02, lever_arm_m=NAVBASE)
    fit = preprocess(p).fits[2]
    assert fit._fast and not fit._shared
    assert np.allclose(fit.velocity.x, fit.t_knots - 0.02, rtol=0, atol=1e-12)
    t = np.linspace(0.0, 300.0, 5555)
    w, f_p, _ = fit._rotation_rates(t)
    assert np.abs(w - RotationSpline(fit.t_knots, fit.attitude.rotations)(t, 1)).max() < 1e-12
    assert np.abs(f_p - fit.velocity(t, 1)).max() < 1e-12
