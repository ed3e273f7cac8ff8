"""ACIP strapdown data: calibration, thinning 170 → 50 Hz, and IMU-minus-ACIP differences.

The ACIP (Aerodynamic Coefficient Identification Package) outputs body rates and body
accelerations directly at 170 Hz (paper, Introduction; Figs. 5–6). Its error model is the
paper's eqs. (1)–(2) written forwards, per triad (gyros, accelerometers), in sensor axes:

    m = (I + diag(k)) · C_s_b · x + b          (+ noise and structural vibration)

with x the true body-axis quantity, C_s_b = exp([μ×]) a small misalignment rotation
(rotation vector μ, rad), k the scale-factor errors and b the biases (rad/s, m/s²). The
correction (eqs. 1–2 with T = C_s_bᵀ (I + diag(k))⁻¹) inverts it exactly. The forward
model lives here too so that the simulator and the correction share one convention.

Thinning: a polyphase anti-alias FIR (``scipy.signal.resample_poly``) onto an exact
50 Hz grid — the default, because the structural modes and noise above 25 Hz would
otherwise alias into the band — or plain nearest-sample decimation (``method="nearest"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import h5py
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import resample_poly
from scipy.spatial.transform import Rotation

from estimator.errors import InputError
from estimator.h5store import read_array, read_group, write_array
from estimator.records import AcipData, StrapdownData, check_time_series


def _vec(x) -> np.ndarray:
    return np.asarray(x, dtype=float).reshape(3)


@dataclass
class TriadCalibration:
    """One sensor triad: bias (SI), scale-factor errors k (1) and misalignment rotation vector μ (rad)."""

    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scale_factor: np.ndarray = field(default_factory=lambda: np.zeros(3))
    misalignment: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        self.bias, self.scale_factor, self.misalignment = (
            _vec(self.bias), _vec(self.scale_factor), _vec(self.misalignment))
        for name in ("bias", "scale_factor", "misalignment"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise InputError(f"acip calibration: {name} is not finite")
        if np.any(self.scale_factor <= -1.0):
            raise InputError("acip calibration: scale_factor must be > -1")

    def measure(self, x: np.ndarray) -> np.ndarray:
        """Forward model m = (I + diag k) C_s_b x + b (no noise)."""
        return (1.0 + self.scale_factor) * Rotation.from_rotvec(self.misalignment).apply(x) + self.bias

    def correct(self, m: np.ndarray) -> np.ndarray:
        """Inverse model x = C_s_bᵀ (I + diag k)⁻¹ (m − b) (paper eqs. 1–2)."""
        return Rotation.from_rotvec(self.misalignment).inv().apply((np.asarray(m) - self.bias)
                                                                    / (1.0 + self.scale_factor))


@dataclass
class AcipCalibration:
    """The ACIP's known calibration: gyro triad (rad/s) and accelerometer triad (m/s²).

    Stored under ``/acip/calibration`` (``rate_*``, ``accel_*`` datasets).
    """

    rate: TriadCalibration = field(default_factory=TriadCalibration)
    accel: TriadCalibration = field(default_factory=TriadCalibration)

    _UNITS = {"rate": "rad/s", "accel": "m/s^2"}

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group("acip/calibration")
        for triad, unit in self._UNITS.items():
            c = getattr(self, triad)
            write_array(g, f"{triad}_bias", c.bias, unit, frame="sensor")
            write_array(g, f"{triad}_scale_factor", c.scale_factor, "1")
            write_array(g, f"{triad}_misalignment", c.misalignment, "rad",
                        description="rotation vector, body to sensor axes")
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group) -> "AcipCalibration":
        g = read_group(parent, "acip/calibration")
        triads = {t: TriadCalibration(*(read_array(g, f"{t}_{n}") for n in
                                        ("bias", "scale_factor", "misalignment")))
                  for t in cls._UNITS}
        return cls(**triads)


def _check(acip: AcipData) -> None:
    check_time_series("acip", acip, ("w_body", "f_body"))


def correct(acip: AcipData, calibration: AcipCalibration) -> AcipData:
    """Remove the known bias, scale factor and misalignment from ACIP data (paper eqs. 1–2)."""
    _check(acip)
    return AcipData(t=np.array(acip.t, float), w_body=calibration.rate.correct(acip.w_body),
                    f_body=calibration.accel.correct(acip.f_body), lever_arm_m=acip.lever_arm_m)


def sample_rate_hz(t: np.ndarray, tolerance: float = 1e-3) -> float:
    """The uniform sample rate of ``t``; InputError naming the first sample off the clock."""
    t = np.asarray(t, float)
    dt = np.diff(t)
    step = float(np.median(dt))
    k = np.rint((t - t[0]) / step)
    off = np.abs(t - t[0] - k * step) > tolerance * step
    if off.any() or np.any(np.diff(k) != 1):
        i = int(np.flatnonzero(off | np.r_[False, np.diff(k) != 1])[0])
        raise InputError(f"acip: t sample {i} ({t[i]:.4f} s) is off the uniform "
                         f"{1 / step:.3f} Hz clock (gap or jitter); split the record first")
    return 1.0 / step


def thin(acip: AcipData, rate_hz: float = 50.0, method: str = "polyphase") -> AcipData:
    """Resample uniform ACIP data to ``rate_hz``.

    ``polyphase``: ``resample_poly`` with its Kaiser-window anti-alias FIR (cut-off at the
    output Nyquist frequency, linear-trend padding at the ends) onto t0 + j / rate_hz.
    ``nearest``: plain decimation, the input sample nearest each output tick (keeps its
    own time tag; aliases whatever lies above rate_hz / 2).
    """
    _check(acip)
    if not rate_hz > 0:
        raise InputError(f"acip thinning: rate_hz must be > 0, got {rate_hz}")
    t = np.asarray(acip.t, float)
    fs = sample_rate_hz(t)
    if rate_hz > fs * (1 + 1e-9):
        raise InputError(f"acip thinning: rate_hz {rate_hz} exceeds the input rate {fs:.3f} Hz")
    if method == "nearest":
        n_out = int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
        idx = np.unique(np.rint(np.arange(n_out) * fs / rate_hz).astype(int).clip(0, len(t) - 1))
        return AcipData(t=t[idx], w_body=np.asarray(acip.w_body)[idx], f_body=np.asarray(acip.f_body)[idx],
                        lever_arm_m=acip.lever_arm_m)
    if method != "polyphase":
        raise InputError(f"acip thinning: unknown method {method!r} (polyphase, nearest)")
    ratio = Fraction(rate_hz / fs).limit_denominator(1000)
    up, down = ratio.numerator, ratio.denominator
    data = np.concatenate([acip.w_body, acip.f_body], axis=1)
    out = resample_poly(data, up, down, axis=0, padtype="line")
    t_out = t[0] + np.arange(len(out)) * down / (up * fs)
    keep = t_out <= t[-1] + 1e-9
    return AcipData(t=t_out[keep], w_body=out[keep, :3], f_body=out[keep, 3:], lever_arm_m=acip.lever_arm_m)


@dataclass
class ClockOffset:
    """ACIP time tag minus IMU time of the same instant (s): the ACIP sample tagged τ was
    taken at IMU time τ − offset_s. ``sigma_s``: formal 1σ of the estimate (white-residual
    least squares; optimistic for the coloured residuals of structural modes), NaN if given."""

    offset_s: float
    sigma_s: float = float("nan")
    estimated: bool = False


def estimate_clock_offset(strapdown: StrapdownData, acip: AcipData, *, search_s: float = 1.0,
                          iterations: int = 3) -> ClockOffset:
    """The ACIP clock's offset from the IMU's, from the body rates (both body axes).

    Model: w_acip(τ) = (1 + k)∘w_imu(τ − δ) + b per axis (b, k absorb an uncalibrated
    package). 1. Coarse: the discrete cross-correlation (``scipy.signal.correlate``) of
    the de-meaned ACIP rates with the IMU rates interpolated to the ACIP tags (uniform),
    summed over the axes, peak within ±``search_s``, refined to sub-sample by the parabola
    through the peak and its neighbours. 2. Fine: Gauss–Newton least squares of δ, b, k
    (Jacobian of δ: −(1 + k)∘ẇ_imu), so the reversals — where ẇ is large — carry the
    estimate. Raises InputError when the rates hold too little dynamics to fix δ.
    """
    from scipy.signal import correlate, correlation_lags
    finite = np.isfinite(strapdown.w_body).all(axis=1)
    ts = np.asarray(strapdown.t, float)[finite]
    spline = CubicSpline(ts, np.asarray(strapdown.w_body, float)[finite], axis=0)
    t = np.asarray(acip.t, float)
    sel = (t >= ts[0] + search_s) & (t <= ts[-1] - search_s)
    if sel.sum() < 50:
        raise InputError(f"acip clock offset: fewer than 50 ACIP samples inside the IMU span "
                         f"[{ts[0]:.3f}, {ts[-1]:.3f}] s less the ±{search_s} s search")
    t, y = t[sel], np.asarray(acip.w_body, float)[sel]
    dt = float(np.median(np.diff(t)))
    x = spline(t)
    yc, xc = y - y.mean(axis=0), x - x.mean(axis=0)
    c = sum(correlate(yc[:, k], xc[:, k], mode="full", method="fft") for k in range(3))
    lags = correlation_lags(len(yc), len(xc), mode="full")
    inside = np.abs(lags) * dt <= search_s
    c, lags = c[inside], lags[inside]
    i = int(np.clip(np.argmax(c), 1, len(c) - 2))
    den = c[i - 1] - 2.0 * c[i] + c[i + 1]
    delta = (lags[i] + (0.5 * (c[i - 1] - c[i + 1]) / den if den < 0 else 0.0)) * dt
    if not np.any(spline(t, 1)):
        raise InputError("acip clock offset: the IMU body rates are constant, so they cannot fix "
                         "the offset; give clock_offset_s")
    n = len(t)
    gain = np.ones(3)                               # 1 + k of the previous iteration
    A = np.zeros((3 * n, 7))                        # unknowns [δ, b (3), k (3)], the axes stacked
    r = np.empty(3 * n)
    for _ in range(iterations):
        xs, xd = spline(t - delta), spline(t - delta, 1)
        for k in range(3):
            rows = slice(k * n, (k + 1) * n)
            A[rows, 0] = -gain[k] * xd[:, k]
            A[rows, 1 + k] = 1.0
            A[rows, 4 + k] = xs[:, k]
            r[rows] = y[:, k] - gain[k] * xs[:, k]
        sol, *_ = np.linalg.lstsq(A, r, rcond=None)
        delta += sol[0]
        gain = gain + sol[4:]
    resid = r - A @ sol
    cov = np.linalg.pinv(A.T @ A)[0, 0]
    sigma = float(np.sqrt(resid @ resid / (3 * n - 7) * cov))
    if not np.isfinite(sigma) or sigma > 0.1 * search_s or abs(delta) > search_s:
        raise InputError(f"acip clock offset: not determined by the body rates (estimate "
                         f"{delta * 1e3:.1f} ± {sigma * 1e3:.1f} ms within ±{search_s} s); give clock_offset_s")
    return ClockOffset(offset_s=float(delta), sigma_s=sigma, estimated=True)


@dataclass
class AcipDifference:
    """IMU (equivalent strapdown) minus ACIP on the ACIP time tags (paper Fig. 6).

    t : (N,) the ACIP samples' times on the IMU clock (tags − clock offset). dw : (N, 3)
    rad/s, df : (N, 3) m/s², both at the CG. mean_*, std_* : (3,) μ and σ over the window,
    excluding samples where the IMU data were bridging a gap (``in_gap``). clock : the
    ACIP clock offset applied (estimated or given).
    """

    t: np.ndarray
    dw: np.ndarray
    df: np.ndarray
    in_gap: np.ndarray
    mean_w: np.ndarray
    std_w: np.ndarray
    mean_f: np.ndarray
    std_f: np.ndarray
    clock: ClockOffset = field(default_factory=lambda: ClockOffset(0.0))

    @property
    def clock_offset_s(self) -> float:
        return self.clock.offset_s


def difference(strapdown: StrapdownData, acip: AcipData, window: tuple[float, float] | None = None,
               calibration: AcipCalibration | None = None, rate_hz: float | None = 50.0,
               method: str = "polyphase", clock_offset_s: float | None = None,
               clock_search_s: float = 1.0, lever_arm: bool = True) -> AcipDifference:
    """IMU-minus-ACIP differences with mean μ and σ over ``window`` (paper Fig. 6).

    The ACIP data are corrected with ``calibration`` (if given), thinned to ``rate_hz``
    (None: keep the input rate), put on the IMU clock — ``clock_offset_s`` if given, else
    :func:`estimate_clock_offset` (±``clock_search_s``) — cut to ``window`` (IMU time) and
    to the span of the strapdown data, and moved to the CG (``lever_arm``, from
    ``acip.lever_arm_m``): f_cg = f_r − ω̇×r − ω×(ω×r) with the IMU's ω and ω̇ (the
    strapdown rates' cubic spline and its derivative). The IMU's, not the ACIP's own:
    differentiating the ACIP rates amplifies its structural modes (0.04 °/s at 5–14 Hz is
    1.3–4 °/s², i.e. 2–7 mg at 1 m) while the IMU's ω̇ is a smooth spline of a 1 Hz fit, and
    the modes are not rigid-body motion a lever-arm formula could transfer anyway. The
    strapdown data (non-finite samples dropped) are interpolated to the ACIP times with a
    cubic spline.
    """
    from estimator.preprocess import lever_arm_acceleration
    data = correct(acip, calibration) if calibration is not None else acip
    if rate_hz is not None:
        data = thin(data, rate_hz, method)
    finite = np.isfinite(strapdown.w_body).all(axis=1) & np.isfinite(strapdown.f_body).all(axis=1)
    if finite.sum() < 2:
        raise InputError("acip difference: fewer than 2 finite strapdown samples")
    if clock_offset_s is None:
        clock = estimate_clock_offset(strapdown, data, search_s=clock_search_s)
    elif np.isfinite(clock_offset_s):
        clock = ClockOffset(float(clock_offset_s))
    else:
        raise InputError(f"acip difference: clock_offset_s must be finite, got {clock_offset_s!r}")
    t_acip = np.asarray(data.t, float) - clock.offset_s
    ts = np.asarray(strapdown.t, float)[finite]
    lo, hi = (ts[0], ts[-1]) if window is None else (max(window[0], ts[0]), min(window[1], ts[-1]))
    sel = (t_acip >= lo) & (t_acip <= hi)
    if sel.sum() < 2:
        raise InputError(f"acip difference: fewer than 2 ACIP samples in [{lo:.3f}, {hi:.3f}] s "
                         "within the strapdown data span")
    t = t_acip[sel]
    w_spline = CubicSpline(ts, np.asarray(strapdown.w_body)[finite], axis=0)
    w_imu = w_spline(t)
    f_imu = CubicSpline(ts, np.asarray(strapdown.f_body)[finite], axis=0)(t)
    f_acip = data.f_body[sel]
    r = np.asarray(data.lever_arm_m, float)
    if lever_arm and np.any(r != 0.0):
        f_acip = f_acip - lever_arm_acceleration(w_imu, w_spline(t, 1), r)
    gap_idx = np.clip(np.searchsorted(ts, t), 1, len(ts) - 1)
    in_gap = np.asarray(strapdown.in_gap, bool)[finite]
    in_gap = in_gap[gap_idx] | in_gap[gap_idx - 1]
    dw = w_imu - data.w_body[sel]
    df = f_imu - f_acip
    use = ~in_gap if (~in_gap).sum() >= 2 else np.ones(len(t), bool)
    return AcipDifference(t=t, dw=dw, df=df, in_gap=in_gap,
                          mean_w=dw[use].mean(axis=0), std_w=dw[use].std(axis=0, ddof=1),
                          mean_f=df[use].mean(axis=0), std_f=df[use].std(axis=0, ddof=1), clock=clock)
