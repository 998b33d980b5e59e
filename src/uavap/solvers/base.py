"""The method protocol: a registry of :class:`Method` entries and the run behind ``solve()``.

A method is registered once with :func:`register` and then described by a :class:`Method`:
its name, its options dataclass, ``solve(scenario, options) -> Result``, ``accepts(scenario)``
(``None`` when it can solve the problem, else the reason in words) and, where it can reuse
work between scenarios of one structure, ``prepare(scenario, options)`` (a prepared solver
with ``solve(scenario) -> Result``) and ``structure_key(scenario, options)`` (equal keys mean
one prepared solver serves both). ``auto``, the sweeps and the CLI talk only to this
protocol. The built-in methods are imported on first use, so ``import uavap`` loads no
solver library.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import time
from collections.abc import Callable, Collection, Hashable, Mapping
from dataclasses import dataclass, fields
from typing import Any, Protocol, TypeVar

from uavap.analysis.bounds import objective_upper_bound
from uavap.errors import UnsupportedProblemError, ValidationError
from uavap.model.limits import check_intervals_size
from uavap.model.scenario import Scenario
from uavap.result import Result
from uavap.solvers.lattice import default_potential, with_lattice_bound
from uavap.util import suggestion

OptionsT = TypeVar("OptionsT")


class PreparedSolver(Protocol):
    """Work a method did once for a structure, reusable for scenarios of that structure."""

    def solve(self, scenario: Scenario | None = None, *, init: Any = None) -> Result:
        """Solve a scenario of the prepared structure (default: the prepared one).

        ``init`` is an initial guess (a Trajectory or a Result) for methods that take one.
        """
        ...


@dataclass(frozen=True)
class Method:
    """One registry entry.

    Attributes
    ----------
    name : str
        The method's name (``solve(..., method=name)``).
    options_type : type
        Its options dataclass (validated in ``__post_init__``).
    solve : callable
        ``(scenario, options) -> Result``.
    accepts : callable
        ``(scenario) -> str | None``: None when the method can solve the scenario's problem,
        else why not, in words that name the objective or constraint.
    prepare : callable or None
        ``(scenario, options) -> PreparedSolver`` for methods that can reuse work.
    structure_key : callable or None
        ``(scenario, options) -> hashable``: scenarios with equal keys share one prepared
        solver.
    summary : str
        One line for listings.
    refine_with : str or None
        A method with ``prepare`` that polishes this method's answers for nearby problems
        (``auto`` -> ``nlp``): a sequence of related solves (the minimum mission time's
        bisection) runs this method once and the prepared one, warm-started, after.
    """

    name: str
    options_type: type
    solve: Callable[[Scenario, Any], Result]
    accepts: Callable[[Scenario], str | None]
    prepare: Callable[[Scenario, Any], PreparedSolver] | None = None
    structure_key: Callable[[Scenario, Any], Hashable] | None = None
    summary: str = ""
    refine_with: str | None = None

    def parse_options(self, options: Mapping[str, Any] | None) -> Any:
        """The options dataclass built from ``options`` (unknown keys rejected)."""
        return parse_options(self.options_type, options, self.name)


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
            raise ValidationError(f"options.{key}",
                                  f"is not an option of {method!r}" + suggestion(key, names),
                                  key)
    return cls(**options)


#: Built-in methods and the module that registers each (imported on first use).
_BUILTIN = {
    "auto": "uavap.solvers.auto",
    "dp": "uavap.solvers.dp",
    "flyhover": "uavap.solvers.baselines",
    "nlp": "uavap.solvers.nlp",
    "sca": "uavap.solvers.sca",
    "straight": "uavap.solvers.baselines",
}
_REGISTRY: dict[str, Method] = {}

SolveFunction = Callable[[Scenario, Any], Result]


def register(
    name: str,
    options_type: type,
    *,
    accepts: Callable[[Scenario], str | None],
    prepare: Callable[[Scenario, Any], PreparedSolver] | None = None,
    structure_key: Callable[[Scenario, Any], Hashable] | None = None,
    summary: str = "",
    refine_with: str | None = None,
) -> Callable[[SolveFunction], SolveFunction]:
    """Register ``function(scenario, options) -> Result`` as method ``name`` (decorator)."""

    def decorate(function: SolveFunction) -> SolveFunction:
        _REGISTRY[name] = Method(name, options_type, function, accepts, prepare,
                                 structure_key, summary or (function.__doc__ or "").split("\n")[0],
                                 refine_with)
        return function

    return decorate


def methods() -> list[str]:
    """Names of the registered methods (the built-in ones without importing them)."""
    return sorted(set(_BUILTIN) | set(_REGISTRY))


def get_method(name: str) -> Method:
    """The registry entry of ``name`` (imports a built-in method's module on first use)."""
    if name not in _REGISTRY and name in _BUILTIN:
        importlib.import_module(_BUILTIN[name])
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown method {name!r}; valid methods: {', '.join(methods())}"
        ) from None


def options_type(method: str) -> type:
    """The options dataclass of ``method``."""
    return get_method(method).options_type


def capable_methods(scenario: Scenario) -> list[str]:
    """The methods whose ``accepts`` takes ``scenario``'s problem."""
    return [name for name in methods() if get_method(name).accepts(scenario) is None]


def check_accepts(method: Method, scenario: Scenario) -> None:
    """Raise :class:`UnsupportedProblemError` when ``method`` cannot solve ``scenario``."""
    reason = method.accepts(scenario)
    if reason is not None:
        raise UnsupportedProblemError(method.name, reason, capable_methods(scenario))


def run(scenario: Scenario, method: str, options: Mapping[str, Any] | None) -> Result:
    """Validate, check that the method accepts the problem, run it, time it, bound it."""
    entry = get_method(method)
    if not isinstance(scenario, Scenario):
        raise ValidationError("scenario", "must be a Scenario", type(scenario).__name__)
    parsed = entry.parse_options(options)
    check_accepts(entry, scenario)
    for name in ("n_intervals", "coarse_intervals"):  # sizes every method turns into plans
        check_intervals_size(getattr(parsed, name, None), method)
    started = time.perf_counter()
    result = entry.solve(scenario, parsed)
    result = finish(result, time.perf_counter() - started)
    if entry.name == "auto" and "bound" not in result.stats:
        # The default solve: the relaxed lattice within a small budget (auto usually
        # computes it itself, side by side with its last NLP solves), and on a thin lens
        # the potential (auto skips both with no-fly zones, whose boxes they remove).
        result = with_lattice_bound(result, potential=default_potential(scenario))
    return result


def finish(result: Result, wall_time_s: float) -> Result:
    """``result`` with its wall time (unless the method recorded one) and the upper bound."""
    if "wall_time_s" not in result.stats:
        result = dataclasses.replace(result, stats={**result.stats, "wall_time_s": wall_time_s})
    return with_upper_bound(result)


@functools.lru_cache(maxsize=128)
def scenario_upper_bound(scenario: Scenario) -> float | None:
    """The rigorous upper bound of ``scenario``'s objective (cached: scenarios are immutable)."""
    return objective_upper_bound(scenario)


def with_upper_bound(result: Result) -> Result:
    """Attach the scenario's upper bound (and so the gap) to ``result``."""
    if result.upper_bound is not None:
        return result
    return dataclasses.replace(result, upper_bound=scenario_upper_bound(result.scenario))


# ------------------------------------------------------------------ what methods accept


def _has_smooth_form(scenario: Scenario) -> bool:
    try:
        scenario.objective.smooth_form(scenario)
    except NotImplementedError:
        return False
    return True


def problem_filter(
    *,
    additive: bool = False,
    smooth: bool = False,
    constraints: Collection[str] = (),
    method: str = "this method",
) -> Callable[[Scenario], str | None]:
    """An ``accepts`` function from what a method needs.

    Parameters
    ----------
    additive : bool
        The objective must be additive over time (a weighted sum of the users' bits with
        non-negative rate weights), as the DP's rewards and constructed plans need.
    smooth : bool
        The objective must have a smooth transcription (:meth:`Objective.smooth_form`).
    constraints : collection of str
        The constraint kinds (beyond the implied end points and speed limit) it honours.
    method : str
        The method's name, for the message.
    """
    allowed = frozenset(constraints)

    def accepts(scenario: Scenario) -> str | None:
        objective = scenario.objective
        if objective.horizon_free:
            return (f"objective {objective.kind!r} makes the horizon the answer: it is solved "
                    "by uavap.solve (a bisection on the horizon), not by one method call")
        if additive:
            weights = objective.rate_weights(scenario) if objective.additive else None
            if weights is None or (weights < 0).any():
                return (f"{method} needs an objective that is additive over time (a "
                        f"non-negative weighted sum of the users' bits); objective "
                        f"{objective.kind!r} is not")
        if smooth and not _has_smooth_form(scenario):
            return f"objective {objective.kind!r} has no smooth form for {method}"
        for item in scenario.constraints:
            if item.kind not in allowed:
                return f"{method} does not honour constraint {item.name!r} ({item.kind})"
        return None

    return accepts


__all__ = [
    "Method",
    "PreparedSolver",
    "capable_methods",
    "check_accepts",
    "finish",
    "get_method",
    "methods",
    "options_type",
    "parse_options",
    "problem_filter",
    "register",
    "run",
    "scenario_upper_bound",
    "with_upper_bound",
]
