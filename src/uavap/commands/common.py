"""What every command shares: exit codes, the usage error, small text and path helpers."""

from __future__ import annotations

from pathlib import Path

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(Exception):
    """A command-line argument is wrong (exit 2)."""


def _plural(count: int, word: str) -> str:
    return f"{count} {word}" + ("" if count == 1 else "s")


def _beside(path: str | Path, tail: str) -> Path:
    """``dir/name.ext`` -> ``dir/name{tail}``: the default output next to an input file."""
    source = Path(path)
    if not source.name:
        raise UsageError(f"{str(path)!r} is not a file name")
    return source.with_name(f"{source.stem}{tail}")
