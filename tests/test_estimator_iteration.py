"""The iterated filter–smoother (estimator.filter): each correction carried once, a damped
Gauss–Newton step that never raises the MAP cost outside the linear regime (within it the
full step, which must converge), the cost per iteration in history.

Real sts1_nominal runs (shared JSBSim truth, real sensors, preprocessor, filterpy).
"""

from __future__ import annotations

import numpy as np
import pytest

from types import SimpleNamespace

from estimator.iteration import (LINEAR_REGIME_SIGMA, LINEARIZATION_TOLERANCE_SIGMA, folded_rows, forward_pass,
                                 linearization_error, reduced_grid)
from sim.runner import run
from test_estimator import OWN_WORLD, variant

from sim.sensors.platform_imu import ERRORS_OFF

NEAR = {"estimate.prior_position_m": 20.0, "estimate.prior_velocity_mps": 0.02,
        **{f"sensors.platform_imu.{name}": 0.0 for name in ERRORS_OFF}}
"""An error-free IMU and an a-priori state close to the truth (drawn with these σ): the
nominal stays within ~60 m of the truth through blackout, the problem is nearly linear
and the first Gauss–Newton correction is already the converged solution; the station
range biases (drawn, 5 m σ) are what the iteration solves."""


def _run(sts1_truth, tmp_path, name, **changes):
    scenario, truth = sts1_truth
    return run(variant(scenario, **{**OWN_WORLD, **changes}), tmp_path / f"{name}.h5", truth=truth)


def _solved(result) -> np.ndarray:
    """Range biases and every error term (SI), in units of their σ."""
    est = result.estimate
    values = [est.range_bias_m / est.range_bias_sigma_m]
    values += [v / s for v, s in est.terms.values() if np.all(s > 0)]
    return np.concatenate(values)


@pytest.fixture(scope="module")
def near(sts1_truth, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("iteration")
    return {m: _run(sts1_truth, tmp, f"near{m}", **NEAR, **({"estimate.max_iterations": m} if m else {}))
            for m in (1, 0)}


@pytest.fixture(scope="module")
def default(own_world_run):
    """The OWN_WORLD run with the default options (the session's, conftest.own_world_run)."""
    return own_world_run


def test_one_iteration_carries_the_first_correction_once(near):
    """Near-linear problem: the single correction ≈ the converged solution (measured
    within 1σ: the remaining nonlinearity); a correction applied twice would be off by
    the whole solution (the drawn 5 m range biases against their ~0.4 m σ)."""
    one, full = near[1].estimate, near[0].estimate
    assert full.converged and not one.converged and one.iterations == 1
    diff = _solved(near[1]) - _solved(near[0])
    print(f"\nmax_iterations=1 vs converged: max |Δ| {np.max(np.abs(diff)):.3f}σ; "
          f"converged solution max |x/σ| {np.max(np.abs(_solved(near[0]))):.2f}")
    # a doubled correction would sit a whole solution (> 5σ) away from the converged one
    assert np.max(np.abs(diff)) < 2.0
    assert np.max(np.abs(_solved(near[0]))) > 5.0
    assert near[1].summary["converged"] is False


def test_two_iterations_from_the_km_prior(sts1_truth, default, tmp_path):
    """The default 1 km / 1 m/s prior, stopped after two iterations: not converged, each of
    the two corrections once — the range biases near the converged ones (the double
    application gave −193 / −155 / −103 m), the MAP cost lowered by the step."""
    two = _run(sts1_truth, tmp_path, "two", **{"estimate.max_iterations": 2})
    e2, ec = two.estimate, default.estimate
    assert not e2.converged and e2.iterations == 2 and ec.converged
    sig = ec.range_bias_sigma_m
    print(f"\nrange biases: 2 iterations {np.round(e2.range_bias_m, 2)}, converged "
          f"{np.round(ec.range_bias_m, 2)} (σ {np.round(sig, 2)})")
    assert np.all(np.abs(e2.range_bias_m - ec.range_bias_m) < 10.0 * sig)
    h = e2.history
    assert [s["iteration"] for s in h] == [1, 2] and h[0]["step"] > 0
    assert h[0]["cost_after_step"] <= h[0]["cost"]
    assert h[0] == ec.history[0]                  # the same first iteration as the converged run


def test_cost_never_increases_and_is_recorded(near, default):
    for result in (near[0], default):
        h = result.estimate.history
        print("\ncost per iteration:", [f"{s['cost']:.4g}" for s in h],
              "steps:", [s.get("step") for s in h])
        for s, after in zip(h[:-1], h[1:]):
            if s.get("undamped"):
                # within the linear regime the full step is taken even where it raises the
                # noise-free cost (process-noise states): it must then converge
                assert (s["max_correction_sigma"] < LINEAR_REGIME_SIGMA
                        or s["linearization_error_sigma"] <= LINEARIZATION_TOLERANCE_SIGMA)
                assert after["max_correction_sigma"] < 0.1 * s["max_correction_sigma"]
            else:
                assert s["cost_after_step"] <= s["cost"]
        # on the same rows the next iteration starts where the step ended
        for a, b in zip(h[:-1], h[1:]):
            if a["rows_in_cost"] == b["rows_in_cost"]:
                assert b["cost"] == pytest.approx(a["cost_after_step"], rel=1e-9)
        assert h[-1]["max_correction_sigma"] < 0.01


def test_reduced_grid_is_the_dense_composition_of_the_epochs_between():
    """The composed Φ and Q of :func:`reduced_grid` (moving rows only) against the dense
    products Φ_e…Φ_1 and Φ_e Q Φ_eᵀ + Q_e written here, on transitions where some states
    are constant (identity rows, zero Q) and others move, with gaps of 1 to 13 epochs."""
    rng = np.random.default_rng(3)
    E, n = 40, 8
    moving = [0, 1, 2, 5]
    Fs = np.tile(np.eye(n), (E, 1, 1))
    Qs = np.zeros((E, n, n))
    for e in range(E):
        Fs[e][moving] += 0.1 * rng.standard_normal((len(moving), n))
        G = rng.standard_normal((len(moving), 2))
        Qs[e][np.ix_(moving, moving)] = 0.01 * G @ G.T
    row_epoch = np.array([3, 3, 4, 10, 11, 11, 17, 30, 31, 39])
    Fr, Qr, row_r = reduced_grid(Fs, Qs, row_epoch)
    keep = np.unique(np.concatenate([[0], row_epoch]))
    assert np.array_equal(keep[row_r], row_epoch)
    for k in range(1, len(keep)):
        F, Q = np.eye(n), np.zeros((n, n))
        for e in range(keep[k - 1] + 1, keep[k] + 1):
            F = Fs[e] @ F
            Q = Fs[e] @ Q @ Fs[e].T + Qs[e]
        assert np.allclose(Fr[k], F, rtol=0, atol=1e-13), k
        assert np.allclose(Qr[k], Q, rtol=0, atol=1e-14), k
    assert np.array_equal(Fr[0], Fs[0])


def _transitions(rng, E, n):
    return np.eye(n) + 0.2 * rng.standard_normal((E, n, n))


def test_folded_rows_map_each_row_through_the_dense_transition():
    """:func:`folded_rows` against states propagated here epoch by epoch (x_e = Φ_e x_{e−1}):
    each folded row on the first measurement epoch of its group (at most 4 rows; an epoch of
    more rows alone) sees H·x of its own epoch; gaps between measurement epochs and several
    rows per epoch included."""
    rng = np.random.default_rng(5)
    E, n = 60, 6
    Fs = _transitions(rng, E, n)
    row_epoch = np.array([2, 2, 3, 5, 9, 9, 9, 10, 11, 20, 21, 21, 22, 23, 30, 30, 30, 30, 30, 40, 41, 59])
    H = rng.standard_normal((len(row_epoch), n))
    H_f, to = folded_rows(Fs, H, row_epoch, 4)
    # groups of at most 4 rows, written out: {2, 2, 3, 5}, {9, 9, 9, 10}, {11, 20, 21, 21},
    # {22, 23}, {30 ×5} (alone: more than 4), {40, 41, 59}
    expected = [2, 2, 2, 2, 9, 9, 9, 9, 11, 11, 11, 11, 22, 22, 30, 30, 30, 30, 30, 40, 40, 40]
    assert to.tolist() == expected
    for trial in range(3):
        x = np.empty((E, n))
        x[0] = rng.standard_normal(n)
        for e in range(1, E):
            x[e] = Fs[e] @ x[e - 1]
        np.testing.assert_allclose(np.einsum("ri,ri->r", H_f, x[to]), np.einsum("ri,ri->r", H, x[row_epoch]),
                                   rtol=1e-10, atol=1e-10)
    one = folded_rows(Fs, H, row_epoch[:2], 4)
    assert one[0] is H and one[1].tolist() == [2, 2]


@pytest.mark.parametrize("noise", [0.0, 1e-2])
def test_a_folded_pass_without_process_noise_is_the_unfolded_smoother_at_t0(noise):
    """With no process noise a row at epoch e is the row H·Φ(e, p) at p: the filterpy pass on
    folded rows gives the unfolded pass's smoothed t0 state and covariance to rounding. With
    process noise (which the fold leaves out) the two differ: the check can tell."""
    rng = np.random.default_rng(8)
    E, n = 50, 6
    Fs = _transitions(rng, E, n) * 0.5 + 0.5 * np.eye(n)
    Qs = np.zeros((E, n, n))
    Qs[1:] = noise * np.eye(n)
    row_epoch = np.repeat(np.arange(5, 45, 2), 2)
    H = rng.standard_normal((len(row_epoch), n))
    sigma = np.full(len(row_epoch), 0.1)
    y = rng.standard_normal(len(row_epoch))
    P0 = np.diag(rng.uniform(1.0, 4.0, n))
    opts = SimpleNamespace(gate_sigma=1e9, gate_arm_position_sigma_m=0.0)

    def smoothed_t0(H_rows, epochs):
        Fr, Qr, row_r = reduced_grid(Fs, Qs, epochs)
        kf, Xs, Ps, *_ = forward_pass(np.zeros(n), P0, Fr, Qr, y, H_rows, sigma, row_r,
                                      np.zeros(len(y), bool), opts, [0, 1, 2])
        xs, Pss, _, _ = kf.rts_smoother(Xs, Ps, Fr, Qr)
        return xs[0, :, 0], Pss[0]

    x_ref, P_ref = smoothed_t0(H, row_epoch)
    x_f, P_f = smoothed_t0(*folded_rows(Fs, H, row_epoch, 10))
    differs = max(np.max(np.abs(x_f - x_ref) / np.sqrt(np.diag(P_ref))),
                  np.max(np.abs(P_f - P_ref)) / np.max(np.abs(P_ref)))
    print(f"\nprocess noise {noise}: folded against unfolded smoothed t0, largest difference {differs:.2e}")
    if noise == 0.0:
        assert differs < 1e-10          # measured 2.5e-11
    else:
        assert differs > 0.5            # measured 1.4


def test_linearization_error_against_the_dense_prediction():
    """The linear model's residuals after a step δx₀, y − H·Φ_e…Φ_1·δx₀, written here with
    dense products: residuals that depart from it by a known d give max |d|/σ over the rows
    asked for (an off-by-one epoch in the propagation is a 10σ error here)."""
    rng = np.random.default_rng(3)
    n, E, R = 6, 9, 40
    Fs = np.eye(n) + 0.3 * rng.normal(size=(E, n, n))
    H = rng.normal(size=(R, n))
    y = rng.normal(size=R)
    sigma = rng.uniform(0.5, 2.0, R)
    row_epoch = np.sort(rng.integers(0, E, R))
    dx0 = rng.normal(size=n)
    x = [dx0] + [np.linalg.multi_dot([*Fs[1:e + 1][::-1], dx0]) for e in range(1, E)]
    predicted = y - np.array([H[r] @ x[row_epoch[r]] for r in range(R)])
    d = 0.01 * rng.normal(size=R)
    rows = rng.random(R) < 0.7
    got = linearization_error(Fs, y, H, row_epoch, dx0, predicted + d, sigma, rows)
    assert got == pytest.approx(np.max(np.abs(d[rows]) / sigma[rows]), rel=1e-9)
    assert linearization_error(Fs, y, H, row_epoch, dx0, predicted, sigma, rows) < 1e-12


def test_consider_mode_converges_through_a_linear_schmidt_step(sts1_truth, tmp_path):
    """Station parameters considered (Schmidt), default world: the 3.4σ Schmidt step raises
    the noise-free cost (it is not that cost's minimizer) but is measured linear, so it is
    taken whole and the iteration converges (before: stopped at iteration 4 with 1.72σ left,
    no step lowering the cost)."""
    scenario, truth = sts1_truth
    result = run(variant(scenario, **{"estimate.station_parameters": "consider"}), tmp_path / "c.h5", truth=truth)
    h = result.estimate.history
    print("\nconsider: corrections", [round(s["max_correction_sigma"], 4) for s in h],
          "linearization errors", [s.get("linearization_error_sigma") for s in h])
    assert result.estimate.converged and h[-1]["max_correction_sigma"] < 0.01
    taken = [s for s in h if s.get("undamped") and s["max_correction_sigma"] >= LINEAR_REGIME_SIGMA]
    assert taken and all(s["linearization_error_sigma"] <= LINEARIZATION_TOLERANCE_SIGMA for s in taken)
    assert all(s["cost_after_step"] > s["cost"] for s in taken)       # the cost would have refused it
