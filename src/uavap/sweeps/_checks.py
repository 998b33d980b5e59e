"""Validation helpers of the sweep modules: the error naming a field, the number test."""

from __future__ import annotations

import math
from typing import Any

from uavap.errors import ValidationError


def field_error(field_name: str, rule: str, value: Any, source: str) -> ValidationError:
    """A :class:`~uavap.errors.ValidationError` for ``field_name``, attributed to ``source``.

    Parameters
    ----------
    field_name : str
        Dotted path in the sweep file (``axes.horizon[2]``).
    rule : str
        The rule in words (``must be > 0``).
    value : Any
        The offending value.
    source : str
        The sweep file's name (empty: no prefix).
    """
    return ValidationError(field_name, rule, value, source or None)


def is_number(value: Any) -> bool:
    """True for a finite int or float (not a bool; not an integer too large for a float)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False
