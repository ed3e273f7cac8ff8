"""Air data from a trajectory and an atmosphere: the air-relative velocity in body axes,
α, β, Mach and q̄ (DESIGN.md, "Air data, aerodynamics and the atmosphere").

    v_air = v − ω_E × r − w        (M50; w the wind, local geodetic north/east → ECEF → M50)
    [u, v, w]_b = C_b_M50 · v_air,  α = atan2(w_b, u_b),  β = asin(v_b / |v_air|)
    Mach = |v_air| / a,   q̄ = ½ ρ |v_air|²

the same definitions as JSBSim's FGAuxiliary (``vAeroUVW = vUVW − Tl2b·vWindNED``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from estimator.atmosphere import AtmosphereSample
from estimator.frames import EarthFrames


@dataclass
class AirData:
    """Air data at E samples (SI): alt (m), v_air_body (E, 3), speed, alpha, beta, mach,
    qbar, and the atmosphere used."""

    alt: np.ndarray
    v_air_body: np.ndarray
    speed: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    mach: np.ndarray
    qbar: np.ndarray
    atmosphere: AtmosphereSample


def wind_m50(frames: EarthFrames, t, lat, lon, wind_ne) -> np.ndarray:
    """The horizontal wind (north, east; E × 2) at geodetic lat, lon (rad) as an M50 vector."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    north = np.stack([-sl * co, -sl * so, cl], axis=-1)
    east = np.stack([-so, co, np.zeros_like(so)], axis=-1)
    w_ecef = wind_ne[:, :1] * north + wind_ne[:, 1:2] * east
    return frames.C_m50_ecef(t).apply(w_ecef)


def air_data(t, r_m50, v_m50, q_m50_body, frames: EarthFrames, atmosphere, *,
             rho_factor=1.0, delta_t_k=0.0, delta_wind_ne=0.0) -> AirData:
    """Air data along a trajectory (t, r, v, body → M50 quaternion scalar-first) in an
    atmosphere source (``estimator.atmosphere``). The keyword perturbations (density
    factor, temperature offset, wind offset) are for the linear error propagation."""
    t = np.asarray(t, float)
    lat, lon, alt = frames.m50_to_geodetic(t, r_m50)
    atm = atmosphere(t, alt)
    T = atm.temperature + delta_t_k
    atm = AtmosphereSample(rho=atm.rho * rho_factor, pressure=atm.pressure, temperature=T,
                           sound_speed=atm.sound_speed * np.sqrt(T / atm.temperature),
                           wind_ne=atm.wind_ne + delta_wind_ne)
    v_rel = v_m50 - np.cross(frames.omega_earth_m50, r_m50)
    v_air = v_rel - wind_m50(frames, t, lat, lon, atm.wind_ne)
    vb = Rotation.from_quat(q_m50_body, scalar_first=True).inv().apply(v_air)
    speed = np.linalg.norm(vb, axis=-1)
    return AirData(alt=alt, v_air_body=vb, speed=speed, alpha=np.arctan2(vb[:, 2], vb[:, 0]),
                   beta=np.arcsin(vb[:, 1] / speed), mach=speed / atm.sound_speed,
                   qbar=0.5 * atm.rho * speed ** 2, atmosphere=atm)
