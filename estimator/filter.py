"""Best estimated trajectory: iterated error-state Kalman filter and RTS smoother (filterpy).

The nominal trajectory is integrated outside the filter (:mod:`estimator.strapdown`); the
filter estimates the error of that nominal, δx = [δr, δv, δθ, δd, δb, δk, δk1, δk2,
range biases, station parameters, platform-error states (:mod:`estimator.platform_errors`)] (M50 axes for the navigation part, C_true = exp([δθ×])·C_nominal; the
sensor error terms in platform axes as the paper's eqs. 4–5 write them), with filterpy's
``KalmanFilter`` (per-epoch F = Φ, Q, scalar H, R; Joseph-form update) forward and its
``rts_smoother`` backward. The smoothed correction at the first epoch is applied to the
initial state and the error terms, the nominal is re-integrated and re-linearized, and
the loop stops when that correction is far below its σ (Gauss–Newton on the MAP problem:
the prior keeps its original mean; DESIGN.md, "Estimator formulations").

One module (over 700 lines) because the hybrid's state layout, its inputs, its radar-row
linearization (with the light-time, troposphere and station-parameter modifiers) and the
assembly of its result all index the same error-state vector; the generic iteration is
already apart (:mod:`estimator.iteration`), and the layout is the next candidate to move.

Formulations (Heck et al., "Comparison of the Hybrid Inertial Formulation With a
Classical Inertial Formulation"):

* ``hybrid`` — the paper's: the nominal attitude is integrated from the equivalent
  strapdown body rates, velocity from C_M50_b·f_b; the initial attitude is the nominal
  REFSMMAT times the resolver attitude at t0, so its error is the platform misalignment
  ε0, which δθ solves from tracking;
* ``classical``, ``classical_no_misalignment`` — their own code path,
  :mod:`estimator.classical`; shared with the hybrid: :func:`measurement_setup`,
  :func:`build_layout`, :func:`prior_covariance`, the radar rows, the instruments' noise
  and :func:`estimator.iteration.iterate`.

Noise model (what the scenario states, nothing inflated): accelerometer noise as a
velocity random walk; the 1-count velocity quantization as a white, non-accumulating
velocity error (σ = q/√12, DESIGN.md) whose integral random-walks the position and which
adds to the range-rate noise; the resolver errors as a white attitude error on the output
(they cancel in C_M50_b·f_b), full 3×3 through the gimbal geometry and scaled by the
preprocessor's noise gain; optional angle random walk. The white terms are added to the
reported covariance.

Iteration (:mod:`estimator.iteration`, generic; this module builds the hybrid's nominal,
Φ, Q, H and R for it): damped Gauss–Newton on the MAP cost (prior + measurement terms,
:func:`estimator.iteration.map_cost`): each smoothed correction is applied with the largest step length that
does not increase the cost; an unconverged result is the last nominal plus its own
correction (each correction carried once). ``history`` holds the cost per iteration.

It stays one module (over 700 lines since the measurement modifiers joined the rows'
linearization): the options, the state layout, the row linearization and the result
assembly all read the same layout, and splitting them would pass it through every call.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator
from scipy.spatial.transform import Rotation

from estimator import light_time
from estimator import measurements as meas
from estimator import platform_errors as pe
from estimator import station_parameters as stpar
from estimator import troposphere
from estimator.errors import InputError
from estimator.estimate import Estimate, Residuals, StateHistory
from estimator.frames import OMEGA_EARTH_RAD_S, EarthFrames
from estimator.gimbals import resolver_attitude_covariance
from estimator.gravity import gravitation_m50
from estimator.iteration import Problem, iterate
from estimator.records import InitialState, StrapdownData, Tracking
from estimator.strapdown import N_NAV, ErrorTerms, integrate, transition

ARCSEC = math.pi / (180.0 * 3600.0)
DEG_H = math.pi / (180.0 * 3600.0)
G0 = 9.80665
FORMULATIONS = ("hybrid", "classical", "classical_no_misalignment")
TERM_NAMES = ("gyro_bias", "accel_bias", "accel_scale", "gyro_g_sensitive", "gyro_g2_sensitive")
"""The error-term blocks, in the order of :class:`estimator.strapdown.ErrorTerms`."""



class EstimatorOptions(pe.PlatformErrorOptions):
    """Estimator settings (the ``estimate`` section of a scenario; ``bet estimate`` flags).

    Priors and noise are 1σ per axis, Table 1 (calibrated) by default. A prior of 0 removes
    that error term (or the range biases) from the state.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    formulation: Literal["hybrid", "classical", "classical_no_misalignment"] = "hybrid"
    epoch_rate_hz: float = Field(1.0, gt=0.0, le=50.0, description="filter epochs (and output grid)")
    transition_step_s: float = Field(0.1, gt=0.0, le=1.0, description="Φ integration sub-step")
    max_iterations: int = Field(8, ge=1, le=50)
    convergence_sigma: float = Field(0.01, gt=0.0, description="stop when every initial-state and "
                                     "error-term correction is below this many of its σ")
    gravity_degree: Literal[2, 3, 4] = 2
    prior_position_m: float = Field(1000.0, gt=0.0)
    prior_velocity_mps: float = Field(1.0, gt=0.0)
    # The sensor-error priors and noise: None = unset, resolved (:meth:`resolve`) from the
    # caller's defaults (bet run: the scenario's sensors) or else Table 1 (SENSOR_DEFAULTS).
    prior_attitude_arcsec: float | None = Field(None, gt=0.0, description="initial misalignment ε0")
    prior_gyro_bias_deg_h: float | None = Field(None, ge=0.0)
    prior_accel_bias_ug: float | None = Field(None, ge=0.0)
    prior_accel_scale_ppm: float | None = Field(None, ge=0.0)
    prior_gyro_g_sensitive_deg_h_g: float | None = Field(None, ge=0.0)
    prior_gyro_g2_sensitive_deg_h_g2: float | None = Field(None, ge=0.0)
    prior_range_bias_m: float | list[float] | None = Field(
        None, description="range-bias 1σ: one value for every station or a list in "
        "/tracking/stations order; 0: that station's bias is not estimated")
    accel_noise_ug: float | None = Field(None, ge=0.0, description="1σ of the 1-s average acceleration (VRW)")
    gyro_random_drift_deg_rt_h: float | None = Field(None, ge=0.0, description="angle random walk")
    velocity_quantum_mps: float | None = Field(None, ge=0.0, description="accumulator count (white velocity error)")
    downlist_interval_s: float | None = Field(None, gt=0.0, description="platform sample spacing")
    resolver_sigma_arcsec: float | None = Field(
        None, ge=0.0, description="1σ white error of each gimbal resolver (quantization and "
        "noise: √(q²/12 + σ_n²)); mapped onto the attitude through the gimbal geometry")
    navbase_pitch_deg: float | None = Field(None, ge=-90.0, le=90.0,
                                            description="IMU case nose-up on the navigation base")
    dynamic_data: Literal["imu", "acip"] = Field("imu", description="the body data the strapdown "
                                                 "formulation integrates: the IMU-derived or the ACIP's")
    acip_calibration: Literal["none", "imu_window"] = Field(
        "none", description="imu_window: the ACIP terms calibrated against the IMU body data on a "
        "quiescent window, their covariance the BET's prior")
    acip_calibration_window_s: tuple[float, float] | None = Field(
        None, description="the window (IMU time); None: first sample to 10 s before the first roll")
    acip_clock_offset_s: float | None = Field(None, description="ACIP tag − IMU time; None: estimated")
    acip_rate_hz: float = Field(10.0, gt=0.0, description="the ACIP data decimated to this rate")
    acip_passband_hz: float = Field(2.0, gt=0.0)
    acip_stopband_hz: float = Field(4.5, gt=0.0, description="below the first mode (5.2 Hz) and "
                                    "the output Nyquist frequency")
    acip_stopband_db: float = Field(60.0, gt=20.0)
    # the ACIP's stated statistics (None: resolved from the sensors section, else ACIP spec)
    prior_acip_rate_bias_dps: tuple[float, float, float] | None = None
    prior_acip_accel_bias_mg: tuple[float, float, float] | None = None
    prior_acip_rate_scale_ppm: float | None = Field(None, ge=0.0)
    prior_acip_accel_scale_ppm: float | None = Field(None, ge=0.0)
    prior_acip_rate_misalignment_arcsec: float | None = Field(None, ge=0.0)
    prior_acip_accel_misalignment_arcsec: float | None = Field(None, ge=0.0)
    acip_rate_noise_dps: float | None = Field(None, ge=0.0, description="white, per package sample")
    acip_accel_noise_mg: float | None = Field(None, ge=0.0, description="white, per package sample")
    acip_sample_rate_hz: float | None = Field(None, gt=0.0)
    acip_modes: list[dict] | None = Field(None, description="structural modes: frequency_hz, "
                                          "damping_ratio, rate_rms_dps (3), accel_rms_mg (3)")
    light_time: Literal["model", "ignore"] | None = Field(None, description="the signal's flight "
                                                          "time (estimator.light_time)")
    troposphere: Literal["model", "ignore"] | None = Field(None, description="closed-form refraction "
                                                           "correction from N_s (estimator.troposphere)")
    surface_refractivity_n: float | list[float] | None = Field(
        None, description="each station's surface refractivity (one value or a list in "
        "/tracking/stations order) for the troposphere correction")
    refractivity_scale_height_m: float | None = Field(None, ge=0.0, description="scale height of "
                                                      "the exponential profile; 0: CRPL from N_s")
    troposphere_scale_sigma: float | None = Field(None, ge=0.0, description="1σ relative error of "
                                                  "the closed-form range and elevation corrections "
                                                  "(states per station; 0: not estimated)")
    station_survey_sigma_m: float | None = Field(None, ge=0.0, description="1σ per ENU axis of "
                                                 "each station's survey error (0: not a state)")
    clock_drift_sigma_ms_h: float | None = Field(None, ge=0.0, description="1σ of each station "
                                                 "clock's drift (0: not a state)")
    clock_offset_sigma_ms: float | None = Field(None, ge=0.0, description="1σ of each station "
                                                "clock's offset (0: not a state)")
    angle_bias_sigma_mrad: float | None = Field(None, ge=0.0, description="1σ of each station's "
                                                "azimuth and elevation bias (0: not a state)")
    station_parameters: Literal["estimate", "consider"] = Field(
        "estimate", description="station survey, clock, angle-bias and troposphere states: "
        "estimated, or considered (Schmidt: in the covariance, never corrected)")
    gate_sigma: float = Field(5.0, gt=0.0, description="reject a measurement beyond this many σ of its innovation")
    gate_arm_position_sigma_m: float = Field(100.0, gt=0.0, description="gating starts once the "
                                             "position σ (largest axis) is below this")

    def resolve(self, **defaults) -> "EstimatorOptions":
        """Every unset (None) sensor field from ``defaults``, else :data:`SENSOR_DEFAULTS`."""
        update = {k: defaults.get(k, v) for k, v in SENSOR_DEFAULTS.items() if getattr(self, k) is None}
        return self.model_copy(update=update) if update else self

    @field_validator("prior_range_bias_m", "surface_refractivity_n")
    @classmethod
    def _non_negative(cls, value):
        values = value if isinstance(value, list) else [value]
        if any(v is not None and not v >= 0.0 for v in values):
            raise ValueError("must be ≥ 0")
        return value

    def per_station(self, name: str, n_stations: int) -> np.ndarray:
        """A field given as one value for every station or a list in /tracking/stations order."""
        value = getattr(self, name)
        if isinstance(value, list):
            if len(value) != n_stations:
                raise InputError(f"estimate.{name}: {len(value)} values for {n_stations} stations")
            return np.asarray(value, float)
        return np.full(n_stations, float(value))

    def range_bias_sigmas(self, n_stations: int) -> np.ndarray:
        """The a-priori range-bias 1σ of each station (m)."""
        return self.per_station("prior_range_bias_m", n_stations)

    def surface_refractivities(self, n_stations: int) -> np.ndarray:
        """Each station's surface refractivity N_s (N units) for the troposphere correction."""
        return self.per_station("surface_refractivity_n", n_stations)

    def term_sigmas(self) -> dict[str, float]:
        """A-priori 1σ of each error-term block, SI."""
        return {"gyro_bias": self.prior_gyro_bias_deg_h * DEG_H,
                "accel_bias": self.prior_accel_bias_ug * 1e-6 * G0,
                "accel_scale": self.prior_accel_scale_ppm * 1e-6,
                "gyro_g_sensitive": self.prior_gyro_g_sensitive_deg_h_g * DEG_H / G0,
                "gyro_g2_sensitive": self.prior_gyro_g2_sensitive_deg_h_g2 * DEG_H / G0 ** 2}


SENSOR_DEFAULTS = {
    "prior_attitude_arcsec": 36.0, "prior_gyro_bias_deg_h": 0.022, "prior_accel_bias_ug": 10.0,
    "prior_accel_scale_ppm": 100.0, "prior_gyro_g_sensitive_deg_h_g": 0.025,
    "prior_gyro_g2_sensitive_deg_h_g2": 0.025, "prior_range_bias_m": 5.0, "accel_noise_ug": 5.0,
    "gyro_random_drift_deg_rt_h": 0.0, "velocity_quantum_mps": 0.01, "downlist_interval_s": 1.0,
    "resolver_sigma_arcsec": math.hypot(20.0 / math.sqrt(12.0), 12.0), "navbase_pitch_deg": 10.6,
    "station_survey_sigma_m": 0.0, "clock_offset_sigma_ms": 0.0, "angle_bias_sigma_mrad": 0.0,
    "clock_drift_sigma_ms_h": 0.0,
    "surface_refractivity_n": 315.0, "light_time": "model", "troposphere": "model",
    "refractivity_scale_height_m": 7350.0, "troposphere_scale_sigma": 0.1}
"""Table 1 (calibrated) values of the sensor fields, for flight data with no better knowledge
(resolvers: 20″ quantization and 12″ noise per gimbal; range bias: the tracking section's
default σ; the station states off; light time and troposphere modelled, ITU-R P.453's mean
surface refractivity and scale height)."""
SENSOR_DEFAULTS.update({
    "prior_acip_rate_bias_dps": (0.1, 0.05, 0.05), "prior_acip_accel_bias_mg": (10.0, 5.0, 30.0),
    "prior_acip_rate_scale_ppm": 2000.0, "prior_acip_accel_scale_ppm": 2000.0,
    "prior_acip_rate_misalignment_arcsec": 100.0, "prior_acip_accel_misalignment_arcsec": 100.0,
    "acip_rate_noise_dps": 0.01, "acip_accel_noise_mg": 1.0, "acip_sample_rate_hz": 170.0,
    "acip_modes": [
        {"frequency_hz": 5.2, "damping_ratio": 0.02, "rate_rms_dps": [0.04, 0.03, 0.0], "accel_rms_mg": [1.0, 0.0, 4.0]},
        {"frequency_hz": 8.8, "damping_ratio": 0.02, "rate_rms_dps": [0.02, 0.0, 0.04], "accel_rms_mg": [0.0, 3.0, 0.0]},
        {"frequency_hz": 13.5, "damping_ratio": 0.03, "rate_rms_dps": [0.05, 0.0, 0.0], "accel_rms_mg": [2.0, 0.0, 1.0]}]})
SENSOR_DEFAULTS.update(pe.SENSOR_DEFAULTS)
"""The ACIP's: 1 % of full scale (±10/5/5 °/s, ±1/0.5/3 g), 2000 ppm, 100″, its noise and
structural modes (the package's specification as the sensors section states it)."""


def options_from(fields: dict) -> EstimatorOptions:
    """EstimatorOptions from a dict; one-line :class:`InputError` naming the field."""
    from pydantic import ValidationError
    try:
        return EstimatorOptions.model_validate(fields)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "(options)"
        msg = "unknown field" if err["type"] == "extra_forbidden" else err["msg"]
        raise InputError(f"estimate.{loc}: {msg}") from None


# ------------------------------------------------------------------------- the state layout

@dataclass(frozen=True)
class StateLayout:
    """Which error states are active and where they sit in the filter vector."""

    names: tuple[str, ...]        # one per active scalar state
    full_index: np.ndarray        # active → index in the full [9 nav, 15·U terms, S biases] vector
    n_stations: int
    bias_stations: np.ndarray     # stations whose range bias is a state
    units: tuple[int, ...] = (0,)  # IMU units with an error-term block each (hybrid: every unit used)
    consider: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # active positions: consider parameters
    terms_per_unit: int = 15       # error terms per block (15 platform terms; 18 ACIP body terms)
    platform_units: int = 0        # unit blocks of estimator.platform_errors' states (hybrid), after the stations'

    @property
    def bias_offset(self) -> int:
        return N_NAV + self.terms_per_unit * len(self.units)

    @property
    def param_offset(self) -> int:
        """Start of the station parameters (estimator.station_parameters), N_PARAM per station."""
        return self.bias_offset + self.n_stations

    @property
    def extra_offset(self) -> int:
        """Start of the platform-error states (estimator.platform_errors), N_UNIT per unit."""
        return self.param_offset + stpar.N_PARAM * self.n_stations

    @property
    def full_n(self) -> int:
        return self.extra_offset + pe.N_UNIT * self.platform_units

    @property
    def n(self) -> int:
        return len(self.names)

    def position(self, full: int) -> int | None:
        hit = np.flatnonzero(self.full_index == full)
        return int(hit[0]) if len(hit) else None


def build_layout(options: EstimatorOptions, n_stations: int, range_stations,
                 units: tuple[int, ...] = (0,), row_stations=(), row_kinds=(), platform: bool = False) -> StateLayout:
    names, full = [], []
    attitude = options.formulation != "classical_no_misalignment"
    for k, group in enumerate(("dr", "dv", "dtheta")):
        if group == "dtheta" and not attitude:
            continue
        for axis in "xyz":
            names.append(f"{group}_{axis}")
            full.append(3 * k + axis_index(axis))
    sig = options.term_sigmas()
    for u, unit in enumerate(units):
        for b, name in enumerate(TERM_NAMES):
            if sig[name] <= 0.0:
                continue
            for axis in "xyz":
                names.append(f"{name}_{axis}" if len(units) == 1 else f"{name}_imu{unit}_{axis}")
                full.append(N_NAV + 15 * u + 3 * b + axis_index(axis))
    bias_sigma = options.range_bias_sigmas(n_stations)
    stations = np.array(sorted(set(int(s) for s in range_stations if bias_sigma[int(s)] > 0)), int)
    offset = N_NAV + 15 * len(units)
    for s in stations:
        names.append(f"range_bias_{s}")
        full.append(offset + s)
    par_sigma = stpar.prior_sigmas(options, n_stations)
    row_stations, row_kinds = np.asarray(row_stations, int), np.asarray(row_kinds, dtype=str)
    consider = []
    for s in range(n_stations):
        kinds_s = set(row_kinds[row_stations == s].tolist())
        for p, pname in enumerate(stpar.NAMES):
            if par_sigma[s, p] > 0 and any(stpar.uses(k, p) for k in kinds_s):
                if options.station_parameters == "consider":
                    consider.append(len(names))
                names.append(f"{pname}_{s}")
                full.append(offset + n_stations + stpar.N_PARAM * s + p)
    if platform:                     # the hybrid's platform-error states (estimator.platform_errors)
        for name, index, cons in pe.layout_entries(options, tuple(units), offset + n_stations * (1 + stpar.N_PARAM)):
            if cons:
                consider.append(len(names))
            names.append(name)
            full.append(index)
    return StateLayout(tuple(names), np.asarray(full, int), n_stations, stations, tuple(units),
                       np.asarray(consider, int), platform_units=len(units) if platform else 0)


def axis_index(axis: str) -> int:
    return "xyz".index(axis)


# ------------------------------------------------------------------------- inputs

@dataclass
class FormulationInputs:
    """What the hybrid integrates: body rates and specific force, and its initial attitude."""

    w_x: np.ndarray
    f_x: np.ndarray
    q0_prior: Rotation            # C_M50_b at t0, a priori


def formulation_inputs(strapdown: StrapdownData, formulation: str = "hybrid") -> FormulationInputs:
    """Hybrid: body data, q0 = C_M50_P(REFSMMAT)·C_P_b(t0) (the classical formulation's
    inputs: :func:`estimator.classical.classical_inputs`)."""
    if formulation != "hybrid":
        raise InputError(f"formulation_inputs: {formulation!r} — the classical inputs are "
                         f"estimator.classical.classical_inputs")
    if strapdown.q_platform_body is None or strapdown.C_platform_m50 is None:
        raise InputError("strapdown: q_platform_body and C_platform_m50 are required "
                         "(re-run the preprocessor: bet preprocess writes them)")
    C_pm = np.asarray(strapdown.C_platform_m50, float)
    if C_pm.shape != (3, 3) or not np.allclose(C_pm @ C_pm.T, np.eye(3), atol=1e-6):
        raise InputError("strapdown: C_platform_m50 is not a 3×3 rotation matrix")
    R_m50_P = Rotation.from_matrix(C_pm.T)
    R_P_b0 = Rotation.from_quat(strapdown.q_platform_body[0], scalar_first=True)
    return FormulationInputs(np.asarray(strapdown.w_body, float), np.asarray(strapdown.f_body, float),
                             R_m50_P * R_P_b0)


def check_inputs(strapdown: StrapdownData, tracking: Tracking, initial: InitialState):
    from estimator.records import check_time_series
    check_time_series("strapdown", strapdown, ("w_body", "f_body"))
    if strapdown.q_platform_body is not None:
        check_time_series("strapdown", strapdown, ("q_platform_body",))
    check_tracking(tracking)
    if abs(initial.t - strapdown.t[0]) > 1e-6:
        raise InputError(f"initial_state: t = {initial.t:.6f} s is not the first strapdown time "
                         f"{strapdown.t[0]:.6f} s")


def check_tracking(tracking: Tracking) -> None:
    """Tracking rows the estimator can use: some, finite, σ > 0, every station listed."""
    if tracking is None or len(tracking.t) == 0:
        raise InputError("tracking: no measurements (the estimator needs /tracking)")
    for name in ("t", "value", "sigma"):
        arr = np.asarray(getattr(tracking, name), float)
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"tracking: {name} is not finite at row {i}")
    sig = np.asarray(tracking.sigma, float)
    if np.any(sig <= 0.0):
        raise InputError(f"tracking: sigma is not positive at row {int(np.flatnonzero(sig <= 0)[0])}")
    n_st = len(tracking.stations.name)
    st = np.asarray(tracking.station, int)
    bad = (st < 0) | (st >= n_st)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"tracking: station {st[i]} at row {i} is not in /tracking/stations "
                         f"({n_st} stations)")


# ------------------------------------------------------------------------- the estimator

def estimate(strapdown: StrapdownData, tracking: Tracking, initial: InitialState,
             frames: EarthFrames, options: EstimatorOptions | None = None) -> Estimate:
    """The hybrid BET from equivalent strapdown data and tracking (module docstring; any
    formulation: :func:`estimator.bet.estimate`)."""
    options = (options or EstimatorOptions()).resolve()
    check_inputs(strapdown, tracking, initial)
    if options.formulation != "hybrid":
        raise InputError(f"estimate.formulation: {options.formulation} is estimator.classical's "
                         f"(estimator.bet.estimate dispatches)")
    t = np.asarray(strapdown.t, float)
    inputs = formulation_inputs(strapdown)
    geometry = meas.StationGeometry.from_stations(tracking.stations)

    setup = measurement_setup(strapdown, tracking, options)
    epoch_index, j, row_epoch, dt_row = setup.epoch_index, setup.j, setup.row_epoch, setup.dt_row
    kinds, stations, z, sigma = setup.kinds, setup.stations, setup.z, setup.sigma

    # one error-term block per IMU unit that fed the data (a unit switch changes the
    # sensor errors, not the body rates)
    feed = np.asarray(strapdown.unit, int)
    dominant = int(np.bincount(feed[feed > 0]).argmax()) if np.any(feed > 0) else 0
    feed = np.where(feed > 0, feed, dominant if dominant > 0 else 1)
    if len(np.unique(feed)) > 1:
        units = tuple(int(u) for u in dict.fromkeys(feed.tolist()))     # in order of first use
        unit_index = np.zeros(len(feed), np.int64)
        for i, u in enumerate(units):
            unit_index[feed == u] = i
        first = [int(np.argmax(feed == u)) for u in units]
    else:
        units, unit_index, first = (int(feed[0]),), None, [0]
    U = len(units)
    layout = build_layout(options, len(tracking.stations.name), stations[kinds == "range"], units,
                          stations, kinds, platform=True)
    modifiers = RowModel.of(options, tracking.stations, geometry, float(np.min(tracking.t)))

    # a-priori values (kept fixed across iterations: MAP Gauss–Newton)
    r_prior, v_prior, R_prior = initial.r_m50.copy(), initial.v_m50.copy(), inputs.q0_prior
    # platform orientation in M50 implied by the initial attitude (fixed relation to q0)
    R_x0_P = (inputs.q0_prior.inv() * Rotation.from_matrix(np.asarray(strapdown.C_platform_m50).T))
    P0 = prior_covariance(options, layout)

    Qs = pe.add_process_noise(_process_noise(t[epoch_index], layout, options), t[epoch_index], layout, options)
    R_P_b = Rotation.from_quat(strapdown.q_platform_body[first], scalar_first=True)
    if unit_index is None:
        unit_index = np.zeros(len(t), np.int64)        # U = 1: the same arithmetic as no index

    def nominal_at(point: InitialPoint, previous):
        """The nominal integrated from ``point`` and the platform of each unit in M50."""
        C_mp = (point.R0 * R_x0_P).as_matrix()
        prev = None if previous is None else previous[0]
        if prev is None and U > 1:                     # the attitude where later units take over
            prev = integrate(t, inputs.w_x, inputs.f_x, point.r0, point.v0,
                             point.R0.as_quat(scalar_first=True), frames,
                             gravity_degree=options.gravity_degree)
        # each later unit's platform in M50: the body attitude where it takes over times its
        # resolver attitude there (from the previous nominal; the terms are small, so an
        # arcminute here is immaterial)
        C_mps = np.stack([C_mp] + [(Rotation.from_quat(prev.q[j_u], scalar_first=True) * R_P_b[u].inv())
                                   .as_matrix() for u, j_u in enumerate(first) if u > 0])
        w_x, f_x = inputs.w_x, inputs.f_x
        if previous is not None:           # the platform-error values, removed as Table 1's are
            w_x, f_x = pe.corrected_inputs(w_x, f_x, t, previous[0].q, previous[1], unit_index, layout,
                                           point.bias, options)
        nom = integrate(t, w_x, f_x, point.r0, point.v0, point.R0.as_quat(scalar_first=True),
                        frames, C_m50_platform=C_mps, terms=[ErrorTerms.from_vector(x) for x in point.terms],
                        gravity_degree=options.gravity_degree, unit_index=unit_index)
        return nom, C_mps

    def linearize(state, point: InitialPoint):
        nom, C_mps = state
        Phi_nn, Phi_ne = transition(nom, C_mps, epoch_index, frames, max_step_s=options.transition_step_s,
                                    gravity_degree=options.gravity_degree, unit_index=unit_index)
        y, H = linearize_rows(nom, j, dt_row, kinds, stations, z, point.bias, geometry, frames, layout,
                              modifiers)
        Phi = pe.transitions(_full_transitions(Phi_nn, Phi_ne, layout), Phi_nn, nom, C_mps,
                             epoch_index, unit_index, layout, options)
        return Phi, y, H

    def prior_offset(point: InitialPoint) -> np.ndarray:
        """Prior mean − ``point`` in error-state coordinates (active states)."""
        full0 = np.concatenate([r_prior - point.r0, v_prior - point.v0, (R_prior * point.R0.inv()).as_rotvec(),
                                -point.terms.ravel(), -point.bias])
        return full0[layout.full_index]

    def residuals_at(state, point: InitialPoint) -> np.ndarray:
        return linearize_rows(state[0], j, dt_row, kinds, stations, z, point.bias, geometry, frames, layout,
                              modifiers, jacobian=False)[0]

    def moved(point: InitialPoint, dx: np.ndarray) -> InitialPoint:
        full = np.zeros(layout.full_n)
        full[layout.full_index] = dx
        return point.moved(full, layout)

    start = InitialPoint(r_prior.copy(), v_prior.copy(), R_prior, np.zeros((U, 15)),
                         np.zeros(layout.full_n - layout.bias_offset))
    problem = Problem(start=start, nominal_at=nominal_at, linearize=linearize, residuals=residuals_at,
                      prior_offset=prior_offset, moved=moved, consider=layout.consider)
    out = iterate(problem, P0, Qs, sigma, row_epoch, options, [layout.position(i) for i in range(3)])
    residuals = setup.residuals(out)
    nominal, C_mps = out.state
    return _result(options, layout, nominal, inputs, epoch_index, out.Xs, out.Ps, out.xs, out.Pss,
                   out.point.terms, out.point.bias, list(C_mps), strapdown, residuals, out.iterations,
                   out.converged, out.history, dominant)


@dataclass
class MeasurementSetup:
    """The tracking rows inside the data span (time-sorted) and the filter epochs, shared by
    every formulation: row r is tied to its nearest sample j[r] (epoch row_epoch[r]),
    dt_row = t_row − t[j]."""

    t_rows: np.ndarray
    j: np.ndarray
    epoch_index: np.ndarray
    row_epoch: np.ndarray
    kinds: np.ndarray
    stations: np.ndarray
    z: np.ndarray
    sigma: np.ndarray
    dt_row: np.ndarray

    def residuals(self, out) -> Residuals:
        """The rows with the last iteration's innovations (an IterationResult ``out``)."""
        return Residuals(t=self.t_rows, station=self.stations, kind=self.kinds, value=self.z, sigma=self.sigma,
                         innovation=out.innovation, nis=out.nis, postfit=out.postfit, accepted=out.accepted,
                         reason=out.reason)


def measurement_setup(strapdown: StrapdownData, tracking: Tracking, options: EstimatorOptions) -> MeasurementSetup:
    """Each row inside the data span tied to its nearest sample (an epoch); epochs on the
    ``epoch_rate_hz`` grid, the first and last sample; the σ the filter uses."""
    t = np.asarray(strapdown.t, float)
    t_m = np.asarray(tracking.t, float)
    inside = (t_m >= t[0]) & (t_m <= t[-1])
    if not inside.any():
        raise InputError(f"tracking: no measurement inside the strapdown span "
                         f"[{t[0]:.3f}, {t[-1]:.3f}] s (tracking t = {t_m.min():.3f}…{t_m.max():.3f} s)")
    if not inside.all():                 # reported, not silently dropped
        import warnings
        out = np.flatnonzero(~inside)
        warnings.warn(f"tracking: {len(out)} row(s) outside the strapdown span [{t[0]:.3f}, {t[-1]:.3f}] s "
                      f"are not used (first: row {out[0]}, t = {t_m[out[0]]:.3f} s)", stacklevel=3)
    rows = np.flatnonzero(inside)
    rows = rows[np.argsort(t_m[rows], kind="stable")]
    j = np.clip(np.searchsorted(t, t_m[rows]), 1, len(t) - 1)
    j = np.where(np.abs(t[j - 1] - t_m[rows]) <= np.abs(t[j] - t_m[rows]), j - 1, j)
    k0 = math.ceil(t[0] * options.epoch_rate_hz - 1e-9)
    k1 = math.floor(t[-1] * options.epoch_rate_hz + 1e-9)
    grid = np.arange(k0, k1 + 1) / options.epoch_rate_hz
    g_idx = np.clip(np.searchsorted(t, grid), 0, len(t) - 1)
    epoch_index = np.unique(np.concatenate([[0, len(t) - 1], g_idx, j]))
    row_epoch = np.searchsorted(epoch_index, j)
    kinds = np.asarray(tracking.kind, dtype=str)[rows]
    stations = np.asarray(tracking.station, int)[rows]
    z = np.asarray(tracking.value, float)[rows]
    sigma = measurement_sigma(kinds, np.asarray(tracking.sigma, float)[rows], options)
    dt_row = t_m[rows] - t[j]
    return MeasurementSetup(t_m[rows], j, epoch_index, row_epoch, kinds, stations, z, sigma, dt_row)


def prior_covariance(options: EstimatorOptions, layout: StateLayout) -> np.ndarray:
    """Diagonal P0 on the active states: initial position, velocity, attitude (hybrid) or
    misalignment ε0 (classical), each unit's error terms, the range biases and the station
    parameters (stated σ)."""
    term_sig = options.term_sigmas()
    full = np.concatenate([np.full(3, options.prior_position_m ** 2),
                           np.full(3, options.prior_velocity_mps ** 2),
                           np.full(3, (options.prior_attitude_arcsec * ARCSEC) ** 2),
                           *[np.full(3, term_sig[name] ** 2) for _ in layout.units for name in TERM_NAMES],
                           options.range_bias_sigmas(layout.n_stations) ** 2,
                           stpar.prior_sigmas(options, layout.n_stations).ravel() ** 2,
                           pe.prior_variances(options, layout.platform_units)])
    return np.diag(full[layout.full_index])


def misalignment_estimate(R_m50_P_est: Rotation, P_m50: np.ndarray, C_pm_nominal: np.ndarray):
    """ε0 and its 1σ in nominal-platform axes (C_M50_P' = exp([ε×])·C_M50_P) from the
    estimated platform C_M50_P' and the covariance (M50 axes) of its correction."""
    eps_m50 = (R_m50_P_est * Rotation.from_matrix(C_pm_nominal)).as_rotvec()
    return (C_pm_nominal @ eps_m50,
            np.sqrt(np.abs(np.diag(C_pm_nominal @ P_m50 @ C_pm_nominal.T))))


@dataclass(frozen=True)
class InitialPoint:
    """Where the nominal starts: r0, v0, C_M50_X(t0), the error terms (U, 15) and the
    station range biases — the parameters the iteration moves."""

    r0: np.ndarray
    v0: np.ndarray
    R0: Rotation
    terms: np.ndarray
    bias: np.ndarray

    def moved(self, full: np.ndarray, layout: StateLayout) -> "InitialPoint":
        """This point plus a correction in full error-state coordinates (C = exp([δθ×])·C)."""
        U = self.terms.shape[0]
        return InitialPoint(self.r0 + full[0:3], self.v0 + full[3:6], Rotation.from_rotvec(full[6:9]) * self.R0,
                            self.terms + full[N_NAV:layout.bias_offset].reshape(U, -1),
                            self.bias + full[layout.bias_offset:])


def attitude_noise_body(strapdown: StrapdownData, index: np.ndarray, options: EstimatorOptions) -> np.ndarray:
    """(E, 3, 3) body-axis covariance of the white resolver error in the attitude at the
    samples ``index``: the gimbal geometry's full 3×3 (:mod:`estimator.gimbals`, at the
    fitted gimbal attitude) times the preprocessor's noise gain there (its smoothing and
    interpolation response; 1 when the data do not say)."""
    W = resolver_attitude_covariance(strapdown.q_platform_body[index], math.radians(options.navbase_pitch_deg),
                                     options.resolver_sigma_arcsec * ARCSEC)
    if strapdown.attitude_noise_gain is not None:
        W = W * np.asarray(strapdown.attitude_noise_gain, float)[index, None, None]
    return W


def measurement_sigma(kinds: np.ndarray, sigma: np.ndarray, options: EstimatorOptions) -> np.ndarray:
    """The σ of each row the filter uses: the radar's, and for range rate also the white
    velocity (quantization) error of the nominal, q/√12 per axis along the unit line of
    sight (∂ρ̇/∂v has unit norm)."""
    sig_q = options.velocity_quantum_mps / math.sqrt(12.0)
    return np.where(kinds == "range_rate", np.hypot(sigma, sig_q), sigma)


def _full_transitions(Phi_nn, Phi_ne, layout: StateLayout) -> np.ndarray:
    """Φ per epoch on the active states (error terms and biases constant)."""
    E = len(Phi_nn)
    idx = layout.full_index
    n = len(idx)
    # only the navigation rows differ from the identity: fill those from [Φ_nn Φ_ne 0]
    top = np.zeros((E, N_NAV, layout.full_n))
    top[:, :, :N_NAV] = Phi_nn
    top[:, :, N_NAV:layout.bias_offset] = Phi_ne
    nav = np.flatnonzero(idx < N_NAV)
    Phi = np.zeros((E, n, n))
    Phi[:, np.arange(n), np.arange(n)] = 1.0
    Phi[:, nav, :] = top[:, idx[nav][:, None], idx[None, :]]
    return Phi


def _process_noise(t_epoch: np.ndarray, layout: StateLayout, options: EstimatorOptions) -> np.ndarray:
    """Q per epoch: accelerometer VRW (double integrator), the position random walk of the
    velocity quantization, angle random walk; Q[0] = 0."""
    E = len(t_epoch)
    dt = np.diff(t_epoch, prepend=t_epoch[0])
    qa = (options.accel_noise_ug * 1e-6 * G0) ** 2 * 1.0            # m²/s³ (1-s average σ)
    qr = (options.velocity_quantum_mps ** 2 / 12.0) * options.downlist_interval_s
    qth = (options.gyro_random_drift_deg_rt_h * math.pi / 180.0 / 60.0) ** 2
    Q_nav = np.zeros((E, N_NAV, N_NAV))
    eye = np.eye(3)
    for a, b, val in ((0, 0, qa * dt ** 3 / 3.0 + qr * dt), (0, 3, qa * dt ** 2 / 2.0),
                      (3, 0, qa * dt ** 2 / 2.0), (3, 3, qa * dt), (6, 6, qth * dt)):
        Q_nav[:, a:a + 3, b:b + 3] = val[:, None, None] * eye
    # only the navigation block is nonzero
    idx = layout.full_index
    nav = np.flatnonzero(idx < N_NAV)
    Q = np.zeros((E, len(idx), len(idx)))
    Q[:, nav[:, None], nav[None, :]] = Q_nav[:, idx[nav][:, None], idx[nav][None, :]]
    return Q


@dataclass(frozen=True)
class RowModel:
    """The measurement modifiers applied to h(x) (Orekit style: each one place, switched by
    ``estimate``): light time, the closed-form troposphere, the station parameters."""

    light_time: bool
    troposphere: bool
    N_s: np.ndarray
    R_station: np.ndarray
    H: np.ndarray
    clock_epoch_s: float = 0.0     # t_c of the station clocks' drift (estimator.station_parameters)

    @classmethod
    def of(cls, options: EstimatorOptions, stations, geometry, clock_epoch_s: float = 0.0) -> "RowModel":
        n = len(stations.name)
        return cls(options.light_time == "model", options.troposphere == "model",
                   options.surface_refractivities(n),
                   troposphere.station_radius(np.atleast_1d(stations.lat), np.atleast_1d(stations.alt)),
                   np.full(n, options.refractivity_scale_height_m), clock_epoch_s)


def linearize_rows(nominal, j, dt_row, kinds, stations, z, bias, geometry, frames, layout,
                   modifiers: RowModel | None = None, jacobian: bool = True):
    """Pre-fit residuals y = z − h(nominal) − b̂ and H rows (R, n) on the active states.

    The nominal is carried from its sample to the exact measurement time by a 2nd-order
    Taylor step (|Δt| ≤ half a sample), and δr(t_m) = δr + Δt·δv. h(x) is the geometry
    with the modifiers of ``modifiers`` (None: none); the Jacobian is the geometric one.
    ``jacobian=False``: y only (H is None; the line search's residuals)."""
    r = nominal.r[j]
    v = nominal.v[j]
    a = nominal.a_sf[j] + gravitation_m50(r, frames)
    d = dt_row[:, None]
    r_m = r + v * d + 0.5 * a * d * d
    v_m = v + a * d
    t_m = nominal.t[j] + dt_row
    h, H6 = meas.predict_m50(kinds, stations, t_m, r_m, v_m, geometry, frames, jacobian=True)
    if modifiers is None:           # the bare geometry
        modifiers = RowModel(False, False, np.zeros(0), np.zeros(0), np.zeros(0))
    if modifiers.light_time:
        h = light_time.predict(kinds, stations, t_m, r_m, v_m, a, geometry, frames)
    r_e, v_e = frames.m50_to_ecef(t_m, r_m, v_m)
    tropo_range = tropo_el = np.zeros(len(z))
    if modifiers.troposphere:
        dh, tropo_range, tropo_el = troposphere.modifier(kinds, stations, r_e, v_e, geometry,
                                                          modifiers.N_s, modifiers.R_station, modifiers.H)
        h = h + dh
    y = meas.residual(kinds, z, h)
    is_range = kinds == "range"
    y = y - np.where(is_range, bias[stations], 0.0)
    H = np.zeros((len(z), layout.full_n)) if jacobian else None
    if jacobian:
        H[:, 0:3] = H6[:, :3]
        H[:, 3:6] = H6[:, 3:] + dt_row[:, None] * H6[:, :3]
        rows = np.flatnonzero(is_range)
        H[rows, layout.bias_offset + stations[rows]] = 1.0
    if layout.full_n > layout.param_offset and len(layout.full_index) and layout.full_index.max() >= layout.param_offset:
        _, H_e = meas.predict(kinds, stations, r_e, v_e, geometry, jacobian=True)
        w = np.array([0.0, 0.0, OMEGA_EARTH_RAD_S])           # Earth-relative acceleration, ECEF
        a_e = frames.C_m50_ecef(t_m).inv().apply(a) - 2.0 * np.cross(w, v_e) - np.cross(w, np.cross(w, r_e))
        D = stpar.partials(kinds, stations, H_e, v_e, a_e, geometry, tropo_range, tropo_el,
                           t_m - modifiers.clock_epoch_s)
        cols = layout.param_offset + stpar.N_PARAM * stations[:, None] + np.arange(stpar.N_PARAM)[None, :]
        if jacobian:
            H[np.arange(len(z))[:, None], cols] = D
        nb = layout.n_stations
        p_hat = bias[nb:nb + nb * stpar.N_PARAM].reshape(nb, stpar.N_PARAM)[stations]
        y = y - np.einsum("np,np->n", D, p_hat)
    return y, np.ascontiguousarray(H[:, layout.full_index]) if jacobian else None


def _result(options, layout, nominal, inputs, epoch_index, Xs, Ps, xs, Pss, terms, bias, C_unit,
            strapdown, residuals, iterations, converged, history, dominant) -> Estimate:
    """States on the epochs: nominal ⊕ filtered / smoothed corrections, with covariances."""
    full_n = layout.full_n
    idx = layout.full_index
    E = len(epoch_index)
    t_e = nominal.t[epoch_index]
    R_nom = Rotation.from_quat(nominal.q[epoch_index], scalar_first=True)
    sig_q = options.velocity_quantum_mps / math.sqrt(12.0)
    W_body = attitude_noise_body(strapdown, epoch_index, options)

    def history_of(X, P) -> StateHistory:
        full_x = np.zeros((E, full_n))
        full_x[:, idx] = X[:, :, 0]
        R_b = Rotation.from_rotvec(full_x[:, 6:9]) * R_nom
        Pn = StateHistory.navigation_block(P, idx)
        Pn[:, 3:6, 3:6] += sig_q ** 2 * np.eye(3)
        C = R_b.as_matrix()
        Pn[:, 6:9, 6:9] += C @ W_body @ np.transpose(C, (0, 2, 1))
        return StateHistory(r_m50=nominal.r[epoch_index] + full_x[:, 0:3],
                            v_m50=nominal.v[epoch_index] + full_x[:, 3:6],
                            q_m50_body=R_b.as_quat(scalar_first=True), P=Pn)

    smoothed = history_of(xs, Pss)
    filtered = history_of(Xs, Ps)
    full_x0 = np.zeros(full_n)
    full_x0[idx] = xs[0, :, 0]
    full_P0 = np.zeros((full_n, full_n))
    full_P0[idx[:, None], idx[None, :]] = Pss[0]
    sd = np.sqrt(np.diag(full_P0))
    C_pm_nominal = np.asarray(strapdown.C_platform_m50, float)
    by_unit = {}
    for u, unit in enumerate(layout.units):
        out_terms = {}
        for b, name in enumerate(TERM_NAMES):
            sl = slice(N_NAV + 15 * u + 3 * b, N_NAV + 15 * u + 3 * b + 3)
            out_terms[name] = (terms[u, 3 * b:3 * b + 3] + full_x0[sl], sd[sl])
        # the platform misalignment ε0 in nominal-platform axes: C_M50_P' = exp([ε×])·C_M50_P
        R_mp_est = Rotation.from_rotvec(full_x0[6:9]) * Rotation.from_matrix(C_unit[u])
        out_terms["misalignment"] = misalignment_estimate(R_mp_est, full_P0[6:9, 6:9], C_pm_nominal)
        if layout.platform_units:
            out_terms.update(pe.estimates(layout, bias, full_x0, sd, u))
        by_unit[int(unit)] = out_terms
    main_unit = dominant if dominant in by_unit else int(layout.units[0])
    nb = layout.n_stations
    bias_out = (bias + full_x0[layout.bias_offset:])[:nb]
    return Estimate(formulation=options.formulation, t=t_e, smoothed=smoothed, filtered=filtered,
                    terms=by_unit[main_unit], terms_unit=main_unit,
                    terms_by_unit=by_unit if len(by_unit) > 1 else {},
                    range_bias_m=bias_out, range_bias_sigma_m=sd[layout.bias_offset:layout.bias_offset + nb],
                    residuals=residuals, iterations=iterations, converged=converged,
                    history=history, options_json=json.dumps(options.model_dump(mode="json")),
                    station_parameters=(bias + full_x0[layout.bias_offset:])[nb:nb + nb * stpar.N_PARAM]
                    .reshape(nb, stpar.N_PARAM),
                    station_parameters_sigma=sd[layout.param_offset:layout.extra_offset].reshape(nb, stpar.N_PARAM))


# ------------------------------------------------------------------------- files

def read_inputs(path, tracking_path=None):
    """Everything :func:`estimate` needs from result or flight files.

    ``path`` holds ``/strapdown`` (or ``/imu/N``, then preprocessed with the default
    options), optionally ``/initial_state`` (None when absent: see
    :mod:`estimator.initial_state`) and the root attribute ``epoch_utc`` (``dut1_s``
    optional); ``/tracking`` comes from ``tracking_path`` if given, else from ``path``.
    Returns (strapdown, tracking, initial, frames)."""
    from estimator.h5store import open_h5
    from estimator.preprocess import preprocess
    from estimator.records import PlatformData

    with open_h5(path) as f:
        if "epoch_utc" not in f.attrs:
            raise InputError(f"{path}: missing root attribute epoch_utc (the time origin)")
        from estimator.h5store import read_attr_vector
        dut1 = float(read_attr_vector(f, "dut1_s", 1)[0])          # numeric and finite, or one line
        if abs(dut1) > 1.0:
            raise InputError(f"{path}: root attribute dut1_s = {dut1:g} s, beyond the ±1 s of UT1 − UTC")
        frames = EarthFrames(str(f.attrs["epoch_utc"]), dut1)
        if "strapdown" in f:
            strapdown = StrapdownData.from_h5(f)
        elif PlatformData.units_in(f):
            strapdown = preprocess([PlatformData.from_h5(f, u) for u in PlatformData.units_in(f)]).strapdown
        else:
            raise InputError(f"{path}: no /strapdown and no /imu/N groups")
        initial = InitialState.from_h5(f) if "initial_state" in f else None
        if tracking_path is None:
            tracking = Tracking.from_h5(f)
    if tracking_path is not None:
        with open_h5(tracking_path) as f:
            tracking = Tracking.from_h5(f)
    return strapdown, tracking, initial, frames
