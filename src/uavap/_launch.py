"""The ``uavap`` console script: answers ``--version`` at once, else runs :mod:`uavap.cli`.

The CLI module imports the whole library (model, solvers' registry, checks, files); a
version query needs none of it, so this launcher prints the version itself and imports the
CLI by name only for real commands. :func:`run` (the console script) then exits without
the interpreter's module teardown.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import os
import sys
import threading
from collections.abc import Sequence

from uavap._version import __version__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uavap`` command (same behaviour as :func:`uavap.cli.main`)."""
    args = sys.argv[1:] if argv is None else list(argv)
    if args == ["--version"]:
        print(f"uavap {__version__}")
        return 0
    try:
        return int(importlib.import_module("uavap.cli").main(args))
    except KeyboardInterrupt:
        # Ctrl-C while the library loads (about the first second of every command) or the
        # parser is built: the same one line and exit code as cli.main's, no traceback.
        command = next((a for a in args if not a.startswith("-")), None)
        print(f"uavap {command}: interrupted" if command else "uavap: interrupted",
              file=sys.stderr)
        return 1


def run() -> None:
    """The console script: :func:`main`, then a quick exit with its code.

    Unloading numpy, CasADi and the rest at exit takes 50-90 ms, about 5 % of a default
    solve's whole process. Once the command is done and its output flushed, the exit
    handlers run (nothing registered is skipped) and the process ends without that
    teardown. If some thread other than a daemon is still alive (a library's workers),
    the normal exit waits for it instead.
    """
    code = main()
    others = [t for t in threading.enumerate()
              if t is not threading.main_thread() and not t.daemon]
    if others:
        sys.exit(code)
    atexit._run_exitfuncs()  # before the flush: what they print is not lost
    try:
        sys.stdout.flush()
    except (OSError, ValueError):  # stdout closed early (``uavap ... | head``), as cli.main
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = code or 1
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
