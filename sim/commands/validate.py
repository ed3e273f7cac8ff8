"""``bet validate``: check a scenario file (``--print``: the resolved YAML)."""

from __future__ import annotations

from sim.commands.common import scenario_of, with_scenario


def handle(args) -> int:
    scenario = scenario_of(args)
    if args.print:
        print(scenario.to_yaml(), end="")
    else:
        print(f"{args.scenario}: ok ({scenario.name})")
    return 0


def register(subparsers) -> None:
    p = with_scenario(subparsers.add_parser("validate", help="check a scenario file"))
    p.add_argument("--print", action="store_true",
                   help="print the resolved scenario (extends, --set and defaults applied) as YAML")
    p.set_defaults(func=handle)
