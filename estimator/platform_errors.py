"""Platform error terms beyond Table 1 as optional filter states (issue 17): modelled
(estimated), considered (Schmidt) or ignored, each switched in ``estimate``.

Per IMU unit, in this order (:data:`NAMES`), platform axes, SI:

    accel_nonorthogonality_ij  (6)  accelerometer i's input axis leaning toward platform axis
                                    j (rad): it senses g = (I + N)·f  (ij = xy xz yx yz zx zy)
    accel_scale_asymmetry_i    (3)  sign-dependent scale factor: (1 + s + a·sign f)·f (1)
    gyro_markov_i              (3)  first-order Gauss–Markov drift m (rad/s) beside the
                                    constant bias: ṁ = −m/τ + w, stationary σ

The first nine are constants, the drift decays by φ = exp(−Δt/τ) per epoch with process
noise σ²(1 − φ²) (Gelb, *Applied Optimal Estimation*, 1974, §4.6). Their error dynamics
(δ = true − estimate, C = C_M50_P, f = f_P the nominal's platform-axis specific force)::

    δv̇ = −C·(δN·f) − C·(δa∘|f|)           δθ̇ = C·δm

are integrated here per filter epoch by the trapezoid over the epoch's end samples,
Φ_nx(e) = ½Δt·(Φ_nn(e)·F(t_{e−1}) + F(t_e)·φ(e)), beside the navigation block the
strapdown transition gives. The estimated values p̂ (the iteration's point) are removed
from the body data the nominal is integrated from (:func:`corrected_inputs`), as the
mechanization removes Table 1's terms: the nominal is re-linearized about them. (Carried
instead as a linear offset S(e)·p̂ of a nominal without them, 10″ over 30 min of 1–2 g
puts the nominal hundreds of metres from the vehicle and the rows' Jacobians with it: the
default world's BET was 18 % overconfident on the tracked arc.)

``consider``: in P with their prior and cross-covariances, never corrected (Schmidt 1966;
Bierman 1977, §VIII), so the reported σ includes them.

The told σ is what the scenario states (``prior_…``; unset: the sensors section), never a
draw; σ = 0 or ``ignore``: not a state.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field
from scipy.spatial.transform import Rotation

ARCSEC = math.pi / (180.0 * 3600.0)
DEG_H = math.pi / (180.0 * 3600.0)
NONORTHOGONALITY = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))
NAMES = (*(f"accel_nonorthogonality_{'xyz'[i]}{'xyz'[j]}" for i, j in NONORTHOGONALITY),
         *(f"accel_scale_asymmetry_{a}" for a in "xyz"), *(f"gyro_markov_{a}" for a in "xyz"))
N_UNIT = len(NAMES)
GROUPS = {"accel_nonorthogonality": slice(0, 6), "accel_scale_asymmetry": slice(6, 9),
          "gyro_markov_drift": slice(9, 12)}
"""Switch name (``estimate.<name>``) → its states within a unit's block."""
MARKOV = GROUPS["gyro_markov_drift"]
Mode = Literal["model", "consider", "ignore"]


class PlatformErrorOptions(BaseModel):
    """The ``estimate`` fields of these terms (a base of :class:`estimator.filter.EstimatorOptions`)."""

    accel_nonorthogonality: Mode | None = Field(None, description="accelerometer non-orthogonality "
                                                "(six angles per unit): estimated, considered or ignored")
    prior_accel_nonorthogonality_arcsec: float | None = Field(None, ge=0.0, description="its told 1σ per angle")
    accel_scale_asymmetry: Mode | None = Field(None, description="sign-dependent accelerometer scale factor")
    prior_accel_scale_asymmetry_ppm: float | None = Field(None, ge=0.0, description="its told 1σ per axis")
    gyro_markov_drift: Mode | None = Field(None, description="first-order Gauss–Markov gyro drift")
    gyro_markov_sigma_deg_h: float | None = Field(None, ge=0.0, description="its told stationary 1σ per axis")
    gyro_markov_tau_s: float | None = Field(None, gt=0.0, description="its told correlation time")


SENSOR_DEFAULTS = {"accel_nonorthogonality": "model", "prior_accel_nonorthogonality_arcsec": 0.0,
                   "accel_scale_asymmetry": "model", "prior_accel_scale_asymmetry_ppm": 0.0,
                   "gyro_markov_drift": "model", "gyro_markov_sigma_deg_h": 0.0, "gyro_markov_tau_s": 3600.0}
"""Flight data with no better knowledge: the terms are not states (σ 0), as the station states."""


def sigmas(options) -> np.ndarray:
    """(N_UNIT,) told 1σ of a unit's states, SI (0: not a state: σ 0 or ``ignore``)."""
    out = np.concatenate([np.full(6, options.prior_accel_nonorthogonality_arcsec * ARCSEC),
                          np.full(3, options.prior_accel_scale_asymmetry_ppm * 1e-6),
                          np.full(3, options.gyro_markov_sigma_deg_h * DEG_H)])
    for name, sl in GROUPS.items():
        if getattr(options, name) == "ignore":
            out[sl] = 0.0
    return out


def considered(options) -> np.ndarray:
    """(N_UNIT,) bool: the states kept as consider parameters."""
    out = np.zeros(N_UNIT, bool)
    for name, sl in GROUPS.items():
        out[sl] = getattr(options, name) == "consider"
    return out


def layout_entries(options, units: tuple[int, ...], start: int) -> list[tuple[str, int, bool]]:
    """(name, full index, consider) of every active state; unit u's block at ``start + N_UNIT·u``."""
    sig, cons = sigmas(options), considered(options)
    out = []
    for u, unit in enumerate(units):
        for k, name in enumerate(NAMES):
            if sig[k] > 0.0:
                out.append((name if len(units) == 1 else f"{name}_imu{unit}", start + N_UNIT * u + k, bool(cons[k])))
    return out


def prior_variances(options, n_units: int) -> np.ndarray:
    """(N_UNIT·U,) a-priori variances (the Gauss–Markov drift at its stationary σ²)."""
    return np.tile(sigmas(options) ** 2, n_units)


def decay(t_epoch: np.ndarray, options) -> np.ndarray:
    """(E, N_UNIT) φ per epoch (from e−1 to e): 1 for the constants, exp(−Δt/τ) for the drift."""
    dt = np.diff(t_epoch, prepend=t_epoch[0])
    out = np.ones((len(t_epoch), N_UNIT))
    out[:, MARKOV] = np.exp(-dt / options.gyro_markov_tau_s)[:, None]
    return out


def _block(layout):
    """Active positions and their local column (in the extras' full block) of the extra states."""
    start = layout.extra_offset
    pos = np.flatnonzero(layout.full_index >= start)
    return pos, layout.full_index[pos] - start


def add_process_noise(Qs: np.ndarray, t_epoch: np.ndarray, layout, options) -> np.ndarray:
    """Qs with the drift's σ²(1 − φ²) on its diagonal (in place; Q[0] stays 0)."""
    pos, local = _block(layout)
    if len(pos):
        phi = np.tile(decay(t_epoch, options), (1, len(layout.units)))[:, local]
        var = np.tile(sigmas(options) ** 2, len(layout.units))[local]
        Qs[:, pos, pos] += var[None, :] * (1.0 - phi ** 2)
    return Qs


def force_partials(f_platform: np.ndarray, C_mp: np.ndarray) -> np.ndarray:
    """(K, 9, N_UNIT) ∂[δṙ, δv̇, δθ̇]/∂p at K samples of one unit from f_P (K, 3) and C_M50_P (K, 3, 3)."""
    K = len(f_platform)
    F = np.zeros((K, 9, N_UNIT))
    for k, (i, j) in enumerate(NONORTHOGONALITY):
        F[:, 3:6, k] = -C_mp[:, :, i] * f_platform[:, j, None]
    for i in range(3):
        F[:, 3:6, 6 + i] = -C_mp[:, :, i] * np.abs(f_platform[:, i, None])
        F[:, 6:9, 9 + i] = C_mp[:, :, i]
    return F


def transitions(Phi: np.ndarray, Phi_nn: np.ndarray, nominal, C_mps: np.ndarray, epoch_index: np.ndarray,
                unit_index: np.ndarray, layout, options) -> np.ndarray:
    """The active Φ (E, n, n) with the extras' navigation columns Φ_nx and their decay."""
    U = len(layout.units)
    t_e = nominal.t[epoch_index]
    units = np.asarray(unit_index, int)[epoch_index]
    F = np.zeros((len(epoch_index), 9, N_UNIT * U))
    for u in range(U):
        at = units == u
        if at.any():
            i = epoch_index[at]
            F[at, :, N_UNIT * u:N_UNIT * (u + 1)] = force_partials(nominal.f_platform[i],
                                                                 np.broadcast_to(C_mps[u], (len(i), 3, 3)))
    phi = np.tile(decay(t_e, options), (1, U))
    dt = np.diff(t_e, prepend=t_e[0])
    Phi_nx = np.zeros_like(F)
    Phi_nx[1:] = 0.5 * dt[1:, None, None] * (Phi_nn[1:] @ F[:-1] + F[1:] * phi[1:, None, :])
    pos, local = _block(layout)
    if len(pos):
        nav = np.flatnonzero(layout.full_index < 9)
        Phi[:, nav[:, None], pos[None, :]] = Phi_nx[:, layout.full_index[nav]][:, :, local]
        Phi[:, pos, pos] = phi[:, local]
    return Phi


def sensitivity(Phi: np.ndarray, layout) -> np.ndarray:
    """(E, n_nav, k) the navigation error at each epoch per unit of the k active extras at t0,
    from the active Φ: S(e) = Φ_nn(e)·S(e−1) + Φ_nx(e)·D(e−1), D(e) = φ(e)·D(e−1) (what
    :func:`transitions` tells the filter, for checks against an integration)."""
    pos, _ = _block(layout)
    nav = np.flatnonzero(layout.full_index < 9)
    S = np.zeros((len(Phi), len(nav), len(pos)))
    D = np.ones(len(pos))
    for e in range(1, len(Phi)):
        S[e] = Phi[e][np.ix_(nav, nav)] @ S[e - 1] + Phi[e][np.ix_(nav, pos)] * D
        D = D * Phi[e][pos, pos]
    return S


def corrected_inputs(w_x: np.ndarray, f_x: np.ndarray, t: np.ndarray, q_m50_x: np.ndarray,
                     C_mps: np.ndarray, unit_index: np.ndarray, layout, bias: np.ndarray, options):
    """The body data with the point's platform-error values removed (what the nominal is
    integrated from): f_P = C_P_X·f_x, f_x − C_X_P·(N̂·f_P + â∘|f_P|), w_x + C_X_P·m̂(t) with
    m̂(t) = m̂(t0)·exp(−(t − t0)/τ) — the inverse of the sensing (I + N)·f, (1 + a·sign f)·f
    and the drift, to first order in the terms. C_X_P from ``q_m50_x`` (the previous
    nominal's attitude; the lag is second order and vanishes as the iteration converges)
    and ``C_mps`` (U, 3, 3) per unit. The inputs themselves when every value is zero."""
    U = len(layout.units)
    p = values(layout, bias).reshape(U, N_UNIT)
    if not np.any(p):
        return w_x, f_x
    unit = np.asarray(unit_index, int)
    C_m50_x = Rotation.from_quat(q_m50_x, scalar_first=True).as_matrix()
    C_p_x = np.einsum("uji,njk->unik", np.asarray(C_mps, float), C_m50_x)[unit, np.arange(len(t))]
    f_P = np.einsum("nij,nj->ni", C_p_x, f_x)
    N = np.zeros((U, 3, 3))
    for k, (i, j) in enumerate(NONORTHOGONALITY):
        N[:, i, j] = p[:, k]
    error_P = np.einsum("nij,nj->ni", N[unit], f_P) + p[unit, 6:9] * np.abs(f_P)
    drift_P = p[unit, 9:12] * np.exp(-(np.asarray(t, float) - t[0]) / options.gyro_markov_tau_s)[:, None]
    to_x = np.transpose(C_p_x, (0, 2, 1))
    return (w_x + np.einsum("nij,nj->ni", to_x, drift_P), f_x - np.einsum("nij,nj->ni", to_x, error_P))


def values(layout, bias: np.ndarray) -> np.ndarray:
    """(N_UNIT·U,) the point's values of the extras (from its bias-and-parameter vector)."""
    start = layout.extra_offset - layout.bias_offset
    return np.asarray(bias[start:start + N_UNIT * len(layout.units)], float)


def estimates(layout, bias: np.ndarray, full_x0: np.ndarray, sd: np.ndarray, u: int) -> dict:
    """Unit block u's active groups: ``{group: (value, σ)}`` SI (the drift at t0)."""
    start = layout.extra_offset + N_UNIT * u
    present = set((layout.full_index[(layout.full_index >= start) & (layout.full_index < start + N_UNIT)]
                   - start).tolist())
    value = values(layout, bias)[N_UNIT * u:N_UNIT * (u + 1)] + full_x0[start:start + N_UNIT]
    sig = sd[start:start + N_UNIT]
    return {name: (value[sl], sig[sl]) for name, sl in GROUPS.items()
            if set(range(sl.start, sl.stop)) <= present}
