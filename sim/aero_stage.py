"""The aerodynamicist's stage in a simulated run (and for ``bet aero``, sim.commands.aero):
the vehicle file of the truth (sim/aircraft/orbiter/orbiter.xml) as the database, the
atmosphere source of ``aero.atmosphere``, estimator.aero for the numbers and
sim.aero_score against the truth."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from estimator.aero import AeroOptions, AeroResult, analyse
from estimator.aero_database import AeroDatabase
from estimator.atmosphere import TruthAtmosphere, source
from sim.aero_score import aero_summary
from sim.truth import AIRCRAFT_DIR, VEHICLE

VEHICLE_FILE = AIRCRAFT_DIR / VEHICLE / f"{VEHICLE}.xml"


@lru_cache(maxsize=4)
def database(path: str = str(VEHICLE_FILE)) -> AeroDatabase:
    return AeroDatabase.from_xml(path)


def truth_atmosphere(truth) -> TruthAtmosphere:
    return TruthAtmosphere(truth.t, truth.rho, truth.pressure, truth.temperature, truth.sound_speed, truth.wind_ned)


def resolve(options: AeroOptions, scenario) -> AeroOptions:
    """``aero.accel_sigma_mg`` from the scenario's platform when unset (sim.estimation's
    rule: the filter is told what the sensors are)."""
    if options.accel_sigma_mg is not None:
        return options
    from estimator.aero import accel_sigma_from_platform
    imu = scenario.sensors.platform_imu
    sigma = accel_sigma_from_platform(imu.velocity_quantum_cm_s * 1e-2, 1.0 / imu.downlist_rate_hz,
                                      imu.accel_noise_ug)
    return options.model_copy(update={"accel_sigma_mg": sigma})


def run_stage(scenario, truth, estimate, strapdown, frames) -> tuple[AeroResult, dict]:
    """The stage on a run in memory: (result, the summary's ``aero`` block)."""
    options = resolve(scenario.aero, scenario)
    atm = truth_atmosphere(truth) if options.atmosphere == "truth" else source(options.atmosphere, options.sigma())
    t = estimate.t
    f_b = np.stack([np.interp(t, strapdown.t, strapdown.f_body[:, k]) for k in range(3)], axis=-1)
    bet = estimate.smoothed
    result = analyse(t, bet.r_m50, bet.v_m50, bet.q_m50_body, bet.P, f_b, frames, atm, database(),
                     options, estimate.formulation)
    return result, aero_summary(result, truth, options.qbar_min_pa)
