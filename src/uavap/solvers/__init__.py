"""Solvers behind one front door: ``solve(scenario, method=..., options=...)``.

Every method registers a :class:`~uavap.solvers.base.Method` (name, options, ``solve``,
``accepts`` and, where it can reuse work, ``prepare``); the built-in ones are imported on
first use, so importing this package loads no solver library.
"""

from __future__ import annotations

import time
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
from uavap.solvers.certify import certify as certify_result
from uavap.solvers.certify import check_certify
from uavap.solvers.certify import prepare as prepare_certify
from uavap.solvers.mission import solve_min_time

DEFAULT_METHOD = "auto"


def solve(
    scenario: Scenario, method: str = DEFAULT_METHOD, options: Mapping[str, Any] | None = None,
    *, certify: float | None = None, time_limit: float | None = None,
) -> Result:
    """Solve ``scenario`` with ``method``.

    Parameters
    ----------
    scenario : Scenario
    method : str
        A registered method name (see :func:`methods`); unknown names raise ValueError.
    options : mapping, optional
        Method options; unknown keys raise :class:`uavap.errors.ValidationError`.
    certify : float, optional
        A target relative gap: after the method, the relaxed-lattice bound is refined (and
        the NLP re-started where the bound's best relaxed path leaves the plan) until the
        gap is at most this or ``time_limit`` passes (:mod:`uavap.solvers.certify`).
        ``stats["certify"]`` says whether it was met; additive objectives only (others keep
        their bound and report it).
    time_limit : float, optional
        Seconds for the whole solve with ``certify`` (default 60).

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
    tol, limit = check_certify(certify, time_limit)
    started = time.perf_counter()
    if tol is not None:
        prepare_certify(scenario, limit)
    if isinstance(scenario, Scenario) and scenario.objective.horizon_free:
        result = solve_min_time(scenario, method, options)
    else:
        result = run(scenario, method, options)
    if tol is not None:
        result = certify_result(result, tol, limit, started)
    return result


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
