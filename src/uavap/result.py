"""The answer of every method: :class:`Result`, its status words and :func:`make_result`.

This module sits below the solvers (they build Results) and above the model and the
functions of a scenario alone; the checks, files, figures and sweeps read Results.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavap.model.energy_problems import objective_value, plan_energy
from uavap.model.evaluation import FeasibilityReport, check_feasibility, per_user_bits
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.model.units import to_bits
from uavap.util import ReadOnlyDict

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

# What is known about a plan, in words (Result.guarantee, Result.verdict). The status word
# says how the method ended; what "optimal" means depends on the method: a gradient method
# (nlp, sca, auto) stops at a local optimum, the DP at the optimum of its lattice problem.
#: Guarantees: a converged local method, the DP's lattice, a constructed plan, nothing.
LOCAL, LATTICE, CONSTRUCTED, NO_GUARANTEE = "local", "lattice", "heuristic", "none"
#: Methods whose ``optimal`` is the exact optimum of a discretised (lattice) problem.
LATTICE_METHODS = frozenset({"dp"})
#: A gap to the upper bound at most this certifies the plan ("certified within 0.87 %").
CERTIFIED_GAP = 0.01
_STATUS_WORDS = {
    (OPTIMAL, LOCAL): "locally optimal",
    (OPTIMAL, LATTICE): "lattice-optimal",
    (OPTIMAL_INACCURATE, LOCAL): "locally optimal, inaccurate",
    (OPTIMAL_INACCURATE, LATTICE): "lattice-optimal, inaccurate",
    (HEURISTIC, CONSTRUCTED): "heuristic",
    (MAX_ITERATIONS, NO_GUARANTEE): "not converged (iteration or time limit)",
    (INFEASIBLE, NO_GUARANTEE): "no feasible plan found",
    (ERROR, NO_GUARANTEE): "failed",
}


def _percent_up(fraction: float) -> str:
    """``fraction`` in per cent, rounded up to two significant digits ("0.87 %", "12 %")."""
    pct = max(100.0 * fraction, 1e-3)
    digits = max(0, 1 - math.floor(math.log10(pct)))
    step = 10.0 ** -digits
    return f"{math.ceil(pct / step - 1e-9) * step:.{digits}f} %"


@dataclass(frozen=True, eq=False)
class Multipliers:
    """KKT multipliers of a gradient method's answer, for the unscaled problem.

    Attributes
    ----------
    speed : ndarray, shape (N,)
        ``mu_i >= 0`` of ``|p_{i+1} - p_i|^2 <= (V delta)^2`` for maximising the objective
        itself: ``grad J = sum_i mu_i grad |p_{i+1} - p_i|^2`` at a KKT point.
    objective : ndarray or None
        Multipliers of the objective's own smooth constraints (epigraph rows of
        :class:`~uavap.model.objective.SmoothForm`), when it has any.
    """

    speed: np.ndarray
    objective: np.ndarray | None = None

    def __post_init__(self) -> None:
        speed = np.array(self.speed, dtype=float).reshape(-1)
        speed.flags.writeable = False
        object.__setattr__(self, "speed", speed)
        if self.objective is not None:
            extra = np.array(self.objective, dtype=float).reshape(-1)
            extra.flags.writeable = False
            object.__setattr__(self, "objective", extra)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form."""
        out: dict[str, Any] = {"speed": self.speed.tolist()}
        if self.objective is not None:
            out["objective"] = self.objective.tolist()
        return out

    def __repr__(self) -> str:
        extra = "" if self.objective is None else f", objective=<{self.objective.size}>"
        return f"Multipliers(speed=<{self.speed.size}>{extra})"


@dataclass(frozen=True, eq=False, repr=False)
class Result:
    """The answer of a solver.

    Attributes
    ----------
    trajectory : Trajectory
        The plan (always present, even when the solver did not converge).
    throughput : float
        The evaluator's weighted sum of bits ``w . per_user_bits`` of ``trajectory`` (never
        the solver's own estimate).
    per_user_bits : ndarray, shape (K,)
        Integral of each user's rate over the flight.
    status : str
        One of :data:`STATUSES`.
    message : str
        Human-readable detail from the solver.
    method : str
        Registry name of the method that produced it.
    stats : mapping
        Solver statistics (``wall_time_s``, ``iterations``, ...), JSON-serialisable and
        read-only.
    scenario : Scenario
        The scenario solved.
    upper_bound : float or None
        A proven bound on the optimal objective value, when computed: an upper bound for a
        maximised objective, a lower bound for a minimised one (``min_time``).
    feasibility : FeasibilityReport or None
        The evaluator's check of every constraint.
    objective : float
        The value of the scenario's objective for this plan (``throughput`` for the
        paper's weighted sum).
    multipliers : Multipliers or None
        KKT multipliers, for methods that have them (the NLP).
    energy_j : float or None
        The plan's exact propulsion energy in J (each segment at constant speed,
        :func:`uavap.model.energy.trajectory_energy`) when the scenario has a propulsion
        model (``[uav.propulsion]``), else None. Computed when not given.
    """

    trajectory: Trajectory
    throughput: float
    per_user_bits: np.ndarray
    status: str
    message: str
    method: str
    stats: Mapping[str, Any]
    scenario: Scenario
    upper_bound: float | None = None
    feasibility: FeasibilityReport | None = field(default=None)
    objective: float = math.nan
    multipliers: Multipliers | None = None
    energy_j: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.stats, ReadOnlyDict):
            object.__setattr__(self, "stats", ReadOnlyDict(self.stats))
        if self.energy_j is None and self.scenario.propulsion is not None:
            object.__setattr__(self, "energy_j", plan_energy(self.scenario, self.trajectory))
        if math.isnan(self.objective):
            value = objective_value(self.scenario, self.per_user_bits, self.trajectory)
            object.__setattr__(self, "objective", float(value))

    @property
    def success(self) -> bool:
        """True when the status is a success word, the plan is feasible and values finite.

        A non-finite objective, throughput or upper bound is never a success.
        """
        feasible = self.feasibility.feasible if self.feasibility is not None else True
        bounded = self.upper_bound is None or math.isfinite(self.upper_bound)
        return (self.status in SUCCESS_STATUSES and feasible and bounded
                and math.isfinite(self.objective) and math.isfinite(self.throughput))

    @property
    def gap(self) -> float | None:
        """Relative optimality gap to the bound (:meth:`Objective.gap`).

        ``(upper_bound - objective) / |upper_bound|`` for a maximised objective; for a
        minimised one (``min_time``) ``upper_bound`` holds the proven lower bound and the
        gap is ``(objective - bound) / |objective|``; for proportional fairness (a sum of
        logarithms) the ratio of geometric means, ``exp((bound - objective) / sum w) - 1``.
        """
        bound = self.upper_bound
        if bound is None or not math.isfinite(bound) or not math.isfinite(self.objective):
            return None
        return self.scenario.objective.gap(self.scenario, self.objective, bound)

    @property
    def guarantee(self) -> str:
        """What the status promises, machine-readable.

        ``"local"`` (a converged gradient method: a local optimum), ``"lattice"`` (the DP:
        the optimum of its lattice problem), ``"heuristic"`` (a constructed plan) or
        ``"none"`` (the method did not succeed).
        """
        if self.status == HEURISTIC:
            return CONSTRUCTED
        if self.status not in (OPTIMAL, OPTIMAL_INACCURATE):
            return NO_GUARANTEE
        return LATTICE if self.method in LATTICE_METHODS else LOCAL

    @property
    def verdict(self) -> str:
        """What is known about this plan, in words that do not overclaim.

        The status in words (``locally optimal``, ``lattice-optimal``, ``heuristic``, ``not
        converged (iteration or time limit)``, ...), then what the upper bound proves: ``certified
        within 0.87 % of the optimum`` when the gap is at most :data:`CERTIFIED_GAP`, else
        ``within 12 % of the upper bound`` (percentages rounded up). At the shortest
        horizon the straight line is the only feasible plan, hence ``optimal (the only
        feasible plan)``.
        """
        feasible = self.feasibility.feasible if self.feasibility is not None else True
        sc = self.scenario
        only_plan = sc.uav.max_speed * sc.horizon <= sc.uav.travel_distance * (1 + 1e-9)
        if feasible and only_plan and self.status in SUCCESS_STATUSES:
            return "optimal (the only feasible plan)"
        words = [_STATUS_WORDS.get((self.status, self.guarantee), self.status)]
        if not feasible:
            words.append("infeasible plan")
        gap = self.gap
        if feasible and gap is not None and math.isfinite(self.objective):
            if gap <= CERTIFIED_GAP:
                words.append(f"certified within {_percent_up(gap)} of the optimum")
            else:  # the bound of a minimised objective (min_time) is a lower bound
                side = "lower" if sc.objective.sense == "min" else "upper"
                words.append(f"within {_percent_up(gap)} of the {side} bound")
        return ", ".join(words)

    def objective_text(self, digits: int = 2) -> str:
        """The objective with its name and unit, for legends and summaries.

        ``"J = 32.01 bit/Hz"`` for the paper's weighted sum, ``"max-min = 5.23 bit/Hz"``,
        ``"min-time = 30.10 s"`` otherwise (:func:`objective_text`).
        """
        return objective_text(self.scenario.objective, self.objective, digits)

    @property
    def n_intervals(self) -> int:
        """Number of segments of the plan."""
        return self.trajectory.n_segments

    # Physical units (uavap.model.units): bits where the scenario's channel has a bandwidth.
    @property
    def throughput_bits(self) -> float | None:
        """``throughput`` in bits (``bandwidth_hz`` times the bit/Hz), or None without one."""
        return to_bits(self.scenario, self.throughput)

    @property
    def per_user_throughput_bits(self) -> np.ndarray | None:
        """``per_user_bits`` in bits, or None without a bandwidth."""
        return to_bits(self.scenario, np.asarray(self.per_user_bits, dtype=float))

    @property
    def average_rate(self) -> float:
        """The mean weighted sum-rate ``throughput / T`` in bit/s/Hz."""
        return self.throughput / self.trajectory.horizon

    def __repr__(self) -> str:
        gap = "None" if self.gap is None else f"{self.gap:.4g}"
        objective = ("" if self.scenario.objective.kind == "weighted_sum"
                     else f", objective={self.objective:.10g}")
        return (f"Result(method={self.method!r}, status={self.status!r}, "
                f"success={self.success}, throughput={self.throughput:.10g}{objective}, "
                f"gap={gap}, n_intervals={self.n_intervals})")

    def _repr_html_(self) -> str:
        """Jupyter: the key numbers with units and a small figure (:mod:`uavap.display`)."""
        from uavap.display import result_html  # upward, like plot: loads matplotlib

        return result_html(self)

    def plot(self, **kwargs: Any) -> Any:
        """Plot the trajectory over the rate map (see :func:`uavap.plotting.plot_trajectory`)."""
        # The one upward import: figures load matplotlib, so only when asked for.
        from uavap.plotting import plot_trajectory

        return plot_trajectory(self, **kwargs)


def objective_text(objective: Any, value: float, digits: int = 2) -> str:
    """``"J = 32.01 bit/Hz"`` (weighted sum) or ``"<kind> = <value> <unit>"`` for an objective."""
    name = "J" if objective.kind == "weighted_sum" else objective.kind.replace("_", "-")
    unit = f" {objective.unit}" if objective.unit else ""
    return f"{name} = {value:.{digits}f}{unit}"


def make_result(
    scenario: Scenario,
    trajectory: Trajectory,
    *,
    method: str,
    status: str,
    message: str = "",
    stats: Mapping[str, Any] | None = None,
    multipliers: Multipliers | None = None,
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
        # A plan through a no-fly zone (or out of the area) is no answer at all; rounding
        # of the speed or the end points is the inaccurate kind.
        implied = {c.name for c in scenario.all_constraints if c.implied}
        status = (INFEASIBLE if any(not c.feasible and c.name not in implied
                                    for c in report.checks) else OPTIMAL_INACCURATE)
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
        objective=objective_value(scenario, bits, trajectory),
        multipliers=multipliers,
        energy_j=plan_energy(scenario, trajectory),
    )


__all__ = [
    "CERTIFIED_GAP",
    "ERROR",
    "HEURISTIC",
    "INFEASIBLE",
    "LATTICE_METHODS",
    "MAX_ITERATIONS",
    "OPTIMAL",
    "OPTIMAL_INACCURATE",
    "STATUSES",
    "SUCCESS_STATUSES",
    "Multipliers",
    "Result",
    "make_result",
    "objective_text",
]
