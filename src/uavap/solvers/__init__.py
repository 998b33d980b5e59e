"""Solvers behind one front door: ``solve(scenario, method=..., options=...)``.

Every method registers a :class:`~uavap.solvers.base.Method` (name, options, ``solve``,
``accepts`` and, where it can reuse work, ``prepare``); the built-in ones are imported on
first use, so importing this package loads no solver library.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from uavap.model.scenario import Scenario
from uavap.result import (
    ERROR,
    HEURISTIC,
    INFEASIBLE,
    MAX_ITERATIONS,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    STATUSES,
    SUCCESS_STATUSES,
    Multipliers,
    Result,
    make_result,
)
from uavap.solvers.base import (
    Method,
    PreparedSolver,
    capable_methods,
    get_method,
    methods,
    options_type,
    register,
    run,
)
from uavap.solvers.mission import solve_min_time

DEFAULT_METHOD = "auto"


def solve(
    scenario: Scenario, method: str = DEFAULT_METHOD, options: Mapping[str, Any] | None = None
) -> Result:
    """Solve ``scenario`` with ``method``.

    Parameters
    ----------
    scenario : Scenario
    method : str
        A registered method name (see :func:`methods`); unknown names raise ValueError.
    options : mapping, optional
        Method options; unknown keys raise :class:`uavap.errors.ValidationError`.

    Returns
    -------
    Result
        Always a Result, also when the solver did not converge (see ``status``).

    Raises
    ------
    UnsupportedProblemError
        When the method cannot solve the scenario's objective or constraints; the message
        names the reason and the methods that can.

    Notes
    -----
    A horizon-free objective (``min_time``) is solved by a bisection on the horizon over
    its fixed-horizon surrogate with ``method`` (:mod:`uavap.solvers.mission`).
    """
    if isinstance(scenario, Scenario) and scenario.objective.horizon_free:
        return solve_min_time(scenario, method, options)
    return run(scenario, method, options)


__all__ = [
    "DEFAULT_METHOD",
    "ERROR",
    "HEURISTIC",
    "INFEASIBLE",
    "MAX_ITERATIONS",
    "OPTIMAL",
    "OPTIMAL_INACCURATE",
    "STATUSES",
    "SUCCESS_STATUSES",
    "Method",
    "Multipliers",
    "PreparedSolver",
    "Result",
    "capable_methods",
    "get_method",
    "make_result",
    "methods",
    "options_type",
    "register",
    "solve",
]
