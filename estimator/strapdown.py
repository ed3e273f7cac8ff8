"""Inertial (M50) strapdown mechanization and the error-state transition matrix.

The nominal trajectory of the error-state filter (DESIGN.md, "Estimator formulations").
Frame X is the frame of the input data: the body for the paper's hybrid formulation
(body rates relative to the platform and body specific force, the preprocessor's
output), the platform for the classical one (zero rates, platform-axis specific force).
The platform-axis sensor errors of the paper's eqs. 4–5 are removed during integration:

    C_P_X = C_M50_Pᵀ · C_M50_X          f_P  = C_P_X · f_x
    d     = d0 + k1∘f_P + k2∘f_P∘f_P    ω    = w_x + C_P_Xᵀ · d
    f_Pc  = (f_P − b) / (1 + k)         a_sf = C_M50_P · f_Pc
    q̇ = ½ q ⊗ [0, ω],   ṙ = v,   v̇ = a_sf + g(r)

in the inertial frame (Savage, *Strapdown Analytics*, 2nd ed., 2007, §7.1 and §4.1;
Titterton & Weston, *Strapdown Inertial Navigation Technology*, 2nd ed., 2004, §3.5),
integrated by classical fourth-order Runge–Kutta over each input interval, the whole
state stepped together, the mid-interval inputs from 4-point cubic Lagrange
interpolation on the actual sample times. Gravity is the zonal model of
:mod:`estimator.gravity` (numba twin of :func:`estimator.gravity.gravitation_m50`).

Quaternions are scalar-first ``[w, x, y, z]``; ``q`` is C_M50_X (maps X vectors to M50).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from estimator.errors import InputError
from estimator.gravity import gravitation_m50_scalar, gravity_gradient_m50_scalar

N_NAV = 9
"""Navigation error states: δr (3, m), δv (3, m/s), δθ (3, rad, M50 axes)."""
N_TERMS = 15
"""Error-term states, in :meth:`ErrorTerms.as_vector` order: d0, b, k, k1, k2."""

_TERM_NAMES = ("gyro_bias", "accel_bias", "accel_scale", "gyro_g_sensitive", "gyro_g2_sensitive")


def _zeros3():
    return np.zeros(3)


@dataclass(frozen=True)
class ErrorTerms:
    """Estimated platform-axis sensor errors removed during integration (SI), paper eqs. 4–5.

    gyro_bias : rad/s, platform drift rate d0 (P axes). accel_bias : m/s², b.
    accel_scale : 1, k with f_measured = (1+k)∘f + b. gyro_g_sensitive : (rad/s)/(m/s²),
    drift k1∘f_P. gyro_g2_sensitive : (rad/s)/(m/s²)², drift k2∘f_P∘f_P.
    """

    gyro_bias: np.ndarray = field(default_factory=_zeros3)
    accel_bias: np.ndarray = field(default_factory=_zeros3)
    accel_scale: np.ndarray = field(default_factory=_zeros3)
    gyro_g_sensitive: np.ndarray = field(default_factory=_zeros3)
    gyro_g2_sensitive: np.ndarray = field(default_factory=_zeros3)

    def __post_init__(self):
        for name in _TERM_NAMES:
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != (3,):
                raise InputError(f"ErrorTerms.{name}: shape {value.shape}, expected (3,)")
            if not np.all(np.isfinite(value)):
                raise InputError(f"ErrorTerms.{name}: component {int(np.argmin(np.isfinite(value)))} "
                                 f"is not finite")
            if name == "accel_scale" and np.any(value <= -1.0):
                raise InputError("ErrorTerms.accel_scale: a component is ≤ −1 (1 + k must be positive)")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def zeros(cls) -> "ErrorTerms":
        return cls()

    def as_vector(self) -> np.ndarray:
        """(15,): gyro_bias, accel_bias, accel_scale, gyro_g_sensitive, gyro_g2_sensitive."""
        return np.concatenate([getattr(self, name) for name in _TERM_NAMES])

    @classmethod
    def from_vector(cls, v15) -> "ErrorTerms":
        v = np.asarray(v15, dtype=float)
        if v.shape != (N_TERMS,):
            raise InputError(f"ErrorTerms vector: shape {v.shape}, expected ({N_TERMS},)")
        return cls(*(v[3 * i: 3 * i + 3].copy() for i in range(5)))


@dataclass
class Nominal:
    """The integrated trajectory at every input sample.

    t (N,) s; r, v (N, 3) M50 position (m) and inertial velocity (m/s); q (N, 4)
    scalar-first C_M50_X; a_sf (N, 3) corrected specific force in M50 (no gravity);
    f_platform (N, 3) corrected specific force in platform axes (f_Pc), m/s².
    """

    t: np.ndarray
    r: np.ndarray
    v: np.ndarray
    q: np.ndarray
    a_sf: np.ndarray
    f_platform: np.ndarray


# ------------------------------------------------------------------ validation


def _first_bad(mask) -> int:
    return int(np.flatnonzero(mask)[0])


def _check_times(t) -> np.ndarray:
    t = np.ascontiguousarray(t, dtype=float)
    if t.ndim != 1:
        raise InputError(f"t: shape {t.shape}, expected (N,)")
    if len(t) < 2:
        raise InputError(f"t: {len(t)} samples, at least 2 needed")
    bad = ~np.isfinite(t)
    if bad.any():
        k = _first_bad(bad)
        raise InputError(f"t: sample {k} is not finite ({t[k]})")
    bad = np.diff(t) <= 0.0
    if bad.any():
        k = _first_bad(bad) + 1
        raise InputError(f"t: sample {k} (t = {t[k]!r} s) is not after sample {k - 1} "
                         f"(t = {t[k - 1]!r} s)")
    return t


def _check_series(name, a, n) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    if a.shape != (n, 3):
        raise InputError(f"{name}: shape {a.shape}, expected ({n}, 3)")
    bad = ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        k = _first_bad(bad)
        raise InputError(f"{name}: sample {k} is not finite ({a[k].tolist()})")
    return a


def _check_vector(name, a, size) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    if a.shape != (size,):
        raise InputError(f"{name}: shape {a.shape}, expected ({size},)")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: component {_first_bad(~np.isfinite(a))} is not finite")
    return a


def _check_rotation(name, C) -> np.ndarray:
    C = np.ascontiguousarray(C, dtype=float)
    if C.shape != (3, 3):
        raise InputError(f"{name}: shape {C.shape}, expected (3, 3)")
    if not np.all(np.isfinite(C)):
        raise InputError(f"{name}: not finite")
    if np.abs(C.T @ C - np.eye(3)).max() > 1e-9 or np.linalg.det(C) < 0.0:
        raise InputError(f"{name}: not a rotation matrix (CᵀC ≠ I or det < 0)")
    return C


def _check_degree(degree) -> int:
    if degree not in (2, 3, 4):
        raise InputError(f"gravity_degree: {degree!r}, expected 2, 3 or 4")
    return int(degree)


def quat_to_matrix(q) -> np.ndarray:
    """C (…, 3, 3) from scalar-first unit quaternions (…, 4)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


# ------------------------------------------------------------------ kernels


@njit(cache=True, inline="always")
def _rates(qw, qx, qy, qz, rx, ry, rz, wx, wy, wz, fx, fy, fz, Cmp, T, has_terms, Cg, degree):
    """State derivative at one instant and the corrected specific force (M50 and P).

    Returns (q̇w, q̇x, q̇y, q̇z, gx+ax, gy+ay, gz+az, ax, ay, az, fPx, fPy, fPz)."""
    s = 1.0 / (qw * qw + qx * qx + qy * qy + qz * qz)      # R(q) of the (unnormalized) stage q
    r00 = (qw * qw + qx * qx - qy * qy - qz * qz) * s
    r11 = (qw * qw - qx * qx + qy * qy - qz * qz) * s
    r22 = (qw * qw - qx * qx - qy * qy + qz * qz) * s
    r01 = 2.0 * (qx * qy - qw * qz) * s
    r10 = 2.0 * (qx * qy + qw * qz) * s
    r02 = 2.0 * (qx * qz + qw * qy) * s
    r20 = 2.0 * (qx * qz - qw * qy) * s
    r12 = 2.0 * (qy * qz - qw * qx) * s
    r21 = 2.0 * (qy * qz + qw * qx) * s
    ux = r00 * fx + r01 * fy + r02 * fz                      # raw specific force in M50
    uy = r10 * fx + r11 * fy + r12 * fz
    uz = r20 * fx + r21 * fy + r22 * fz
    # raw specific force in platform axes
    px = Cmp[0, 0] * ux + Cmp[1, 0] * uy + Cmp[2, 0] * uz
    py = Cmp[0, 1] * ux + Cmp[1, 1] * uy + Cmp[2, 1] * uz
    pz = Cmp[0, 2] * ux + Cmp[1, 2] * uy + Cmp[2, 2] * uz
    if has_terms:
        # paper eq. 5: platform drift d (P axes) → rate of X, X axes
        dx = T[0, 0] + T[3, 0] * px + T[4, 0] * px * px
        dy = T[0, 1] + T[3, 1] * py + T[4, 1] * py * py
        dz = T[0, 2] + T[3, 2] * pz + T[4, 2] * pz * pz
        mx = Cmp[0, 0] * dx + Cmp[0, 1] * dy + Cmp[0, 2] * dz
        my = Cmp[1, 0] * dx + Cmp[1, 1] * dy + Cmp[1, 2] * dz
        mz = Cmp[2, 0] * dx + Cmp[2, 1] * dy + Cmp[2, 2] * dz
        wx = wx + r00 * mx + r10 * my + r20 * mz
        wy = wy + r01 * mx + r11 * my + r21 * mz
        wz = wz + r02 * mx + r12 * my + r22 * mz
        # paper eq. 4: accelerometer bias and scale factor
        px = (px - T[1, 0]) / (1.0 + T[2, 0])
        py = (py - T[1, 1]) / (1.0 + T[2, 1])
        pz = (pz - T[1, 2]) / (1.0 + T[2, 2])
        ax = Cmp[0, 0] * px + Cmp[0, 1] * py + Cmp[0, 2] * pz
        ay = Cmp[1, 0] * px + Cmp[1, 1] * py + Cmp[1, 2] * pz
        az = Cmp[2, 0] * px + Cmp[2, 1] * py + Cmp[2, 2] * pz
    else:
        ax, ay, az = ux, uy, uz
    gx, gy, gz = gravitation_m50_scalar(rx, ry, rz, Cg, degree)
    dqw = -0.5 * (qx * wx + qy * wy + qz * wz)
    dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
    dqy = 0.5 * (qw * wy + qz * wx - qx * wz)
    dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
    return dqw, dqx, dqy, dqz, gx + ax, gy + ay, gz + az, ax, ay, az, px, py, pz


@njit(cache=True, inline="always")
def _record(k, rx, ry, rz, vx, vy, vz, qw, qx, qy, qz, a1, r_out, v_out, q_out, a_out, fp_out):
    """Sample k of the outputs: the state and, from its rates a1, the M50 acceleration and
    the platform-axis specific force."""
    r_out[k, 0], r_out[k, 1], r_out[k, 2] = rx, ry, rz
    v_out[k, 0], v_out[k, 1], v_out[k, 2] = vx, vy, vz
    q_out[k, 0], q_out[k, 1], q_out[k, 2], q_out[k, 3] = qw, qx, qy, qz
    a_out[k, 0], a_out[k, 1], a_out[k, 2] = a1[7], a1[8], a1[9]
    fp_out[k, 0], fp_out[k, 1], fp_out[k, 2] = a1[10], a1[11], a1[12]


@njit(cache=True)
def _integrate_kernel(t, w, f, r0, v0, q0, Cmp_u, T_u, has_terms_u, unit, Cg, degree,
                      r_out, v_out, q_out, a_out, fp_out):
    """Cmp_u (U, 3, 3), T_u (U, 5, 3), has_terms_u (U,): per unit; interval k uses unit[k]."""
    n = t.shape[0]
    m = 4 if n >= 4 else n                                   # Lagrange stencil size
    lw = np.empty(4)
    qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    rx, ry, rz = r0[0], r0[1], r0[2]
    vx, vy, vz = v0[0], v0[1], v0[2]
    for k in range(n - 1):
        u = unit[k]
        Cmp = Cmp_u[u]
        T = T_u[u]
        has_terms = has_terms_u[u]
        h = t[k + 1] - t[k]
        tm = t[k] + 0.5 * h
        # 4-point cubic Lagrange weights at the mid-interval time (one-sided at the ends)
        j0 = k - 1
        if j0 > n - m:
            j0 = n - m
        if j0 < 0:
            j0 = 0
        for i in range(m):
            li = 1.0
            ti = t[j0 + i]
            for j in range(m):
                if j != i:
                    tj = t[j0 + j]
                    li *= (tm - tj) / (ti - tj)
            lw[i] = li
        wmx = 0.0
        wmy = 0.0
        wmz = 0.0
        fmx = 0.0
        fmy = 0.0
        fmz = 0.0
        for i in range(m):
            wmx += lw[i] * w[j0 + i, 0]
            wmy += lw[i] * w[j0 + i, 1]
            wmz += lw[i] * w[j0 + i, 2]
            fmx += lw[i] * f[j0 + i, 0]
            fmy += lw[i] * f[j0 + i, 1]
            fmz += lw[i] * f[j0 + i, 2]

        # classical RK4 (Savage 2007 §7.1; Titterton & Weston 2004 §11.2), q, r, v together
        a1 = _rates(qw, qx, qy, qz, rx, ry, rz, w[k, 0], w[k, 1], w[k, 2],
                    f[k, 0], f[k, 1], f[k, 2], Cmp, T, has_terms, Cg, degree)
        _record(k, rx, ry, rz, vx, vy, vz, qw, qx, qy, qz, a1, r_out, v_out, q_out, a_out, fp_out)
        hh = 0.5 * h
        a2 = _rates(qw + hh * a1[0], qx + hh * a1[1], qy + hh * a1[2], qz + hh * a1[3],
                    rx + hh * vx, ry + hh * vy, rz + hh * vz,
                    wmx, wmy, wmz, fmx, fmy, fmz, Cmp, T, has_terms, Cg, degree)
        v2x = vx + hh * a1[4]
        v2y = vy + hh * a1[5]
        v2z = vz + hh * a1[6]
        a3 = _rates(qw + hh * a2[0], qx + hh * a2[1], qy + hh * a2[2], qz + hh * a2[3],
                    rx + hh * v2x, ry + hh * v2y, rz + hh * v2z,
                    wmx, wmy, wmz, fmx, fmy, fmz, Cmp, T, has_terms, Cg, degree)
        v3x = vx + hh * a2[4]
        v3y = vy + hh * a2[5]
        v3z = vz + hh * a2[6]
        a4 = _rates(qw + h * a3[0], qx + h * a3[1], qy + h * a3[2], qz + h * a3[3],
                    rx + h * v3x, ry + h * v3y, rz + h * v3z,
                    w[k + 1, 0], w[k + 1, 1], w[k + 1, 2],
                    f[k + 1, 0], f[k + 1, 1], f[k + 1, 2], Cmp, T, has_terms, Cg, degree)
        v4x = vx + h * a3[4]
        v4y = vy + h * a3[5]
        v4z = vz + h * a3[6]
        h6 = h / 6.0
        rx += h6 * (vx + 2.0 * v2x + 2.0 * v3x + v4x)
        ry += h6 * (vy + 2.0 * v2y + 2.0 * v3y + v4y)
        rz += h6 * (vz + 2.0 * v2z + 2.0 * v3z + v4z)
        vx += h6 * (a1[4] + 2.0 * a2[4] + 2.0 * a3[4] + a4[4])
        vy += h6 * (a1[5] + 2.0 * a2[5] + 2.0 * a3[5] + a4[5])
        vz += h6 * (a1[6] + 2.0 * a2[6] + 2.0 * a3[6] + a4[6])
        qw += h6 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0])
        qx += h6 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1])
        qy += h6 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2])
        qz += h6 * (a1[3] + 2.0 * a2[3] + 2.0 * a3[3] + a4[3])
        nq = 1.0 / np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw *= nq
        qx *= nq
        qy *= nq
        qz *= nq

    k = n - 1
    u = unit[k]
    Cmp = Cmp_u[u]
    T = T_u[u]
    has_terms = has_terms_u[u]
    a1 = _rates(qw, qx, qy, qz, rx, ry, rz, w[k, 0], w[k, 1], w[k, 2],
                f[k, 0], f[k, 1], f[k, 2], Cmp, T, has_terms, Cg, degree)
    _record(k, rx, ry, rz, vx, vy, vz, qw, qx, qy, qz, a1, r_out, v_out, q_out, a_out, fp_out)


def _check_unit_index(unit_index, n) -> np.ndarray:
    """(N,) int64 unit of each sample's interval (range checked once U is known)."""
    idx = np.asarray(unit_index)
    if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
        raise InputError(f"unit_index: expected a 1-D integer array, got shape {idx.shape} "
                         f"dtype {idx.dtype}")
    if len(idx) != n:
        raise InputError(f"unit_index: {len(idx)} entries, expected one per sample ({n})")
    return np.ascontiguousarray(idx, dtype=np.int64)


def _check_unit_range(idx, n_units) -> None:
    bad = (idx < 0) | (idx >= n_units)
    if bad.any():
        k = _first_bad(bad)
        raise InputError(f"unit_index: sample {k} ({idx[k]}) is not a unit index 0…{n_units - 1} "
                         f"({n_units} units)")


def _check_rotations(name, C) -> np.ndarray:
    """(U, 3, 3) per-unit rotation matrices, U ≥ 1."""
    C = np.ascontiguousarray(C, dtype=float)
    if C.ndim != 3 or C.shape[1:] != (3, 3) or C.shape[0] < 1:
        raise InputError(f"{name}: shape {C.shape}, expected (U, 3, 3) with unit_index")
    for u in range(C.shape[0]):
        _check_rotation(f"{name}[{u}]", C[u])
    return C


def _check_terms(name, terms, n_units) -> np.ndarray:
    """(U, 5, 3) stacked :meth:`ErrorTerms.as_vector` of a sequence of U ErrorTerms (None = 0)."""
    if terms is None:
        return np.zeros((n_units, 5, 3))
    if isinstance(terms, ErrorTerms) or not hasattr(terms, "__len__"):
        raise InputError(f"{name}: {type(terms).__name__}, expected a sequence of {n_units} "
                         f"ErrorTerms with unit_index")
    if len(terms) != n_units:
        raise InputError(f"{name}: {len(terms)} entries, expected one ErrorTerms per unit ({n_units})")
    out = np.empty((n_units, 5, 3))
    for u, tu in enumerate(terms):
        tu = ErrorTerms() if tu is None else tu
        if not isinstance(tu, ErrorTerms):
            raise InputError(f"{name}[{u}]: {type(tu).__name__}, expected ErrorTerms")
        out[u] = tu.as_vector().reshape(5, 3)
    return out


def integrate(t, w_x, f_x, r0, v0, q0, frames, *, C_m50_platform=None, terms=None,
              gravity_degree=2, unit_index=None) -> Nominal:
    """Integrate the strapdown equations in M50 from (r0, v0, q0) at t[0].

    Parameters
    ----------
    t : (N,) strictly increasing sample times, s (non-uniform allowed).
    w_x : (N, 3) rate of frame X relative to the platform, X axes, rad/s (zeros when X
        is the platform, the classical formulation).
    f_x : (N, 3) specific force in X axes, m/s².
    r0, v0 : (3,) M50 position (m) and inertial velocity (m/s) at t[0].
    q0 : (4,) scalar-first C_M50_X at t[0] (normalized here).
    frames : :class:`estimator.frames.EarthFrames` (gravity in the spin frame).
    C_m50_platform : (3, 3) estimated actual-platform orientation in M50, constant
        (default: C_M50_X at t[0]); with ``unit_index`` (U, 3, 3), one per unit.
    terms : :class:`ErrorTerms` removed as the paper's eqs. 4–5 (default: none); with
        ``unit_index`` a sequence of U ErrorTerms (None, or a None entry: zeros).
    gravity_degree : 2 (JSBSim's J2), 3 or 4.
    unit_index : optional (N,) integer unit of each sample (data from several IMU units,
        e.g. ``StrapdownData.unit``). The interval k → k+1 (all four RK4 stages) uses unit
        ``unit_index[k]``'s C and terms, as do ``a_sf[k]`` and ``f_platform[k]``; the last
        entry sets only ``a_sf[N-1]``, ``f_platform[N-1]``. U = len(C_m50_platform), else
        len(terms), else max(unit_index) + 1 (every unit's C then defaults to C_M50_X(t0)).
        None: one unit, exactly the single-unit arithmetic.

    Classical RK4 per input interval, mid-interval inputs by 4-point cubic Lagrange
    interpolation (Savage, *Strapdown Analytics* §7.1); q renormalized every step.
    """
    t = _check_times(t)
    n = len(t)
    w_x = _check_series("w_x", w_x, n)
    f_x = _check_series("f_x", f_x, n)
    r0 = _check_vector("r0", r0, 3)
    v0 = _check_vector("v0", v0, 3)
    q0 = _check_vector("q0", q0, 4)
    nq = np.linalg.norm(q0)
    if not 0.5 < nq < 2.0:
        raise InputError(f"q0: norm {nq:.3g} is not that of a unit quaternion")
    q0 = q0 / nq
    degree = _check_degree(gravity_degree)
    if unit_index is None:
        Cmp = quat_to_matrix(q0) if C_m50_platform is None else C_m50_platform
        Cmp = _check_rotation("C_m50_platform", Cmp)[None]
        terms = ErrorTerms() if terms is None else terms
        if not isinstance(terms, ErrorTerms):
            raise InputError(f"terms: {type(terms).__name__}, expected ErrorTerms")
        T = np.ascontiguousarray(terms.as_vector().reshape(1, 5, 3))
        unit = np.zeros(n, dtype=np.int64)
    else:
        unit = _check_unit_index(unit_index, n)
        if C_m50_platform is not None:
            Cmp = _check_rotations("C_m50_platform", C_m50_platform)
            n_units = Cmp.shape[0]
        elif terms is not None and hasattr(terms, "__len__") and not isinstance(terms, ErrorTerms):
            n_units = len(terms)
        else:
            n_units = int(unit.max()) + 1 if unit.min() >= 0 else 1
        T = _check_terms("terms", terms, n_units)
        _check_unit_range(unit, n_units)
        if C_m50_platform is None:
            Cmp = np.ascontiguousarray(np.broadcast_to(quat_to_matrix(q0), (n_units, 3, 3)))
    has_terms = np.ascontiguousarray(np.any(T != 0.0, axis=(1, 2)))
    Cg = np.ascontiguousarray(frames.C_m50_jsb.as_matrix())
    r = np.empty((n, 3))
    v = np.empty((n, 3))
    q = np.empty((n, 4))
    a = np.empty((n, 3))
    fp = np.empty((n, 3))
    _integrate_kernel(t, w_x, f_x, r0, v0, q0, Cmp, T, has_terms, unit, Cg, degree, r, v, q, a, fp)
    return Nominal(t=t, r=r, v=v, q=q, a_sf=a, f_platform=fp)


# ------------------------------------------------------------------ transition matrix


@njit(cache=True)
def _Fnn_at(i, r, a, Cg, degree, G, Fnn):
    """Navigation block F_nn of the continuous error dynamics at sample i (DESIGN.md)."""
    gravity_gradient_m50_scalar(r[i, 0], r[i, 1], r[i, 2], Cg, degree, G)
    for p in range(9):
        for c in range(9):
            Fnn[p, c] = 0.0
    for p in range(3):
        Fnn[p, 3 + p] = 1.0                                 # δṙ = δv
        for c in range(3):
            Fnn[3 + p, c] = G[p, c]                         # δv̇ = G δr …
    ax, ay, az = a[i, 0], a[i, 1], a[i, 2]                  # … − [a_sf×] δθ
    Fnn[3, 7] = az
    Fnn[3, 8] = -ay
    Fnn[4, 6] = -az
    Fnn[4, 8] = ax
    Fnn[5, 6] = ay
    Fnn[5, 7] = -ax


@njit(cache=True)
def _Fne_of(Cmp, f0, f1, f2, Fne):
    """Error-term block F_ne (9, 15) of one unit from its C_M50_P and f_P."""
    for p in range(9):
        for c in range(15):
            Fne[p, c] = 0.0
    for p in range(3):
        for c in range(3):
            C = Cmp[p, c]
            f = f0 if c == 0 else (f1 if c == 1 else f2)
            Fne[3 + p, 3 + c] = -C                          # accel bias
            Fne[3 + p, 6 + c] = -C * f                      # accel scale
            Fne[6 + p, c] = C                               # gyro bias (drift)
            Fne[6 + p, 9 + c] = C * f                       # g-sensitive drift
            Fne[6 + p, 12 + c] = C * f * f                  # g²-sensitive drift


@njit(cache=True)
def _Fne_at(i, u, unit, a, fp, Cmp_u, Fne):
    """F_ne of unit u at sample i: f_P from the nominal when sample i is unit u's, else
    Cᵀ_M50_P(u)·a_sf (the end sample of u's last interval, already another unit's)."""
    Cmp = Cmp_u[u]
    if unit[i] == u:
        _Fne_of(Cmp, fp[i, 0], fp[i, 1], fp[i, 2], Fne)
    else:
        f0 = Cmp[0, 0] * a[i, 0] + Cmp[1, 0] * a[i, 1] + Cmp[2, 0] * a[i, 2]
        f1 = Cmp[0, 1] * a[i, 0] + Cmp[1, 1] * a[i, 1] + Cmp[2, 1] * a[i, 2]
        f2 = Cmp[0, 2] * a[i, 0] + Cmp[1, 2] * a[i, 1] + Cmp[2, 2] * a[i, 2]
        _Fne_of(Cmp, f0, f1, f2, Fne)


@njit(cache=True)
def _matmul(A, B, out):
    n, m = A.shape
    p = B.shape[1]
    for i in range(n):
        for j in range(p):
            s = 0.0
            for k in range(m):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@njit(cache=True)
def _transition_kernel(t, r, a, fp, Cmp_u, unit, epochs, Cg, degree, max_step, Phi_nn, Phi_ne):
    """Cmp_u (U, 3, 3); Phi_ne (E, 9, 15U), block u driven on the sub-steps of unit u."""
    nc = Phi_ne.shape[2]
    G = np.empty((3, 3))
    Fnn0 = np.empty((9, 9))
    Fne0 = np.empty((9, 15))
    Fnn1 = np.empty((9, 9))
    Fne1 = np.empty((9, 15))
    Fd = np.empty((9, 9))
    Fd2 = np.empty((9, 9))
    Fd3 = np.empty((9, 9))
    Ann = np.empty((9, 9))
    M = np.empty((9, 9))
    Ane = np.empty((9, 15))
    Bd = np.empty((9, 15))
    Pnn = np.empty((9, 9))
    Pne = np.empty((9, nc))
    Tnn = np.empty((9, 9))
    Tne = np.empty((9, nc))
    E = epochs.shape[0]
    for p in range(9):
        for c in range(9):
            Phi_nn[0, p, c] = 1.0 if p == c else 0.0
        for c in range(nc):
            Phi_ne[0, p, c] = 0.0
    tol = 1e-9 * max_step
    for e in range(1, E):
        i0 = epochs[e - 1]
        i1 = epochs[e]
        for p in range(9):
            for c in range(9):
                Pnn[p, c] = 1.0 if p == c else 0.0
            for c in range(nc):
                Pne[p, c] = 0.0
        ia = i0
        u = unit[ia]
        _Fnn_at(ia, r, a, Cg, degree, G, Fnn0)
        _Fne_at(ia, u, unit, a, fp, Cmp_u, Fne0)
        while ia < i1:
            if unit[ia] != u:                               # a unit switch at sample ia
                u = unit[ia]
                _Fne_at(ia, u, unit, a, fp, Cmp_u, Fne0)
            ib = ia + 1                                     # ≥ one sample interval
            while ib < i1 and unit[ib] == u and t[ib + 1] - t[ia] <= max_step + tol:
                ib += 1                                     # … of one unit only
            dt = t[ib] - t[ia]
            _Fnn_at(ib, r, a, Cg, degree, G, Fnn1)
            _Fne_at(ib, u, unit, a, fp, Cmp_u, Fne1)
            for p in range(9):                              # F averaged over the two ends
                for c in range(9):
                    Fd[p, c] = 0.5 * (Fnn0[p, c] + Fnn1[p, c]) * dt
                for c in range(15):
                    Bd[p, c] = 0.5 * (Fne0[p, c] + Fne1[p, c]) * dt
            _matmul(Fd, Fd, Fd2)
            _matmul(Fd2, Fd, Fd3)
            # A = exp of the block-triangular [[Fd, Bd], [0, 0]] to third order
            for p in range(9):
                for c in range(9):
                    idn = 1.0 if p == c else 0.0
                    Ann[p, c] = idn + Fd[p, c] + 0.5 * Fd2[p, c] + Fd3[p, c] / 6.0
                    M[p, c] = idn + 0.5 * Fd[p, c] + Fd2[p, c] / 6.0
            _matmul(M, Bd, Ane)
            _matmul(Ann, Pne, Tne)
            _matmul(Ann, Pnn, Tnn)
            c0 = 15 * u
            for p in range(9):
                for c in range(9):
                    Pnn[p, c] = Tnn[p, c]
                for c in range(nc):
                    Pne[p, c] = Tne[p, c]
                for c in range(15):
                    Pne[p, c0 + c] = Tne[p, c0 + c] + Ane[p, c]
            ia = ib
            for p in range(9):
                for c in range(9):
                    Fnn0[p, c] = Fnn1[p, c]
                for c in range(15):
                    Fne0[p, c] = Fne1[p, c]
        for p in range(9):
            for c in range(9):
                Phi_nn[e, p, c] = Pnn[p, c]
            for c in range(nc):
                Phi_ne[e, p, c] = Pne[p, c]


def transition(nominal: Nominal, C_m50_platform, epoch_index, frames, *, max_step_s=0.1,
               gravity_degree=2, unit_index=None) -> tuple[np.ndarray, np.ndarray]:
    """Error-state transition from filter epoch e−1 to e along ``nominal``.

    Error state: δr, δv (true − nominal, M50), δθ with C_true = exp([δθ×])·C_nominal
    (M50 axes), and the 15 error terms δ = true − estimate (:meth:`ErrorTerms.as_vector`
    order, constant). Continuous dynamics (Titterton & Weston 2004 §12.3; paper eqs. 4–5)::

        δṙ = δv
        δv̇ = G(r) δr − [a_sf×] δθ − C_MP δb − C_MP diag(f_P) δk
        δθ̇ = C_MP (δd + diag(f_P) δk1 + diag(f_P∘f_P) δk2)

    G = ∂g/∂r by central differences of the numba zonal kernel. Integrated in sub-steps
    of at most ``max_step_s`` ending on sample times (at least one sample interval), F
    averaged over each sub-step's ends, A = I + FΔ + F²Δ²/2 + F³Δ³/6 in blocks.

    With ``unit_index`` ((N,) integers, as given to :func:`integrate`), C_m50_platform is
    (U, 3, 3) and there are 15 error terms per unit: columns 15u:15u+15 of ``Phi_ne`` are
    the sensitivity to unit u's terms, driven only on the intervals k with
    ``unit_index[k] == u``. Sub-steps never cross a sample where the unit changes; at the
    end sample of a unit's last interval (already the next unit's) its f_P is
    C_M50_P(u)ᵀ·a_sf.

    Returns ``Phi_nn`` (E, 9, 9) and ``Phi_ne`` (E, 9, 15), with ``unit_index``
    (E, 9, 15·U); entry 0 is I / 0.
    """
    t = np.ascontiguousarray(nominal.t, dtype=float)
    n = len(t)
    r = _check_series("nominal.r", nominal.r, n)
    a = _check_series("nominal.a_sf", nominal.a_sf, n)
    fp = _check_series("nominal.f_platform", nominal.f_platform, n)
    if unit_index is None:
        Cmp = _check_rotation("C_m50_platform", C_m50_platform)[None]
        unit = np.zeros(n, dtype=np.int64)
    else:
        unit = _check_unit_index(unit_index, n)
        Cmp = _check_rotations("C_m50_platform", C_m50_platform)
        _check_unit_range(unit, Cmp.shape[0])
    degree = _check_degree(gravity_degree)
    idx = np.asarray(epoch_index)
    if idx.ndim != 1 or len(idx) < 1 or not np.issubdtype(idx.dtype, np.integer):
        raise InputError(f"epoch_index: expected a non-empty 1-D integer array, got "
                         f"shape {idx.shape} dtype {idx.dtype}")
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    bad = (idx < 0) | (idx >= n)
    if bad.any():
        k = _first_bad(bad)
        raise InputError(f"epoch_index: entry {k} ({idx[k]}) is outside the {n} nominal samples")
    bad = np.diff(idx) <= 0
    if bad.any():
        k = _first_bad(bad) + 1
        raise InputError(f"epoch_index: entry {k} ({idx[k]}) is not after entry {k - 1} ({idx[k - 1]})")
    if not (np.isfinite(max_step_s) and max_step_s > 0.0):
        raise InputError(f"max_step_s: {max_step_s!r}, expected a positive number")
    Cg = np.ascontiguousarray(frames.C_m50_jsb.as_matrix())
    E = len(idx)
    Phi_nn = np.empty((E, N_NAV, N_NAV))
    Phi_ne = np.empty((E, N_NAV, N_TERMS * Cmp.shape[0]))
    _transition_kernel(t, r, a, fp, Cmp, unit, idx, Cg, degree, float(max_step_s), Phi_nn, Phi_ne)
    return Phi_nn, Phi_ne
