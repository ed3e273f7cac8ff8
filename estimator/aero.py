"""The aerodynamicist's stage: from the BET (r, v, attitude and their covariance), the
equivalent strapdown specific force, the vehicle's database and an atmosphere source, the
air data (estimator.air_data), the coefficients (estimator.aerodynamics) and the
atmosphere reconstructed from the drag (estimator.atmosphere_reconstruction), each with
its 1σ. HDF5 group ``/aero/<formulation>`` (README.md, "HDF5 layout").

1σ by linear propagation: the Jacobian of every output with respect to the BET's
[δr, δv, δθ] (M50; C_true = exp([δθ×]) C_est), the specific force (body axes), the
density (relative), temperature and the two horizontal wind components is taken by
central differences of the whole chain (atmosphere lookup at the perturbed altitude
included), then σ² = J_x P J_xᵀ + Σ (J_i σ_i)² with P the BET's 9×9 covariance, the
accelerometer σ per axis and the atmosphere's stated σ (independent of the BET's).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import h5py
import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.spatial.transform import Rotation

from estimator.aerodynamics import coefficients
from estimator.air_data import air_data
from estimator.atmosphere import AtmosphereSigma
from estimator.atmosphere_reconstruction import (drag_density, pressure_temperature_sigma, reconstruct)
from estimator.errors import InputError
from estimator.h5store import read_array, read_group, write_array

G0 = 9.80665
DEFAULT_DENSITY_SIGMA = [[0.0, 0.02], [20000.0, 0.03], [50000.0, 0.06], [80000.0, 0.12], [120000.0, 0.25]]
DEFAULT_TEMPERATURE_SIGMA = [[0.0, 4.0], [20000.0, 4.0], [50000.0, 6.0], [80000.0, 8.0], [120000.0, 15.0]]
DEFAULT_WIND_SIGMA = [[0.0, 5.0], [12000.0, 15.0], [30000.0, 10.0], [60000.0, 20.0], [120000.0, 30.0]]
OUTPUTS = ("alpha", "beta", "mach", "qbar", "cl", "cd", "cy", "ld", "rho")
UNITS = {"alpha": "rad", "beta": "rad", "mach": "1", "qbar": "Pa", "cl": "1", "cd": "1", "cy": "1",
         "ld": "1", "rho": "kg/m^3", "pressure": "Pa", "temperature": "K"}


class AeroOptions(BaseModel):
    """The ``aero`` section of a scenario (``bet aero`` flags). σ tables are rows
    [altitude_m, σ] by increasing altitude (linear, constant beyond the ends). Defaults:
    density 2 % at the ground to 12 % at 80 km, temperature 4–8 K, wind 5–20 m/s — the
    1σ departures of monthly atmospheres from their mean that GRAM-class models give at
    mid-latitudes (order of magnitude, stated, not fitted to any truth)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    atmosphere: str = Field("standard", description="standard, truth or the path of a profile CSV")
    qbar_min_pa: float = Field(1000.0, ge=0.0, description="statistics over samples with q̄ at least this")
    accel_sigma_mg: float | None = Field(None, ge=0.0, description="1σ per axis of the equivalent "
                                         "strapdown specific force; default (bet run, bet aero on a run "
                                         "file): from the platform's velocity quantum, downlist interval "
                                         "and accelerometer noise (accel_sigma_from_platform)")
    density_sigma_rel: list[tuple[float, float]] = Field(default_factory=lambda: [tuple(r) for r in DEFAULT_DENSITY_SIGMA])
    temperature_sigma_k: list[tuple[float, float]] = Field(default_factory=lambda: [tuple(r) for r in DEFAULT_TEMPERATURE_SIGMA])
    wind_sigma_mps: list[tuple[float, float]] = Field(default_factory=lambda: [tuple(r) for r in DEFAULT_WIND_SIGMA])
    reconstruction_start_mg: float = Field(5.0, gt=0.0, description="the reconstruction's pressure "
                                           "integration starts where the drag first reaches this")

    def sigma(self) -> AtmosphereSigma:
        return AtmosphereSigma(self.density_sigma_rel, self.temperature_sigma_k, self.wind_sigma_mps)


def spline_derivative_noise_gain() -> float:
    """σ of an interpolating cubic spline's derivative at its knots per unit white noise on the
    knot values, knots 1 apart (de Boor, *A Practical Guide to Splines*: interior knot slopes
    m solve m_i−1 + 4 m_i + m_i+1 = 3 (y_i+1 − y_i−1)/h, so m(ω) = 6i sin ω/(4 + 2 cos ω)·y(ω));
    ≈ 1.180 (a finite not-a-knot spline of white noise measures 1.196)."""
    from scipy.integrate import quad
    var, _ = quad(lambda w: (6.0 * np.sin(w) / (4.0 + 2.0 * np.cos(w))) ** 2, 0.0, np.pi)
    return float(np.sqrt(var / np.pi))


def accel_sigma_from_platform(velocity_quantum_mps: float, downlist_interval_s: float,
                              accel_noise_ug: float) -> float:
    """1σ per axis (mg) of the derived specific force at the downlist instants: the velocity
    count's quantization (uniform, q/√12) through the spline's derivative gain, and the
    accelerometer noise (1-s average σ), root-sum-squared. Spline truncation and the
    attitude's share are left out (stated; bet run's σ-ratio shows what they add)."""
    quant = spline_derivative_noise_gain() * velocity_quantum_mps / np.sqrt(12.0) / downlist_interval_s
    return float(np.hypot(quant, accel_noise_ug * 1e-6 * G0) / (1e-3 * G0))


def options_from(fields: dict) -> AeroOptions:
    """AeroOptions from a dict; one-line :class:`InputError` naming the field."""
    from pydantic import ValidationError
    try:
        return AeroOptions.model_validate(fields)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InputError(f"aero: {'.'.join(map(str, err['loc']))}: {err['msg']}") from None


@dataclass
class AeroResult:
    """The stage's output on the BET epochs: every name of :data:`OUTPUTS` plus pressure and
    temperature (reconstructed), each with ``sigma[name]``; alt (m); ``database`` the C_L,
    C_D, C_Y of the database at the estimated α, β, Mach."""

    formulation: str
    atmosphere: str
    t: np.ndarray
    alt: np.ndarray
    values: dict
    sigma: dict
    database: dict
    reconstruction_start_s: float
    attrs: dict = field(default_factory=dict)

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group(f"aero/{self.formulation}")
        g.attrs["atmosphere"] = self.atmosphere
        g.attrs["reconstruction_start_s"] = self.reconstruction_start_s
        for key, value in self.attrs.items():
            g.attrs[key] = value
        write_array(g, "t", self.t, "s")
        write_array(g, "alt", self.alt, "m", description="BET height above the WGS-84 ellipsoid")
        for name, value in self.values.items():
            write_array(g, name, value, UNITS[name])
            write_array(g, f"{name}_sigma", self.sigma[name], UNITS[name], description="1-sigma, linear propagation")
        for name, value in self.database.items():
            write_array(g, f"database_{name.lower()}", value, "1",
                        description=f"{name} of the vehicle database at the estimated alpha, beta, Mach")
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group, formulation: str) -> "AeroResult":
        g = read_group(parent, f"aero/{formulation}")
        names = [*OUTPUTS, "pressure", "temperature"]
        return cls(formulation, str(g.attrs["atmosphere"]), read_array(g, "t"), read_array(g, "alt"),
                   {n: read_array(g, n) for n in names}, {n: read_array(g, f"{n}_sigma") for n in names},
                   {c: read_array(g, f"database_{c.lower()}") for c in ("CL", "CD", "CY")},
                   float(g.attrs["reconstruction_start_s"]),
                   {k: v for k, v in g.attrs.items() if k not in ("atmosphere", "reconstruction_start_s")})


STEPS = {"r": 1.0, "v": 1e-3, "theta": 1e-7, "f": 1e-5, "rho": 1e-6, "T": 1e-3, "wind": 1e-3}
"""Central-difference half-steps (m, m/s, rad, m/s², relative, K, m/s)."""


def analyse(t, r_m50, v_m50, q_m50_body, P, f_body, frames, atmosphere, database,
            options: AeroOptions, formulation: str = "hybrid") -> AeroResult:
    """Air data, coefficients, the reconstructed atmosphere and their σ (module docstring)."""
    t = np.asarray(t, float)
    E = len(t)
    R = Rotation.from_quat(q_m50_body, scalar_first=True)
    m, S = database.mass_kg, database.area_m2

    def chain(dr=0.0, dv=0.0, dth=None, df=0.0, rho_factor=1.0, dT=0.0, dw=0.0, full=False):
        q = q_m50_body if dth is None else (Rotation.from_rotvec(np.tile(dth, (E, 1))) * R).as_quat(scalar_first=True)
        ad = air_data(t, r_m50 + dr, v_m50 + dv, q, frames, atmosphere,
                      rho_factor=rho_factor, delta_t_k=dT, delta_wind_ne=dw)
        f = f_body + df
        c = coefficients(f, ad.alpha, ad.beta, ad.qbar, m, S)
        rho = drag_density(f, ad.alpha, ad.beta, ad.speed, ad.mach, database)
        out = np.stack([ad.alpha, ad.beta, ad.mach, ad.qbar, c["cl"], c["cd"], c["cy"], c["ld"], rho], axis=-1)
        return (out, ad, c) if full else out

    base, ad, coef = chain(full=True)
    unit = np.eye(3)
    J_state = np.empty((E, len(OUTPUTS), 9))
    for k in range(3):
        for block, key, name in ((0, "dr", "r"), (3, "dv", "v"), (6, "dth", "theta")):
            h = STEPS[name]
            plus, minus = chain(**{key: h * unit[k]}), chain(**{key: -h * unit[k]})
            J_state[:, :, block + k] = (plus - minus) / (2 * h)
    var = np.einsum("eoi,eij,eoj->eo", J_state, P, J_state)
    if options.accel_sigma_mg is None:
        raise InputError("aero.accel_sigma_mg: not set (and no platform data to derive it from)")
    sigma_f = options.accel_sigma_mg * 1e-3 * G0
    for k in range(3):
        h = STEPS["f"]
        J = (chain(df=h * unit[k]) - chain(df=-h * unit[k])) / (2 * h)
        var += (J * sigma_f) ** 2
    s_rho, s_T, s_w = atmosphere.sigma.at(ad.alt)
    if np.any(s_rho > 0):
        h = STEPS["rho"]
        var += ((chain(rho_factor=1 + h) - chain(rho_factor=1 - h)) / (2 * h) * s_rho[:, None]) ** 2
    if np.any(s_T > 0):
        h = STEPS["T"]
        var += ((chain(dT=h) - chain(dT=-h)) / (2 * h) * s_T[:, None]) ** 2
    if np.any(s_w > 0):
        h = STEPS["wind"]
        for k in range(2):
            dw = np.zeros(2)
            dw[k] = h
            var += ((chain(dw=dw) - chain(dw=-dw)) / (2 * h) * s_w[:, None]) ** 2
    sig = np.sqrt(var)

    rec = reconstruct(ad.alt, ad.speed, ad.alpha, ad.beta, f_body, database, ad.atmosphere.pressure, ad.mach,
                      start_drag_mps2=options.reconstruction_start_mg * 1e-3 * G0)
    values = {name: base[:, i] for i, name in enumerate(OUTPUTS)}
    sigma = {name: sig[:, i] for i, name in enumerate(OUTPUTS)}
    values["rho"] = rec.rho
    start_rel = float(s_rho[rec.start]) if rec.start < E else 0.0
    sp, sT = pressure_temperature_sigma(rec, ad.alt, sigma["rho"], start_rel)
    values["pressure"], values["temperature"] = rec.pressure, rec.temperature
    sigma["pressure"], sigma["temperature"] = sp, sT
    db = database.coefficients(ad.alpha, ad.beta, ad.mach)
    return AeroResult(formulation, atmosphere.name, t, ad.alt, values, sigma, db,
                      float(t[rec.start]) if rec.start < E else float("nan"),
                      {"vehicle": database.path, "mass_kg": m, "area_m2": S,
                       "options_json": options.model_dump_json(),
                       "reconstruction_iterations": rec.iterations})


def read_inputs(f: h5py.File, formulation: str | None):
    """(formulation, BET epochs, smoothed history, f_body on the epochs, EarthFrames) of an
    open results file; :class:`InputError` naming what is missing."""
    from estimator.estimate import Estimate
    from estimator.frames import EarthFrames
    from estimator.records import StrapdownData
    name = f.filename
    present = Estimate.formulations_in(f)
    if not present:
        raise InputError(f"{name}: no /estimate group (make it with bet estimate or bet run)")
    if formulation is None:
        formulation = "hybrid" if "hybrid" in present else present[0]
    if formulation not in present:
        raise InputError(f"{name}: no /estimate/{formulation} (present: {', '.join(present)})")
    if "epoch_utc" not in f.attrs:
        raise InputError(f"{name}: no root attribute epoch_utc")
    est = Estimate.from_h5(f, formulation)
    sd = StrapdownData.from_h5(f)
    t = est.t
    if t[0] < sd.t[0] - 1e-9 or t[-1] > sd.t[-1] + 1e-9:
        raise InputError(f"{name}: /estimate/{formulation} spans {t[0]:.2f}–{t[-1]:.2f} s, outside /strapdown")
    f_b = np.stack([np.interp(t, sd.t, sd.f_body[:, k]) for k in range(3)], axis=-1)
    frames = EarthFrames(str(f.attrs["epoch_utc"]), float(f.attrs.get("dut1_s", 0.0)))
    return formulation, t, est.smoothed, f_b, frames


def aero_from_file(f: h5py.File, database, options: AeroOptions, formulation: str | None = None) -> AeroResult:
    """The stage on an open results file (BET, /strapdown; /truth for ``truth``)."""
    from estimator.atmosphere import source
    formulation, t, bet, f_b, frames = read_inputs(f, formulation)
    atm = source(options.atmosphere, options.sigma(), f)
    return analyse(t, bet.r_m50, bet.v_m50, bet.q_m50_body, bet.P, f_b, frames, atm, database, options, formulation)


