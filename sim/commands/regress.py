"""``bet regress``: re-run the scenario suite and compare with ``results/reference/*.json``."""

from __future__ import annotations

from sim.commands.common import dumps


def handle(args) -> int:
    from sim.regress import CASES, regress, side_by_side
    result = regress(args.names or None, update=args.update)
    if args.update:
        for name in result:
            print(f"updated results/reference/{name}.json")
        return 0
    changed = {n: bad for n, bad in result.items() if bad}
    if args.json:
        print(dumps({n: [{"metric": k, "reference": a, "now": b, "rtol": t} for k, a, b, t in bad]
                          for n, bad in result.items()}))
    else:
        for name, bad in result.items():
            print(side_by_side(name, bad) if bad else f"{name}: unchanged ({len(CASES)} cases known)")
    return 1 if changed else 0


def register(subparsers) -> None:
    p = subparsers.add_parser("regress", help="re-run the scenario suite and compare with results/reference/*.json")
    p.add_argument("names", nargs="*", help="cases (default: all; the scenario names)")
    p.add_argument("--update", action="store_true", help="rewrite the references from this run, on purpose")
    p.add_argument("--json", action="store_true", help="print the changes as one JSON object")
    p.set_defaults(func=handle)
