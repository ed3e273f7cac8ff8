"""The aerodynamicist's stage in a simulated run and on a results file (``bet aero``):
the vehicle file of the truth (sim/aircraft/orbiter/orbiter.xml) as the database, the
atmosphere source of ``aero.atmosphere``, estimator.aero for the numbers and
sim.aero_score against the truth."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from estimator.aero import AeroOptions, AeroResult, analyse, aero_from_file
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


def command(args) -> int:
    """``bet aero FILE.h5 [--atmosphere A] [--formulation F] [--vehicle XML] [--json]``:
    writes /aero/<formulation> into FILE (atomically) and prints the summary."""
    import json

    from estimator.errors import InputError
    from estimator.h5store import atomic_h5, open_h5
    from sim.truth import Truth
    import yaml

    from estimator.aero import options_from
    fields, scenario = {}, None
    with open_h5(args.file) as f:
        if "scenario_yaml" in f.attrs:        # the run's aero section (its stated σ) and sensors
            from sim.scenario import Scenario
            scenario = Scenario.model_validate(yaml.safe_load(str(f.attrs["scenario_yaml"])))
            fields = scenario.aero.model_dump()
    if args.atmosphere:
        fields["atmosphere"] = args.atmosphere
    options = options_from(fields)
    if scenario is not None:
        options = resolve(options, scenario)
    db = database(str(args.vehicle)) if args.vehicle else database()
    try:
        with open_h5(args.file) as f:
            result = aero_from_file(f, db, options, args.formulation)
            truth = Truth.from_h5(f) if "truth" in f else None
            summary = (aero_summary(result, truth, options.qbar_min_pa) if truth is not None and truth.cl is not None
                       else {"atmosphere": result.atmosphere, "qbar_min_pa": options.qbar_min_pa})
    except InputError as exc:
        text = str(exc)          # a profile's or vehicle file's own error names that file
        named = text.startswith((str(args.file), str(args.atmosphere), str(args.vehicle), "atmosphere"))
        raise InputError(text if named else f"{args.file}: {text}") from None
    with atomic_h5(args.file, "a") as out:
        result.to_h5(out)
        out[f"aero/{result.formulation}"].attrs["summary_json"] = json.dumps(summary)
    summary["output"] = f"{args.file}:/aero/{result.formulation}"
    if args.json:
        from sim.cli import _dumps
        print(_dumps(summary))
    else:
        print(f"wrote {args.file}: /aero/{result.formulation} ({len(result.t)} epochs, atmosphere {result.atmosphere})")
        if "cd_rel_rms" in summary and summary.get("samples"):
            print(f"vs truth where q̄ ≥ {options.qbar_min_pa:g} Pa: C_L {summary['cl_rel_rms']:.3%}, "
                  f"C_D {summary['cd_rel_rms']:.3%}, L/D {summary['ld_rel_rms']:.3%}, "
                  f"α {summary['alpha_rms_deg']:.4f}° rms; ρ from drag {summary['rho_rel_rms']:.3%}; "
                  f"within 3σ {summary['within_3sigma_fraction']:.3f}")
    return 0
