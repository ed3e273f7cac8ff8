"""The generic iterated filter–smoother, for any formulation (DESIGN.md, "Estimator formulations").

A formulation (:mod:`estimator.filter`'s hybrid, or another) builds its nominal and the
linearization about it — per-epoch Φ, pre-fit residuals y and their H rows on its error
state — and hands them to :func:`iterate` as a :class:`Problem`. Here: filterpy's
``KalmanFilter`` forward (one vector update per epoch, each row NIS-gated as a sequential
filter would, :func:`forward_pass`) and
its ``rts_smoother`` backward; the smoothed correction at t0 moves the formulation's point
by a damped Gauss–Newton step on the MAP cost (:func:`map_cost`: prior + measurement
terms; Bell 1994, the iterated Kalman smoother as Gauss–Newton; backtracking line search,
Nocedal & Wright §3.1), re-linearize, until the correction is far below its σ. Far from
the solution the passes run on the measurement epochs only (:func:`reduced_grid`), with
the rows of a few measurement epochs folded onto the first of them (:data:`FOLD_ROWS`,
:func:`folded_rows`; not with consider states); once a
step was in the linear regime the next pass runs on every epoch and, when it converges, is
the result.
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
    """Iterated filter–smoother, any formulation: filterpy forward pass (one vector update
    per epoch, NIS gating per row) and RTS smoother on the linearization about the nominal; the smoothed
    correction at t0 moves the point by a damped Gauss–Newton step (the largest of
    :data:`LINE_SEARCH_STEPS` that does not raise :func:`map_cost` on the same rows); stop
    when every correction is below ``convergence_sigma`` of its σ, after
    ``max_iterations`` (the result is then the last nominal ⊕ its own correction: each
    correction carried once), or when no step lowers the cost — unless the correction is
    below :data:`LINEAR_REGIME_SIGMA`: then the full step is taken.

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
        # far from the solution: the measurement epochs only (the same t0 correction, half
        # the epochs on a tracked arc). After a step in the linear regime this pass is
        # likely the last: every epoch, so that it is the result (not run again below)
        full_grid = bool(history) and (history[-1]["max_correction_sigma"] < LINEAR_REGIME_SIGMA
                                       or history[-1].get("undamped", False))
        # on the reduced grid the rows of a few epochs at a time, folded onto the first (the
        # step's direction; the result never). Not with consider states: a Schmidt update of
        # many rows at once is not the same as one per epoch (their estimate is restored after each)
        fold = not full_grid and not len(problem.consider)
        H_r, row_f = folded_rows(Fs, H, row_epoch, FOLD_ROWS) if fold else (H, row_epoch)
        Fr, Qr, row_r = (Fs, Qs, row_epoch) if full_grid else reduced_grid(Fs, Qs, row_f)
        kf, Xs, Ps, innov, nis, accepted, reason = forward_pass(x0, P0, Fr, Qr, y_pre, H_r, sigma, row_r,
                                                                postfit_reject, options, position_states,
                                                                consider=problem.consider)
        xs, Pss, _, _ = kf.rts_smoother(Xs, Ps, Fr, Qr)
        dx0 = xs[0, :, 0].copy()
        dx0[problem.consider] = 0.0          # considered: never corrected (the smoother keeps them too)
        ratio = float(np.max(np.abs(dx0) / np.sqrt(np.diag(Pss[0]))))
        postfit = y_pre - np.einsum("ri,ri->r", H_r, xs[row_r, :, 0])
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
            trial_residuals = problem.residuals(trial_state, trial)
            trial_cost = map_cost(problem.prior_offset(trial), P0_diag, trial_residuals, sigma, in_cost)
            if trial_cost <= cost:
                break
            if alpha == LINE_SEARCH_STEPS[0]:
                # in the linear regime the full step (this first trial) is the smoother's
                # solution; the noise-free cost is not its objective (below)
                linear = ratio < LINEAR_REGIME_SIGMA
                if not linear:
                    step["linearization_error_sigma"] = linearization_error(
                        Fs, y_pre, H, row_epoch, dx0, trial_residuals, sigma, in_cost)
                    linear = step["linearization_error_sigma"] <= LINEARIZATION_TOLERANCE_SIGMA
                if linear:
                    step["undamped"] = True
                    break
        else:
            step["step"] = 0.0
            break        # no step lowers the cost: stop (not converged) rather than climb
        step["step"] = alpha
        step["cost_after_step"] = trial_cost
        point, state = trial, trial_state
        postfit_reject = np.abs(postfit) > options.gate_sigma * sigma
        postfit_reject &= accepted | (reason == "post-fit")
    # the result on every epoch: the last iteration's linearization and post-fit flags (the
    # loop only changes those after a step, never after its last pass) — that pass itself
    # when it ran on every epoch
    if not full_grid:
        kf, Xs, Ps, innov, nis, accepted, reason = forward_pass(x0, P0, Fs, Qs, y_pre, H, sigma, row_epoch,
                                                                postfit_reject, options, position_states,
                                                                consider=problem.consider)
        xs, Pss, _, _ = kf.rts_smoother(Xs, Ps, Fs, Qs)
    xs[0, problem.consider, 0] = 0.0
    postfit = y_pre - np.einsum("ri,ri->r", H, xs[row_epoch, :, 0])
    return IterationResult(point, state, Xs, Ps, xs, Pss, innov, nis, postfit, accepted, reason,
                           iteration, converged, history)


def reduced_grid(Fs: np.ndarray, Qs: np.ndarray, row_epoch: np.ndarray):
    """The filter on its measurement epochs only (and the first): Φ and Q composed over the
    epochs between (Φ ← Φ_e Φ, Q ← Φ_e Q Φ_eᵀ + Q_e), the rows' epochs renumbered — the same
    filtered states at the kept epochs and the same smoothed t0 (no row between them to
    tell the two apart; the RTS recursion over a composed interval is the recursion over
    its parts). Returns (Φ, Q, row epoch) on the kept epochs.

    The composition runs on the states that move between the kept epochs (:func:`moving_states`):
    a constant state's Φ row is the identity row and its Q row zero, so a product's rows
    there stay the identity's and only the moving rows are multiplied."""
    keep = np.unique(np.concatenate([[0], row_epoch]))
    Fr, Qr = Fs[keep], Qs[keep]
    gaps = (np.flatnonzero(np.diff(keep) > 1) + 1).tolist()
    if not gaps:
        return Fr, Qr, np.searchsorted(keep, row_epoch)
    # over each gap's epochs as views (a copy of all of them is tens of MB of fresh pages)
    m = np.unique(np.concatenate([moving_states(Fs[keep[k - 1] + 1:keep[k] + 1], Qs[keep[k - 1] + 1:keep[k] + 1])
                                  for k in gaps]))
    mm = np.ix_(m, m)
    for k in gaps:
        first = keep[k - 1] + 1
        F, Q = Fs[first][m], Qs[first][mm]          # the moving rows of Φ (all columns); Q's block
        for e in range(first + 1, keep[k] + 1):
            F_e = Fs[e][m]
            F_mm = F_e[:, m]
            F_next = F_mm @ F
            F_next += F_e
            F_next[:, m] -= F_mm          # Φ_e's moving rows times [F; identity rows elsewhere]
            F = F_next
            Q = F_mm @ Q @ F_mm.T + Qs[e][mm]
        Fr[k][m] = F
        Qr[k][mm] = Q
    return Fr, Qr, np.searchsorted(keep, row_epoch)


FOLD_ROWS = 48
"""Far from the solution, each pass folds the rows of consecutive measurement epochs onto
the first of them (:func:`folded_rows`), as many epochs as keep a group within this many
rows: about a ninth of the filter and smoother epochs on sts1_nominal's tracked arc (5.4 rows
an epoch). The bound also keeps each vector update's innovation covariance small: OpenBLAS
inverts one of 128 rows differently with one thread and with two (measured), so larger
groups would make a run's result depend on the machine's thread count (a dask worker
runs with one). Measured on sts1_nominal (seed 1): every iteration's largest correction the
same to 0.001σ as unfolded (20.312, 51.312, 58.732, 0.506σ)."""

def folded_rows(Fs: np.ndarray, H: np.ndarray, row_epoch: np.ndarray, max_rows: int):
    """Each row of measurement epoch e moved to the first measurement epoch p of its group
    (consecutive measurement epochs, as many as hold at most ``max_rows`` rows; an epoch with
    more is a group of its own): H_e·Φ(e, p), Φ(e, p) = Φ_e ⋯ Φ_{p+1} — exact where no
    process noise enters between p and e (then x_e = Φ(e, p)·x_p), which it leaves out. The
    rows stay in their order. Returns (H, row epoch) of the folded rows."""
    epochs, counts = np.unique(row_epoch, return_counts=True)
    if len(epochs) < 2:
        return H, row_epoch
    starts, rows = [], 0
    for e, c in zip(epochs.tolist(), counts.tolist()):
        if not starts or rows + c > max_rows:
            starts.append(e)
            rows = 0
        rows += c
    kept = np.asarray(starts)
    to = kept[np.searchsorted(kept, row_epoch, side="right") - 1]
    H_f = H.copy()
    first = np.searchsorted(row_epoch, epochs).tolist()
    last = np.searchsorted(row_epoch, epochs, side="right").tolist()
    Phi, at = None, -1                      # Φ(at, p) of the current group
    for e, a, b in zip(epochs.tolist(), first, last):
        p = int(to[a])
        if p == e:
            continue
        if at < p:                          # a new group: Φ(p, p) = I
            Phi, at = np.eye(Fs.shape[1]), p
        for k in range(at + 1, e + 1):
            Phi = Fs[k] @ Phi
        at = e
        H_f[a:b] = H[a:b] @ Phi
    return H_f, to


def moving_states(Fs: np.ndarray, Qs: np.ndarray) -> np.ndarray:
    """The states whose Φ row is not the identity row, or whose Q row is not zero, at some
    epoch of ``Fs`` / ``Qs`` (E, n, n): the ones a composition of these transitions moves."""
    n = Fs.shape[1]
    off = Fs != np.eye(n)
    moving = off.any(axis=(0, 2)) | (Qs != 0).any(axis=(0, 2)) | (Qs != 0).any(axis=(0, 1))
    return np.flatnonzero(moving)


LINE_SEARCH_STEPS = (1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125)
"""Step lengths tried, in order, for the damped Gauss–Newton update."""

LINEAR_REGIME_SIGMA = 1.0
"""Below this largest correction (in σ) a step the line search would refuse is taken whole
(``"undamped": true`` in the history). :func:`map_cost` is the cost of a nominal with no
process noise along it; the smoother's estimate with process-noise states (the
Gauss–Markov drift, the accelerometer's velocity random walk) minimizes the cost with the
noise in it, so near the solution its full step may raise the noise-free cost (measured:
75 of 100 default-world runs stopped unconverged at a 0.2–0.4σ correction before this).
Nor is it the objective of a Schmidt filter (consider parameters): its estimate weighs the
rows the considered biases correlate less than the cost does. The line search is kept
where it matters — far from the solution, where the linearization is off."""

LINEARIZATION_TOLERANCE_SIGMA = 0.25
"""A larger step the cost refuses is taken whole, too, when it is measured to be in the
linear regime: the nominal it leads to reproduces the linearization's prediction
y − H·Φ(t, t0)·δx₀ of every residual in the cost to within this fraction of the row's σ
(:func:`linearization_error`; ``linearization_error_sigma`` in the history). Then the
step is the linear estimator's own solution. Measured on sts1_nominal with
``station_parameters: consider``: the 3.4σ Schmidt step has a 0.073σ error and raises the
noise-free cost 16,354 → 19,318 as the linear model predicts (its measurement term: 19,421
predicted, 19,292 re-integrated); the 47σ step before it has 5.0σ. Seed 2's runs 0 and 84
stopped unconverged at 0.1σ (3.3σ and 1.1σ steps with 0.106σ and 0.105σ errors): 0.25σ
still sits 20× below the far steps' errors."""


def linearization_error(Fs: np.ndarray, y_pre: np.ndarray, H: np.ndarray, row_epoch: np.ndarray,
                        dx0: np.ndarray, residuals: np.ndarray, sigma: np.ndarray, rows: np.ndarray) -> float:
    """Largest |actual − predicted| / σ over ``rows`` of the residuals after moving the point
    by ``dx0``: predicted y − H·x_e with x_e = Φ_e…Φ_1·dx0 (the error-state transition that
    the filter uses), actual those of the re-integrated nominal (Gauss–Newton's linear
    model against the problem; Nocedal & Wright §10.3)."""
    x = np.empty((len(Fs), len(dx0)))
    x[0] = dx0
    for e in range(1, len(Fs)):
        x[e] = Fs[e] @ x[e - 1]
    predicted = y_pre - np.einsum("ri,ri->r", H, x[row_epoch])
    return float(np.max(np.abs(residuals[rows] - predicted[rows]) / sigma[rows], initial=0.0))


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
    """filterpy forward pass, one vector update per epoch with the epoch's accepted rows
    (Joseph form, P kept symmetric), each row NIS-gated as the sequential scalar filter
    would gate it (:mod:`estimator.epoch_update`) once the largest position σ is below the
    arming level; rows flagged ``postfit_reject`` are skipped; ``inputs`` (E, n): a known
    input u_e added in each prediction (x = Φx + u, filterpy's B = I). The ``consider``
    states are restored after each update (Schmidt: K = 0 on them — their estimate and own
    covariance keep the prior, the cross-covariances follow the full update). Returns (kf,
    Xs, Ps, innovation, nis, accepted, reason) per epoch / row."""
    from estimator.epoch_update import ACCEPTED, REASONS, gate_rows
    n = len(x0)
    kf = KalmanFilter(dim_x=n, dim_z=1)
    if inputs is not None:
        kf.B = np.eye(n)
    kf.x = x0.reshape(n, 1).copy()
    kf.P = P0.copy()
    E = len(Fs)
    Xs = np.zeros((E, n, 1))
    Ps = np.zeros((E, n, n))
    R = len(y_pre)
    innov = np.full(R, np.nan)
    nis = np.full(R, np.nan)
    code = np.full(R, -1, np.int64)
    pos = np.asarray(list(position_states), int)
    armed = False
    gate2 = float(options.gate_sigma ** 2)
    arm2 = float(options.gate_arm_position_sigma_m ** 2)
    starts = np.searchsorted(row_epoch, np.arange(E + 1)).tolist()
    r2 = sigma ** 2
    y_col = y_pre.reshape(R, 1)
    skip = np.ascontiguousarray(postfit_reject, bool)
    dot = np.dot
    consider = np.asarray(consider, int)
    cc = np.ix_(consider, consider)
    x_c, P_cc = x0.reshape(n, 1)[consider].copy(), P0[cc].copy()
    for e in range(E):
        if e > 0:
            kf.F = Fs[e]
            kf.Q = Qs[e]
            kf.predict(u=None if inputs is None else inputs[e][:, None])
        a, b = starts[e], starts[e + 1]
        if b > a:
            h = H[a:b]
            P = kf.P
            PHT = dot(P, h.T)
            S = dot(h, PHT)
            S[np.diag_indices(b - a)] += r2[a:b]
            nu = y_pre[a:b] - dot(h, kf.x)[:, 0]
            armed = gate_rows(S, nu, PHT[pos], P[pos, pos], skip[a:b], armed, gate2, arm2,
                              innov[a:b], nis[a:b], code[a:b])
            use = np.flatnonzero(code[a:b] == ACCEPTED)
            if len(use):
                rows = use + a
                kf.update(y_col[rows], R=np.diag(r2[rows]), H=h[use])
                P = kf.P + kf.P.T           # symmetrize: 0.5·(P + Pᵀ), one temporary
                P *= 0.5
                if len(consider):
                    kf.x[consider] = x_c
                    P[cc] = P_cc
                kf.P = P
        Xs[e] = kf.x
        Ps[e] = kf.P
    accepted = code == ACCEPTED
    reason = np.where(code < 0, "", REASONS[np.clip(code, 0, None)])
    return kf, Xs, Ps, innov, nis, accepted, reason.astype(str)
