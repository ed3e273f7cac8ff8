"""``bet report``: figures and an ``index.html`` of a results file."""

from __future__ import annotations

from pathlib import Path

from sim.commands.common import checked_output


def handle(args) -> int:
    from sim.report import make_report
    if args.outdir is not None:
        checked_output(args.outdir, args.results, flag="-o", directory=True)
    print(make_report(args.results, args.outdir, force=args.force))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("report", help="figures and an index.html a reviewer opens (single run, Monte Carlo or sweep file)")
    p.add_argument("results", type=Path, help="results HDF5 file (bet run, bet montecarlo or bet sweep)")
    p.add_argument("-o", "--outdir", type=Path, default=None, help="output folder (default results/report/<file stem>)")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that holds other files (they are kept)")
    p.set_defaults(func=handle)
