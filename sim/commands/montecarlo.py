"""``bet montecarlo``: N runs on dask, their statistics; resumable."""

from __future__ import annotations

from pathlib import Path

from estimator.errors import InputError
from sim.commands.common import checked_output, default_output, dumps, scenario_of, with_cluster, with_scenario


def handle(args) -> int:
    from sim.montecarlo import montecarlo, run_scenario
    scenario = scenario_of(args)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be at least 1")
    if args.run is not None:
        from sim.runner import run, summary_table
        if args.run < 0:
            raise InputError(f"--run {args.run}: run indices start at 0")
        one = run_scenario(scenario, args.run)
        output = checked_output(args.output or default_output(args, scenario, f"_run{args.run}"), args.scenario)
        from sim.output_safety import refuse_study_overwrite
        refuse_study_overwrite(output, args.force)
        result = run(one, output)
        print(dumps(result.summary) if args.json else summary_table(result.summary))
        return 0
    output = checked_output(args.output or default_output(args, scenario, "_mc"), args.scenario)
    stats = montecarlo(scenario, args.n, output, workers=args.workers, scheduler=args.scheduler,
                       force=args.force, progress=not args.no_progress)
    if args.json:
        print(dumps(stats))
    else:
        b = stats["bet"]
        print(f"wrote {output}: {stats['runs']} runs; σ-ratio (MC rms / formal) "
              + ", ".join(f"{g} {v:.3f}" for g, v in stats["sigma_ratio"].items())
              + f"; average NEES in its 95 % band at {stats['nees_in_band_fraction']:.1%} of the epochs")
        it = stats["iterations"]["mean"]
        print(f"converged: {stats['converged_runs']} of {stats['runs']} runs"
              + ("" if it is None else f" ({it:.2f} iterations per run)"))
        for arc in ("tracked", "untracked"):
            a = stats["arcs"][arc]
            if a["nees_mean"] is not None:
                z = "" if a["nees_mean_z"] is None else f", {a['nees_mean_z']:+.2f} standard errors from 9 (runs as the samples)"
                print(f"BET {arc} arc: σ-ratio " + ", ".join(f"{g} {v:.3f}" for g, v in a["sigma_ratio"].items())
                      + f"; NEES mean {a['nees_mean']:.2f}{z}; in band at {a['nees_in_band_fraction']:.1%} of its epochs")
        print(f"BET tracked-arc position rms: mean {b['tracked_pos_rms_m']['mean']:.2f} m, "
              f"p95 {b['tracked_pos_rms_m']['p95']:.2f} m; whole entry mean {b['pos_rms_m']['mean']:.1f} m")
        if "aero" in stats:
            a = stats["aero"]
            print(f"aero ({a['atmosphere']}): σ-ratio C_D {a['sigma_ratio']['cd']:.3f}, ρ {a['sigma_ratio']['rho']:.3f}; "
                  f"C_D rms mean {a['cd_rel_rms']['mean']:.3%}, ρ from drag {a['rho_rel_rms']['mean']:.3%}")
    return 0


def register(subparsers) -> None:
    p = with_scenario(subparsers.add_parser("montecarlo", help="N runs on dask; statistics; resumable"))
    p.add_argument("-n", type=int, default=100, help="number of runs (default 100)")
    with_cluster(p, "address of an existing dask scheduler, e.g. tcp://host:8786")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="results HDF5 file (default results/<scenario>_mc.h5, -<digest> with --set; "
                        "no second _mc when the name ends in it)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--force", action="store_true", help="replace results of another scenario/seed/overrides")
    p.add_argument("--run", type=int, default=None, metavar="K",
                   help="run only run K, as bet run would (writes a single-run file)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=handle)
