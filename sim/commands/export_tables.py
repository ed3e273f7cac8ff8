"""``bet export``: any of our HDF5 files → DIR/manifest.yaml and its CSV tables (estimator.tables)."""

from __future__ import annotations

from pathlib import Path

from sim.commands.common import checked_output


def handle(args) -> int:
    from estimator.tables import export_tables
    checked_output(args.output, args.file, directory=True)
    print(f"wrote {export_tables(args.file, args.output)}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("export", help="any of our HDF5 files → DIR/manifest.yaml and its CSV tables")
    p.add_argument("file", type=Path, help="HDF5 file (bet sense, preprocess, run, import …)")
    p.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    p.set_defaults(func=handle)
