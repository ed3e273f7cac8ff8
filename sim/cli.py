"""The ``bet`` command line. Every command that takes a scenario accepts ``--set k=v``.

A dispatcher: each command is a module of sim.commands (its parser and its handler).
Bad input ends with one line on stderr naming the file and field, and exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from estimator.errors import InputError
from sim.commands import COMMANDS


def _version() -> str:
    """The installed distribution's version (importlib.metadata), or "unknown" when not installed."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("bet-testbed")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    from sim.error_line import OneLineParser
    parser = OneLineParser(prog="bet", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


def _terminate(signum, frame):
    """SIGINT and SIGTERM: note it (an output being written is then never renamed into
    place) and raise KeyboardInterrupt — at once, or, while an HDF5 file is being written,
    when that write ends (raised inside h5py's code it could surface as another error)."""
    from estimator import h5store
    if h5store.interrupted:            # a second signal while the first one is handled
        return
    h5store.interrupted = True
    if h5store.writing:
        return
    raise KeyboardInterrupt


def _warning_line(prefix: str, lines: list[str]):
    """A ``warnings.showwarning`` that collects one line, ``bet: warning: [FILE: ]message``
    (no source line): rejected samples, failed units and the like are reported, not fatal.
    ``main`` prints them when the command succeeds (on an error only the error line)."""
    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        lines.append(f"bet: warning: {prefix}{text}")
    return show


def main(argv: list[str] | None = None) -> int:
    import signal
    import warnings
    from estimator import h5store
    args = build_parser().parse_args(argv)
    args.notes = []                                   # lines for stderr when the command succeeds
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):      # SIGTERM cleans up like Ctrl-C
        current = signal.getsignal(sig)
        if current in (signal.SIG_DFL, signal.default_int_handler):
            with contextlib.suppress(ValueError):    # not in the main thread: leave it
                signal.signal(sig, _terminate)
                previous[sig] = current
    source = (getattr(args, "sensors", None) or getattr(args, "file", None) or getattr(args, "results", None)
              or getattr(args, "manifest", None))
    h5store.interrupted = False
    interrupted = False
    try:
        lines: list[str] = []
        with warnings.catch_warnings():
            warnings.showwarning = _warning_line(f"{source}: " if source is not None else "", lines)
            code = args.func(args)
        if h5store.interrupted:
            raise KeyboardInterrupt
        for line in lines + args.notes:
            print(line, file=sys.stderr)
        return code
    except InputError as exc:
        from sim.error_line import input_error_line
        print(input_error_line(str(exc), args), file=sys.stderr)
        return 2
    except OSError as exc:                            # disk full, file size limit, …
        from sim.error_line import os_error_line
        print(os_error_line(exc, args), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        interrupted = True
        print("bet: interrupted", file=sys.stderr)
        return 130
    finally:
        h5store.interrupted = False
        for sig, handler in previous.items():
            # after an interrupt of the command itself, a second Ctrl-C / SIGTERM during
            # the shutdown (dask's cluster, atexit) is ignored: the exit status stays 130
            signal.signal(sig, signal.SIG_IGN if interrupted and argv is None else handler)


if __name__ == "__main__":
    sys.exit(main())
