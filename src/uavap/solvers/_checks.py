"""Validation of solver options shared by the methods (messages name field, rule, value)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from uavap.errors import ValidationError


def check_int(value: Any, name: str, minimum: int, *, allow_none: bool = False) -> int | None:
    """An integer >= ``minimum`` (or None when allowed), else a ValidationError."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        rule = "must be an integer or None" if allow_none else "must be an integer"
        raise ValidationError(name, rule, value)
    if value < minimum:
        raise ValidationError(name, f"must be >= {minimum}", value)
    return int(value)


def check_positive(value: Any, name: str) -> float:
    """A finite number > 0, else a ValidationError."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValidationError(name, "must be a number", value)
    try:
        out = float(value)
    except OverflowError:  # an integer too large for a float
        raise ValidationError(name, "must be finite and > 0", value) from None
    if not math.isfinite(out) or out <= 0:
        raise ValidationError(name, "must be finite and > 0", value)
    return out


def check_bool(value: Any, name: str) -> bool:
    """A boolean, else a ValidationError."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValidationError(name, "must be a boolean", value)
    return bool(value)


def check_passthrough(value: Any, name: str, reserved: frozenset[str]) -> dict[str, Any] | None:
    """Options passed through to a backend solver: a str-keyed mapping without ``reserved``."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ValidationError(name, "must be a mapping", value)
    for key in value:
        if not isinstance(key, str):
            raise ValidationError(name, "keys must be strings", key)
        if key in reserved:
            raise ValidationError(f"{name}.{key}", "is set by uavap and may not be overridden", key)
    return dict(value)
