"""Light-time measurement modifier: round-trip range and range rate, angles at reception.

A row tagged t_R (reception) saw the vehicle at the bounce time t_B = t_R − τ_d, the signal
having left the station at t_T = t_B − τ_u (Moyer, *Formulation for Observed and Computed
Values of Deep Space Network Data Types*, JPL 2000, §8: the round-trip light-time
solution; Orekit's ``RangeModifier``/light-time handling). In M50, with the station carried
by the Earth's rotation, R_s(t) = C_M50_ECEF(t)·r_s, V_s = ω × R_s:

    τ_d = |r(t_R − τ_d) − R_s(t_R)| / c,   τ_u = |r(t_B) − R_s(t_B − τ_u)| / c   (fixed point)
    ρ   = c·(τ_d + τ_u) / 2
    ρ̇_d = u_d·(v_B − V_s(t_R)) / (1 + u_d·v_B/c)
    ρ̇_u = b·u_u·(v_B − V_s(t_T)) / (1 − u_u·V_s(t_T)/c),   b = dt_B/dt_R = 1 − ρ̇_d/c
    ρ̇   = (ρ̇_d + ρ̇_u) / 2
    angles: the down-leg line of sight r(t_B) − R_s(t_R), in the station frame at t_R

The vehicle is carried from the row's state (r, v, a at t_R) to t_B by a second-order
Taylor step (|τ| ≤ 5 ms). The Jacobian stays the geometric one (its change is O(v/c)).
"""

from __future__ import annotations

import numpy as np

from estimator import measurements as meas
from estimator.frames import OMEGA_EARTH_RAD_S

C_LIGHT = 299_792_458.0


def predict(kinds, stations, t_R, r_m50, v_m50, a_m50, geometry, frames) -> np.ndarray:
    """h(x) with light time for rows of mixed kinds (M50 state at the reception time)."""
    kinds = np.asarray(kinds, dtype=str)
    t_R = np.asarray(t_R, float)
    r, v, a = (np.atleast_2d(np.asarray(x, float)) for x in (r_m50, v_m50, a_m50))
    r_s = geometry.r_ecef[np.asarray(stations, int)]
    C_R = frames.C_m50_ecef(t_R)
    w = OMEGA_EARTH_RAD_S * frames.spin_axis_m50
    R_R = C_R.apply(r_s)
    tau_d = np.zeros(len(t_R))
    for _ in range(3):
        r_B = r - v * tau_d[:, None] + 0.5 * a * tau_d[:, None] ** 2
        tau_d = np.linalg.norm(r_B - R_R, axis=1) / C_LIGHT
    r_B = r - v * tau_d[:, None] + 0.5 * a * tau_d[:, None] ** 2
    v_B = v - a * tau_d[:, None]
    tau_u = tau_d.copy()
    for _ in range(2):
        R_T = frames.C_m50_ecef(t_R - tau_d - tau_u).apply(r_s)
        tau_u = np.linalg.norm(r_B - R_T, axis=1) / C_LIGHT
    out = np.empty(len(kinds))
    is_range = kinds == "range"
    out[is_range] = 0.5 * C_LIGHT * (tau_d + tau_u)[is_range]
    rate = kinds == "range_rate"
    if rate.any():
        V_R = np.cross(w, R_R)
        V_T = np.cross(w, R_T)
        u_d = (r_B - R_R) / np.linalg.norm(r_B - R_R, axis=1, keepdims=True)
        u_u = (r_B - R_T) / np.linalg.norm(r_B - R_T, axis=1, keepdims=True)
        dot = lambda x, y: np.einsum("ni,ni->n", x, y)   # noqa: E731
        rd = dot(u_d, v_B - V_R) / (1.0 + dot(u_d, v_B) / C_LIGHT)
        b = 1.0 - rd / C_LIGHT
        ru = b * dot(u_u, v_B - V_T) / (1.0 - dot(u_u, V_T) / C_LIGHT)
        out[rate] = 0.5 * (rd + ru)[rate]
    ang = ~(is_range | rate)
    if ang.any():
        r_app = C_R[np.flatnonzero(ang)].inv().apply(r_B[ang])
        out[ang] = meas.predict(kinds[ang], np.asarray(stations, int)[ang], r_app, np.zeros_like(r_app), geometry)
    return out
