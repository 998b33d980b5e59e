"""Solvers behind one front door: ``solve(scenario, method=..., options=...)``.

Every method has the signature ``function(scenario, options) -> Result`` and registers
itself under its name; importing this package imports the built-in methods.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from uavap.model.scenario import Scenario

# Importing a method module registers it.
from uavap.solvers import auto, baselines, dp, nlp, sca  # noqa: F401
from uavap.solvers.base import (
    ERROR,
    HEURISTIC,
    INFEASIBLE,
    MAX_ITERATIONS,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    STATUSES,
    SUCCESS_STATUSES,
    Result,
    make_result,
    methods,
    options_type,
    run,
)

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
    """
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
    "Result",
    "make_result",
    "methods",
    "options_type",
    "solve",
]
