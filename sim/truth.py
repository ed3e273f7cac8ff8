"""JSBSim entry truth generator: flies our orbiter-like vehicle from the entry interface
and records the truth at every JSBSim step (the :class:`Truth` record and its HDF5 form).

One module (over 700 lines) because the per-step property list, the hot loop that reads
it into a flat buffer and :func:`_derive`, which takes the buffer apart by column index,
are one contract: split, a new recorded property would touch three files (the
non-standard atmosphere's settings live apart, in sim.truth_atmosphere).

The vehicle is data (``sim/aircraft/orbiter/orbiter.xml``: aerodynamics and the attitude
loop); the guidance (``sim/guidance.py``) writes α and bank commands once per guidance
cycle. Per step the loop only reads the state (cached property nodes, 17 doubles); every
derived quantity is computed vectorized afterwards.

Start and roll law. The flight starts trimmed (:func:`_trim`): body rates equal to the
rotation of the flight-path frame, and the small bank and sideslip at which the continuous
loops command exactly those rates, so the first samples carry no start-up transient (a
start at rest pitched at 0.21 °/s² for ~1 s). ``truth.attitude_control`` selects the roll
law in the FCS: ``shaped`` (rate-limited, lagged bank command, continuous loop) or ``rcs``
(jet-like: stability-axis roll acceleration ∈ {−a, 0, +a}, :class:`RcsSettings`).

Sample alignment. ``FGFDMExec::Run`` integrates the state first (FGPropagate, with the
derivatives of the previous frame) and then runs every other model on the new state, so
after ``run()`` the state, forces, Mach and q̄ all belong to the same instant t_k (the
FCS alone sees α, β, Mach, q̄ of t_{k-1}: that is the vehicle's control law, not a record
misalignment). Sample 0 is the state after ``run_ic()``.

Integrators (chosen so the recorded samples are consistent with smooth interpolation,
which is how every consumer reads them):

- rotational rate: rectangular Euler, so ω_{k+1} = ω_k + Δt·ω̇_k exactly;
- attitude: Buss' augmented second-order method (JSBSim 7),
  q_{k+1} = q_k ⊗ exp(½Δt(ω_k + ½Δt·ω̇_k + Δt²/12·ω̇_k×ω_k)), i.e. with Euler rates the
  exact second-order integral of the piecewise-linear recorded ω (Buss, *Accurate and
  efficient simulation of rigid-body rotations*, J. Comput. Phys. 164, 2000, §4);
  the first-order Buss method would lag a linearly interpolated ω by ½Δt (≈ 75″ of attitude
  during a 5 °/s reversal at 120 Hz);
- translational rate and position: third-order Adams–Bashforth (JSBSim 4).

Frames. JSBSim's inertial frame coincides with ECEF at the start of the run (its
``epa`` starts at 0), i.e. at the entry-interface time t_EI past the epoch, so
C_M50_JSB,run = C_M50_ECEF(t_EI) (estimator.frames). Attitude: C_b_JSB is rebuilt from
JSBSim's Euler angles (local geodetic NED) and the CG's geodetic latitude (erfa) and
inertial longitude; it reproduces ``get_Tec2b()·R3(epa)`` to ~1e-11 rad, the difference
between JSBSim's and erfa's geodetic latitudes (checked at the end of every flight).
Bank μ is the wind-axis bank about the Earth-relative velocity (geodetic vertical).
"""

from __future__ import annotations

import math
import warnings
from array import array
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Literal

import erfa
import h5py
import numpy as np
from pydantic import Field, model_validator
from scipy.spatial.transform import Rotation

from estimator.errors import InputError
from estimator.frames import OMEGA_EARTH_RAD_S, EarthFrames
from estimator.h5store import QUATERNION_ORDER, read_array, read_group, write_array
from sim.guidance import AlphaSchedule, BankProfile, Guidance
from sim.schema import StrictModel
from sim.truth_atmosphere import TruthAtmosphere, WindProfile

FT_M = 0.3048
G0 = 9.80665
GROUND_CONTACT_M = 5.0
"""The vehicle is on the ground when its CG is at or below this height above the WGS-84
ellipsoid (JSBSim's terrain): the gear contacts sit 4 m below the CG (orbiter.xml), so
JSBSim's ground reaction holds the CG near 4 m after a touchdown or an impact."""
LOAD_FACTOR_LIMIT_G = 10.0
"""Structural limit: a sensed acceleration |f| above this many g (the orbiter's design
limit is about 3 g; an entry of this vehicle stays below 2 g) is a crash, not a flight."""
MAX_TRUTH_STEPS = 5_000_000
"""Upfront guard: (end.max_time_s − entry_interface.time_s) / step_s above this is refused
before flying (the raw state alone would need 17 doubles per step, ≈ 0.7 GB here)."""
PSF_PA = 47.88025898033584
SLUG_FT3_KG_M3 = 515.3788183931961
"""slug/ft³ → kg/m³ (14.593902937206364 kg / 0.3048³ m³)."""
AIRCRAFT_DIR = Path(__file__).resolve().parent / "aircraft"
VEHICLE = "orbiter"

INTEGRATORS = {
    "simulation/integrator/rate/rotational": 1,        # rectangular Euler
    "simulation/integrator/position/rotational": 7,    # Buss, augmented 2nd order
    "simulation/integrator/rate/translational": 4,     # Adams-Bashforth 3
    "simulation/integrator/position/translational": 4,  # Adams-Bashforth 3
}

# Read at every step, in this order (the columns of the raw buffer).
STATE_PROPERTIES = (
    "position/eci-x-ft", "position/eci-y-ft", "position/eci-z-ft",
    "velocities/eci-x-fps", "velocities/eci-y-fps", "velocities/eci-z-fps",
    "velocities/pi-rad_sec", "velocities/qi-rad_sec", "velocities/ri-rad_sec",
    "forces/fbx-total-lbs", "forces/fby-total-lbs", "forces/fbz-total-lbs",
    "velocities/mach", "aero/qbar-psf",
    "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
    # air data, the atmosphere and the coefficients JSBSim applied (issue 19)
    "aero/alpha-rad", "aero/beta-rad",
    "atmosphere/rho-slugs_ft3", "atmosphere/P-psf", "atmosphere/T-R", "atmosphere/a-fps",
    "atmosphere/total-wind-north-fps", "atmosphere/total-wind-east-fps", "atmosphere/total-wind-down-fps",
    "aero/coefficient/CL", "aero/coefficient/CD", "aero/coefficient/CY",
)
WIND_PROPERTIES = ("atmosphere/wind-north-fps", "atmosphere/wind-east-fps")
COMMAND_PROPERTIES = ("fcs/alpha-cmd-rad", "fcs/alpha-cmd-initial-rad", "fcs/bank-cmd-rad",
                      "fcs/bank-rate-limit-rad_sec", "fcs/attitude-control-mode",
                      "fcs/rcs/roll-accel-rad_sec2", "fcs/rcs/attitude-deadband-rad",
                      "fcs/rcs/rate-deadband-rad_sec", "fcs/rcs/min-on-time-sec",
                      "fcs/gain/bank-k", "fcs/gain/beta-k")
OTHER_PROPERTIES = (*WIND_PROPERTIES, "atmosphere/delta-T", "atmosphere/SL-graded-delta-T",
                    "inertia/mass-slugs", "position/lat-geod-rad", "position/geod-alt-ft", "position/epa-rad",
                    "aero/alpha-rad", "aero/beta-rad", "simulation/sim-time-sec")


class EntryInterface(StrictModel):
    """The state at the entry interface (Earth-relative velocity, WGS-84 geodetic position)."""

    time_s: float = Field(0.0, ge=0.0, description="time of this state past the epoch")
    altitude_m: float = Field(gt=20_000.0, le=300_000.0, description="height above the WGS-84 ellipsoid")
    speed_mps: float = Field(gt=0.0, le=12_000.0, description="Earth-relative speed")
    flight_path_deg: float = Field(ge=-30.0, le=10.0, description="Earth-relative flight-path angle")
    heading_deg: float = Field(ge=-360.0, le=360.0, description="Earth-relative velocity azimuth from true north")
    latitude_deg: float = Field(ge=-89.0, le=89.0, description="geodetic latitude")
    longitude_deg: float = Field(ge=-360.0, le=360.0)
    alpha_deg: float | None = Field(None, ge=-20.0, le=60.0,
                                    description="initial α; default: the schedule's α at the initial Mach")


class EndCondition(StrictModel):
    """The run ends at the first sample where ANY given criterion holds."""

    altitude_m: float | None = Field(None, description="end at or below this geodetic height")
    mach: float | None = Field(None, gt=0.0, description="end at or below this Mach number")
    time_s: float | None = Field(None, gt=0.0, description="end at this time past the epoch")
    max_time_s: float = Field(4000.0, gt=0.0, description="safety: give up (error) past this time")

    @model_validator(mode="after")
    def _check(self):
        if self.altitude_m is None and self.mach is None and self.time_s is None:
            raise ValueError("give at least one of altitude_m, mach, time_s")
        return self


class RcsSettings(StrictModel):
    """``truth.rcs``: the jet-like roll law of ``attitude_control: rcs`` (orbiter.xml, channel
    "roll jets"). Stability-axis roll acceleration ∈ {−a, 0, +a}; a phase-plane switching law
    toward the raw bank command: desired rate 0 inside the attitude deadband, else along the
    parabola of deceleration 0.8·a beyond it, capped at ``bank.roll_rate_deg_s`` and near
    the deadband edge by 1 s⁻¹ × (|e| − deadband); jets fire when the rate error leaves the
    rate deadband and stay on until it is removed and for at least the minimum on-time
    (Shuttle primary jets: 40 ms minimum impulse)."""

    roll_accel_limit_deg_s2: float = Field(1.5, ge=0.5, le=6.0, allow_inf_nan=False,
                                           description="jet stability-axis roll acceleration a")
    attitude_deadband_deg: float = Field(0.5, gt=0.0, le=5.0, allow_inf_nan=False,
                                         description="bank error below which no rate is demanded")
    rate_deadband_deg_s: float | None = Field(
        None, gt=0.0, le=1.0, allow_inf_nan=False,
        description="roll-rate error that switches a jet on; default: 0.1 °/s or the rate step "
                    "of one minimum firing, a × min_on_time_s, whichever is larger (below half "
                    "that step one firing crosses the deadband and the jets chatter)")
    min_on_time_s: float = Field(0.04, ge=0.0, le=0.5, allow_inf_nan=False,
                                 description="shortest jet firing (rounded up to whole steps)")


ATTITUDE_CONTROL_MODES = {"shaped": 0.0, "rcs": 1.0}
"""``truth.attitude_control`` → the value of the vehicle's ``fcs/attitude-control-mode``."""


class TruthSettings(StrictModel):
    """The ``truth`` section of a scenario."""

    step_s: float = Field(1.0 / 120.0, gt=0.0, le=1.0 / 120.0 + 1e-15,
                          description="JSBSim integration step (at least 120 Hz)")
    guidance_period_s: float = Field(0.1, gt=0.0, le=2.0,
                                     description="guidance cycle (rounded to whole steps)")
    entry_interface: EntryInterface
    atmosphere: TruthAtmosphere = Field(default_factory=TruthAtmosphere,
                                        description="the non-standard atmosphere flown (sim.truth_atmosphere)")
    alpha_schedule: AlphaSchedule
    bank: BankProfile
    end: EndCondition
    attitude_control: Literal["shaped", "rcs"] = Field(
        "shaped", description="roll law: shaped (rate-limited, lagged bank command, continuous "
                              "loop) or rcs (jet-like on/off roll acceleration, truth.rcs)")
    rcs: RcsSettings = RcsSettings()

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data):
        if isinstance(data, dict) and "atmosphere_delta_t_k" in data:
            raise ValueError("atmosphere_delta_t_k was renamed: use truth.atmosphere.delta_t_k "
                             "(truth.atmosphere also has graded_delta_t_k and wind)")
        return data

    @model_validator(mode="after")
    def _check(self):
        t0 = self.entry_interface.time_s
        if self.end.max_time_s <= t0:
            raise ValueError("end.max_time_s must come after entry_interface.time_s")
        if self.end.time_s is not None and not t0 < self.end.time_s <= self.end.max_time_s:
            raise ValueError("end.time_s must lie after entry_interface.time_s and within end.max_time_s")
        check_steps(self)
        return self


def truth_steps(settings: "TruthSettings") -> int:
    """The number of JSBSim steps up to ``end.max_time_s`` (the most a flight can take)."""
    return math.ceil((settings.end.max_time_s - settings.entry_interface.time_s) / settings.step_s)


def check_steps(settings: "TruthSettings") -> None:
    """Refuse more than :data:`MAX_TRUTH_STEPS` steps (ValueError naming the fields and the limit)."""
    n = truth_steps(settings)
    if n > MAX_TRUTH_STEPS:
        raise ValueError(f"(end.max_time_s − entry_interface.time_s) / step_s = {n:,} truth steps "
                         f"exceeds the limit of {MAX_TRUTH_STEPS:,}; raise step_s or lower end.max_time_s")


_TRUTH_UNITS = {
    "t": ("s", None),
    "r_m50": ("m", "M50 position of the CG"),
    "v_m50": ("m/s", "M50 inertial velocity of the CG"),
    "q_m50_body": ("1", "body → M50 attitude quaternion, " + QUATERNION_ORDER),
    "w_body": ("rad/s", "inertial body rates in body axes"),
    "f_body": ("m/s^2", "specific force at the CG in body axes"),
    "lat": ("rad", "WGS-84 geodetic latitude"),
    "lon": ("rad", "longitude"),
    "alt": ("m", "height above the WGS-84 ellipsoid"),
    "mach": ("1", None),
    "qbar": ("Pa", "dynamic pressure"),
    "alpha": ("rad", "angle of attack"),
    "beta": ("rad", "sideslip angle"),
    "bank": ("rad", "bank angle about the Earth-relative velocity vector"),
    "rho": ("kg/m^3", "air density JSBSim flew"),
    "pressure": ("Pa", "static pressure JSBSim flew"),
    "temperature": ("K", "static temperature JSBSim flew"),
    "sound_speed": ("m/s", "speed of sound JSBSim flew"),
    "wind_ned": ("m/s", "wind JSBSim applied, local geodetic north, east, down"),
    "cl": ("1", "lift coefficient JSBSim applied (aero/coefficient/CL)"),
    "cd": ("1", "drag coefficient JSBSim applied (aero/coefficient/CD)"),
    "cy": ("1", "side-force coefficient JSBSim applied (aero/coefficient/CY), wind axes"),
}

AIR_FIELDS = ("rho", "pressure", "temperature", "sound_speed", "wind_ned", "cl", "cd", "cy")
"""Truth fields recorded since issue 19 (all present or none)."""


@dataclass
class Truth:
    """The flown entry at every JSBSim step. Arrays of length N (or N×3, N×4)."""

    t: np.ndarray
    r_m50: np.ndarray
    v_m50: np.ndarray
    q_m50_body: np.ndarray
    w_body: np.ndarray
    f_body: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    mach: np.ndarray
    qbar: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    bank: np.ndarray
    # the atmosphere, wind and coefficients JSBSim flew (AIR_FIELDS): None in a synthetic
    # truth or a file written before they were recorded
    rho: np.ndarray | None = None
    pressure: np.ndarray | None = None
    temperature: np.ndarray | None = None
    sound_speed: np.ndarray | None = None
    wind_ned: np.ndarray | None = None
    cl: np.ndarray | None = None
    cd: np.ndarray | None = None
    cy: np.ndarray | None = None

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        """Write group ``/truth`` (every dataset with a ``units`` attribute)."""
        g = parent.require_group("truth")
        for f in fields(self):
            if getattr(self, f.name) is None:
                continue
            units, description = _TRUTH_UNITS[f.name]
            attrs = {"description": description} if description else {}
            if f.name == "q_m50_body":
                attrs["order"] = QUATERNION_ORDER
            write_array(g, f.name, getattr(self, f.name), units, **attrs)
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group) -> "Truth":
        """Read ``/truth``; :class:`InputError` naming the file, dataset and sample if a dataset
        is missing, not numeric, of another length than ``t``, not finite, or ``t`` not increasing."""
        g = read_group(parent, "truth")
        data = {f.name: read_array(g, f.name) for f in fields(cls)
                if f.name not in AIR_FIELDS or AIR_FIELDS[0] in g}
        fname = parent.file.filename
        n = len(data["t"]) if data["t"].ndim == 1 else -1
        if n < 2:
            raise InputError(f"{fname}: /truth/t has shape {data['t'].shape}, expected (N,) with N ≥ 2")
        for name, arr in data.items():
            if arr.ndim == 0 or len(arr) != n:
                raise InputError(f"{fname}: /truth/{name} has shape {arr.shape}, expected {n} samples like /truth/t")
            bad = ~np.isfinite(arr.reshape(n, -1)).all(axis=1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise InputError(f"{fname}: /truth/{name} is not finite at sample {i}")
        if np.any(np.diff(data["t"]) <= 0.0):
            i = int(np.flatnonzero(np.diff(data["t"]) <= 0.0)[0]) + 1
            raise InputError(f"{fname}: /truth/t does not increase at sample {i}")
        return cls(**data)


# --------------------------------------------------------------------------- the flight

def _new_fdm(step_s: float):
    """A JSBSim executive with our vehicle loaded (dt set before loading, as DESIGN.md says)."""
    import jsbsim

    jsbsim.FGJSBBase().debug_lvl = 0          # no console banner or load chatter
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.set_dt(step_s)
    d = str(AIRCRAFT_DIR)
    if not fdm.load_model_with_paths(VEHICLE, d, d, d):
        raise RuntimeError(f"JSBSim could not load {AIRCRAFT_DIR / VEHICLE / VEHICLE}.xml")
    pm = fdm.get_property_manager()
    missing = [n for n in STATE_PROPERTIES + COMMAND_PROPERTIES + OTHER_PROPERTIES + tuple(INTEGRATORS)
               if not pm.hasNode(n)]
    if missing:  # a misspelt property would be silently created on write
        raise RuntimeError(f"JSBSim model lacks properties: {', '.join(missing)}")
    for name, value in INTEGRATORS.items():
        fdm[name] = value
    return fdm


def _set_initial_conditions(fdm, ei: EntryInterface, alpha0: float) -> None:
    """Entry-interface state: Earth-relative NED velocity, wings level, β = 0, α = alpha0."""
    v, gam, psi = ei.speed_mps / FT_M, math.radians(ei.flight_path_deg), math.radians(ei.heading_deg)
    fdm["ic/lat-geod-deg"] = ei.latitude_deg
    fdm["ic/long-gc-deg"] = ei.longitude_deg
    fdm["ic/h-sl-ft"] = ei.altitude_m / FT_M
    fdm["ic/psi-true-rad"] = psi
    fdm["ic/theta-rad"] = gam + alpha0
    fdm["ic/phi-rad"] = 0.0
    fdm["ic/vn-fps"] = v * math.cos(gam) * math.cos(psi)
    fdm["ic/ve-fps"] = v * math.cos(gam) * math.sin(psi)
    fdm["ic/vd-fps"] = -v * math.sin(gam)
    # ic/h-sl-ft is above JSBSim's sea level; correct it to the geodetic height.
    fdm["ic/h-sl-ft"] = fdm["ic/h-sl-ft"] + ei.altitude_m / FT_M - fdm["ic/geod-alt-ft"]


def _set_attitude_control(fdm, s: "TruthSettings") -> None:
    """The roll law and the jet-law parameters into the FCS (before run_ic)."""
    fdm["fcs/attitude-control-mode"] = ATTITUDE_CONTROL_MODES[s.attitude_control]
    fdm["fcs/rcs/roll-accel-rad_sec2"] = math.radians(s.rcs.roll_accel_limit_deg_s2)
    fdm["fcs/rcs/attitude-deadband-rad"] = math.radians(s.rcs.attitude_deadband_deg)
    fdm["fcs/rcs/rate-deadband-rad_sec"] = math.radians(rate_deadband_deg_s(s))
    # the FCS forces the jet on while its on-time (n·dt after n frames) is below this
    fdm["fcs/rcs/min-on-time-sec"] = (min_on_steps(s) - 0.5) * s.step_s


def min_on_steps(s: "TruthSettings") -> int:
    """The shortest jet firing in whole JSBSim steps (``truth.rcs.min_on_time_s`` rounded up)."""
    return math.ceil(s.rcs.min_on_time_s / s.step_s - 1e-9)


def rate_deadband_deg_s(s: "TruthSettings") -> float:
    """``truth.rcs.rate_deadband_deg_s``, or its default (see :class:`RcsSettings`)."""
    if s.rcs.rate_deadband_deg_s is not None:
        return s.rcs.rate_deadband_deg_s
    return max(0.1, s.rcs.roll_accel_limit_deg_s2 * min_on_steps(s) * s.step_s)


TRIM_SPAN_S = 0.5
"""Half-width of the central difference that gives the flight-path frame's rotation rate."""


def _flight_path_frame_rate(fdm) -> tuple[np.ndarray, np.ndarray]:
    """(C_b_JSB, ω) after ``run_ic``: the inertial angular velocity (JSBSim inertial axes) of the
    flight-path frame F (x along the Earth-relative velocity u, y horizontal to its right,
    geodetic vertical), i.e. the body rate that holds α, β and the bank μ constant.

    F is followed along the state's second-order extrapolation r + vτ + ½aτ², u + u̇τ
    (a = C_JSB_b f_b + g(r), JSBSim's J2 gravitation; u̇ = a − Ω×v) over τ = ±TRIM_SPAN_S,
    and ω = log(F(τ)F(−τ)ᵀ)/(2τ)."""
    from estimator.gravity import gravitation_spin_frame
    get = lambda names: np.array([fdm[n] for n in names]) * FT_M
    r, v = get(STATE_PROPERTIES[0:3]), get(STATE_PROPERTIES[3:6])
    f_b = get(STATE_PROPERTIES[9:12]) / fdm["inertia/mass-slugs"]       # lbf/slug·m/ft = m/s²
    with warnings.catch_warnings():      # the binding returns a numpy.matrix
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        Tec2b = np.asarray(fdm.get_propagate().get_Tec2b(), dtype=float)
    C_b_jsb = Tec2b @ Rotation.from_rotvec([0, 0, -fdm["position/epa-rad"]]).as_matrix()
    omega = np.array([0.0, 0.0, OMEGA_EARTH_RAD_S])
    a = C_b_jsb.T @ f_b + gravitation_spin_frame(r)
    u, u_dot = v - np.cross(omega, r), a - np.cross(omega, v)

    def frame(tau):
        r_t, u_t = r + v * tau + 0.5 * a * tau**2, u + u_dot * tau
        _, lat, _ = erfa.gc2gd(1, r_t)
        down = _ned_axes(np.array(lat), np.arctan2(r_t[1], r_t[0]))[2]
        x = u_t / np.linalg.norm(u_t)
        y = np.cross(down, x)
        y /= np.linalg.norm(y)
        return np.column_stack([x, y, np.cross(x, y)])

    h = TRIM_SPAN_S
    rate = Rotation.from_matrix(frame(h) @ frame(-h).T).as_rotvec() / (2 * h)
    return C_b_jsb, rate


def _trim(fdm, ei: EntryInterface, alpha0: float, attitude_control: str) -> tuple[float, float]:
    """Start in the control law's equilibrium instead of at rest (issue 10): body rates equal
    to the flight-path frame's rotation (:func:`_flight_path_frame_rate`), and the small
    bank and sideslip at which the continuous loops command exactly those rates (the bank
    loop p_s = K_μ(μ_cmd − μ) in ``shaped``; none in ``rcs``, whose jets stay off; the
    yaw loop r_s = K_β β in both). Position, velocity and α are the entry interface's.
    Returns (μ0, β0) in rad. Two passes (the rates in body axes depend on the attitude)."""
    gam, psi = math.radians(ei.flight_path_deg), math.radians(ei.heading_deg)
    x = np.array([math.cos(gam) * math.cos(psi), math.cos(gam) * math.sin(psi), -math.sin(gam)])
    y = np.cross([0.0, 0.0, 1.0], x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    k_mu, k_beta = fdm["fcs/gain/bank-k"], fdm["fcs/gain/beta-k"]
    axis_x = np.array([math.cos(alpha0), 0.0, math.sin(alpha0)])      # stability axes
    axis_z = np.array([-math.sin(alpha0), 0.0, math.cos(alpha0)])
    mu0 = beta0 = 0.0
    for _ in range(2):
        C_b_jsb, rate = _flight_path_frame_rate(fdm)
        w_earth = C_b_jsb @ (rate - np.array([0.0, 0.0, OMEGA_EARTH_RAD_S]))    # what ic/pqr take
        mu0 = -float(w_earth @ axis_x) / k_mu if attitude_control == "shaped" else 0.0
        beta0 = float(w_earth @ axis_z) / k_beta
        wind = np.column_stack([x, math.cos(mu0) * y + math.sin(mu0) * z, -math.sin(mu0) * y + math.cos(mu0) * z])
        psi_b, theta_b, phi_b = (Rotation.from_matrix(wind) * Rotation.from_euler("ZY", [-beta0, alpha0])).as_euler("ZYX")
        fdm["ic/psi-true-rad"], fdm["ic/theta-rad"], fdm["ic/phi-rad"] = psi_b, theta_b, phi_b
        fdm["ic/p-rad_sec"], fdm["ic/q-rad_sec"], fdm["ic/r-rad_sec"] = w_earth
        fdm.run_ic()
    return mu0, beta0


def _ned_axes(lat, lon):
    """North, East, Down unit vectors (…, 3) for geodetic latitude ``lat`` at longitude ``lon``
    (in whichever frame ``lon`` is measured, z being the spin axis)."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    north = np.stack([-sl * co, -sl * so, cl], axis=-1)
    east = np.stack([-so, co, np.zeros_like(so)], axis=-1)
    down = np.stack([-cl * co, -cl * so, -sl], axis=-1)
    return north, east, down


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of scalar-first quaternions (…, 4)."""
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _half_angle_quaternion_zyx(cz, sz, cy, sy, cx, sx) -> np.ndarray:
    """Scalar-first quaternion (4, N) of Rz(z)·Ry(y)·Rx(x) from cos/sin of the half angles."""
    return np.stack([cz * cy * cx + sz * sy * sx,
                     cz * cy * sx - sz * sy * cx,
                     cz * sy * cx + sz * cy * sx,
                     sz * cy * cx - cz * sy * sx])


def _attitude_jsb(phi, theta, psi, lat, lon) -> tuple[np.ndarray, tuple]:
    """q_JSB_b (4, N), scalar first, from JSBSim's Euler angles (φ, θ, ψ about the local
    geodetic NED) and the geodetic latitude and inertial longitude of the CG:
    q_JSB_NED ⊗ q_NED_b, with C_JSB_NED = Rz(lon)·Ry(−lat − π/2) and C_NED_b = Rz(ψ)Ry(θ)Rx(φ).

    Closed forms over numpy arrays: scipy ``Rotation`` products of ~2e5 samples would cost
    more than the flight's per-step recording (benchmark goal, issue 2). Also returns
    (sin φ, cos φ, sin θ, cos θ) for the bank formula.
    """
    half = [f(0.5 * a) for a in (psi, theta, phi) for f in (np.cos, np.sin)]
    q_ned_b = _half_angle_quaternion_zyx(*half)
    zero = np.zeros_like(lat)
    ones = np.ones_like(lat)
    b = -0.5 * lat - 0.25 * np.pi
    q_jsb_ned = _half_angle_quaternion_zyx(np.cos(0.5 * lon), np.sin(0.5 * lon), np.cos(b), np.sin(b), ones, zero)
    ct2, st2, cp2, sp2 = half[2], half[3], half[4], half[5]
    trig = (2 * sp2 * cp2, cp2 * cp2 - sp2 * sp2, 2 * st2 * ct2, ct2 * ct2 - st2 * st2)
    return _qmul(q_jsb_ned.T, q_ned_b.T).T, trig


def _continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions lie in the same hemisphere (for interpolation)."""
    flip = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0.0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)])
    return q * sign[:, None]


def bank_about_velocity(v_rel: np.ndarray, y_body: np.ndarray, down: np.ndarray) -> np.ndarray:
    """Wind-axis bank μ (rad) about the Earth-relative velocity ``v_rel``, positive right wing down.

    μ rotates the flight-path frame (x along v_rel, z in the vertical plane through it,
    ``down`` the local vertical) into the wind frame, whose z axis (minus the lift
    direction) is v_rel × y_body: perpendicular to the velocity, in the body's plane of
    symmetry (Stevens & Lewis, *Aircraft Control and Simulation*, §2.4). All vectors (…, 3)
    in one frame.
    """
    x = v_rel / np.linalg.norm(v_rel, axis=-1, keepdims=True)
    y_f = np.cross(down, x)
    y_f /= np.linalg.norm(y_f, axis=-1, keepdims=True)
    z_f = np.cross(x, y_f)
    z_w = np.cross(x, y_body)
    z_w /= np.linalg.norm(z_w, axis=-1, keepdims=True)
    return np.arctan2(-np.einsum("ij,ij->i", z_w, y_f), np.einsum("ij,ij->i", z_w, z_f))


def bank_from_euler(phi, theta, alpha, beta):
    """Wind-axis bank μ from Euler angles (φ, θ about local NED) and α, β (Stevens & Lewis,
    *Aircraft Control and Simulation*, eq. 2.4-… for the wind-axis angles):

        sin μ cos γ = sin θ cos α sin β + sin φ cos θ cos β − sin α sin β cos φ cos θ
        cos μ cos γ = sin θ sin α + cos α cos φ cos θ

    The FCS of the vehicle computes the same, and so does :func:`_derive` (from sines and
    cosines it already has); tests check it against :func:`bank_about_velocity`."""
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    sa, ca, sb, cb = np.sin(alpha), np.cos(alpha), np.sin(beta), np.cos(beta)
    return np.arctan2(st * ca * sb + sp * ct * cb - sa * sb * cp * ct, st * sa + ca * cp * ct)


def _end_index(settings: TruthSettings, t, alt, mach) -> int | None:
    """First sample where any end criterion holds, or None."""
    end = settings.end
    hit = np.zeros(t.shape, bool)
    if end.altitude_m is not None:
        hit |= alt <= end.altitude_m
    if end.mach is not None:
        hit |= mach <= end.mach
    if end.time_s is not None:
        hit |= t >= end.time_s - 1e-9
    idx = np.flatnonzero(hit)
    return int(idx[0]) if idx.size else None


def fly(scenario) -> Truth:
    """Fly the scenario's entry in JSBSim; return the :class:`Truth` at every JSBSim step.

    Raises :class:`InputError` (naming ``truth.end``, with the time and place) if the end
    condition is not met by ``truth.end.max_time_s``, or the vehicle reaches the ground
    (CG at or below :data:`GROUND_CONTACT_M` above the ellipsoid) or senses more than
    :data:`LOAD_FACTOR_LIMIT_G` first (checked once per guidance cycle, the load over every
    step of the cycle); and before flying if the flight could take more than
    :data:`MAX_TRUTH_STEPS` steps.
    """
    s: TruthSettings = scenario.truth
    ei = s.entry_interface
    dt = s.step_s
    try:
        check_steps(s)          # also in the schema; again here for settings built by model_copy
    except ValueError as exc:
        raise InputError(f"truth: {exc}") from None
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    guidance = Guidance(s.alpha_schedule, s.bank)

    fdm = _new_fdm(dt)
    pm = fdm.get_property_manager()
    node = pm.get_node
    fdm["fcs/bank-rate-limit-rad_sec"] = guidance.roll_rate_rad_s
    _set_attitude_control(fdm, s)
    fdm["atmosphere/delta-T"] = 1.8 * s.atmosphere.delta_t_k          # Rankine
    fdm["atmosphere/SL-graded-delta-T"] = 1.8 * s.atmosphere.graded_delta_t_k
    wind = WindProfile(s.atmosphere.wind) if s.atmosphere.wind else None
    set_wind_n, set_wind_e = (node(n).set_double_value for n in WIND_PROPERTIES)
    get_alt = node("position/geod-alt-ft").get_double_value

    def set_wind():
        """The profile's wind at the present geodetic altitude into JSBSim (ft/s)."""
        north, east = wind(get_alt() * FT_M)
        set_wind_n(north / FT_M)
        set_wind_e(east / FT_M)
    alpha0 = math.radians(ei.alpha_deg) if ei.alpha_deg is not None else None
    # The initial α follows the schedule at the initial Mach (two passes: Mach needs the IC).
    _set_initial_conditions(fdm, ei, alpha0 if alpha0 is not None else guidance.alpha(30.0))
    fdm.run_ic()
    if wind is not None:        # the entry interface's wind (applied from the next run_ic on)
        set_wind()
        fdm.run_ic()
    if alpha0 is None:
        alpha0 = guidance.alpha(fdm["velocities/mach"])
        _set_initial_conditions(fdm, ei, alpha0)
        fdm.run_ic()
    _trim(fdm, ei, alpha0, s.attitude_control)
    for name, value in INTEGRATORS.items():
        if fdm[name] != value:
            raise RuntimeError(f"JSBSim reset {name} to {fdm[name]}")
    set_alpha = node("fcs/alpha-cmd-rad").set_double_value
    set_bank = node("fcs/bank-cmd-rad").set_double_value
    get_mach = node("velocities/mach").get_double_value
    t0 = ei.time_s
    set_alpha(guidance.alpha(get_mach()))
    node("fcs/alpha-cmd-initial-rad").set_double_value(guidance.alpha(get_mach()))
    set_bank(guidance.bank(t0))
    # First guidance cycle: run again with the commands in place (dt = 0, state unchanged).
    fdm.run_ic()
    mass_slugs = fdm["inertia/mass-slugs"]

    getters = [node(n).get_double_value for n in STATE_PROPERTIES]
    (g0, g1, g2, g3, g4, g5, g6, g7, g8, g9, g10, g11, g12, g13, g14, g15, g16,
     g17, g18, g19, g20, g21, g22, g23, g24, g25, g26, g27, g28) = getters
    raw = array("d")
    ext = raw.extend
    run = fdm.run
    ext([g() for g in getters])

    cycle = max(1, round(s.guidance_period_s / dt))
    n_max = math.ceil((s.end.max_time_s - t0) / dt)
    end = s.end
    alt_end_ft = None if end.altitude_m is None else end.altitude_m / FT_M
    ground_ft = GROUND_CONTACT_M / FT_M
    force_limit_sq = (LOAD_FACTOR_LIMIT_G * G0 * mass_slugs / FT_M) ** 2     # lbf², |F| = m|f|
    width = len(STATE_PROPERTIES)
    k = 0
    reached = False
    while k < n_max:
        for _ in range(cycle):       # the hot loop: one step, one read of the state
            if wind is not None:
                set_wind()
            run()
            ext((g0(), g1(), g2(), g3(), g4(), g5(), g6(), g7(), g8(), g9(),
                 g10(), g11(), g12(), g13(), g14(), g15(), g16(),
                 g17(), g18(), g19(), g20(), g21(), g22(), g23(), g24(), g25(), g26(), g27(), g28()))
        k += cycle
        t = t0 + k * dt
        mach, alt_ft = get_mach(), get_alt()
        if not (math.isfinite(mach) and math.isfinite(alt_ft)):
            raise InputError(f"truth: the flight diverged (non-finite state) at t = {t:.2f} s")
        if ((alt_end_ft is not None and alt_ft <= alt_end_ft)
                or (end.mach is not None and mach <= end.mach)
                or (end.time_s is not None and t >= end.time_s - 1e-9)):
            reached = True
            break
        last = raw[-cycle * width:]                  # a copy: raw keeps growing
        peak = max(last[i] ** 2 + last[i + 1] ** 2 + last[i + 2] ** 2 for i in range(9, len(last), width))
        if alt_ft <= ground_ft or peak > force_limit_sq:
            where = (f"lat {fdm['position/lat-geod-deg']:.4f}°, lon {fdm['position/long-gc-deg']:.4f}°, "
                     f"altitude {alt_ft * FT_M:.1f} m, Mach {mach:.2f}")
            load = math.sqrt(peak) * FT_M / mass_slugs / G0
            if alt_ft <= ground_ft:
                what = f"the vehicle reached the ground (altitude ≤ {GROUND_CONTACT_M:g} m)"
            else:
                what = f"sensed acceleration {load:.1f} g exceeds the structural limit {LOAD_FACTOR_LIMIT_G:g} g"
            raise InputError(f"truth.end: {what} at t = {t:.1f} s ({where}) before the end condition")
        set_alpha(guidance.alpha(mach))
        set_bank(guidance.bank(t))
    if not reached:
        raise InputError(f"truth.end: end condition never reached by max_time_s = {end.max_time_s:g} s "
                         f"(altitude {get_alt() * FT_M / 1000:.1f} km, Mach {get_mach():.2f} then)")

    data = np.frombuffer(raw).reshape(-1, len(STATE_PROPERTIES))
    n = data.shape[0]
    t = t0 + dt * np.arange(n)
    truth = _derive(data, t, frames, mass_slugs)
    last = _end_index(s, truth.t, truth.alt, truth.mach)
    if last is None:
        raise InputError("truth.end: end condition never reached (JSBSim and WGS-84 altitudes disagree)")
    _check_consistency(fdm, truth, t0, n, frames)
    return Truth(**{f.name: np.ascontiguousarray(getattr(truth, f.name)[: last + 1]) for f in fields(Truth)})


def _derive(data: np.ndarray, t: np.ndarray, frames: EarthFrames, mass_slugs: float) -> Truth:
    """Every Truth field from the raw per-step state, vectorized over contiguous columns."""
    X = np.ascontiguousarray(data.T)
    rx, ry, rz = X[0:3] * FT_M                   # JSBSim inertial frame of this run
    vx, vy, vz = X[3:6] * FT_M
    r_jsb = np.stack([rx, ry, rz], -1)
    # Geodetic latitude and height (WGS-84, erfa; invariant under the rotation about z) and
    # longitude: ECEF = Rz(−ω(t − t_EI)) · run frame (the Earth of estimator.frames).
    _, lat, alt = erfa.gc2gd(1, r_jsb)
    lam = np.arctan2(ry, rx)                     # inertial longitude
    lon = np.remainder(lam - OMEGA_EARTH_RAD_S * (t - t[0]) + np.pi, 2 * np.pi) - np.pi
    q_jsb_b, (sphi, cphi, sth, cth) = _attitude_jsb(X[14], X[15], X[16], lat, lam)
    C_m50_run = frames.C_m50_ecef(t[0])
    q_m50_b = _qmul(C_m50_run.as_quat(scalar_first=True), q_jsb_b.T)
    # Earth-relative velocity in body axes (C_JSB_b from q_JSB_b): the bank about it; and the
    # air-relative velocity (minus the recorded wind): α, β to check against JSBSim's
    w, x, y, z = q_jsb_b

    def body(ux, uy, uz):
        return ((1 - 2 * (y * y + z * z)) * ux + 2 * (x * y + w * z) * uy + 2 * (x * z - w * y) * uz,
                2 * (x * y - w * z) * ux + (1 - 2 * (x * x + z * z)) * uy + 2 * (y * z + w * x) * uz,
                2 * (x * z + w * y) * ux + 2 * (y * z - w * x) * uy + (1 - 2 * (x * x + y * y)) * uz)

    ux, uy, uz = vx + OMEGA_EARTH_RAD_S * ry, vy - OMEGA_EARTH_RAD_S * rx, vz
    ub, vb, wb = body(ux, uy, uz)
    uw = np.hypot(ub, wb)
    speed = np.hypot(uw, vb)
    sa, ca, sb, cb = wb / uw, ub / uw, vb / speed, uw / speed
    bank = np.arctan2(sth * ca * sb + sphi * cth * cb - sa * sb * cphi * cth, sth * sa + ca * cphi * cth)
    wind = np.einsum("nij,ni->nj", np.stack(_ned_axes(lat, lam), axis=1), data[:, 23:26] * FT_M)
    ua, va, wa = body(ux - wind[:, 0], uy - wind[:, 1], uz - wind[:, 2])
    alpha_air, beta_air = np.arctan2(wa, ua), np.arcsin(va / np.sqrt(ua * ua + va * va + wa * wa))
    worst = max(np.max(np.abs(alpha_air - X[17])), np.max(np.abs(beta_air - X[18])))
    if worst > 1e-8:
        raise RuntimeError(f"α, β from the state and the recorded wind differ from JSBSim's by {worst:.3g} rad")
    return Truth(
        t=t,
        r_m50=C_m50_run.apply(r_jsb),
        v_m50=C_m50_run.apply(np.stack([vx, vy, vz], -1)),
        q_m50_body=_continuous_quaternions(q_m50_b),
        w_body=np.ascontiguousarray(data[:, 6:9]),
        f_body=data[:, 9:12] * (FT_M / mass_slugs),
        lat=lat, lon=lon, alt=alt,
        mach=X[12].copy(),
        qbar=X[13] * PSF_PA,
        alpha=X[17].copy(), beta=X[18].copy(), bank=bank,
        rho=X[19] * SLUG_FT3_KG_M3, pressure=X[20] * PSF_PA, temperature=X[21] / 1.8,
        sound_speed=X[22] * FT_M, wind_ned=np.ascontiguousarray(data[:, 23:26]) * FT_M,
        cl=X[26].copy(), cd=X[27].copy(), cy=X[28].copy(),
    )


def _check_consistency(fdm, truth: Truth, t0: float, n: int, frames: EarthFrames) -> None:
    """Internal checks of the last sample against JSBSim's own matrix and angles."""
    epa = fdm["position/epa-rad"]
    with warnings.catch_warnings():      # the binding returns a numpy.matrix
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        Tec2b = np.asarray(fdm.get_propagate().get_Tec2b(), dtype=float)
    if abs(epa - OMEGA_EARTH_RAD_S * (n - 1) * fdm.get_delta_t()) > 1e-9:
        raise RuntimeError(f"JSBSim's Earth rotation differs from estimator.frames (epa {epa})")
    C_b_jsb = Tec2b @ Rotation.from_rotvec([0, 0, -epa]).as_matrix()
    C_m50_b = frames.C_m50_ecef(t0) * Rotation.from_matrix(C_b_jsb.T)
    err = (C_m50_b.inv() * Rotation.from_quat(truth.q_m50_body[-1], scalar_first=True)).magnitude()
    if err > 1e-9:
        raise RuntimeError(f"attitude rebuilt from Euler angles differs from Tec2b by {err:.3g} rad")
    if abs(truth.lat[-1] - fdm["position/lat-geod-rad"]) > 1e-9:
        raise RuntimeError("geodetic latitude differs from JSBSim's")
