"""The ``uavap`` console script: answers ``--version`` at once, else runs :mod:`uavap.cli`.

The CLI module imports the whole library (model, solvers' registry, checks, files); a
version query needs none of it, so this launcher prints the version itself and imports the
CLI by name only for real commands.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from uavap._version import __version__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``uavap`` command (same behaviour as :func:`uavap.cli.main`)."""
    args = sys.argv[1:] if argv is None else list(argv)
    if args == ["--version"]:
        print(f"uavap {__version__}")
        return 0
    return int(importlib.import_module("uavap.cli").main(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
