"""The generic iterated filter–smoother, for any formulation (DESIGN.md, "Estimator formulations").

A formulation (:mod:`estimator.filter`'s hybrid, or another) builds its nominal and the
linearization about it — per-epoch Φ, pre-fit residuals y and their H rows on its error
state — and hands them to :func:`iterate` as a :class:`Problem`. Here: filterpy's
``KalmanFilter`` forward (one scalar update per row, NIS gating, :func:`forward_pass`) and
its ``rts_smoother`` backward; the smoothed correction at t0 moves the formulation's point
by a damped Gauss–Newton step on the MAP cost (:func:`map_cost`: prior + measurement
terms; Bell 1994, the iterated Kalman smoother as Gauss–Newton; backtracking line search,
Nocedal & Wright §3.1), re-linearize, until the correction is far below its σ.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from filterpy.kalman import KalmanFilter


@dataclass
class Problem:
    """What a formulation hands the generic iteration (:func:`iterate`). ``point`` is the
    formulation's own record of what the iteration moves (its initial state, error terms,
    biases); ``state`` is whatever :attr:`nominal_at` returns (the integrated nominal and
    what its linearization needs)."""

    start: object
    nominal_at: Callable          # (point, previous state or None) → state
    linearize: Callable           # (state, point) → (Φ (E, n, n), pre-fit residuals y (R,), H (R, n))
    residuals: Callable           # (state, point) → pre-fit residuals y (R,) (no Jacobians)
    prior_offset: Callable        # point → prior mean − point, (n,) error-state coordinates
    moved: Callable               # (point, δx (n,)) → the point corrected by δx
    consider: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    """Positions of consider parameters (Schmidt–Kalman): in P with their prior, never corrected."""


@dataclass
class IterationResult:
    """The last iteration: its point and nominal state, filtered (Xs, Ps) and smoothed
    (xs, Pss) error states per epoch, the residual rows, and the history."""

    point: object
    state: object
    Xs: np.ndarray
    Ps: np.ndarray
    xs: np.ndarray
    Pss: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    postfit: np.ndarray
    accepted: np.ndarray
    reason: np.ndarray
    iterations: int
    converged: bool
    history: list[dict]


def iterate(problem: Problem, P0: np.ndarray, Qs: np.ndarray, sigma: np.ndarray, row_epoch: np.ndarray,
            options, position_states) -> IterationResult:
    """Iterated filter–smoother, any formulation: filterpy forward pass (scalar updates,
    NIS gating) and RTS smoother on the linearization about the nominal; the smoothed
    correction at t0 moves the point by a damped Gauss–Newton step (the largest of
    :data:`LINE_SEARCH_STEPS` that does not raise :func:`map_cost` on the same rows); stop
    when every correction is below ``convergence_sigma`` of its σ, after
    ``max_iterations`` (the result is then the last nominal ⊕ its own correction: each
    correction carried once), or when no step lowers the cost.

    ``options``: the estimator options (``max_iterations``, ``convergence_sigma``,
    ``gate_sigma``, ``gate_arm_position_sigma_m``); ``position_states``: where δr x, y, z
    sit in the state vector (gating arms on their σ)."""
    history: list[dict] = []
    postfit_reject = np.zeros(len(sigma), bool)
    converged = False
    P0_diag = np.diag(P0)
    point = problem.start
    state = problem.nominal_at(point, None)
    for iteration in range(1, options.max_iterations + 1):
        Fs, y_pre, H = problem.linearize(state, point)
        x0 = problem.prior_offset(point)
        kf, Xs, Ps, innov, nis, accepted, reason = forward_pass(x0, P0, Fs, Qs, y_pre, H, sigma, row_epoch,
                                                                postfit_reject, options, position_states,
                                                                consider=problem.consider)
        xs, Pss, _, _ = kf.rts_smoother(Xs, Ps, Fs, Qs)
        dx0 = xs[0, :, 0]
        dx0[problem.consider] = 0.0          # considered: never corrected (the smoother keeps them too)
        ratio = float(np.max(np.abs(dx0) / np.sqrt(np.diag(Pss[0]))))
        postfit = y_pre - np.einsum("ri,ri->r", H, xs[row_epoch, :, 0])
        in_cost = ~postfit_reject          # every row this iteration offers (gated ones too)
        cost = map_cost(x0, P0_diag, y_pre, sigma, in_cost)
        step = {"iteration": iteration, "cost": cost, "max_correction_sigma": ratio,
                "rows_in_cost": int(in_cost.sum())}
        history.append(step)
        if ratio < options.convergence_sigma:
            converged = True
            break
        if iteration == options.max_iterations:
            break        # unconverged: the result is this nominal ⊕ this correction (applied once)
        for alpha in LINE_SEARCH_STEPS:
            trial = problem.moved(point, alpha * dx0)
            trial_state = problem.nominal_at(trial, state)
            trial_cost = map_cost(problem.prior_offset(trial), P0_diag, problem.residuals(trial_state, trial),
                                  sigma, in_cost)
            if trial_cost <= cost:
                break
        else:
            step["step"] = 0.0
            break        # no step lowers the cost: stop (not converged) rather than climb
        step["step"] = alpha
        step["cost_after_step"] = trial_cost
        point, state = trial, trial_state
        postfit_reject = np.abs(postfit) > options.gate_sigma * sigma
        postfit_reject &= accepted | (reason == "post-fit")
    return IterationResult(point, state, Xs, Ps, xs, Pss, innov, nis, postfit, accepted, reason,
                           iteration, converged, history)


LINE_SEARCH_STEPS = (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125)
"""Step lengths tried, in order, for the damped Gauss–Newton update."""


def map_cost(prior_offset: np.ndarray, prior_variance: np.ndarray, residuals: np.ndarray,
             sigma: np.ndarray, rows: np.ndarray) -> float:
    """MAP cost of a nominal (no process noise along it): Σ (x̂⁻ − x)²/σ₀² over the active
    states (P0 is diagonal) + Σ (z − h(x))²/σ² over ``rows`` — what each damped
    Gauss–Newton step must not increase (Bell 1994, the iterated Kalman smoother as
    Gauss–Newton; the step length by backtracking, Nocedal & Wright §3.1)."""
    return float(np.sum(prior_offset ** 2 / prior_variance)
                 + np.sum((residuals[rows] / sigma[rows]) ** 2))


def forward_pass(x0, P0, Fs, Qs, y_pre, H, sigma, row_epoch, postfit_reject, options, position_states,
                 inputs=None, consider=()):
    """filterpy forward pass, one scalar update per measurement row (Joseph form, P kept
    symmetric), NIS gating once the largest position σ is below the arming level; rows
    flagged ``postfit_reject`` are skipped; ``inputs`` (E, n): a known input u_e added in
    each prediction (x = Φx + u, filterpy's B = I). The ``consider`` states are restored after
    each update (Schmidt: K = 0 on them — their estimate and own covariance keep the prior, the
    cross-covariances follow the full update). Returns (kf, Xs, Ps, innovation, nis,
    accepted, reason) per epoch / row."""
    n = len(x0)
    kf = KalmanFilter(dim_x=n, dim_z=1)
    if inputs is not None:
        kf.B = np.eye(n)
    kf.inv = _inv_1x1          # scalar updates: S is 1×1 (np.linalg.inv costs ~10 µs a call)
    kf.x = x0.reshape(n, 1).copy()
    kf.P = P0.copy()
    E = len(Fs)
    Xs = np.zeros((E, n, 1))
    Ps = np.zeros((E, n, n))
    R = len(y_pre)
    innov = np.full(R, np.nan)
    nis = np.full(R, np.nan)
    accepted = np.zeros(R, bool)
    reason = np.full(R, "", dtype=object)
    pos = list(position_states)
    armed = False
    gate2 = options.gate_sigma ** 2
    arm2 = options.gate_arm_position_sigma_m ** 2
    starts = np.searchsorted(row_epoch, np.arange(E + 1)).tolist()
    # per-row Python scalars and views, made once; F, Q and R are handed to filterpy as
    # its attributes (predict/update use them when not passed: the same arrays, less checking)
    R2 = (sigma ** 2).reshape(R, 1, 1)
    r2 = (sigma ** 2).tolist()
    ys = y_pre.tolist()
    skip = postfit_reject.tolist()
    Hr = [H[r:r + 1] for r in range(R)]
    dot = np.dot
    consider = np.asarray(consider, int)
    cc = np.ix_(consider, consider)
    x_c, P_cc = x0.reshape(n, 1)[consider].copy(), P0[cc].copy()
    for e in range(E):
        if e > 0:
            kf.F = Fs[e]
            kf.Q = Qs[e]
            kf.predict(u=None if inputs is None else inputs[e][:, None])
        for r in range(starts[e], starts[e + 1]):
            h = Hr[r]
            P = kf.P
            s = dot(h, dot(P, h.T)).item() + r2[r]
            nu = ys[r] - dot(h, kf.x).item()
            innov[r] = nu
            q = nu * nu / s
            nis[r] = q
            if not armed:
                armed = max(P[p, p] for p in pos) < arm2
            if skip[r]:
                reason[r] = "post-fit"
                continue
            if armed and q > gate2:
                reason[r] = "gate"
                continue
            kf.R = R2[r]
            kf.update(ys[r], H=h)
            P = kf.P + kf.P.T           # symmetrize: 0.5·(P + Pᵀ), one temporary
            P *= 0.5
            if len(consider):
                kf.x[consider] = x_c
                P[cc] = P_cc
            kf.P = P
            accepted[r] = True
        Xs[e] = kf.x
        Ps[e] = kf.P
    return kf, Xs, Ps, innov, nis, accepted, reason.astype(str)


def _inv_1x1(S: np.ndarray) -> np.ndarray:
    """Inverse of a 1×1 innovation covariance (``KalmanFilter.inv`` for scalar updates)."""
    return 1.0 / S
