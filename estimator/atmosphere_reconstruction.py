"""The inverse of the air data: the atmosphere from the measured drag with the vehicle's
aerodynamic database known (planetary-entry practice; DESIGN.md).

    ρ = 2 m f_D / (C_D(α, M) |v_air|² S)            f_D = −f_xw, the drag specific force
    p(h_k+1) = p(h_k) + ½(ρ_k g_k + ρ_k+1 g_k+1)(h_k − h_k+1)   hydrostatic, trapezoidal,
                                                     down the BET altitude from the start
    T = p / (ρ R),  M = |v_air| / √(γ R T)          iterated until M no longer changes

g(h) = g0 (r0 / (r0 + h))² (U.S. Standard Atmosphere 1976, eq. 17: the gravity its
hydrostatics use, r0 = 6 356 766 m). The integration starts at the first sample whose
drag reaches ``start_drag_mps2`` (below it the drag is mostly accelerometer noise), from
the source atmosphere's pressure there — its error decays relatively as p grows
downward. Before the start p and T are NaN; Mach there is the source's.

σ: of ρ by the caller's linear propagation; of p the start value's (the source's stated
density σ, relatively) plus ∫ σ_ρ g |dh| (errors of ρ taken fully correlated: they are
dominated by slowly varying BET and accelerometer errors); of T,
(σ_T/T)² = (σ_p/p)² + (σ_ρ/ρ)².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimator.aerodynamics import wind_axes
from estimator.atmosphere import GAMMA_AIR, R_AIR

G0 = 9.80665
R0_M = 6_356_766.0


def gravity_1976(alt_m) -> np.ndarray:
    """The 1976 standard atmosphere's gravity at geometric altitude (eq. 17)."""
    return G0 * (R0_M / (R0_M + np.asarray(alt_m, float))) ** 2


def drag_density(f_body, alpha, beta, speed, mach, database) -> np.ndarray:
    """ρ = 2 m f_D / (C_D(α, M) V² S) per sample."""
    f_drag = -wind_axes(f_body, alpha, beta)[:, 0]
    cd = database.coefficients(alpha, beta, mach)["CD"]
    return 2.0 * database.mass_kg * f_drag / (cd * speed ** 2 * database.area_m2)


@dataclass
class Reconstruction:
    """ρ, p, T and the Mach they imply (E,); ``start``: index where p, T begin (NaN before)."""

    rho: np.ndarray
    pressure: np.ndarray
    temperature: np.ndarray
    mach: np.ndarray
    start: int
    iterations: int


def reconstruct(alt, speed, alpha, beta, f_body, database, source_pressure, source_mach, *,
                start_drag_mps2: float, max_iterations: int = 30) -> Reconstruction:
    """The atmosphere along a trajectory (time-ordered samples) from its drag (module docstring)."""
    f_drag = -wind_axes(f_body, alpha, beta)[:, 0]
    above = np.flatnonzero(f_drag >= start_drag_mps2)
    n = len(alt)
    mach = np.array(source_mach, float)
    if len(above) == 0:
        nan = np.full(n, np.nan)
        return Reconstruction(drag_density(f_body, alpha, beta, speed, mach, database), nan, nan, mach, n, 0)
    s = int(above[0])
    g = gravity_1976(alt)
    dh = np.diff(alt[s:])
    for it in range(1, max_iterations + 1):
        rho = drag_density(f_body, alpha, beta, speed, mach, database)
        rg = rho[s:] * g[s:]
        p = np.full(n, np.nan)
        p[s:] = source_pressure[s] - np.concatenate([[0.0], np.cumsum(0.5 * (rg[1:] + rg[:-1]) * dh)])
        T = p / (rho * R_AIR)
        new = mach.copy()
        ok = np.isfinite(T) & (T > 0)
        new[ok] = speed[ok] / np.sqrt(GAMMA_AIR * R_AIR * T[ok])
        change = np.max(np.abs(new - mach) / mach)
        mach = new
        if change < 1e-12:
            break
    rho = drag_density(f_body, alpha, beta, speed, mach, database)
    return Reconstruction(rho, p, p / (rho * R_AIR), mach, s, it)


def pressure_temperature_sigma(rec: Reconstruction, alt, rho_sigma, start_density_sigma_rel: float):
    """(σ_p, σ_T) of a :class:`Reconstruction` (module docstring); NaN before the start."""
    s, n = rec.start, len(alt)
    sp = np.full(n, np.nan)
    if s >= n:
        return sp, sp.copy()
    g = gravity_1976(alt)
    sg = np.nan_to_num(rho_sigma[s:]) * g[s:]
    sp[s:] = rec.pressure[s] * start_density_sigma_rel + np.concatenate(
        [[0.0], np.cumsum(0.5 * (sg[1:] + sg[:-1]) * np.abs(np.diff(alt[s:])))])
    st = rec.temperature * np.hypot(sp / rec.pressure, rho_sigma / rec.rho)
    return sp, st
