"""IMU–ACIP clock offset (estimated from the body rates) and the ACIP lever-arm transfer.

The ACIP tags here are shifted by a known offset (τ = t + offset): the estimate must find
it. On the real entry the IMU side is the preprocessor's output from the platform
simulator (Table 1) and the ACIP is the package simulator with its default errors.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from estimator.acip import difference, estimate_clock_offset
from estimator.errors import InputError
from estimator.preprocess import PreprocessOptions, preprocess
from sim.sensors.acip import AcipSettings, simulate
from test_acip import OFF, _strapdown_from_truth, synthetic_truth
from test_preprocess import ALL_OFF, MG, _imu

OFFSET_S = 0.037


def shifted(acip, offset_s):
    return dataclasses.replace(acip, t=acip.t + offset_s)


def test_clock_offset_exact_data():
    """Error-free ACIP on a smooth synthetic flight, tags shifted by 37 ms."""
    truth = synthetic_truth()
    imu = _strapdown_from_truth(truth)
    acip, _ = simulate(AcipSettings(**OFF), truth, None, np.random.SeedSequence(1))
    for offset in (OFFSET_S, -0.4):
        c = estimate_clock_offset(imu, shifted(acip, offset))
        print(f"\noffset {offset * 1e3:.0f} ms: estimated {c.offset_s * 1e3:.5f} ± {c.sigma_s * 1e3:.5f} ms")
        assert c.estimated and abs(c.offset_s - offset) <= 1e-5
    d = difference(imu, shifted(acip, OFFSET_S))
    k = (d.t - acip.t[0]) / 0.02                    # back on the true 50 Hz grid
    assert np.allclose(k, np.round(k), rtol=0, atol=1e-6)
    d0 = difference(imu, acip, clock_offset_s=0.0)         # the unshifted tags
    # the same samples, matched on the 50 Hz grid (the estimate's last 1e-9 s may move an
    # edge sample in or out of the overlap)
    _, i, j = np.intersect1d(np.round(d.t / 0.02).astype(int), np.round(d0.t / 0.02).astype(int),
                             return_indices=True)
    assert len(i) >= max(len(d.t), len(d0.t)) - 2
    assert np.allclose(d.t[i], d0.t[j], rtol=0, atol=1e-6)
    assert np.abs(d.dw[i] - d0.dw[j]).max() < 1e-8


@pytest.fixture(scope="module")
def entry(sts1_truth):
    _, truth = sts1_truth
    imu = preprocess(_imu(truth), PreprocessOptions()).strapdown
    acip, errors = simulate(AcipSettings(), truth, None, np.random.SeedSequence(5))
    return truth, imu, acip, errors


def test_sts1_clock_offset_37_ms(entry):
    """The package simulator's default clock offset (37 ms, its truth in the errors dict)."""
    truth, imu, acip, errors = entry
    true_s = float(errors["clock_offset_s"][0])
    assert abs(true_s - OFFSET_S) < 1e-12
    d = difference(imu, acip)
    err_ms = (d.clock_offset_s - true_s) * 1e3
    print(f"\nACIP clock +{true_s * 1e3:.0f} ms: estimated {d.clock_offset_s * 1e3:.2f} ± "
          f"{d.clock.sigma_s * 1e3:.2f} ms (error {err_ms:.2f} ms)")
    assert d.clock.estimated and abs(err_ms) <= 2.0
    assert 0.7e-3 <= d.clock.sigma_s <= 2.8e-3
    # shifted by a further 37 ms here: the estimate follows
    d2 = estimate_clock_offset(imu, shifted(acip, OFFSET_S))
    assert abs(d2.offset_s - d.clock_offset_s - OFFSET_S) <= 0.2e-3
    # a known offset is applied as given: the times are back on the true 50 Hz grid
    known = difference(imu, acip, clock_offset_s=true_s)
    k = (known.t - truth.t[0]) / 0.02
    assert not known.clock.estimated and np.allclose(k, np.round(k), rtol=0, atol=1e-6)


def test_sts1_acip_lever_arm_transfer(sts1_truth):
    """Error-free ACIP at r against the same at the CG: with the transfer (the IMU's ω, ω̇)
    the specific-force difference is the CG's; without it, the lever-arm term."""
    _, truth = sts1_truth
    imu = preprocess(_imu(truth, **ALL_OFF), PreprocessOptions()).strapdown
    r = (2.0, 0.5, -1.0)
    at_cg, _ = simulate(AcipSettings(**OFF), truth, None, np.random.SeedSequence(1))
    at_r, _ = simulate(AcipSettings(**{**OFF, "lever_arm_m": r}), truth, None, np.random.SeedSequence(1))
    ref = difference(imu, at_cg, clock_offset_s=0.0)
    on = difference(imu, at_r, clock_offset_s=0.0)
    off = difference(imu, at_r, clock_offset_s=0.0, lever_arm=False)
    res = np.sqrt(np.mean((on.df - ref.df) ** 2, axis=0)) / MG
    term = np.sqrt(np.mean((off.df - ref.df) ** 2, axis=0)) / MG
    print(f"\nACIP at {r} m: lever-arm term rms {term.round(3)} mg, left after the transfer {res.round(4)} mg")
    # the term against its closed-form size ω̇×r + ω×(ω×r) from the truth (an independent
    # reference: the truth's rates, not the IMU spline the transfer uses), per axis
    w = truth.w_body
    w_dot = np.gradient(w, truth.t, axis=0)
    closed = np.cross(w_dot, r) + np.cross(w, np.cross(w, r))
    closed_rms = np.sqrt(np.mean(closed[(truth.t >= on.t[0]) & (truth.t <= on.t[-1])] ** 2, axis=0)) / MG
    print(f"closed form from the truth: {closed_rms.round(3)} mg (relative difference {np.abs(term / closed_rms - 1).max():.1e})")
    assert np.allclose(term, closed_rms, rtol=2e-5, atol=0)          # 0.14 / 0.37 / 0.23 mg, agree to 6e-6
    assert np.all(res <= 0.05 * term)                                  # measured 0.007–0.022 of it
    assert np.array_equal(on.dw, ref.dw)


def test_clock_offset_bad_input():
    truth = synthetic_truth()
    imu = _strapdown_from_truth(truth)
    acip, _ = simulate(AcipSettings(**OFF), truth, None, np.random.SeedSequence(1))
    with pytest.raises(InputError, match="clock_offset_s must be finite"):
        difference(imu, acip, clock_offset_s=float("nan"))
    still = dataclasses.replace(imu, w_body=np.tile([0.01, 0.0, 0.0], (len(imu.t), 1)))
    flat = dataclasses.replace(acip, w_body=np.tile([0.01, 0.0, 0.0], (len(acip.t), 1)))
    with pytest.raises(InputError, match="give clock_offset_s"):
        difference(still, flat)
