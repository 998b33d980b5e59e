"""Exceptions raised by uavap for bad input."""

from __future__ import annotations

from typing import Any

#: Placeholder value for a required field that is absent.
MISSING: Any = type("Missing", (), {"__repr__": lambda self: "<missing>"})()


class ValidationError(ValueError):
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
        text = f"{field} {rule}" if value is MISSING else f"{field} {rule}, got {value!r}"
        if source:
            text = f"{source}: {text}"
        super().__init__(text)

    def with_source(self, source: str) -> ValidationError:
        """Return the same error attributed to ``source`` (a file name)."""
        return ValidationError(self.field, self.rule, self.value, source)


class FileFormatError(ValueError):
    """A file could not be parsed (syntax error, wrong structure, unknown key)."""
