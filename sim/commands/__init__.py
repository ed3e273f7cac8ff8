"""The ``bet`` commands, one module each. Every module has ``register(subparsers)``, which
adds its parser and sets ``func`` to its handler (``handle(args) -> exit status``).
A new command is its module plus one entry in :data:`COMMANDS` (the order of ``bet --help``)."""

from sim.commands import (aero, estimate, export_tables, figures, import_tables, montecarlo, preprocess,
                          regress, report, run, score, sense, sweep, truth, validate)

COMMANDS = (validate, truth, sense, import_tables, export_tables, preprocess, run, estimate, aero, score,
            montecarlo, sweep, regress, report, figures)
