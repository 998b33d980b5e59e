"""Coercion of file values shared by the problem description: numbers and points.

Each raises :class:`~uavap.errors.ValidationError` naming the field, the rule and the value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from uavap.errors import ValidationError

Point = tuple[float, float]


def number(value: Any, name: str) -> float:
    """Coerce to a finite float or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValidationError(name, "must be a number", value)
    try:
        out = float(value)
    except OverflowError:  # an integer literal too large for a float
        raise ValidationError(name, "must be a finite number (too large for a float)",
                              value) from None
    if not math.isfinite(out):
        raise ValidationError(name, "must be finite", out)
    return out


def positive(value: Any, name: str) -> float:
    """Coerce to a finite float > 0 or raise naming ``name``."""
    out = number(value, name)
    if out <= 0:
        raise ValidationError(name, "must be > 0", out)
    return out


def point(value: Any, name: str) -> Point:
    """Coerce to a finite 2-D point or raise naming ``name``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValidationError(name, "must be a pair of numbers [x, y]", value)
    if len(value) != 2:
        raise ValidationError(name, "must have exactly 2 coordinates", value)
    return (number(value[0], f"{name}[0]"), number(value[1], f"{name}[1]"))


__all__ = ["Point", "number", "point", "positive"]
