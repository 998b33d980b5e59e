"""Constraints of a plan, each checked exactly on every straight segment between waypoints.

Every scenario carries the paper's two constraints, implied by its ``[uav]`` table and its
horizon: :class:`FixedEndpoints` (start at t = 0, end at t = T) and :class:`SpeedLimit`
(``|s'| <= V``). Further constraints are written as ``[[constraints]]`` tables in the
scenario file and registered here by kind (:func:`register_constraint`).

A constraint gives :meth:`Constraint.margins` of a trajectory: one number per item it
checks (a segment, an end point), ``>= 0`` when satisfied, exact for the piecewise-linear
plan (a segment between waypoints is flown straight at constant speed, so a condition on
the segment, not only on its end points, is what must hold). The evaluator turns margins
into a :class:`ConstraintCheck` with the constraint's tolerance.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from uavap.errors import ValidationError
from uavap.util import suggestion

#: Tolerance on end-point positions (absolute; never below 16 ulps of the largest
#: coordinate of start and end, the float spacing far from the origin) and on the horizon
#: (absolute, relative beyond T = 1).
POSITION_TOLERANCE = 1e-9
#: Relative tolerance on the speed limit (plus the rounding of the coordinates themselves).
SPEED_TOLERANCE = 1e-9
#: Rounding of a segment's length from the rounding of its end points: a few ulps of the
#: largest coordinate (1e-16 relative for each of the four coordinates).
_ROUNDING = 4.0 * float(np.finfo(float).eps)


@dataclass(frozen=True)
class ConstraintCheck:
    """How a plan meets one constraint.

    Attributes
    ----------
    name : str
        The constraint's name.
    feasible : bool
        Every margin ``>= -tolerance``.
    worst_margin : float
        The smallest margin (``inf`` when there is nothing to check).
    violating : tuple of int
        Indices (segments, or the items the constraint checks) with margin below
        ``-tolerance``.
    """

    name: str
    feasible: bool
    worst_margin: float
    violating: tuple[int, ...]


class Constraint:
    """Base class of the constraints (subclasses are frozen dataclasses).

    Attributes
    ----------
    kind : str
        The name in scenario files (``[[constraints]] kind = "..."``).
    implied : bool
        Part of every scenario (derived from ``[uav]`` and the horizon, never written).
    tolerance : float
        A margin ``>= -tolerance`` counts as satisfied.
    """

    kind: ClassVar[str] = ""
    implied: ClassVar[bool] = False
    tolerance: ClassVar[float] = 1e-9

    @property
    def name(self) -> str:
        """Name in reports (the kind unless a subclass says more)."""
        return self.kind

    def validate(self, scenario: Any) -> None:
        """Check the constraint against a scenario (raise ValidationError if unusable)."""

    def margins(self, scenario: Any, trajectory: Any) -> np.ndarray:
        """One margin per checked item, ``>= 0`` when satisfied (exact on segments)."""
        raise NotImplementedError

    def check(self, scenario: Any, trajectory: Any) -> ConstraintCheck:
        """The :class:`ConstraintCheck` of ``trajectory``."""
        margins = np.asarray(self.margins(scenario, trajectory), dtype=float)
        worst = float(margins.min()) if margins.size else math.inf
        bad = tuple(int(i) for i in np.flatnonzero(~(margins >= -self.tolerance)))
        return ConstraintCheck(self.name, not bad, worst, bad)

    def describe(self) -> str:
        """One line for humans."""
        return self.kind

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, a ``[[constraints]]`` table."""
        return {"kind": self.kind}


@dataclass(frozen=True)
class FixedEndpoints(Constraint):
    """Start at ``uav.start`` at t = 0 and end at ``uav.end`` at t = T (implied).

    Margins: minus the start and end errors (divided by ``max(1, 16 eps |x| / tolerance)``
    for the largest coordinate ``|x|`` of start and end, so the tolerance is never below the
    float spacing there), minus the horizon error relative to ``max(1, T)``.
    """

    kind: ClassVar[str] = "fixed_endpoints"
    implied: ClassVar[bool] = True
    tolerance: ClassVar[float] = POSITION_TOLERANCE

    def margins(self, scenario: Any, trajectory: Any) -> np.ndarray:
        """``[-start_error / s, -end_error / s, -horizon_error / max(1, T)]``, ``s`` the scale."""
        largest = max(abs(v) for v in (*scenario.uav.start, *scenario.uav.end))
        scale = max(1.0, 4.0 * _ROUNDING * largest / POSITION_TOLERANCE)
        start_error = math.dist(trajectory.waypoints[0], scenario.uav.start)
        end_error = math.dist(trajectory.waypoints[-1], scenario.uav.end)
        horizon_error = abs(trajectory.horizon - scenario.horizon) / max(1.0, scenario.horizon)
        return np.array([-start_error / scale, -end_error / scale, -horizon_error])

    def describe(self) -> str:
        """One line for humans."""
        return "start at uav.start at t = 0, end at uav.end at t = horizon"


@dataclass(frozen=True)
class SpeedLimit(Constraint):
    """``|s'| <= V`` on every segment (implied). Margin ``1 - |step| / (V dt)`` per segment.

    The length of a step is known only to the rounding of its end points (a few ulps of
    the largest coordinate): far from the origin that rounding is credited to the plan.
    """

    kind: ClassVar[str] = "speed_limit"
    implied: ClassVar[bool] = True
    tolerance: ClassVar[float] = SPEED_TOLERANCE

    def margins(self, scenario: Any, trajectory: Any) -> np.ndarray:
        """``1 - (|p_{i+1} - p_i| - rounding) / (V (t_{i+1} - t_i))`` for every segment."""
        points = np.abs(trajectory.waypoints).max(axis=1)
        rounding = _ROUNDING * np.maximum(points[:-1], points[1:])
        return 1.0 - (trajectory.step_lengths - rounding) / (scenario.uav.max_speed
                                                              * trajectory.durations)

    def describe(self) -> str:
        """One line for humans."""
        return "speed at most uav.max_speed on every segment"


IMPLIED_CONSTRAINTS: tuple[Constraint, ...] = (FixedEndpoints(), SpeedLimit())

_CONSTRAINTS: dict[str, type[Constraint]] = {}


def register_constraint(cls: type[Constraint]) -> type[Constraint]:
    """Make ``cls`` known under ``cls.kind`` to scenario files (usable as a decorator).

    ``cls`` needs a ``from_dict(data, where)`` class method that validates its table.
    """
    if not cls.kind:
        raise ValueError(f"{cls.__name__} needs a non-empty class attribute 'kind'")
    _CONSTRAINTS[cls.kind] = cls
    return cls


def constraint_kinds() -> list[str]:
    """Names of the constraint kinds a scenario file may list."""
    return sorted(_CONSTRAINTS)


def constraint_from_dict(data: Any, where: str) -> Constraint:
    """Build a constraint from one ``[[constraints]]`` table."""
    if not isinstance(data, Mapping):
        raise ValidationError(where, "must be a table with a 'kind'", data)
    if "kind" not in data:
        raise ValidationError(f"{where}.kind", "is required (one of: "
                              f"{', '.join(constraint_kinds()) or 'none registered'})",
                              None)
    kind = data["kind"]
    if kind in (c.kind for c in IMPLIED_CONSTRAINTS):
        raise ValidationError(f"{where}.kind", "is implied by [uav] and the horizon and may "
                              "not be listed", kind)
    if kind not in _CONSTRAINTS:
        listing = constraint_kinds()
        tail = suggestion(kind, listing) if listing else "; no constraint kinds are registered"
        raise ValidationError(f"{where}.kind", "is not a known constraint" + tail, kind)
    return _CONSTRAINTS[kind].from_dict(data, where)  # type: ignore[attr-defined]


__all__ = [
    "IMPLIED_CONSTRAINTS",
    "POSITION_TOLERANCE",
    "SPEED_TOLERANCE",
    "Constraint",
    "ConstraintCheck",
    "FixedEndpoints",
    "SpeedLimit",
    "constraint_from_dict",
    "constraint_kinds",
    "register_constraint",
]
