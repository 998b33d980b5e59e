"""The exceptions of uavap: one root, :class:`UavapError`, with a class per kind of bad input.

Everything a user can cause (a bad value, a malformed file, a method asked to solve a
problem it cannot, a broken sweep) raises a subclass of :class:`UavapError` with a message
that names the field, the rule and the value. The command line maps the root to exit code 2
and one line of text. The value errors also derive from :class:`ValueError`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: Placeholder value for a required field that is absent.
MISSING: Any = type("Missing", (), {"__repr__": lambda self: "<missing>"})()


def _short(value: Any, limit: int = 160) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one readable line)."""
    try:
        text = repr(value)
    except Exception:  # a value whose repr fails is still named by its type
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class UavapError(Exception):
    """Root of every error uavap raises for bad input or an unsupported request."""


class ValidationError(UavapError, ValueError):
    """A value broke a rule; the message names the field, the rule and the value.

    Parameters
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"users[3].weight"``.
    rule : str
        The rule in words, e.g. ``"must be >= 0"``.
    value : Any
        The offending value.
    source : str, optional
        Where the value came from (a file name), prefixed to the message.
    """

    def __init__(self, field: str, rule: str, value: Any, source: str | None = None) -> None:
        self.field = field
        self.rule = rule
        self.value = value
        self.source = source
        # The value follows the rule, before a hint ("...; did you mean 'weight'?").
        head, sep, hint = rule.partition("; ")
        text = (f"{field} {rule}" if value is MISSING
                else f"{field} {head}, got {_short(value)}{sep}{hint}")
        if source:
            text = f"{source}: {text}"
        super().__init__(text)

    def with_source(self, source: str) -> ValidationError:
        """Return the same error attributed to ``source`` (a file name)."""
        return ValidationError(self.field, self.rule, self.value, source)


class FileFormatError(UavapError, ValueError):
    """A file could not be parsed (syntax error, wrong structure, unknown key)."""


class UnsupportedProblemError(UavapError, ValueError):
    """A method was asked to solve a problem it cannot (objective or constraint it lacks).

    Parameters
    ----------
    method : str
        The method asked.
    reason : str
        Why it cannot, in words (names the objective or constraint).
    capable : sequence of str
        The methods that can solve the problem.
    """

    def __init__(self, method: str, reason: str, capable: Sequence[str] = ()) -> None:
        self.method = method
        self.reason = reason
        self.capable = tuple(capable)
        tail = (f"; methods that can: {', '.join(self.capable)}" if self.capable
                else "; no registered method can")
        super().__init__(f"method {method!r} cannot solve this problem: {reason}{tail}")


class SweepError(UavapError):
    """A sweep cannot run or its store cannot be used (the message says what to do)."""


class FileAccessError(UavapError, OSError):
    """A file or folder could not be read or written; the message says which, and why.

    Permission denied, a symlink loop, a folder where a file belongs, a full disk, ...
    Also an :class:`OSError` with ``errno`` and ``filename``.

    Parameters
    ----------
    path : str or PathLike
        The file the user named (not a temporary file).
    action : str
        What was attempted, e.g. ``"read"`` or ``"write"``.
    reason : str
        Why it failed (the system's words, e.g. ``"Permission denied"``).
    errno : int, optional
        The system error number.
    """

    def __init__(self, path: Any, action: str, reason: str, errno: int | None = None) -> None:
        super().__init__(errno, reason, str(path))
        self.action = action
        self.message = f"{path}: cannot {action}: {reason}"

    def __str__(self) -> str:
        return self.message

    @classmethod
    def from_os_error(cls, path: Any, action: str, err: OSError) -> FileAccessError:
        """The error for ``err`` (raised while trying to ``action`` ``path``)."""
        reason = err.strerror or str(err) or type(err).__name__
        return cls(path, action, reason, err.errno)
