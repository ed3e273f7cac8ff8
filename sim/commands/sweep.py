"""``bet sweep``: one scenario field over values × the three formulations."""

from __future__ import annotations

from pathlib import Path

from estimator.errors import InputError
from sim.commands.common import checked_output, default_output, dumps, scenario_of, with_cluster, with_scenario


def handle(args) -> int:
    import json
    from sim.sweep import parse_param, sweep
    scenario = scenario_of(args)
    if args.param:
        key, values = parse_param(args.param)
        runs, formulations = (1 if args.n is None else args.n), None
    elif scenario.sweep is not None:
        key, values = scenario.sweep.param, scenario.sweep.values
        runs = scenario.sweep.runs if args.n is None else args.n
        formulations = scenario.sweep.formulations
    else:
        raise InputError("--param: required (the scenario has no sweep section)")
    output = checked_output(args.output or default_output(args, scenario, "_sweep"), args.scenario)
    kwargs = {"formulations": formulations} if formulations else {}
    result = sweep(scenario, key, values, output, runs=runs, workers=args.workers,
                   scheduler=args.scheduler, force=args.force, progress=not args.no_progress, **kwargs)
    if args.json:
        print(dumps(result))
    else:
        forms = result["formulations"]
        print(f"wrote {output}: {key} over {len(values)} values × {len(forms)} formulations × {runs} run(s)")
        print(f"{'value':>24}" + "".join(f"{f + ' pos/att':>36}" for f in forms))
        for p in result["points"]:
            print(f"{json.dumps(p['value']):>24}" + "".join(
                f"{p[f]['pos_rms_m']:>20.2f} m {p[f]['att_rms_arcsec']:>10.2f}″" for f in forms))
    return 0


def register(subparsers) -> None:
    p = with_scenario(subparsers.add_parser("sweep", help="one field over values × the three formulations"))
    p.add_argument("--param", metavar="KEY=V1,V2,…", help="swept field and values (default: the scenario's sweep section)")
    p.add_argument("-n", type=int, default=None, help="runs per point (default 1: the scenario's own seed)")
    with_cluster(p)
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="default results/<scenario>_sweep.h5 (-<digest> with --set; no second _sweep "
                        "when the name ends in it: results/misalignment_sweep.h5)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--force", action="store_true", help="replace results of another sweep")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=handle)
