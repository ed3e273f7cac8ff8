"""The four-gimbal resolver geometry: how resolver errors map onto the body attitude.

The Shuttle IMU case sits on the navigation base pitched nose-up about body y
(C_b_case = R_y(pitch)); its gimbals, outer to inner, are outer roll (case x), pitch (y),
inner roll (x, held at 0 by the redundant-gimbal servo) and azimuth (z), intrinsic:
C_case_P = R_x(OR)·R_y(PI)·R_x(IR)·R_z(AZ). An error δ_k on gimbal k's resolver rotates
the rebuilt C_b_P by δ_k about that gimbal's axis, which in body axes is

    u_k = C_b_case · R_1 ⋯ R_k · e_k          (R_j the j-th gimbal rotation)

so independent resolver errors of 1σ s_k give the body-axis attitude error covariance
W_b = Σ_k s_k² u_k u_kᵀ (full 3×3). With inner roll 0 the pitch, inner-roll and azimuth
axes form an orthonormal triad, so for equal s_k = r it is r²·(I + x_c x_cᵀ), x_c the
case x axis in the body, whatever the gimbal angles: r²·[[1+c², 0, −cs], [0, 1, 0],
[−cs, 0, 1+s²]], c = cos 10.6°, s = sin 10.6° (off-diagonal −0.181·r²).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

GIMBAL_AXES = "XYXZ"
"""Outer roll, pitch, inner roll, azimuth: the axis each gimbal turns about."""


def body_case(navbase_pitch_rad: float) -> Rotation:
    """C_b_case: the IMU case pitched nose-up about body y on the navigation base."""
    return Rotation.from_euler("Y", navbase_pitch_rad)


def gimbal_axes_body(q_platform_body: np.ndarray, navbase_pitch_rad: float) -> np.ndarray:
    """(N, 4, 3): each gimbal's rotation axis in body axes at the attitudes C_P_b
    (scalar-first quaternions (N, 4)), the gimbal angles recovered with inner roll 0."""
    C_b_case = body_case(navbase_pitch_rad)
    C_case_P = C_b_case.inv() * Rotation.from_quat(np.atleast_2d(q_platform_body), scalar_first=True).inv()
    outer, pitch, azimuth = C_case_P.as_euler("XYZ").T
    angles = (outer, pitch, np.zeros_like(outer))
    axes = np.zeros((len(outer), 4, 3))
    R = Rotation.identity(len(outer))
    for k, axis in enumerate(GIMBAL_AXES):
        e = np.zeros(3)
        e["XYZ".index(axis)] = 1.0
        axes[:, k] = (C_b_case * R).apply(e)       # R_1⋯R_{k−1}·e_k = R_1⋯R_k·e_k
        if k < 3:
            R = R * Rotation.from_euler(axis, angles[k][:, None])
    return axes


def resolver_attitude_covariance(q_platform_body: np.ndarray, navbase_pitch_rad: float,
                                 sigma_rad) -> np.ndarray:
    """(N, 3, 3) body-axis covariance of the rebuilt attitude from independent resolver
    errors of 1σ ``sigma_rad`` (scalar or one per gimbal, outer roll → azimuth)."""
    u = gimbal_axes_body(q_platform_body, navbase_pitch_rad)
    s2 = np.broadcast_to(np.asarray(sigma_rad, float) ** 2, (4,))
    return np.einsum("k,nki,nkj->nij", s2, u, u)
