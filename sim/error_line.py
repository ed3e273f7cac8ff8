"""The one error line of the command line: ``bet: error: FILE: field or dataset: reason``.

- :class:`OneLineParser`: argparse's usage errors as that one line (exit 2), not its
  two-line ``usage: …`` / ``bet run: error: …``.
- :func:`input_error_line`: an :class:`InputError`'s message, prefixed with the command's
  first input file when it names none of the command's files.
- :func:`os_error_line`: a write that failed (disk full, file size limit, a folder that
  vanished) as one line naming the file.
"""

from __future__ import annotations

import argparse
import sys

PATH_ARGS = ("scenario", "truth", "sensors", "file", "tracking", "initial_state", "manifest", "results",
             "output", "outdir")
"""The argparse destinations that name files, in the order a prefix is chosen."""


class OneLineParser(argparse.ArgumentParser):
    """argparse with its usage errors as one ``bet: error:`` line and exit status 2."""

    def error(self, message):
        command = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        where = f"bet {command}: " if command else ""
        text = " ".join(f"{where}{message} (see {self.prog} --help)".split())
        print(f"bet: error: {text}", file=sys.stderr)
        sys.exit(2)


def _named(args) -> list[str]:
    return [str(getattr(args, a)) for a in PATH_ARGS if getattr(args, a, None) is not None]


def input_error_line(message: str, args) -> str:
    """``bet: error: …`` for an InputError: prefixed with the first input file (the
    scenario, else the data file) unless the message already starts with one of the
    command's files or with another existing file (a table a manifest names, a run file)."""
    import os
    named = _named(args)
    head = message.split(": ", 1)[0]
    names_a_file = any(message.startswith(n) for n in named) or (
        ": " in message and len(head) < 4096 and os.path.exists(head))
    if named and not names_a_file:
        message = f"{named[0]}: {message}"
    return f"bet: error: {' '.join(message.split())}"


def os_error_line(exc: OSError, args) -> str:
    """``bet: error: FILE: cannot write (reason)`` for an OSError that escaped a command."""
    import errno
    import os
    name = exc.filename or getattr(args, "output", None) or getattr(args, "outdir", None) or ""
    reason = exc.strerror or (os.strerror(exc.errno) if exc.errno else "") or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT) or "write" in str(exc).lower():
        what = "cannot write"
    else:
        what = "failed"
    prefix = f"{name}: " if name else ""
    return f"bet: error: {' '.join(f'{prefix}{what} ({reason})'.split())}"
