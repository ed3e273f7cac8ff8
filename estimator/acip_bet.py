"""The strapdown formulation on the ACIP's body data (paper eqs. 1–2), as it was first built.

Heck et al., "Description of the Strapdown Formulation of the Estimator": the measured body
rates and accelerations "may be corrected for misalignment, scale factor, and bias errors"
(eqs. 1–2, T_g, T_a and biases), "known a priori or solved for in an extended solution
set"; "the error terms are expressed in the sensor (body-mounted) coordinates".

Inputs (:func:`acip_inputs`): the ACIP record (its own clock, its lever arm), put on the
IMU clock with the offset :func:`estimator.acip.estimate_clock_offset` finds (as the
preprocessor does), low-pass filtered and decimated by ``scipy.signal.resample_poly`` with
a Kaiser-window FIR (``scipy.signal.firwin``): passband ``acip_passband_hz`` (2 Hz),
stopband from ``acip_stopband_hz`` (4.5 Hz, below the first structural mode at 5.2 Hz and
below the 5 Hz Nyquist frequency of the 10 Hz output), ``acip_stopband_db`` (60 dB), then
cubic-spline interpolated onto the filter's grid t0 + k/``acip_rate_hz``.

Error model, per triad in sensor axes (:class:`estimator.acip.TriadCalibration`):
m = (I + diag k)·exp([μ×])·x + b; the nominal removes the current estimate exactly
(eqs. 1–2, T = exp(−[μ×])·(I + diag k)⁻¹), then moves the accelerations from the package to
the CG with its own filtered rates (f_cg = f − ω̇×r − ω×(ω×r); the modes are out of the
band, so ω̇ of the filtered rates is the rigid body's). Error states (true − nominal),
18 in body axes: δb_g, δk_g, δμ_g, δb_a, δk_a, δμ_a, with

    δω_b = −δb_g − diag(ω) δk_g + [ω×] δμ_g,    δf_b = −δb_a − diag(f) δk_a + [f×] δμ_a
    δθ̇ = C_M50_b δω_b,     δv̇ = G δr − [a×] δθ + C_M50_b δf_b,     δṙ = δv

Noise (a model of what the package does, nothing inflated): the white noise (σ per sample
at the package rate: two-sided PSD σ²/f_s) and each structural mode j (a second-order
oscillator, rms a_j, damping ζ_j, ω_j = 2πf_j) whose low-frequency tail is what passes the
anti-alias filter: PSD at DC 4ζ_j a_j²/ω_j (∫|H|² dω = πω/(2ζ) for H = ω²/(s² + 2ζωs + ω²));
one modal coordinate drives both triads, so the rate–acceleration cross-PSD is
4ζ_j a_r a_a/ω_j. These drive the attitude (angle random walk) and velocity (velocity
random walk) as Q = ∫Φ G S Gᵀ Φᵀ with Φ ≈ I + F s over each epoch interval.

Gaps: samples lost are bridged (:func:`bridge`, a straight line between 0.5-s means) and
the bridge's error enters as process noise at the gap's end, its covariance measured on the
record's own windows of the gap's length nearby (:func:`bridge_covariance`): the paper's
"the missing data must be guessed".

Initial attitude: the IMU's at the first sample (REFSMMAT · C_P_b(t0), the hybrid's), with
covariance ε0² I + C W Cᵀ (ε0's stated σ; W the resolver error through the gimbals).

Calibration (``acip_calibration: imu_window``, :func:`calibrate`): the triads' 18 terms by
generalized least squares against the IMU-derived body data on a quiescent window before
the first roll, with the stated σ as the prior and the IMU's own platform errors (bias, scale factor,
non-orthogonality, asymmetry, drift: told σ) as consider terms of the block means; its mean
and covariance become the BET's prior (its covariance full, 18×18).

Why one module (over 700 lines): the ACIP inputs (FIR decimation, the gap bridge and its
covariance), the body-axis error model, the calibration and the re-linearized smoothing
pass share one state layout and one nominal; split, each part would import the others'
internals. The duplicated transition kernel and result scatter shared with
:mod:`estimator.classical` are a known leftover (issue 20's notes).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.interpolate import CubicSpline
from scipy.signal import firwin, kaiser_beta, resample_poly
from scipy.spatial.transform import Rotation

from estimator import station_parameters as stpar
from estimator.acip import AcipCalibration, TriadCalibration, estimate_clock_offset
from estimator.errors import InputError
from estimator.estimate import Estimate, StateHistory
from estimator.records import AcipData, StrapdownData
from estimator.strapdown import N_NAV, integrate

ARCSEC = math.pi / (180.0 * 3600.0)
G0 = 9.80665
N_ACIP = 18
ACIP_TERMS = ("acip_rate_bias", "acip_rate_scale_factor", "acip_rate_misalignment",
              "acip_accel_bias", "acip_accel_scale_factor", "acip_accel_misalignment")
"""The 18 error states, in order (3 each, body/sensor axes, SI)."""


# ------------------------------------------------------------------ inputs


def anti_alias_filter(fs: float, options) -> tuple[np.ndarray, int]:
    """(FIR taps, decimation factor) for ``fs`` → ``acip_rate_hz``: Kaiser window, cut-off
    midway between passband and stopband edges, length for the stated attenuation."""
    down = fs / options.acip_rate_hz
    if abs(down - round(down)) > 1e-6 or round(down) < 1:
        raise InputError(f"estimate.acip_rate_hz: {options.acip_rate_hz} Hz does not divide the "
                         f"ACIP rate {fs:.3f} Hz")
    nyq = 0.5 * fs
    width = (options.acip_stopband_hz - options.acip_passband_hz) / nyq
    n = int(math.ceil((options.acip_stopband_db - 7.95) / (2.285 * math.pi * width))) + 1
    n += 1 - n % 2                                      # odd: linear phase, integer delay
    beta = kaiser_beta(options.acip_stopband_db)
    taps = firwin(n, 0.5 * (options.acip_passband_hz + options.acip_stopband_hz), window=("kaiser", beta), fs=fs)
    return taps / taps.sum(), int(round(down))


@dataclass
class AcipInputs:
    """The measured (uncorrected) ACIP data at the CG's clock on the filter grid ``t``:
    w_m, f_m (N, 3), body axes at the package; lever_arm_m; the clock offset applied."""

    t: np.ndarray
    w_m: np.ndarray
    f_m: np.ndarray
    lever_arm_m: np.ndarray
    clock_offset_s: float
    in_gap: np.ndarray


def acip_inputs(acip: AcipData, strapdown: StrapdownData, options) -> AcipInputs:
    """Clock offset, anti-alias decimation and interpolation onto t0 + k/acip_rate_hz
    over the strapdown span (module docstring). A gap in the record (samples missing) is
    bridged before the filter (:func:`bridge`)."""
    t_raw = np.asarray(acip.t, float)
    if len(t_raw) < 100:
        raise InputError("acip: fewer than 100 samples")
    grid, dt, k, data, missing = _raw_grid(acip)
    fs = 1.0 / dt
    if missing.any():
        data = bridge(grid, k, data)
    if options.acip_clock_offset_s is not None:
        offset = float(options.acip_clock_offset_s)
    else:
        offset = estimate_clock_offset(strapdown, AcipData(t=t_raw, w_body=acip.w_body, f_body=acip.f_body)).offset_s
    taps, down = anti_alias_filter(round(fs, 6), options)
    out = resample_poly(data, 1, down, axis=0, window=taps, padtype="line")
    t_out = grid[0] + down * dt * np.arange(len(out)) - offset
    # an output sample within a filter half-length of a bridged one is in the gap
    near = np.convolve(missing.astype(float), np.ones(len(taps)), "same") > 0
    gap_out = near[::down][: len(out)]
    t0, t1 = float(strapdown.t[0]), float(strapdown.t[-1])
    lo, hi = max(t0, t_out[0]), min(t1, t_out[-1])
    n = int(math.floor((hi - t0) * options.acip_rate_hz + 1e-9)) + 1
    t = t0 + np.arange(n) / options.acip_rate_hz
    t = t[t >= lo - 1e-9]
    if len(t) < 10 or t[0] - t0 > 1.0 / options.acip_rate_hz:
        raise InputError(f"acip: the record (IMU time {t_out[0]:.3f}–{t_out[-1]:.3f} s) does not "
                         f"cover the strapdown start {t0:.3f} s")
    spline = CubicSpline(t_out, out, axis=0)
    y = spline(np.clip(t, t_out[0], t_out[-1]))
    in_gap = gap_out[np.clip(np.searchsorted(t_out, t), 0, len(t_out) - 1)]
    return AcipInputs(t=t, w_m=np.ascontiguousarray(y[:, :3]), f_m=np.ascontiguousarray(y[:, 3:]),
                      lever_arm_m=np.asarray(acip.lever_arm_m, float), clock_offset_s=offset, in_gap=in_gap)


def bridge(grid: np.ndarray, k: np.ndarray, data: np.ndarray, average_s: float = 0.5) -> np.ndarray:
    """``data`` (taken at ``grid[k]``) on the whole ``grid``, each gap bridged by the straight
    line between the means of ``average_s`` of samples on either side (a spline through
    170 Hz samples with the modes on them would swing by their derivatives across seconds)."""
    out = np.full((len(grid), data.shape[1]), np.nan)
    out[k] = data
    n = max(1, int(round(average_s / (grid[1] - grid[0]))))
    for i in np.flatnonzero(np.diff(k) > 1):
        a, b = k[i], k[i + 1]
        left, right = data[max(0, i - n + 1):i + 1].mean(axis=0), data[i + 1:i + 1 + n].mean(axis=0)
        s = (grid[a + 1:b] - grid[a]) / (grid[b] - grid[a])
        out[a + 1:b] = left + s[:, None] * (right - left)
    return out


GAP_STATISTICS_SPAN = 3.0
"""The bridge's error statistics come from the windows of the gap's length within this
many gap lengths either side of it (:func:`bridge_covariance`): the local dynamics (a
roll reversal lasts about six gap lengths of the paper's 7 s)."""


def _raw_grid(acip: AcipData):
    """(grid, dt, k, data, missing): the record on its own regular grid (samples at
    grid[k]), [w, f] (N, 6), which grid samples are missing."""
    t_raw = np.asarray(acip.t, float)
    dt = float(np.median(np.diff(t_raw)))
    k = np.rint((t_raw - t_raw[0]) / dt).astype(int)
    grid = t_raw[0] + dt * np.arange(k[-1] + 1)
    missing = np.ones(len(grid), bool)
    missing[k] = False
    return grid, dt, k, np.concatenate([acip.w_body, acip.f_body], axis=1), missing


def bridge_covariance(acip: AcipData, offset_s: float, options, nominal, span: float = GAP_STATISTICS_SPAN):
    """Per gap of the record: (IMU time at which the bridged span's effect is complete,
    the (9, 9) covariance of [δr, δv, δθ] in body axes there) — the error of the guessed
    data (paper: the ACIP's "missing data must be guessed — the resulting rates … may not
    integrate exactly into the attitude"), measured on the record itself: the same bridge
    (:func:`bridge`) laid over every window of the gap's length (steps of half of it)
    within ``span`` gap lengths either side, each filtered as the data are and its difference from the
    real data integrated through the linear error equations (δθ̇ = C δω, δv̇ = −[a×]δθ +
    C δf, δṙ = δv, about ``nominal``) and expressed in the body axes at its end; the mean of
    x xᵀ over the windows. Windows that touch a real gap (with the filter's length) are left
    out."""
    grid, dt, k, data, missing = _raw_grid(acip)
    if not missing.any():
        return []
    taps, down = anti_alias_filter(round(1.0 / dt, 6), options)
    if missing.all() or len(grid) < 3 * len(taps):
        return []
    full = bridge(grid, k, data)
    edges = np.flatnonzero(np.diff(np.r_[0, missing.astype(np.int8), 0]))
    runs = list(zip(edges[0::2], edges[1::2]))               # [a, b) missing samples
    margin = len(taps) + 2 * down
    bad = np.zeros(len(grid), bool)
    for a, b in runs:
        bad[max(0, a - margin):b + margin] = True
    R_nom = Rotation.from_quat(nominal.q, scalar_first=True)
    out = []
    for a, b in runs:
        n = b - a
        reach = int(round(span * n))
        x = []
        for s0 in range(max(margin, a - reach), min(len(grid) - margin - n, b + reach), max(1, n // 2)):
            lo, hi = s0 - margin, s0 + n + margin
            if bad[lo:hi].any():
                continue
            seg = full[lo:hi]
            keep = np.r_[np.arange(0, margin), np.arange(margin + n, hi - lo)]
            guessed = bridge(grid[lo:hi], keep, seg[keep])
            e = (resample_poly(guessed, 1, down, axis=0, window=taps, padtype="line")
                 - resample_poly(seg, 1, down, axis=0, window=taps, padtype="line"))  # guessed − real
            t_e = grid[lo] + down * dt * np.arange(len(e)) - offset_s
            i = np.clip(np.searchsorted(nominal.t, t_e), 0, len(nominal.t) - 1)
            C = R_nom[i].as_matrix()
            a_sf = nominal.a_sf[i]
            h = down * dt
            th, v, r = np.zeros(3), np.zeros(3), np.zeros(3)
            for j in range(len(e)):                          # true − nominal: δω = −e_w, δf = −e_f
                r = r + v * h
                v = v + (-np.cross(a_sf[j], th) - C[j] @ e[j, 3:]) * h
                th = th - C[j] @ e[j, :3] * h
            CT = C[-1].T
            x.append(np.r_[CT @ r, CT @ v, CT @ th])
        if len(x) < 3:
            raise InputError(f"acip: the gap at {grid[a] - offset_s:.3f} s: fewer than 3 windows of its "
                             f"length within {span:g} lengths of it to measure the bridge's error on")
        x = np.asarray(x)
        t_end = grid[min(b + margin // 2, len(grid) - 1)] - offset_s
        out.append((float(t_end), x.T @ x / len(x)))
    return out


def gap_process_noise(gaps, nominal, epoch_index, layout) -> np.ndarray:
    """(E, n, n): each gap's covariance (:func:`bridge_covariance`, body axes) rotated to M50
    with the nominal attitude and added at the first epoch at or after its end."""
    idx = layout.full_index
    nav = np.flatnonzero(idx < N_NAV)
    t_e = nominal.t[epoch_index]
    Q = np.zeros((len(epoch_index), len(idx), len(idx)))
    for t_end, Qb in gaps:
        e = min(int(np.searchsorted(t_e, t_end - 1e-9)), len(t_e) - 1)
        C = Rotation.from_quat(nominal.q[epoch_index[e]], scalar_first=True).as_matrix()
        T = np.kron(np.eye(3), C)
        Qn = T @ Qb @ T.T
        Q[e][nav[:, None], nav[None, :]] += Qn[idx[nav][:, None], idx[nav][None, :]]
    return Q


def calibration_from_vector(x: np.ndarray) -> AcipCalibration:
    x = np.asarray(x, float)
    return AcipCalibration(rate=TriadCalibration(x[0:3], x[3:6], x[6:9]),
                           accel=TriadCalibration(x[9:12], x[12:15], x[15:18]))


def corrected(inputs: AcipInputs, terms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body rates and CG specific force from the measured data with ``terms`` (18,) removed
    (eqs. 1–2 exactly), then the lever arm with the corrected rates and their spline slope."""
    cal = calibration_from_vector(terms)
    w = cal.rate.correct(inputs.w_m)
    f = cal.accel.correct(inputs.f_m)
    r = inputs.lever_arm_m
    if np.any(r != 0.0):
        from estimator.preprocess import lever_arm_acceleration
        w_dot = CubicSpline(inputs.t, w, axis=0)(inputs.t, 1)
        f = f - lever_arm_acceleration(w, w_dot, r)
    return np.ascontiguousarray(w), np.ascontiguousarray(f)


# ------------------------------------------------------------------ noise


def noise_psd(options) -> np.ndarray:
    """(6, 6) two-sided PSD at low frequency of the [rate, acceleration] noise, body axes,
    SI: white σ²/f_s per channel plus each mode's 4ζa_ia_j/ω (module docstring)."""
    S = np.zeros((6, 6))
    fs = options.acip_sample_rate_hz
    S[:3, :3] += np.eye(3) * math.radians(options.acip_rate_noise_dps) ** 2 / fs
    S[3:, 3:] += np.eye(3) * (options.acip_accel_noise_mg * 1e-3 * G0) ** 2 / fs
    for m in options.acip_modes:
        a = np.concatenate([np.radians(m["rate_rms_dps"]), np.asarray(m["accel_rms_mg"], float) * 1e-3 * G0])
        S += 4.0 * m["damping_ratio"] / (2.0 * math.pi * m["frequency_hz"]) * np.outer(a, a)
    return S


def process_noise(t_epoch, C_epoch, a_epoch, S, n_active_nav, layout) -> np.ndarray:
    """Q per epoch interval: Q = S̃Δ + (F S̃ + S̃ Fᵀ)Δ²/2 + F S̃ Fᵀ Δ³/3 with S̃ the
    navigation-state PSD (δv, δθ driven by C·n_f, C·n_ω) and F the nominal's at the epoch
    (δṙ = δv, δv̇ = −[a×]δθ); Q[0] = 0."""
    E = len(t_epoch)
    dt = np.diff(t_epoch, prepend=t_epoch[0])
    idx = layout.full_index
    nav = np.flatnonzero(idx < N_NAV)
    Q = np.zeros((E, len(idx), len(idx)))
    for e in range(1, E):
        C = C_epoch[e]
        G = np.zeros((9, 6))
        G[3:6, 3:6] = C
        G[6:9, 0:3] = C
        St = G @ S @ G.T
        F = np.zeros((9, 9))
        F[0:3, 3:6] = np.eye(3)
        ax, ay, az = a_epoch[e]
        F[3:6, 6:9] = -np.array([[0.0, -az, ay], [az, 0.0, -ax], [-ay, ax, 0.0]])
        h = dt[e]
        FS = F @ St
        Qn = St * h + (FS + FS.T) * h ** 2 / 2.0 + F @ St @ F.T * h ** 3 / 3.0
        Q[e][nav[:, None], nav[None, :]] = Qn[idx[nav][:, None], idx[nav][None, :]]
    return Q


# ------------------------------------------------------------------ transition


from estimator.gravity import gravity_gradient_m50_scalar as _gradient  # noqa: E402


@njit(cache=True)
def _F_at(i, r, a, w, f, C, Cg, degree, G, Fnn, Fne):
    _gradient(r[i, 0], r[i, 1], r[i, 2], Cg, degree, G)
    Fnn[:, :] = 0.0
    Fne[:, :] = 0.0
    ax, ay, az = a[i, 0], a[i, 1], a[i, 2]
    S = np.array([[0.0, az, -ay], [-az, 0.0, ax], [ay, -ax, 0.0]])        # −[a×]
    Ci = C[i]
    Wx = np.array([[0.0, -w[i, 2], w[i, 1]], [w[i, 2], 0.0, -w[i, 0]], [-w[i, 1], w[i, 0], 0.0]])
    Fx = np.array([[0.0, -f[i, 2], f[i, 1]], [f[i, 2], 0.0, -f[i, 0]], [-f[i, 1], f[i, 0], 0.0]])
    CW = Ci @ Wx
    CF = Ci @ Fx
    for p in range(3):
        Fnn[p, 3 + p] = 1.0
        for c in range(3):
            Fnn[3 + p, c] = G[p, c]
            Fnn[3 + p, 6 + c] = S[p, c]
            Fne[6 + p, c] = -Ci[p, c]                   # rate bias → δθ̇
            Fne[6 + p, 3 + c] = -Ci[p, c] * w[i, c]     # rate scale factor
            Fne[6 + p, 6 + c] = CW[p, c]                # rate misalignment
            Fne[3 + p, 9 + c] = -Ci[p, c]               # accel bias → δv̇
            Fne[3 + p, 12 + c] = -Ci[p, c] * f[i, c]    # accel scale factor
            Fne[3 + p, 15 + c] = CF[p, c]               # accel misalignment


@njit(cache=True)
def _transition_kernel(t, r, a, w, f, C, epochs, Cg, degree, max_step, Phi_nn, Phi_ne):
    G = np.empty((3, 3))
    Fnn0 = np.empty((9, 9))
    Fne0 = np.empty((9, 18))
    Fnn1 = np.empty((9, 9))
    Fne1 = np.empty((9, 18))
    I9 = np.eye(9)
    Phi_nn[0] = I9
    Phi_ne[0] = 0.0
    tol = 1e-9 * max_step
    for e in range(1, epochs.shape[0]):
        i0 = epochs[e - 1]
        i1 = epochs[e]
        Pnn = I9.copy()
        Pne = np.zeros((9, 18))
        ia = i0
        _F_at(ia, r, a, w, f, C, Cg, degree, G, Fnn0, Fne0)
        while ia < i1:
            ib = ia + 1
            while ib < i1 and t[ib + 1] - t[ia] <= max_step + tol:
                ib += 1
            dt = t[ib] - t[ia]
            _F_at(ib, r, a, w, f, C, Cg, degree, G, Fnn1, Fne1)
            Fd = 0.5 * (Fnn0 + Fnn1) * dt
            Bd = 0.5 * (Fne0 + Fne1) * dt
            Fd2 = Fd @ Fd
            A = I9 + Fd + 0.5 * Fd2 + Fd2 @ Fd / 6.0
            Ane = (I9 + 0.5 * Fd + Fd2 / 6.0) @ Bd
            Pne = A @ Pne + Ane
            Pnn = A @ Pnn
            ia = ib
            Fnn0[:, :] = Fnn1
            Fne0[:, :] = Fne1
        Phi_nn[e] = Pnn
        Phi_ne[e] = Pne


def transition(nominal, w, f, epoch_index, frames, *, max_step_s=0.1, gravity_degree=2):
    """Φ between epochs: (E, 9, 9) on [δr, δv, δθ] and (E, 9, 18) on the ACIP terms, F of
    the module docstring averaged over sub-steps ≤ ``max_step_s``, third-order series."""
    idx = np.ascontiguousarray(epoch_index, dtype=np.int64)
    C = np.ascontiguousarray(Rotation.from_quat(nominal.q, scalar_first=True).as_matrix())
    E = len(idx)
    Phi_nn = np.empty((E, 9, 9))
    Phi_ne = np.empty((E, 9, N_ACIP))
    _transition_kernel(np.ascontiguousarray(nominal.t), np.ascontiguousarray(nominal.r),
                       np.ascontiguousarray(nominal.a_sf), w, f, C, idx,
                       np.ascontiguousarray(frames.C_m50_jsb.as_matrix()), int(gravity_degree),
                       float(max_step_s), Phi_nn, Phi_ne)
    return Phi_nn, Phi_ne


# ------------------------------------------------------------------ priors and calibration


def stated_sigmas(options) -> np.ndarray:
    """(18,) a-priori 1σ of the terms from the package's stated σ (SI)."""
    return np.concatenate([np.radians(options.prior_acip_rate_bias_dps),
                           np.full(3, options.prior_acip_rate_scale_ppm * 1e-6),
                           np.full(3, options.prior_acip_rate_misalignment_arcsec * ARCSEC),
                           np.asarray(options.prior_acip_accel_bias_mg, float) * 1e-3 * G0,
                           np.full(3, options.prior_acip_accel_scale_ppm * 1e-6),
                           np.full(3, options.prior_acip_accel_misalignment_arcsec * ARCSEC)])


@dataclass
class Calibration:
    """The ACIP terms from the IMU window: mean (18,), covariance (18, 18), the window."""

    mean: np.ndarray
    covariance: np.ndarray
    window_s: tuple[float, float]


def quiet_window(strapdown: StrapdownData, threshold_dps: float = 0.5, margin_s: float = 10.0):
    """From the first sample to ``margin_s`` before the IMU body rate first exceeds
    ``threshold_dps`` (the first roll)."""
    w = np.degrees(np.linalg.norm(np.asarray(strapdown.w_body, float), axis=1))
    t = np.asarray(strapdown.t, float)
    over = np.flatnonzero(w > threshold_dps)
    end = t[over[0]] - margin_s if len(over) else t[-1]
    return float(t[0]), float(end)


def imu_consider_covariance(strapdown: StrapdownData, t_blocks, options) -> tuple[np.ndarray, np.ndarray]:
    """(3nb, 3nb) covariances, rate and acceleration, of the block means of the IMU-derived
    body data's error from the IMU's platform terms the calibration does not estimate, as
    consider terms at their told σ (never the draws): accelerometer bias b, scale factor s,
    non-orthogonality N and scale-factor asymmetry a (f_P sensed as (I + N)(1 + s + a·sign f)∘f
    + b, :mod:`estimator.platform_errors`), gyro bias and Gauss–Markov drift d (constant
    over the window, τ ≫ its length; the body rate relative to the drifting platform errs by
    C_b_P d). Each block mean's error is J_i p, J_i the block's mean of C_b_P(t)·∂e_P/∂p at
    f_P = C_P_b f_b; the terms are constants, so the blocks' errors are correlated: J Σ Jᵀ."""
    from estimator import platform_errors as pe
    ts = np.asarray(strapdown.t, float)
    C_Pb = Rotation.from_quat(strapdown.q_platform_body, scalar_first=True)     # body → platform
    pe_sd = pe.sigmas(options)
    sd_f = np.concatenate([np.full(3, (options.prior_accel_bias_ug or 0.0) * 1e-6 * G0),
                           np.full(3, (options.prior_accel_scale_ppm or 0.0) * 1e-6),
                           pe_sd[pe.GROUPS["accel_nonorthogonality"]], pe_sd[pe.GROUPS["accel_scale_asymmetry"]]])
    gyro_deg_h = math.hypot(options.prior_gyro_bias_deg_h or 0.0, pe_sd[pe.MARKOV][0] / pe.DEG_H)
    sd_w = np.full(3, gyro_deg_h * pe.DEG_H)
    J_f, J_w = [], []
    for tb in t_blocks:
        i = np.clip(np.searchsorted(ts, tb), 0, len(ts) - 1)
        C = C_Pb[i].as_matrix()                                   # (n, 3, 3) C_P_b
        f_P = np.einsum("nij,nj->ni", C, np.asarray(strapdown.f_body, float)[i])
        D = np.zeros((len(i), 3, 15))
        D[:, :, 0:3] = np.eye(3)
        for a in range(3):
            D[:, a, 3 + a] = f_P[:, a]
            D[:, a, 12 + a] = np.abs(f_P[:, a])
        for col, (r, c) in enumerate(pe.NONORTHOGONALITY):
            D[:, r, 6 + col] = f_P[:, c]
        Cb = np.transpose(C, (0, 2, 1))                           # C_b_P
        J_f.append(np.einsum("nij,njk->ik", Cb, D) / len(i))
        J_w.append(Cb.mean(axis=0))
    J_f, J_w = np.concatenate(J_f), np.concatenate(J_w)
    return (J_w * sd_w ** 2) @ J_w.T, (J_f * sd_f ** 2) @ J_f.T


def calibrate(inputs: AcipInputs, strapdown: StrapdownData, options, block_s: float = 20.0,
              attitude_sigma_rad: float = 0.0) -> Calibration:
    """GLS of the 18 terms on the window: block means (``block_s``) of ACIP − IMU body data
    (the IMU's at the CG, the ACIP's moved there with its rates) against the linear model
    m − x = b + diag(x) k − [x×] μ, with the stated σ as prior. Block-mean noise: the
    ACIP's low-frequency PSD (:func:`noise_psd`) / block length, plus the IMU's — the
    derivative of white attitude (``attitude_sigma_rad``) and velocity-count errors
    (q/√12), i.e. (e_{i+1} − e_i)/B, tridiagonal — and the IMU's platform terms as
    consider covariance (:func:`imu_consider_covariance`; none without
    ``strapdown.q_platform_body``)."""
    window = tuple(options.acip_calibration_window_s) if options.acip_calibration_window_s else quiet_window(strapdown)
    ts = np.asarray(strapdown.t, float)
    nb = int((window[1] - window[0]) // block_s)
    if nb < 3:
        raise InputError(f"estimate.acip_calibration_window_s: the window {window[0]:.1f}–{window[1]:.1f} s "
                         f"holds fewer than 3 blocks of {block_s:g} s")
    edges = window[0] + block_s * np.arange(nb + 1)
    zero = np.zeros(N_ACIP)
    w_a, f_a = corrected(inputs, zero)                 # the measured data, at the CG
    spl_w = CubicSpline(ts, strapdown.w_body, axis=0)
    spl_f = CubicSpline(ts, strapdown.f_body, axis=0)
    sel = [(inputs.t >= a) & (inputs.t < b) for a, b in zip(edges[:-1], edges[1:])]
    S = noise_psd(options)
    q_vel = options.velocity_quantum_mps / math.sqrt(12.0)
    prior_sd = stated_sigmas(options)
    mean = np.zeros(N_ACIP)
    cov = np.zeros((N_ACIP, N_ACIP))
    R_imu = ((np.zeros((3 * nb, 3 * nb)),) * 2 if strapdown.q_platform_body is None
             else imu_consider_covariance(strapdown, [inputs.t[s] for s in sel], options))
    for tri, (m_data, spl, e_imu, off) in enumerate(((w_a, spl_w, attitude_sigma_rad, 0),
                                                      (f_a, spl_f, q_vel, 9))):
        x = np.array([spl(inputs.t[s]).mean(axis=0) for s in sel])          # (nb, 3)
        y = np.array([m_data[s].mean(axis=0) for s in sel]) - x
        A = np.zeros((3 * nb, 9))
        for i in range(nb):
            xi = x[i]
            A[3 * i:3 * i + 3, 0:3] = np.eye(3)
            A[3 * i:3 * i + 3, 3:6] = np.diag(xi)
            A[3 * i:3 * i + 3, 6:9] = -np.array([[0.0, -xi[2], xi[1]], [xi[2], 0.0, -xi[0]], [-xi[1], xi[0], 0.0]])
        Sa = S[3 * tri:3 * tri + 3, 3 * tri:3 * tri + 3] / block_s
        D = (2.0 * np.eye(nb) - np.eye(nb, k=1) - np.eye(nb, k=-1)) * (e_imu / block_s) ** 2
        R = np.kron(np.eye(nb), Sa) + np.kron(D, np.eye(3)) + R_imu[tri]
        Ri = np.linalg.inv(R)
        info = A.T @ Ri @ A + np.diag(1.0 / prior_sd[off:off + 9] ** 2)
        c = np.linalg.inv(info)
        mean[off:off + 9] = c @ (A.T @ Ri @ y.reshape(-1))
        cov[off:off + 9, off:off + 9] = c
    return Calibration(mean, 0.5 * (cov + cov.T), window)


# ------------------------------------------------------------------ the estimator


def estimate(strapdown: StrapdownData, acip: AcipData, tracking, initial, frames, options) -> Estimate:
    """The ACIP BET: the generic machinery of :mod:`estimator.filter` on the ACIP's
    corrected body data (module docstring)."""
    from types import SimpleNamespace

    from estimator import filter as flt
    from estimator import measurements as meas
    if acip is None:
        raise InputError("acip: estimate.dynamic_data is acip but the file holds no /acip")
    if options.formulation != "hybrid":
        raise InputError(f"estimate.formulation: {options.formulation} takes IMU data; "
                         "dynamic_data acip runs the strapdown formulation (hybrid)")
    inputs = acip_inputs(acip, strapdown, options)
    grid = SimpleNamespace(t=inputs.t)
    setup = flt.measurement_setup(grid, tracking, options)
    geometry = meas.StationGeometry.from_stations(tracking.stations)
    layout = acip_layout(options, len(tracking.stations.name), setup.stations[setup.kinds == "range"],
                         setup.stations, setup.kinds)
    modifiers = flt.RowModel.of(options, tracking.stations, geometry, float(np.min(tracking.t)))     # light time, troposphere
    epoch_index = setup.epoch_index
    fi = flt.formulation_inputs(strapdown)
    q0 = fi.q0_prior                                    # the IMU's attitude at t0
    # its covariance: ε0 (stated σ) and the resolver error at t0 (body → M50)
    W0 = flt.attitude_noise_body(strapdown, np.array([0]), options)[0]
    C0 = q0.as_matrix()
    P_att = (options.prior_attitude_arcsec * ARCSEC) ** 2 * np.eye(3) + C0 @ W0 @ C0.T
    calibration = None
    prior_terms = np.zeros(N_ACIP)
    P_terms = np.diag(stated_sigmas(options) ** 2)
    if options.acip_calibration == "imu_window":
        att_sd = math.sqrt(np.trace(W0) / 3.0)
        calibration = calibrate(inputs, strapdown, options, attitude_sigma_rad=att_sd)
        prior_terms, P_terms = calibration.mean, calibration.covariance
    full_P0 = np.zeros((layout.full_n, layout.full_n))
    full_P0[0:3, 0:3] = options.prior_position_m ** 2 * np.eye(3)
    full_P0[3:6, 3:6] = options.prior_velocity_mps ** 2 * np.eye(3)
    full_P0[6:9, 6:9] = P_att
    full_P0[N_NAV:N_NAV + N_ACIP, N_NAV:N_NAV + N_ACIP] = P_terms
    # the range biases and station parameters: the hybrid's prior (stated σ)
    full_P0[layout.bias_offset:, layout.bias_offset:] = np.diag(np.concatenate([
        options.range_bias_sigmas(layout.n_stations) ** 2,
        stpar.prior_sigmas(options, layout.n_stations).ravel() ** 2]))
    P0 = full_P0[layout.full_index[:, None], layout.full_index[None, :]]
    S = noise_psd(options)
    r0, v0 = initial.r_m50.copy(), initial.v_m50.copy()
    if abs(inputs.t[0] - strapdown.t[0]) > 1e-9:
        raise InputError("acip: the first filter sample is not the strapdown start")

    w_cache = {}

    def data_for(terms):
        key = terms.tobytes()
        if key not in w_cache:
            w_cache.clear()
            w_cache[key] = corrected(inputs, terms)
        return w_cache[key]

    def rows_at(nom, bias):
        return flt.linearize_rows(nom, setup.j, setup.dt_row, setup.kinds, setup.stations, setup.z,
                                   bias, geometry, frames, layout, modifiers)

    prior = flt.InitialPoint(r0, v0, q0, prior_terms.reshape(1, N_ACIP),
                             np.zeros(layout.full_n - layout.bias_offset))
    w, f = data_for(prior.terms[0])
    nom = integrate(inputs.t, w, f, r0, v0, q0.as_quat(scalar_first=True), frames,
                    gravity_degree=options.gravity_degree)
    C_e = Rotation.from_quat(nom.q[epoch_index], scalar_first=True).as_matrix()
    Qs = process_noise(inputs.t[epoch_index], C_e, nom.a_sf[epoch_index], S, 9, layout)
    gaps = bridge_covariance(acip, inputs.clock_offset_s, options, nom)
    if gaps:                                            # the guessed data's error
        Qs = Qs + gap_process_noise(gaps, nom, epoch_index, layout)
    sol = smooth_iterated(prior, nom, w, f, data_for, rows_at, P0, Qs, setup, layout, options, frames)
    return _result(options, layout, inputs, epoch_index, sol, setup.residuals(sol), calibration)


def piecewise_nominal(t, w, f, epoch_index, r_e, v_e, R_e, frames, gravity_degree):
    """The nominal restarted at every epoch from (r_e, v_e, R_e) (the previous smoothed
    trajectory) and the defects u_e (E, 9): the piece ending at epoch e minus the state it
    restarts from there ([δr, δv, δθ], C = exp([δθ×])·C)."""
    from estimator.strapdown import Nominal
    n = len(t)
    r, v, q, a = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3))
    u = np.zeros((len(epoch_index), 9))
    q_e = R_e.as_quat(scalar_first=True)
    for e in range(len(epoch_index) - 1):
        i0, i1 = int(epoch_index[e]), int(epoch_index[e + 1])
        piece = integrate(t[i0:i1 + 1], w[i0:i1 + 1], f[i0:i1 + 1], r_e[e], v_e[e], q_e[e], frames,
                          gravity_degree=gravity_degree)
        r[i0:i1], v[i0:i1], q[i0:i1], a[i0:i1] = piece.r[:-1], piece.v[:-1], piece.q[:-1], piece.a_sf[:-1]
        u[e + 1, 0:3] = piece.r[-1] - r_e[e + 1]
        u[e + 1, 3:6] = piece.v[-1] - v_e[e + 1]
        u[e + 1, 6:9] = (Rotation.from_quat(piece.q[-1], scalar_first=True) * R_e[e + 1].inv()).as_rotvec()
    k = int(epoch_index[-1])
    r[k], v[k], q[k] = r_e[-1], v_e[-1], q_e[-1]
    a[k] = R_e[-1].apply(np.asarray(f)[k])
    return Nominal(t=t, r=r, v=v, q=q, a_sf=a, f_platform=np.asarray(f)), u


def rts_with_input(Xs, Ps, Fs, Qs, U):
    """Rauch–Tung–Striebel smoother for x_e = Φ_e x_{e−1} + u_e + w (filterpy's
    ``rts_smoother`` has no input term): x̂_e = x_e + K_e (x̂_{e+1} − Φ x_e − u_{e+1}),
    K_e = P_e Φᵀ P⁻¹_{e+1|e}, P̂_e = P_e + K (P̂_{e+1} − P_{e+1|e}) Kᵀ."""
    xs, Pss = Xs.copy(), Ps.copy()
    for e in range(len(Xs) - 2, -1, -1):
        F = Fs[e + 1]
        Pp = F @ Ps[e] @ F.T + Qs[e + 1]
        K = np.linalg.solve(Pp.T, (Ps[e] @ F.T).T).T
        xs[e] = Xs[e] + K @ (xs[e + 1] - F @ Xs[e] - U[e + 1][:, None])
        Pss[e] = Ps[e] + K @ (Pss[e + 1] - Pp) @ K.T
        Pss[e] = 0.5 * (Pss[e] + Pss[e].T)
    return xs, Pss


def smooth_iterated(prior, nom, w, f, data_for, rows_at, P0, Qs, setup, layout, options, frames):
    """The iterated extended Kalman smoother (Bell 1994): each iteration linearizes about
    the previous smoothed trajectory (the nominal restarted at every epoch from it, the
    defects the filter's known inputs), so the process noise — here km and tenths of a degree
    of structural-mode and noise random walk — moves the linearization point too (the
    initial-point iteration of :func:`estimator.iteration.iterate` can only move t0). Stops when
    every epoch's correction is below ``convergence_sigma`` of its σ."""
    from estimator import filter as flt
    from estimator.iteration import IterationResult, forward_pass
    idx = layout.full_index
    epoch_index = setup.epoch_index
    E = len(epoch_index)
    nav = np.flatnonzero(idx < N_NAV)
    terms = prior.terms[0].copy()
    bias = prior.bias.copy()
    U = np.zeros((E, len(idx)))
    postfit_reject = np.zeros(len(setup.sigma), bool)
    history, converged = [], False
    for iteration in range(1, options.max_iterations + 1):
        Phi_nn, Phi_ne = transition(nom, w, f, epoch_index, frames, max_step_s=options.transition_step_s,
                                    gravity_degree=options.gravity_degree)
        Fs = flt._full_transitions(Phi_nn, Phi_ne, layout)
        y_pre, H = rows_at(nom, bias)
        full0 = np.concatenate([prior.r0 - nom.r[0], prior.v0 - nom.v[0],
                                (prior.R0 * Rotation.from_quat(nom.q[0], scalar_first=True).inv()).as_rotvec(),
                                prior.terms[0] - terms, prior.bias - bias])
        x0 = full0[idx]
        kf, Xs, Ps, innov, nis, accepted, reason = forward_pass(
            x0, P0, Fs, Qs, y_pre, H, setup.sigma, setup.row_epoch, postfit_reject, options,
            [layout.position(i) for i in range(3)], inputs=U, consider=layout.consider)
        xs, Pss = rts_with_input(Xs, Ps, Fs, Qs, U)
        xs[:, layout.consider] = 0.0        # considered: never corrected (as estimator.iteration)
        sd = np.sqrt(np.einsum("eii->ei", Pss))
        ratio = float(np.max(np.abs(xs[:, :, 0]) / sd))
        postfit = y_pre - np.einsum("ri,ri->r", H, xs[setup.row_epoch, :, 0])
        history.append({"iteration": iteration, "max_correction_sigma": ratio,
                        "accepted": int(accepted.sum())})
        if ratio < options.convergence_sigma or iteration == options.max_iterations:
            converged = ratio < options.convergence_sigma
            break
        # the new linearization point: the smoothed trajectory and terms
        full = np.zeros((E, layout.full_n))
        full[:, idx] = xs[:, :, 0]
        terms = terms + full[0, N_NAV:N_NAV + N_ACIP]
        bias = bias + full[0, layout.bias_offset:]
        R_e = Rotation.from_rotvec(full[:, 6:9]) * Rotation.from_quat(nom.q[epoch_index], scalar_first=True)
        w, f = data_for(terms)
        nom, u = piecewise_nominal(nom.t, w, f, epoch_index, nom.r[epoch_index] + full[:, 0:3],
                                   nom.v[epoch_index] + full[:, 3:6], R_e, frames, options.gravity_degree)
        U = np.zeros((E, len(idx)))
        U[:, nav] = u[:, idx[nav]]
        postfit_reject = np.abs(postfit) > options.gate_sigma * setup.sigma
        postfit_reject &= accepted | (reason == "post-fit")
    point = flt.InitialPoint(nom.r[0], nom.v[0], Rotation.from_quat(nom.q[0], scalar_first=True),
                             terms.reshape(1, N_ACIP), bias)
    return IterationResult(point, (nom, w, f), Xs, Ps, xs, Pss, innov, nis, postfit, accepted, reason,
                           iteration, converged, history)



def acip_layout(options, n_stations: int, range_stations, row_stations=(), row_kinds=()):
    """The state layout: δr, δv, δθ, the 18 ACIP terms (those with σ > 0), then the hybrid's
    range biases and station parameters (:func:`estimator.filter.build_layout` with no IMU
    block, shifted past the ACIP terms; its consider positions likewise)."""
    from estimator.filter import StateLayout, build_layout
    base = build_layout(options, n_stations, range_stations, (), row_stations, row_kinds)
    names = list(base.names[:N_NAV])
    full = list(base.full_index[:N_NAV])
    sig = stated_sigmas(options)
    for b, name in enumerate(ACIP_TERMS):
        for k, a in enumerate("xyz"):
            if sig[3 * b + k] > 0.0:
                names.append(f"{name}_{a}")
                full.append(N_NAV + 3 * b + k)
    shift = len(names) - N_NAV
    names += base.names[N_NAV:]
    full += [int(i) + N_ACIP for i in base.full_index[N_NAV:]]
    return StateLayout(tuple(names), np.asarray(full, int), n_stations, base.bias_stations, (0,),
                       terms_per_unit=N_ACIP, consider=np.asarray(base.consider, int) + shift)


def _result(options, layout, inputs, epoch_index, sol, residuals, calibration) -> Estimate:
    """States on the epochs: nominal ⊕ corrections; the ACIP terms with their σ."""
    nominal = sol.state[0]
    idx = layout.full_index
    full_n = layout.full_n
    E = len(epoch_index)
    R_nom = Rotation.from_quat(nominal.q[epoch_index], scalar_first=True)

    def history_of(X, P) -> StateHistory:
        full_x = np.zeros((E, full_n))
        full_x[:, idx] = X[:, :, 0]
        R_b = Rotation.from_rotvec(full_x[:, 6:9]) * R_nom
        return StateHistory(r_m50=nominal.r[epoch_index] + full_x[:, 0:3],
                            v_m50=nominal.v[epoch_index] + full_x[:, 3:6],
                            q_m50_body=R_b.as_quat(scalar_first=True), P=StateHistory.navigation_block(P, idx))

    smoothed = history_of(sol.xs, sol.Pss)
    filtered = history_of(sol.Xs, sol.Ps)
    full_x0 = np.zeros(full_n)
    full_x0[idx] = sol.xs[0, :, 0]
    full_P0 = np.zeros((full_n, full_n))
    full_P0[idx[:, None], idx[None, :]] = sol.Pss[0]
    sd = np.sqrt(np.diag(full_P0))
    terms = {}
    for b, name in enumerate(ACIP_TERMS):
        sl = slice(N_NAV + 3 * b, N_NAV + 3 * b + 3)
        terms[name] = (sol.point.terms[0, 3 * b:3 * b + 3] + full_x0[sl], sd[sl])
    if calibration is not None:
        csd = np.sqrt(np.diag(calibration.covariance))
        for b, name in enumerate(ACIP_TERMS):
            terms[f"{name}_calibration"] = (calibration.mean[3 * b:3 * b + 3], csd[3 * b:3 * b + 3])
    nb = layout.n_stations
    opts = options.model_dump(mode="json")
    opts["acip_clock_offset_s_applied"] = inputs.clock_offset_s
    if calibration is not None:
        opts["acip_calibration_window_applied_s"] = list(calibration.window_s)
    return Estimate(formulation="strapdown_acip", t=nominal.t[epoch_index], smoothed=smoothed,
                    filtered=filtered, terms=terms, terms_unit=0, terms_by_unit={},
                    range_bias_m=(sol.point.bias + full_x0[layout.bias_offset:])[:nb],
                    range_bias_sigma_m=sd[layout.bias_offset:layout.bias_offset + nb],
                    station_parameters=(sol.point.bias + full_x0[layout.bias_offset:])[nb:].reshape(nb, stpar.N_PARAM),
                    station_parameters_sigma=sd[layout.param_offset:].reshape(nb, stpar.N_PARAM),
                    residuals=residuals, iterations=sol.iterations, converged=sol.converged,
                    history=sol.history, options_json=json.dumps(opts))
