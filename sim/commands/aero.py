"""``bet aero``: the aerodynamicist's stage on a results file — air data, C_L, C_D, L/D and
the atmosphere reconstructed from the drag, each with σ, into ``/aero/<formulation>``
(estimator.aero; the database from the vehicle file; scored against ``/truth`` when present)."""

from __future__ import annotations

from pathlib import Path

from sim.commands.common import dumps


def handle(args) -> int:
    """``bet aero FILE.h5 [--atmosphere A] [--formulation F] [--vehicle XML] [--json]``:
    writes /aero/<formulation> into FILE (atomically) and prints the summary."""
    import json

    import yaml

    from estimator.aero import aero_from_file, options_from
    from estimator.errors import InputError
    from estimator.h5store import atomic_h5, open_h5
    from sim.aero_score import aero_summary
    from sim.aero_stage import database, resolve
    from sim.truth import Truth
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
        print(dumps(summary))
    else:
        print(f"wrote {args.file}: /aero/{result.formulation} ({len(result.t)} epochs, atmosphere {result.atmosphere})")
        if "cd_rel_rms" in summary and summary.get("samples"):
            print(f"vs truth where q̄ ≥ {options.qbar_min_pa:g} Pa: C_L {summary['cl_rel_rms']:.3%}, "
                  f"C_D {summary['cd_rel_rms']:.3%}, L/D {summary['ld_rel_rms']:.3%}, "
                  f"α {summary['alpha_rms_deg']:.4f}° rms; ρ from drag {summary['rho_rel_rms']:.3%}; "
                  f"within 3σ {summary['within_3sigma_fraction']:.3f}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("aero", help="BET + strapdown → air data, C_L, C_D, L/D and the atmosphere "
                              "from the drag, with σ (/aero/<formulation>)")
    p.add_argument("file", type=Path, help="HDF5 file with /estimate/<formulation>, /strapdown and epoch_utc "
                   "(/truth too for --atmosphere truth and the scores)")
    p.add_argument("--atmosphere", help="standard (1976, fluids), truth, or a profile CSV "
                   "(default: the file's scenario aero.atmosphere, else standard)")
    p.add_argument("--formulation", choices=["hybrid", "classical", "classical_no_misalignment"],
                   help="which /estimate (default hybrid if present)")
    p.add_argument("--vehicle", type=Path, help="JSBSim vehicle file with the aero/coefficient/* tables "
                   "(default sim/aircraft/orbiter/orbiter.xml)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    p.set_defaults(func=handle)
