"""Aerodynamic coefficients from the sensed specific force and the air data.

Without thrust the specific force at the CG is aerodynamic (DESIGN.md): body axes
C_A = −m f_x/(q̄S), C_N = −m f_z/(q̄S), C_Y,b = m f_y/(q̄S); wind axes through JSBSim's
``Tb2w`` (FGAuxiliary, x along the air-relative velocity, rotated by α then β):
C_D = −m f_xw/(q̄S), C_Y = m f_yw/(q̄S), C_L = −m f_zw/(q̄S) — at β = 0,
C_L = C_N cos α − C_A sin α and C_D = C_A cos α + C_N sin α. C_Y is JSBSim's SIDE axis
coefficient (wind axes), the one the vehicle file tabulates.
"""

from __future__ import annotations

import numpy as np


def wind_axes(f_body: np.ndarray, alpha, beta) -> np.ndarray:
    """Body-axis vectors (E, 3) in wind axes: C_w_b = Tb2w(α, β) of JSBSim."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    fx, fy, fz = f_body[:, 0], f_body[:, 1], f_body[:, 2]
    return np.stack([ca * cb * fx + sb * fy + sa * cb * fz,
                     -ca * sb * fx + cb * fy - sa * sb * fz,
                     -sa * fx + ca * fz], axis=-1)


def coefficients(f_body: np.ndarray, alpha, beta, qbar, mass_kg: float, area_m2: float) -> dict:
    """{"ca", "cn", "cy_body", "cl", "cd", "cy", "ld"} (module docstring)."""
    k = mass_kg / (np.asarray(qbar) * area_m2)
    fw = wind_axes(f_body, alpha, beta)
    cl, cd = -k * fw[:, 2], -k * fw[:, 0]
    return {"ca": -k * f_body[:, 0], "cn": -k * f_body[:, 2], "cy_body": k * f_body[:, 1],
            "cl": cl, "cd": cd, "cy": k * fw[:, 1], "ld": cl / cd}
