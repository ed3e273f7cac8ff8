"""The a-priori initial state when a flight file has none: from the tracking, or a file.

A real flight has no truth to draw a prior from. :func:`fit_to_tracking` derives the
state at the first strapdown sample t0 from the data alone:

1. *Coarse start* (:func:`coarse_state`): the first station epoch with range, azimuth and
   elevation → ECEF position (pymap3d ``aer2ecef``) → M50; a quadratic through the first
   ~20 s of such positions gives the velocity (differences). That state, at the first
   tracking time t_f, is carried back to t0 through the project's mechanization
   (:func:`estimator.strapdown.integrate`) run in reversed time (τ = −t: the same
   equations with w → −w, v → −v, f and gravity unchanged).
2. *Batch least squares* (Gauss–Newton, ``scipy.optimize.least_squares``) of (r0, v0)
   at t0: the strapdown propagation from t0 — the hybrid formulation's attitude from the
   data (REFSMMAT × resolver attitude at t0) and its body rates and specific force — fitted
   to the first ``window_s`` of radar; the Jacobian is the error-state transition
   (:func:`estimator.strapdown.transition`) times the measurement partials, Huber loss
   against outliers.
3. *Covariance, inflated honestly*: the fit's noise covariance (JᵀWJ)⁻¹, scaled by the
   reduced χ² when it exceeds 1, plus a consider analysis of what the fit does not
   estimate — the initial misalignment ε0, the 15 platform error terms and the station
   range biases at their a-priori σ (the filter's own priors) — mapped through the same
   Jacobian: S = (JᵀWJ)⁻¹JᵀW·J_c, P = P_noise + S·P_c·Sᵀ (Tapley, Schutz & Born,
   *Statistical Orbit Determination* §6.4). The filter takes one σ per axis for position
   and one for velocity (``prior_position_m``, ``prior_velocity_mps``); the smallest such
   pair whose diagonal covariance bounds P (λ_max(D⁻¹PD⁻¹) ≤ 1, D scaled to P's largest
   position and velocity σ) is taken and multiplied by :data:`PRIOR_INFLATION`.

Or the user gives the state: :func:`load_initial_state` reads YAML or JSON with ``t``,
``r_m50``, ``v_m50`` and optional ``sigma_position_m``, ``sigma_velocity_mps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimator import station_parameters as stpar
from estimator import measurements as meas
from estimator.errors import InputError
from estimator.records import InitialState, StrapdownData, Tracking
from estimator.strapdown import integrate, transition

PRIOR_INFLATION = 3.0
"""The filter's prior σ = this × the bounding σ of the fit's covariance (noise + consider):
the fit's error then lies within 1/3 of the prior in every direction when the covariance
is right, and the prior still holds if it is wrong by up to 3× (e.g. the time-tag jitter
or the preprocessor's spline error, which the consider analysis does not carry)."""
COARSE_SPAN_S = 20.0
"""The span of the first positions whose quadratic gives the coarse velocity."""


@dataclass
class InitialStateFit:
    """The fitted a-priori state at t0 with what the filter needs to trust it.

    covariance : (6, 6) of [r0, v0] (noise + consider); noise_covariance the noise part;
    sigma_position_m, sigma_velocity_mps : the filter's prior σ per axis (bounding σ ×
    :data:`PRIOR_INFLATION`); rows : measurement rows used; rms : post-fit rms of the
    whitened residuals of the inlying rows; coarse : the coarse start at t0."""

    state: InitialState
    covariance: np.ndarray
    noise_covariance: np.ndarray
    sigma_position_m: float
    sigma_velocity_mps: float
    window_s: tuple[float, float]
    rows: int
    outliers: int
    rms: float
    iterations: int
    converged: bool
    coarse: InitialState
    extra: dict = field(default_factory=dict)

    def describe(self) -> dict:
        """JSON-ready summary (recorded in ``/estimate/<f>`` and printed)."""
        sd = np.sqrt(np.diag(self.covariance))
        return {"source": "fit to tracking", "t": self.state.t, "r_m50": self.state.r_m50.tolist(),
                "v_m50": self.state.v_m50.tolist(),
                "sigma_position_m": self.sigma_position_m, "sigma_velocity_mps": self.sigma_velocity_mps,
                "fit_sigma_position_m": sd[:3].tolist(), "fit_sigma_velocity_mps": sd[3:].tolist(),
                "prior_inflation": PRIOR_INFLATION, "window_s": list(self.window_s), "rows": self.rows,
                "outliers": self.outliers, "whitened_rms": self.rms, "iterations": self.iterations,
                "converged": self.converged,
                "coarse_r_m50": self.coarse.r_m50.tolist(), "coarse_v_m50": self.coarse.v_m50.tolist()}


def coarse_state(tracking: Tracking, frames, span_s: float = COARSE_SPAN_S) -> tuple[float, np.ndarray, np.ndarray]:
    """(t_f, r, v) in M50 from the first measurements: range/azimuth/elevation of one
    station at one time → position; a quadratic fit through the positions of that station
    within ``span_s`` → velocity at t_f (the first such time)."""
    import pymap3d

    from estimator.frames import WGS84
    t = np.asarray(tracking.t, float)
    kind = np.asarray(tracking.kind, str)
    st = np.asarray(tracking.station, int)
    z = np.asarray(tracking.value, float)
    keys = {}
    for i in np.argsort(t, kind="stable"):
        keys.setdefault((st[i], t[i]), {})[kind[i]] = z[i]
    full = [(s, tt, d) for (s, tt), d in keys.items() if {"range", "azimuth", "elevation"} <= d.keys()]
    if not full:
        raise InputError("tracking: no time with range, azimuth and elevation from one station "
                         "(needed for the coarse initial state; give one with --initial-state)")
    s0, t_f, _ = min(full, key=lambda x: x[1])
    pts = sorted((tt, d) for s, tt, d in full if s == s0 and tt <= t_f + span_s)
    if len(pts) < 3:
        raise InputError(f"tracking: station {s0} has {len(pts)} range/azimuth/elevation epochs within "
                         f"{span_s:g} s of t = {t_f:.3f} s, need 3 for the coarse velocity "
                         f"(give the state with --initial-state)")
    lat, lon, alt = (float(np.asarray(a, float)[s0]) for a in
                     (tracking.stations.lat, tracking.stations.lon, tracking.stations.alt))
    tt = np.array([p[0] for p in pts])
    r_e = np.array([pymap3d.aer2ecef(d["azimuth"], d["elevation"], d["range"], lat, lon, alt,
                                     ell=WGS84, deg=False) for _, d in pts])
    r_m = frames.ecef_to_m50(tt, r_e)
    keep = np.ones(len(tt), bool)
    for _ in range(2):                   # a wild point (an outlier row) left out, then refitted
        c = np.polyfit(tt[keep] - t_f, r_m[keep], 2)
        miss = np.linalg.norm(r_m - np.polynomial.polynomial.polyval(tt - t_f, c[::-1]).T, axis=1)
        keep = miss <= max(5.0 * float(np.median(miss)), 1e-9)
        if keep.sum() < 3:
            break
    return float(t_f), c[2], c[1]


def propagate_back(strapdown: StrapdownData, k: int, r: np.ndarray, v: np.ndarray, frames,
                   gravity_degree: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(r, v) at sample k carried back to sample 0 through the mechanization in reversed
    time τ = −t (dr/dτ = −v, d(−v)/dτ = C·f + g, dC/dτ = C·[−w×]); the attitude at k
    from the data (hybrid: REFSMMAT × resolver attitude)."""
    from estimator.filter import formulation_inputs
    from scipy.spatial.transform import Rotation
    if k == 0:
        return np.asarray(r, float), np.asarray(v, float)
    inputs = formulation_inputs(strapdown, "hybrid")
    R_m50_P = inputs.q0_prior * Rotation.from_quat(strapdown.q_platform_body[0], scalar_first=True).inv()
    q_k = (R_m50_P * Rotation.from_quat(strapdown.q_platform_body[k], scalar_first=True)).as_quat(scalar_first=True)
    t = np.asarray(strapdown.t, float)
    back = integrate(-t[k::-1], -inputs.w_x[k::-1], inputs.f_x[k::-1], r, -np.asarray(v, float), q_k,
                     frames, gravity_degree=gravity_degree)
    return back.r[-1], -back.v[-1]


def fit_to_tracking(strapdown: StrapdownData, tracking: Tracking, frames, options=None,
                    window_s: float = 120.0, start: InitialState | None = None) -> InitialStateFit:
    """The initial state at the first strapdown sample from the first ``window_s`` of tracking
    (module docstring). ``start``: a coarse start at t0 to begin from instead of
    :func:`coarse_state` carried back (a test starts it 10 km and 10 m/s off)."""
    from scipy.optimize import least_squares

    from estimator.filter import (ARCSEC, EstimatorOptions, RowModel, linearize_rows, build_layout,
                                  formulation_inputs)
    from estimator.filter import check_tracking
    from estimator.records import check_time_series
    options = (options or EstimatorOptions()).resolve()
    if not (math.isfinite(window_s) and window_s > 0):
        raise InputError(f"--fit-window: {window_s!r}, expected a positive number of seconds")
    check_time_series("strapdown", strapdown, ("w_body", "f_body"))
    check_tracking(tracking)
    t = np.asarray(strapdown.t, float)
    t_m = np.asarray(tracking.t, float)
    inside = np.flatnonzero((t_m >= t[0]) & (t_m <= t[-1]))
    if not len(inside):
        raise InputError(f"tracking: no measurement inside the strapdown span [{t[0]:.3f}, {t[-1]:.3f}] s")
    t_first = float(t_m[inside].min())
    rows = inside[t_m[inside] <= t_first + window_s]
    rows = rows[np.argsort(t_m[rows], kind="stable")]
    if start is None:
        t_f, r_f, v_f = coarse_state(_subset(tracking, inside), frames)
        k_f = int(np.clip(np.searchsorted(t, t_f), 0, len(t) - 1))
        dt = t[k_f] - t_f                    # to the nearest sample at or after t_f: a Taylor step
        r_f, v_f = r_f + v_f * dt, v_f
        r0, v0 = propagate_back(strapdown, k_f, r_f, v_f, frames, options.gravity_degree)
        start = InitialState(t=t[0], r_m50=r0, v_m50=v0)
    # the data up to the window's end, the rows tied to their nearest sample
    n_used = min(len(t), int(np.searchsorted(t, t_m[rows].max())) + 2)
    ts = t[:n_used]
    inputs = formulation_inputs(strapdown, "hybrid")
    w_x, f_x = inputs.w_x[:n_used], inputs.f_x[:n_used]
    q0 = inputs.q0_prior.as_quat(scalar_first=True)
    C_mp = (inputs.q0_prior * _R_p_b0(strapdown).inv()).as_matrix()
    j = np.clip(np.searchsorted(ts, t_m[rows]), 1, n_used - 1)
    j = np.where(np.abs(ts[j - 1] - t_m[rows]) <= np.abs(ts[j] - t_m[rows]), j - 1, j)
    epochs = np.unique(np.concatenate([[0], j]))
    row_epoch = np.searchsorted(epochs, j)
    kinds = np.asarray(tracking.kind, str)[rows]
    stations = np.asarray(tracking.station, int)[rows]
    z = np.asarray(tracking.value, float)[rows]
    sigma = np.asarray(tracking.sigma, float)[rows]
    dt_row = t_m[rows] - ts[j]
    geometry = meas.StationGeometry.from_stations(tracking.stations)
    layout = build_layout(options, len(tracking.stations.name), stations[kinds == "range"],
                          row_stations=stations, row_kinds=kinds)      # station parameters: considered below
    no_bias = np.zeros(layout.n_stations * (1 + stpar.N_PARAM))
    modifiers = RowModel.of(options, tracking.stations, geometry)    # light time, troposphere
    x_ref = np.concatenate([start.r_m50, start.v_m50])
    cache = {}

    def linearize(p):
        key = p.tobytes()
        if key not in cache:
            x = x_ref + p
            nominal = integrate(ts, w_x, f_x, x[:3], x[3:], q0, frames, C_m50_platform=C_mp,
                                gravity_degree=options.gravity_degree)
            y, H = linearize_rows(nominal, j, dt_row, kinds, stations, z, no_bias, geometry, frames, layout,
                                  modifiers)
            cache.clear()
            cache[key] = (nominal, y, H)
        return cache[key]

    def residuals(p):
        return linearize(p)[1] / sigma

    def cumulative(nominal):
        Phi_nn, Phi_ne = transition(nominal, C_mp, epochs, frames, max_step_s=options.transition_step_s,
                                    gravity_degree=options.gravity_degree)
        Pn, Pe = np.empty_like(Phi_nn), np.empty_like(Phi_ne)
        Pn[0], Pe[0] = np.eye(Phi_nn.shape[1]), 0.0
        for e in range(1, len(epochs)):
            Pn[e] = Phi_nn[e] @ Pn[e - 1]
            Pe[e] = Phi_nn[e] @ Pe[e - 1] + Phi_ne[e]
        return Pn[row_epoch], Pe[row_epoch]

    def jacobian(p):
        nominal, _, H = linearize(p)
        Pn, _ = cumulative(nominal)
        return -np.einsum("ri,rij->rj", H[:, :6], Pn[:, :6, :6]) / sigma[:, None]   # y = z − h

    x_scale = np.array([1e3, 1e3, 1e3, 1.0, 1.0, 1.0])
    sol = least_squares(residuals, np.zeros(6), jac=jacobian, method="trf", loss="huber", f_scale=3.0,
                        x_scale=x_scale, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=200)
    nominal, y, H = linearize(sol.x)
    r_w = y / sigma
    inl = np.abs(r_w) < 5.0
    Pn, Pe = cumulative(nominal)
    J = np.einsum("ri,rij->rj", H[:, :6], Pn[:, :6, :6]) / sigma[:, None]
    Ji = J[inl]
    N_inv = np.linalg.inv(Ji.T @ Ji)
    dof = max(int(inl.sum()) - 6, 1)
    chi2 = float(r_w[inl] @ r_w[inl]) / dof
    P_noise = N_inv * max(chi2, 1.0)
    # consider parameters: ε0 (δθ0), the 15 error terms, the range biases and the station
    # parameters (survey, clock, angle biases, troposphere scale), at their priors
    term_sig = options.term_sigmas()
    from estimator.filter import TERM_NAMES
    c_sig = np.concatenate([np.full(3, options.prior_attitude_arcsec * ARCSEC),
                            *[np.full(3, term_sig[name]) for name in TERM_NAMES]])
    J_c = np.einsum("ri,rij->rj", H[:, :6], np.concatenate([Pn[:, :6, 6:9], Pe[:, :6, :]], axis=2))
    cols = [J_c]
    b_sig = []
    for s in layout.bias_stations:
        col = layout.position(layout.bias_offset + int(s))
        cols.append(H[:, col:col + 1])
        b_sig.append(options.prior_range_bias_m)
    par_sig = stpar.prior_sigmas(options, layout.n_stations)
    for pos, full in enumerate(layout.full_index):
        if full >= layout.param_offset:
            s, p = divmod(int(full) - layout.param_offset, stpar.N_PARAM)
            cols.append(H[:, pos:pos + 1])
            b_sig.append(par_sig[s, p])
    J_c = np.concatenate(cols, axis=1) / sigma[:, None]
    c_sig = np.concatenate([c_sig, b_sig])
    S = N_inv @ Ji.T @ J_c[inl]
    P = P_noise + (S * c_sig ** 2) @ S.T
    s_r, s_v = _bounding_sigmas(P)
    x = x_ref + sol.x
    state = InitialState(t=t[0], r_m50=x[:3], v_m50=x[3:])
    return InitialStateFit(state=state, covariance=P, noise_covariance=P_noise,
                           sigma_position_m=PRIOR_INFLATION * s_r,
                           sigma_velocity_mps=PRIOR_INFLATION * s_v,
                           window_s=(t_first, float(t_m[rows].max())), rows=len(rows),
                           outliers=int((~inl).sum()), rms=float(np.sqrt(np.mean(r_w[inl] ** 2))),
                           iterations=int(sol.nfev), converged=bool(sol.status > 0), coarse=start)


def _R_p_b0(strapdown):
    from scipy.spatial.transform import Rotation
    return Rotation.from_quat(strapdown.q_platform_body[0], scalar_first=True)


def _subset(tracking: Tracking, rows) -> Tracking:
    return Tracking(t=np.asarray(tracking.t)[rows], station=np.asarray(tracking.station)[rows],
                    kind=np.asarray(tracking.kind)[rows], value=np.asarray(tracking.value)[rows],
                    sigma=np.asarray(tracking.sigma)[rows], stations=tracking.stations)


def _bounding_sigmas(P: np.ndarray) -> tuple[float, float]:
    """The smallest (s_r, s_v), in the ratio of P's largest position and velocity σ, with
    diag(s_r² I₃, s_v² I₃) ⪰ P."""
    d = np.sqrt(np.diag(P))
    D = np.concatenate([np.full(3, d[:3].max()), np.full(3, d[3:].max())])
    lam = float(np.linalg.eigvalsh(P / np.outer(D, D)).max())
    scale = math.sqrt(max(lam, 1.0))
    return float(D[0] * scale), float(D[3] * scale)


def load_initial_state(path) -> tuple[InitialState, dict]:
    """``--initial-state FILE``: YAML or JSON with ``t`` (s), ``r_m50`` (3, m), ``v_m50``
    (3, m/s) and optional ``sigma_position_m``, ``sigma_velocity_mps`` (1σ per axis).
    Returns the state and the σ fields given; one-line :class:`InputError` naming the file."""
    import yaml
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
        data = yaml.safe_load(text)          # JSON is YAML
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: cannot read the initial state ({exc.__class__.__name__})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping with t, r_m50, v_m50")
    known = {"t", "r_m50", "v_m50", "sigma_position_m", "sigma_velocity_mps"}
    for key in data:
        if key not in known:
            raise InputError(f"{path}: {key}: unknown field (known: {', '.join(sorted(known))})")
    for key in ("t", "r_m50", "v_m50"):
        if key not in data:
            raise InputError(f"{path}: {key}: missing")
    sig = {}
    for key in ("sigma_position_m", "sigma_velocity_mps"):
        if key in data:
            try:
                value = float(data[key])
            except (TypeError, ValueError):
                raise InputError(f"{path}: {key}: not a number") from None
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"{path}: {key}: must be a finite positive number, got {data[key]!r}")
            sig[key] = value
    try:
        state = InitialState(t=float(data["t"]), r_m50=np.asarray(data["r_m50"], float),
                             v_m50=np.asarray(data["v_m50"], float))
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    except (TypeError, ValueError):
        raise InputError(f"{path}: t, r_m50, v_m50 must be numbers (3 each for r_m50, v_m50)") from None
    return state, sig


def at_first_sample(state: InitialState, strapdown: StrapdownData, frames, where: str,
                    gravity_degree: int = 2) -> InitialState:
    """A given state carried to the first strapdown sample t0 (backwards through the
    mechanization, :func:`propagate_back`) when it is given at a later sample time; a time
    before t0, after the last sample or more than 1 ms from a sample is refused."""
    t = np.asarray(strapdown.t, float)
    if abs(state.t - t[0]) <= 1e-6:
        return InitialState(t=t[0], r_m50=state.r_m50, v_m50=state.v_m50)
    k = int(np.clip(np.searchsorted(t, state.t), 0, len(t) - 1))
    if k > 0 and abs(t[k - 1] - state.t) < abs(t[k] - state.t):
        k -= 1
    if state.t < t[0] or state.t > t[-1] or abs(t[k] - state.t) > 1e-3:
        raise InputError(f"{where}: t = {state.t:.6f} s is not a strapdown sample time in "
                         f"[{t[0]:.3f}, {t[-1]:.3f}] s (give the state at the first sample, {t[0]:.6f} s)")
    r0, v0 = propagate_back(strapdown, k, state.r_m50, state.v_m50, frames, gravity_degree)
    return InitialState(t=t[0], r_m50=r0, v_m50=v0)


def choose(strapdown: StrapdownData, tracking: Tracking, frames, options, in_file: InitialState | None,
           given=None, window_s: float = 120.0):
    """The initial state, the options with its prior σ, and the record of where it came
    from: ``given`` (a ``--initial-state`` path) first, else the file's ``/initial_state``
    (prior σ from ``options``), else :func:`fit_to_tracking`."""
    from estimator.filter import EstimatorOptions
    options = options or EstimatorOptions()
    if given is not None:
        state, sig = load_initial_state(given)
        state = at_first_sample(state, strapdown, frames, str(given), options.gravity_degree)
        source = f"--initial-state {given}"
    elif in_file is not None:
        state, sig, source = in_file, {}, "file /initial_state"
    else:
        fit = fit_to_tracking(strapdown, tracking, frames, options, window_s=window_s)
        options = options.model_copy(update={"prior_position_m": fit.sigma_position_m,
                                             "prior_velocity_mps": fit.sigma_velocity_mps})
        return fit.state, options, fit.describe()
    options = options.model_copy(update={"prior_position_m": sig.get("sigma_position_m", options.prior_position_m),
                                         "prior_velocity_mps": sig.get("sigma_velocity_mps", options.prior_velocity_mps)})
    return state, options, {"source": source, "t": state.t, "r_m50": state.r_m50.tolist(),
                            "v_m50": state.v_m50.tolist(), "sigma_position_m": options.prior_position_m,
                            "sigma_velocity_mps": options.prior_velocity_mps}


def summary_line(record: dict) -> str:
    """One line for the terminal: where the initial state came from and its prior σ."""
    text = (f"initial state: {record['source']}, prior σ {record['sigma_position_m']:.0f} m, "
            f"{record['sigma_velocity_mps']:.2f} m/s per axis")
    if record["source"] == "fit to tracking":
        a, b = record["window_s"]
        text += (f" (radar {a:.0f}–{b:.0f} s, {record['rows']} rows, whitened rms "
                 f"{record['whitened_rms']:.2f}, carried back to t0 = {record['t']:.2f} s)")
    return text
