"""Tropospheric refraction of a radar ray, by ray tracing through an exponential profile.

The world's troposphere (deliberately not the closed form the estimator corrects with,
``estimator.troposphere``): a spherically stratified refractivity about the station,

    n(r) = 1 + 1e-6 · N_s · exp(−(r − R)/H),    R = station's radius of curvature + height,

(ITU-R P.453-14 §2: N0 = 315, h0 = 7.35 km, the mean reference atmosphere). A ray leaving
the station at the apparent elevation E_a keeps Bouguer's invariant n·r·cos θ = n_s·R·cos E_a
(Snell's law in spherical layers; Born & Wolf §3.2.2), so along it

    dφ/dr = c / (r·√(n²r² − c²)),      dL/dr = n²·r / √(n²r² − c²),     c = n_s·R·cos E_a

(φ the central angle, L the optical — for a non-dispersive troposphere also the group —
path). For each row the apparent elevation is solved (secant iteration) so that the ray
reaches the target's radius at the target's central angle; the range error is
L − ρ (ρ the straight-line range), the elevation error E_a − E_g. Azimuth is unchanged
(spherical symmetry). Quadrature: Gauss–Legendre in u with r = R + (r_t − R)·u²
(no singularity for E_a > 0; nodes cluster near the station where the refractivity is);
the vacuum path over the same nodes is subtracted so the delay keeps its digits. The
tests compare it with an ODE integration of the ray (scipy.integrate) and with the
high-elevation closed forms.
"""

from __future__ import annotations

import numpy as np

N_NODES = 96
_U, _W = np.polynomial.legendre.leggauss(N_NODES)
_U = 0.5 * (_U + 1.0)          # on [0, 1]
_W = 0.5 * _W


def _paths(R, n_s, N_s, H, r_t, E_a):
    """Central angle φ(r_t) and optical-minus-vacuum path for rays of apparent elevation E_a,
    and the vacuum straight-line length over the same nodes (arrays of rows)."""
    span = (r_t - R)[:, None]
    r = R[:, None] + span * _U[None, :] ** 2
    dr = 2.0 * span * _U[None, :] * _W[None, :]
    n = 1.0 + 1e-6 * N_s[:, None] * np.exp(-(r - R[:, None]) / H[:, None])
    c = (n_s * R * np.cos(E_a))[:, None]
    root = np.sqrt(np.maximum(n * n * r * r - c * c, 1e-300))
    phi = np.sum(c / (r * root) * dr, axis=1)
    L = np.sum(n * n * r / root * dr, axis=1)
    return phi, L


def trace(R, N_s, H, rho, E_g, iterations: int = 8):
    """Range error (m) and elevation error (rad) of rows seen from stations of radius R (m).

    R, N_s (N units), H (m), rho (geometric range, m), E_g (geometric elevation, rad) are
    arrays of equal length (one per row). Returns (delay L − ρ, E_a − E_g)."""
    R, N_s, H, rho, E_g = (np.asarray(x, float) for x in np.broadcast_arrays(R, N_s, H, rho, E_g))
    if R.size == 0:
        return np.zeros(0), np.zeros(0)
    r_t = np.sqrt(R * R + rho * rho + 2.0 * R * rho * np.sin(E_g))
    phi_t = np.arctan2(rho * np.cos(E_g), R + rho * np.sin(E_g))
    n_s = 1.0 + 1e-6 * N_s
    # secant on E_a: start at the flat-earth bending and 10 % more
    e0 = E_g + 1e-6 * N_s / np.tan(np.maximum(E_g, 0.02)) * 0.5
    e1 = e0 + 1e-5
    f0 = _paths(R, n_s, N_s, H, r_t, e0)[0] - phi_t
    f1 = _paths(R, n_s, N_s, H, r_t, e1)[0] - phi_t
    for _ in range(iterations):
        denom = np.where(f1 != f0, f1 - f0, 1.0)
        e2 = np.where(f1 != f0, e1 - f1 * (e1 - e0) / denom, e1)
        e0, f0 = e1, f1
        e1 = e2
        f1 = _paths(R, n_s, N_s, H, r_t, e1)[0] - phi_t
        if np.max(np.abs(e1 - e0)) < 1e-12:
            break
    _, L = _paths(R, n_s, N_s, H, r_t, e1)
    return L - rho, e1 - E_g
