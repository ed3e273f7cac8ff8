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
    parser = argparse.ArgumentParser(prog="bet", description=__doc__.splitlines()[0])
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
        message = str(exc)
        source = getattr(args, "scenario", None)
        named = [str(getattr(args, a)) for a in ("scenario", "truth", "sensors", "file", "tracking",
                                                  "initial_state", "manifest", "results", "output", "outdir")
                 if getattr(args, a, None)]
        if source is not None and not any(message.startswith(n) for n in named):
            message = f"{source}: {message}"
        print(f"bet: error: {' '.join(message.split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bet: interrupted", file=sys.stderr)
        return 130
    finally:
        h5store.interrupted = False
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
