"""Closed-form tropospheric correction of radar range and elevation from the surface refractivity.

What a trajectory analyst applies (the estimator's measurement modifier; the simulator ray
traces instead, ``sim/sensors/refraction.py``):

* the profile is exponential, N(h) = N_s·exp(−h/H), with the station's surface
  refractivity N_s and the stated scale height H (ITU-R P.453: 7.35 km), or, H unset, the
  CRPL exponential reference atmosphere (Bean & Thayer 1959, NBS Monograph 4; Bean &
  Dutton, *Radio Meteorology*, 1966, §3.6), H fixed by the surface value:
  ΔN = −7.32·exp(0.005577·N_s) per km, H = 1 km / ln(N_s / (N_s + ΔN));
* straight ray in spherical geometry, h(s) ≈ s·sin E + s²/(2R) along the slant range s, so
  the range error (one way) and the elevation error (apparent − geometric, for a target at
  range ρ: a ray bend at s tilts the apparent direction by (1 − s/ρ) of it) are Gaussian
  integrals (with a = sin E·√(R/2H), b = (ρ + R sin E)/√(2RH)):

      ΔR = 1e-6·N_s·I₀,           I₀ = √(πRH/2)·[erfcx(a) − e^{a²−b²}·erfcx(b)]
      ε  = 1e-6·N_s·cos E / H · (I₀ − I₁/ρ),   I₁ = RH·(1 − e^{−h(ρ)/H}) − R sin E · I₀

  At high elevation and a target above the troposphere they reduce to the textbook
  ΔR = 1e-6·N_s·H / sin E and ε = 1e-6·N_s·cot E (Bean & Dutton eq. 3.64 form).

* the ray's curvature, to second order in N (Fermat's principle): the ray leaves at
  E + ε, rises above the chord by δh(s) = ∫₀ˢ θ and meets it at the target, θ(s) = ε − τ(s)
  its angle to the chord, τ(s) = 1e-6·N_s·cos E/H·I₀(s) the straight-ray bending
  accumulated to s and ε = (1/ρ)∫₀^ρ τ its mean. Lifting the ray by δh lowers the
  refractivity it crosses by −∫(N/H)·δh = −∫θ² (by parts, δh(0) = δh(ρ) = 0); its extra
  length is +½∫θ². So

      ΔR = 1e-6·N_s·I₀(ρ) − ½·∫₀^ρ (τ(s) − ε)² ds        (straight ray at the geometric E),

  the integral by Gauss–Legendre over s = ρ·u² (nodes where τ changes, near the station).
  The elevation error is the straight-ray ε along the mean ray elevation E + ε₀/2 (ε₀ the
  first bending: the ray leaves at E + ε and meets the target near E). Against the world's
  ray trace (same profile) this leaves ≤ 0.05 % of the bending and ≤ 0.15 % (6 cm) of the
  delay over 2–40°, 50–700 km (the straight ray alone at E + ε/2 left 2 % of the delay,
  −0.9 m at 2°, 600 km: the first rows of every pass).

The correction is computed at the geometric elevation of the predicted line of sight.
Neglected (the residual the world carries): higher orders of the curvature, the day's
departure of N_s from the value told (estimated per station as relative scale states,
``estimator.station_parameters``).
"""

from __future__ import annotations

import numpy as np
from scipy.special import erfcx


def station_radius(lat_rad, alt_m) -> np.ndarray:
    """Radius (m) of the local sphere the refractivity is stratified about: the Gaussian
    radius of curvature √(M·N) of WGS-84 at the geodetic latitude, plus the height."""
    from estimator.frames import WGS84
    a, b = WGS84.semimajor_axis, WGS84.semiminor_axis
    e2 = 1.0 - (b / a) ** 2
    w = 1.0 - e2 * np.sin(np.asarray(lat_rad, float)) ** 2
    return np.sqrt(a * (1.0 - e2) / w ** 1.5 * a / np.sqrt(w)) + np.asarray(alt_m, float)


def crpl_scale_height_m(N_s) -> np.ndarray:
    """Scale height (m) of the CRPL exponential reference atmosphere for surface refractivity N_s."""
    N_s = np.asarray(N_s, float)
    dN = -7.32 * np.exp(0.005577 * N_s)
    return 1000.0 / np.log(N_s / (N_s + dN))


def _partial_path(R, H, s, sE):
    """I₀(s) = ∫₀ˢ exp(−h(s′)/H) ds′ along the straight ray, h ≈ s′·sin E + s′²/(2R)."""
    a = sE * np.sqrt(R / (2.0 * H))
    b = (s + R * sE) / np.sqrt(2.0 * R * H)
    return np.sqrt(np.pi * R * H / 2.0) * (erfcx(a) - np.exp(a * a - b * b) * erfcx(b))


def _straight_ray(N_s, R, H, rho, E):
    """(∫N ds along the chord, mean straight-ray bending ε) at elevation E."""
    sE = np.sin(E)
    I0 = _partial_path(R, H, rho, sE)
    h_rho = rho * sE + rho * rho / (2.0 * R)
    I1 = R * H * (-np.expm1(-h_rho / H)) - R * sE * I0
    return 1e-6 * N_s * I0, 1e-6 * N_s * np.cos(E) / H * (I0 - I1 / rho)


CURVATURE_NODES = 32
_U, _W = np.polynomial.legendre.leggauss(CURVATURE_NODES)
_U, _W = 0.5 * (_U + 1.0), 0.5 * _W


def _curvature_shortening(N_s, R, H, rho, E):
    """½·∫₀^ρ (τ(s) − ε)² ds (module docstring), Gauss–Legendre over s = ρ·u²."""
    s = rho[:, None] * _U[None, :] ** 2
    ds = (2.0 * rho)[:, None] * (_U * _W)[None, :]
    tau = (1e-6 * N_s * np.cos(E) / H)[:, None] * _partial_path(R[:, None], H[:, None], s, np.sin(E)[:, None])
    mean = np.sum(tau * ds, axis=1) / rho
    return 0.5 * np.sum((tau - mean[:, None]) ** 2 * ds, axis=1)


def correction(N_s, R, rho, elevation, H=None):
    """(range error m, elevation error rad) of rows: apparent − geometric (module docstring).

    N_s surface refractivity (N units), R station radius (m), rho slant range (m),
    elevation geometric elevation (rad), H scale height (m; None or 0: the CRPL value from
    N_s); arrays of equal length. Range: the chord's refractivity less the curvature term;
    elevation: the straight-ray bending along the mean ray elevation E + ε₀/2."""
    delay, curvature, bend = _correction_terms(N_s, R, rho, elevation, H)
    return delay, bend


def _correction_terms(N_s, R, rho, elevation, H):
    """(delay, its curvature term, bending): the delay is chord − curvature, first and
    second order in N, so its partial in a relative scale of N is delay − curvature."""
    N_s, R, rho, E = (np.asarray(x, float) for x in np.broadcast_arrays(N_s, R, rho, elevation))
    H = np.broadcast_to(crpl_scale_height_m(N_s) if H is None else np.asarray(H, float), N_s.shape)
    H = np.where(H > 0, H, crpl_scale_height_m(N_s))
    chord, bend0 = _straight_ray(N_s, R, H, rho, E)
    shape = N_s.shape
    flat = [np.atleast_1d(x).reshape(-1) for x in (N_s, R, H, rho, E)]
    curvature = _curvature_shortening(*flat).reshape(shape)
    return chord - curvature, curvature, _straight_ray(N_s, R, H, rho, E + 0.5 * bend0)[1]


def modifier(kinds, stations, r_ecef, v_ecef, geometry, N_s, R_station, H, rate_step_s: float = 0.5):
    """Per row: the correction to add to h(x) (range: delay; elevation: bending; range rate:
    the delay's rate, by a central difference over ±``rate_step_s`` along v), then the
    partials of a relative refractivity error k·N_s at k = 1 on range and range-rate rows
    (delay − curvature term: the curvature is second order in N) and on elevation rows.

    N_s, R_station, H : (S,) per station. Returns (correction, range-scale partial,
    elevation-scale partial) per row."""
    from estimator import measurements as meas
    kinds = np.asarray(kinds, dtype=str)
    stations = np.asarray(stations, int)
    n = len(kinds)

    def at(r):
        rho = meas.predict(np.full(n, "range"), stations, r, v_ecef, geometry)
        el = meas.predict(np.full(n, "elevation"), stations, r, v_ecef, geometry)
        delay, curvature, bend = _correction_terms(N_s[stations], R_station[stations], rho,
                                                   np.maximum(el, 1e-3), H[stations])
        return np.stack([delay, delay - curvature]), bend

    (delay, scale_partial), bend = at(r_ecef)
    is_rate = kinds == "range_rate"
    if is_rate.any():
        rate = (at(r_ecef + rate_step_s * v_ecef)[0] - at(r_ecef - rate_step_s * v_ecef)[0]) / (2.0 * rate_step_s)
        delay = np.where(is_rate, rate[0], delay)
        scale_partial = np.where(is_rate, rate[1], scale_partial)
    is_range = (kinds == "range") | is_rate
    range_part = np.where(is_range, delay, 0.0)
    elevation_part = np.where(kinds == "elevation", bend, 0.0)
    return range_part + elevation_part, np.where(is_range, scale_partial, 0.0), elevation_part
