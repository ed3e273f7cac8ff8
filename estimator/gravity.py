"""Zonal gravity in M50 that agrees with JSBSim's WGS-84 J2 model (FGInertial::GetGravityJ2).

Gravitation only (no centrifugal term): in the inertial frame dv/dt = C_M50_b·f_b + g(r).
The zonal harmonics are symmetric about the spin axis, so the field is evaluated in
JSBSim's inertial frame (z = spin axis) and rotated to M50. J3 and J4 are optional
(``degree`` 3 or 4); JSBSim itself models J2 only.
"""

from __future__ import annotations

import numpy as np

from estimator.frames import EarthFrames

FT_M = 0.3048
GM_M3_S2 = 14.0764417572e15 * FT_M**3   # JSBSim's WGS-84 GM
A_M = 20925646.32546 * FT_M             # JSBSim's semimajor axis (= 6378137 m)
J2 = 1.08262982e-03                     # JSBSim's J2
J3 = -2.53215306e-06                    # EGM-96 (unnormalized), optional
J4 = -1.61098761e-06


def gravitation_spin_frame(r: np.ndarray, degree: int = 2) -> np.ndarray:
    """Zonal gravitation (m/s²) at positions ``r`` (…, 3) in a frame whose z is the spin axis.

    J2 as in JSBSim (Stevens & Lewis eq. 1.4-16); J3, J4 from the standard zonal
    potential gradient (Vallado, *Fundamentals of Astrodynamics*, eq. 8-5 family).
    """
    r = np.asarray(r, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    rn = np.linalg.norm(r, axis=-1)
    s = z / rn
    s2 = s * s
    mu_r2 = GM_M3_S2 / rn**2
    ar = A_M / rn
    k2 = 1.5 * J2 * ar**2
    fxy = 1.0 + k2 * (1.0 - 5.0 * s2)
    fz = 1.0 + k2 * (3.0 - 5.0 * s2)
    fz_offset = np.zeros_like(s)  # the part of the z-component not proportional to z
    if degree >= 3:
        k3 = 2.5 * J3 * ar**3
        fxy = fxy + k3 * (3.0 * s - 7.0 * s2 * s)
        fz_offset = fz_offset + k3 * (6.0 * s2 - 7.0 * s2 * s2 - 0.6)
    if degree >= 4:
        k4 = -0.625 * J4 * ar**4
        fxy = fxy + k4 * (3.0 - 42.0 * s2 + 63.0 * s2 * s2)
        fz = fz + k4 * (15.0 - 70.0 * s2 + 63.0 * s2 * s2)
    g = np.empty_like(r)
    g[..., 0] = -mu_r2 * fxy * x / rn
    g[..., 1] = -mu_r2 * fxy * y / rn
    g[..., 2] = -mu_r2 * (fz * s + fz_offset)
    return g


def gravitation_m50(r_m50: np.ndarray, frames: EarthFrames, degree: int = 2) -> np.ndarray:
    """Zonal gravitation (m/s²) in M50 at M50 positions ``r_m50`` (…, 3)."""
    C = frames.C_m50_jsb
    return C.apply(gravitation_spin_frame(C.inv().apply(r_m50), degree))


# --- numba scalar kernels (the same field, for compiled loops) ----------------------

from numba import njit  # noqa: E402


@njit(cache=True)
def gravitation_spin_frame_scalar(x: float, y: float, z: float, degree: int):
    """Scalar numba twin of :func:`gravitation_spin_frame`: the same constants and the same
    operation order, returning ``(gx, gy, gz)`` (m/s²) in the spin frame."""
    rn = np.sqrt(x * x + y * y + z * z)
    s = z / rn
    s2 = s * s
    mu_r2 = GM_M3_S2 / rn**2
    ar = A_M / rn
    k2 = 1.5 * J2 * ar**2
    fxy = 1.0 + k2 * (1.0 - 5.0 * s2)
    fz = 1.0 + k2 * (3.0 - 5.0 * s2)
    fz_offset = 0.0
    if degree >= 3:
        k3 = 2.5 * J3 * ar**3
        fxy = fxy + k3 * (3.0 * s - 7.0 * s2 * s)
        fz_offset = fz_offset + k3 * (6.0 * s2 - 7.0 * s2 * s2 - 0.6)
    if degree >= 4:
        k4 = -0.625 * J4 * ar**4
        fxy = fxy + k4 * (3.0 - 42.0 * s2 + 63.0 * s2 * s2)
        fz = fz + k4 * (15.0 - 70.0 * s2 + 63.0 * s2 * s2)
    return -mu_r2 * fxy * x / rn, -mu_r2 * fxy * y / rn, -mu_r2 * (fz * s + fz_offset)


@njit(cache=True)
def gravitation_m50_scalar(rx: float, ry: float, rz: float, C_m50_jsb: np.ndarray, degree: int):
    """Scalar numba twin of :func:`gravitation_m50`: ``C_m50_jsb`` is the 3×3 matrix
    ``frames.C_m50_jsb.as_matrix()``; returns ``(gx, gy, gz)`` in M50 (m/s²)."""
    C = C_m50_jsb
    x = C[0, 0] * rx + C[1, 0] * ry + C[2, 0] * rz
    y = C[0, 1] * rx + C[1, 1] * ry + C[2, 1] * rz
    z = C[0, 2] * rx + C[1, 2] * ry + C[2, 2] * rz
    gx, gy, gz = gravitation_spin_frame_scalar(x, y, z, degree)
    return (C[0, 0] * gx + C[0, 1] * gy + C[0, 2] * gz,
            C[1, 0] * gx + C[1, 1] * gy + C[1, 2] * gz,
            C[2, 0] * gx + C[2, 1] * gy + C[2, 2] * gz)


@njit(cache=True)
def gravity_gradient_m50_scalar(rx: float, ry: float, rz: float, C_m50_jsb: np.ndarray,
                                degree: int, out: np.ndarray):
    """G = ∂g/∂r (1/s², M50) into ``out`` (3×3) by central differences of
    :func:`gravitation_m50_scalar` with a step of 1e-6·|r| (truncation ~(h/r)² ≈ 1e-12,
    rounding ~1e-10 relative)."""
    h = 1e-6 * np.sqrt(rx * rx + ry * ry + rz * rz)
    for j in range(3):
        dx = h if j == 0 else 0.0
        dy = h if j == 1 else 0.0
        dz = h if j == 2 else 0.0
        px, py, pz = gravitation_m50_scalar(rx + dx, ry + dy, rz + dz, C_m50_jsb, degree)
        mx, my, mz = gravitation_m50_scalar(rx - dx, ry - dy, rz - dz, C_m50_jsb, degree)
        out[0, j] = (px - mx) / (2.0 * h)
        out[1, j] = (py - my) / (2.0 * h)
        out[2, j] = (pz - mz) / (2.0 * h)
