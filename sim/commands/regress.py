"""``bet regress``: re-run the scenario suite and compare with ``results/reference/*.json``."""

from __future__ import annotations

from sim.commands.common import dumps


def handle(args) -> int:
    from sim.regress import regress, side_by_side
    compared: dict = {}
    result = regress(args.names or None, update=args.update, compared=compared)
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
            print(side_by_side(name, bad, compared[name]) if bad else
                  f"{name}: unchanged ({compared[name]} numbers compared with results/reference/{name}.json)")
        total = sum(compared.values())
        print(f"bet regress: {len(result)} case(s), {total} numbers compared, "
              f"{sum(len(b) for b in result.values())} changed beyond tolerance")
    return 1 if changed else 0


def register(subparsers) -> None:
    p = subparsers.add_parser("regress", help="re-run the scenario suite and compare with results/reference/*.json")
    p.add_argument("names", nargs="*", help="cases (default: all; the scenario names)")
    p.add_argument("--update", action="store_true", help="rewrite the references from this run, on purpose")
    p.add_argument("--json", action="store_true", help="print the changes as one JSON object")
    p.set_defaults(func=handle)
