"""The common ground of every solver: status words, options, ``Result`` and the registry."""

from __future__ import annotations

import dataclasses
import difflib
import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

import numpy as np

from uavap.analysis.bounds import upper_bound
from uavap.errors import ValidationError
from uavap.model.evaluation import FeasibilityReport, check_feasibility, per_user_bits
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory

# Status words, after cvxpy's.
OPTIMAL = "optimal"
OPTIMAL_INACCURATE = "optimal_inaccurate"
MAX_ITERATIONS = "max_iterations"
INFEASIBLE = "infeasible"
ERROR = "error"
#: A constructed plan (baselines): feasible by construction, not the result of an optimiser.
HEURISTIC = "heuristic"
SUCCESS_STATUSES = frozenset({OPTIMAL, OPTIMAL_INACCURATE, HEURISTIC})
STATUSES = frozenset({OPTIMAL, OPTIMAL_INACCURATE, MAX_ITERATIONS, INFEASIBLE, ERROR, HEURISTIC})


@dataclass(frozen=True, eq=False)
class Result:
    """The answer of a solver.

    Attributes
    ----------
    trajectory : Trajectory
        The plan (always present, even when the solver did not converge).
    throughput : float
        The evaluator's throughput of ``trajectory`` (never the solver's own estimate).
    per_user_bits : ndarray, shape (K,)
        Integral of each user's rate over the flight.
    status : str
        One of :data:`STATUSES`.
    message : str
        Human-readable detail from the solver.
    method : str
        Registry name of the method that produced it.
    stats : dict
        Solver statistics (``wall_time_s``, ``iterations``, ...), JSON-serialisable.
    scenario : Scenario
        The scenario solved.
    upper_bound : float or None
        A proven upper bound on the optimal throughput, when computed.
    """

    trajectory: Trajectory
    throughput: float
    per_user_bits: np.ndarray
    status: str
    message: str
    method: str
    stats: dict[str, Any]
    scenario: Scenario
    upper_bound: float | None = None
    feasibility: FeasibilityReport | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        """True when the status is a success word and the plan is feasible."""
        feasible = self.feasibility.feasible if self.feasibility is not None else True
        return self.status in SUCCESS_STATUSES and feasible

    @property
    def gap(self) -> float | None:
        """Relative optimality gap ``(upper_bound - throughput) / upper_bound``."""
        if self.upper_bound is None or self.upper_bound <= 0:
            return None
        return (self.upper_bound - self.throughput) / self.upper_bound

    def plot(self, **kwargs: Any) -> Any:
        """Plot the trajectory over the rate map (see :func:`uavap.plotting.plot_trajectory`)."""
        from uavap.plotting import plot_trajectory

        return plot_trajectory(self, **kwargs)


def make_result(
    scenario: Scenario,
    trajectory: Trajectory,
    *,
    method: str,
    status: str,
    message: str = "",
    stats: Mapping[str, Any] | None = None,
) -> Result:
    """Evaluate ``trajectory`` with the solver-independent evaluator and wrap it in a Result.

    A plan reported as a success that fails the feasibility check is downgraded to
    ``optimal_inaccurate`` with the reason appended to the message.
    """
    if status not in STATUSES:
        raise ValueError(f"unknown status {status!r}; valid: {sorted(STATUSES)}")
    bits = per_user_bits(scenario, trajectory)
    report = check_feasibility(scenario, trajectory)
    if status in SUCCESS_STATUSES and not report.feasible:
        status = OPTIMAL_INACCURATE
        message = f"{message}; {report.summary()}" if message else report.summary()
    return Result(
        trajectory=trajectory,
        throughput=float(bits @ scenario.weights),
        per_user_bits=bits,
        status=status,
        message=message,
        method=method,
        stats=dict(stats or {}),
        scenario=scenario,
        feasibility=report,
    )


OptionsT = TypeVar("OptionsT")


def parse_options(cls: type[OptionsT], options: Mapping[str, Any] | None, method: str) -> OptionsT:
    """Build the options dataclass ``cls`` of ``method``, rejecting unknown keys with a hint."""
    if options is None:
        return cls()
    if isinstance(options, cls):
        return options
    if not isinstance(options, Mapping):
        raise ValidationError(f"options ({method})", "must be a mapping", options)
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    for key in options:
        if key not in names:
            hint = difflib.get_close_matches(str(key), names, n=1)
            tip = f"; did you mean {hint[0]!r}?" if hint else f"; valid: {', '.join(names)}"
            raise ValidationError(f"options.{key}", f"is not an option of {method!r}{tip}", key)
    return cls(**options)


SolverFunction = Callable[[Scenario, Any], Result]
_REGISTRY: dict[str, SolverFunction] = {}
_OPTION_TYPES: dict[str, type] = {}


def register(name: str, options_type: type) -> Callable[[SolverFunction], SolverFunction]:
    """Register ``function(scenario, options) -> Result`` as method ``name``."""

    def decorate(function: SolverFunction) -> SolverFunction:
        _REGISTRY[name] = function
        _OPTION_TYPES[name] = options_type
        return function

    return decorate


def methods() -> list[str]:
    """Names of the registered methods."""
    return sorted(_REGISTRY)


def options_type(method: str) -> type:
    """The options dataclass of ``method``."""
    _lookup(method)
    return _OPTION_TYPES[method]


def _lookup(method: str) -> SolverFunction:
    try:
        return _REGISTRY[method]
    except KeyError:
        raise ValueError(
            f"unknown method {method!r}; valid methods: {', '.join(methods())}"
        ) from None


def run(scenario: Scenario, method: str, options: Mapping[str, Any] | None) -> Result:
    """Validate the options, run the method and record its wall time in ``stats``."""
    function = _lookup(method)
    if not isinstance(scenario, Scenario):
        raise ValidationError("scenario", "must be a Scenario", type(scenario).__name__)
    parsed = parse_options(_OPTION_TYPES[method], options, method)
    started = time.perf_counter()
    result = function(scenario, parsed)
    result.stats.setdefault("wall_time_s", time.perf_counter() - started)
    return with_upper_bound(result)


@functools.lru_cache(maxsize=128)
def scenario_upper_bound(scenario: Scenario) -> float:
    """The rigorous upper bound of ``scenario`` (cached: scenarios are immutable)."""
    return upper_bound(scenario).value


def with_upper_bound(result: Result) -> Result:
    """Attach the scenario's upper bound (and so the gap) to ``result``."""
    if result.upper_bound is not None:
        return result
    return dataclasses.replace(result, upper_bound=scenario_upper_bound(result.scenario))
