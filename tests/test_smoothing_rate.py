"""``auto`` smoothing: λ from the downlist rate and the noise (estimator.smoothing.auto_smooth).

References: Silverman's (1984) equivalent kernel of the cubic smoothing spline,
K(u) = e^{−|u|/√2}·sin(|u|/√2 + π/4)/2 (h = 1), whose ∫K'² = 1/(8√2) fixes the derived-rate
noise for h ≫ Δ; a Monte Carlo of white noise through scipy's splines; and the JSBSim
truth at downlist rates of 1 and 10 Hz.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline, make_smoothing_spline

from estimator.preprocess import PreprocessOptions, preprocess
from estimator.smoothing import derivative_noise_gain, matched_bandwidth
from test_preprocess import _err, _grid, _imu, _manoeuvre


def test_noise_gain_against_equivalent_kernel_and_monte_carlo():
    def dK(u):
        a = abs(u) / np.sqrt(2.0)
        return np.sign(u) / np.sqrt(2.0) * 0.5 * np.exp(-a) * (np.cos(a + np.pi / 4) - np.sin(a + np.pi / 4))
    c = 2.0 * quad(lambda u: dK(u) ** 2, 0.0, 60.0)[0]
    assert abs(c * 8.0 * np.sqrt(2.0) - 1.0) < 1e-6
    for H in (4.0, 8.0):                                   # h ≫ Δ: g(H) → ∫K'²/H³
        assert abs(derivative_noise_gain(H) * H ** 3 / c - 1.0) < 1e-3
    rng = np.random.default_rng(0)
    x, u = np.arange(400.0), np.linspace(150.0, 250.0, 2001)
    for H in (0.0, 0.5, 2.0):
        d = [CubicSpline(x, (e if H == 0.0 else make_smoothing_spline(x, e, lam=H ** 4)(x)))(u, 1)
             for e in rng.standard_normal((300, 400))]
        mc = float(np.var(np.array(d)))
        print(f"\nH = {H}: g {derivative_noise_gain(H):.4f}, Monte Carlo {mc:.4f}")
        assert abs(mc / derivative_noise_gain(H) - 1.0) < 0.05


def test_matched_bandwidth_holds_the_reference_noise():
    g0 = derivative_noise_gain(0.0)
    assert matched_bandwidth(1.0) == 0.0 and matched_bandwidth(2.0) == 0.0
    for dt, ratio in ((0.5, 1.0), (0.1, 1.0), (0.1, 2.0), (1.0, 1.5)):
        h = matched_bandwidth(dt, ratio)
        assert h > 0.0
        # derived-rate noise at dt with ratio·σ equals the 1 Hz interpolation's with σ
        assert abs(derivative_noise_gain(h / dt) * ratio ** 2 / dt ** 2 / g0 - 1.0) < 1e-3


@pytest.fixture(scope="module")
def records(sts1_truth):
    _, truth = sts1_truth
    return truth, {(hz, where): _imu(truth, downlist_rate_hz=hz, **kw)[1] for hz in (1.0, 10.0)
                   for where, kw in (("nav", {}), ("CG", {"lever_arm_m": [0.0, 0.0, 0.0]}))}


def test_sts1_auto_is_the_paper_at_1_hz(records):
    truth, rec = records
    r1 = rec[1.0, "nav"]
    t = _grid(truth, [r1])
    a = preprocess(r1, PreprocessOptions(selection="fixed"), t=t)
    b = preprocess(r1, PreprocessOptions(selection="fixed", smoothing="interpolate"), t=t)
    assert a.fits[2].smoothed is False
    assert np.array_equal(a.strapdown.f_body, b.strapdown.f_body)
    assert np.array_equal(a.strapdown.w_body, b.strapdown.w_body)


def test_sts1_auto_not_worse_at_10_hz(records):
    """Table 1 at a 10 Hz downlist: interpolation differentiates the counts' noise (36×
    worse than at 1 Hz); auto holds the 1 Hz level — exactly for platforms at the CG; at
    the navigation base the transfer's ω noise × 16 m, differentiated at h ≈ 0.15 s
    instead of 1 s, adds ~15 % (a finding, not tuned away)."""
    truth, rec = records
    t = _grid(truth, [rec[1.0, "nav"], rec[10.0, "nav"]])
    man = _manoeuvre(t)
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))
    out = {}
    for hz, where, mode in ((1.0, "nav", "auto"), (10.0, "nav", "interpolate"), (10.0, "nav", "auto"),
                            (1.0, "CG", "auto"), (10.0, "CG", "auto")):
        ew, ef = _err(truth, preprocess(rec[hz, where], PreprocessOptions(selection="fixed", smoothing=mode),
                                        t=t).strapdown)
        o = out[hz, where, mode] = (rms(ew), rms(ef), np.abs(ew[man]).max(), np.abs(ef[man]).max())
        print(f"\n{hz:.0f} Hz at the {where} {mode}: rate rms {o[0]:.2e} °/s, accel rms {o[1]:.3f} mg; "
              f"max in the rolls {o[2]:.3f} °/s {o[3]:.2f} mg")
    ref, interp, auto = out[1.0, "nav", "auto"], out[10.0, "nav", "interpolate"], out[10.0, "nav", "auto"]
    assert interp[0] >= 5.0 * ref[0] and interp[1] >= 18.0 * ref[1]
    assert auto[0] <= 1.0 * ref[0] and auto[1] <= 1.3 * ref[1]
    assert auto[2] <= 1.0 * ref[2] and auto[3] <= 1.6 * ref[3]
    cg1, cg10 = out[1.0, "CG", "auto"], out[10.0, "CG", "auto"]
    assert cg10[0] <= 1.0 * cg1[0] and cg10[1] <= 1.1 * cg1[1]
