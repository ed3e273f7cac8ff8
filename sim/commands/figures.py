"""``bet figures``: the PNG figures of a results file."""

from __future__ import annotations

from pathlib import Path

from sim.commands.common import checked_output


def handle(args) -> int:
    from sim.report import make_figures
    outdir = args.outdir if args.outdir is not None else Path("results/figures") / args.results.stem
    checked_output(outdir, args.results, flag="-o", directory=True)
    for path in make_figures(args.results, outdir):
        print(path)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("figures", help="PNG figures of a results file: Figs. 3–8 and the BET errors/residuals (bet run), or the Monte Carlo envelopes and NEES")
    p.add_argument("results", type=Path, help="results HDF5 file from bet run")
    p.add_argument("-o", "--outdir", type=Path, default=None,
                   help="output folder (default results/figures/<file stem>, as bet report)")
    p.set_defaults(func=handle)
