"""Minimum mission time (``[objective] kind = "min_time"``): a bisection on the horizon.

The smallest T such that every served user's bits reach its demand, ``b_k >= D_k``. A plan
for T extends to any T' > T by hovering, so "every demand met" is monotone in T, and for a
fixed T it is decided by the max-min problem with the demands as shares
(``MaxMin(shares="demand")``): its optimum is >= 1 exactly when some plan meets every
demand. :func:`solve_min_time` therefore

1. solves that max-min problem at the file's horizon (the upper limit of the search): below
   1 the demands cannot be met within it, and the answer says so (status ``infeasible``);
2. bisects on T between a lower end and the upper limit, solving max-min with the chosen
   method at each trial horizon (warm-started from the best plan so far when the method
   takes an ``init``), until the bracket is within ``rtol`` relative;
3. returns the plan of the smallest T that met every demand (checked by the evaluator: the
   ``min_time`` objective of a plan is its horizon when every demand is met, else inf).

The lower end of the bracket is the largest T where the *method* found no plan; it is not
a proof. The certified lower bound (``Result.upper_bound`` for this minimised objective,
the bound in the objective's direction) is the largest T at which the rigorous max-min
upper bound with the demands as shares is below 1
(:func:`uavap.analysis.bounds.min_time_lower_bound`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from typing import Any

from uavap.analysis.bounds import min_time_lower_bound
from uavap.errors import ValidationError
from uavap.model.scenario import Scenario
from uavap.result import INFEASIBLE, Result, make_result
from uavap.solvers.base import check_accepts, get_method
from uavap.solvers.baselines import default_n_intervals, straight_trajectory

#: Relative width of the final bracket.
DEFAULT_RTOL = 1e-3
#: A trial horizon meets the demands when the max-min value reaches 1 - this.
MEET_TOL = 1e-9
#: The fresh start of auto's trials that is SCA's own solve (from fly-hover), not an NLP.
SCA_START = "sca"


def meets_demands(result: Result) -> bool:
    """Whether a max-min (demand shares) answer meets every demand: its value reaches 1."""
    return bool(result.success and result.objective >= 1 - MEET_TOL)


def certified_lower_bound(scenario: Scenario, *, rtol: float = 1e-4) -> float:
    """A horizon below which no plan meets every demand (the max-min bound with demand shares).

    :func:`uavap.analysis.bounds.min_time_lower_bound` (rigorous: every T whose max-min
    upper bound with the demands as shares is below 1 is a lower bound), never below the
    shortest feasible horizon |end - start| / V.
    """
    return max(scenario.min_horizon, min_time_lower_bound(scenario, rtol=rtol))


class _Trials:
    """Solves of the surrogate at trial horizons, reusing one prepared solver when possible.

    A method with ``prepare`` (the NLP) is built once at a fixed N (the default for the
    horizon limit unless the options give one) and re-solved for every trial horizon,
    warm-started from the best plan so far. A method that names a ``refine_with`` method
    (``auto`` -> ``nlp``) solves the horizon limit itself; the trials after it are solved
    by that prepared method from the best plan so far (its global search once, then local
    polishing: the bisection moves T by small steps). A polish that misses the demands is
    not the last word: the trial is also solved from the straight line and from the
    time-sharing tour of the horizon limit, and by SCA (the starts of the ``nlp`` and ``sca``
    runs auto must match; each only if it meets the demands at the limit), and fails only
    when every start does.
    A local solve's success is not monotone in T, and a bisection never revisits a horizon
    it has given up.
    """

    def __init__(self, scenario: Scenario, method: str, options: Mapping[str, Any]) -> None:
        self.entry = get_method(method)
        self.scenario = scenario
        self.options = dict(options)
        names = {f.name for f in dataclasses.fields(self.entry.options_type)}
        self.takes_init = "init" in names and "init" not in options
        self.prepared = None
        self.refiner: Any = None
        if self.entry.prepare is not None:
            if "n_intervals" in names and self.options.get("n_intervals") is None:
                self.options["n_intervals"] = default_n_intervals(scenario)
            self.prepared = self.entry.prepare(scenario, self.entry.parse_options(self.options))
        elif self.entry.refine_with is not None:
            refiner = get_method(self.entry.refine_with)
            if refiner.prepare is not None and refiner.accepts(scenario) is None:
                n = self.options.get("n_intervals") or default_n_intervals(scenario)
                self.refiner = (refiner, n)
        self.solved = 0
        self.retries = 0  # polishes that missed and were solved again from fresh starts
        self._fresh: list[str | Result] | None = None

    def _fresh_solve(self, trial: Scenario, start: str | Result) -> Result:
        """The trial from a fresh start: the NLP from it, or SCA itself (:data:`SCA_START`)."""
        if isinstance(start, str) and start == SCA_START:
            sca = get_method("sca")
            return sca.solve(trial, sca.parse_options(
                {"n_intervals": self.refiner.n_intervals, "init": "flyhover"}))
        return self.refiner.solve(trial, init=start)

    def _fresh_starts(self) -> list[str | Result]:
        """Starts tried after the polish from the best plan: the straight line, the tour, SCA.

        Only those whose own solve meets the demands at the horizon limit: the bisection
        from such a start alone would stop there (quality.py min_time case 18: neither NLP
        start does, and trying both at every failed trial had tripled its time). SCA comes
        last, the dearest: in cases 7 and 21 it was the only method that met the demands at
        the limit, and the polishes alone stopped 1.7 % above its T in case 21.
        """
        if self._fresh is None:
            candidates: list[str | Result] = ["straight"]
            tour = get_method("flyhover")
            if tour.accepts(self.scenario) is None:
                try:
                    candidates.append(tour.solve(self.scenario, tour.parse_options(
                        {"n_intervals": self.refiner.n_intervals})))
                except Exception:  # a failing construction is skipped, never fatal
                    pass
            if get_method("sca").accepts(self.scenario) is None:
                candidates.append(SCA_START)
            self._fresh = []
            for start in candidates:
                self.retries += 1
                try:
                    met = meets_demands(self._fresh_solve(self.scenario, start))
                except Exception:  # a failing start is dropped, never fatal
                    met = False
                if met:
                    self._fresh.append(start)
        return self._fresh

    def describe(self, count: int) -> str:
        """``"11 nlp solves"`` or ``"1 auto solve, 10 nlp polishes"``."""
        if self.refiner is None or count == 1:
            return f"{count} {self.entry.name} solve{'s' if count != 1 else ''}"
        retried = f" + {self.retries} from fresh starts" if self.retries else ""
        return (f"1 {self.entry.name} solve, {count - 1} {self.entry.refine_with} "
                f"polishes{retried}")

    def solve(self, horizon: float, init: Result | None) -> Result:
        try:
            trial = self.scenario.with_horizon(horizon)
        except ValidationError as err:
            # A constraint that no plan of this horizon meets (an energy budget below the
            # cheapest flight of T): the trial fails, the bisection moves up.
            plan = straight_trajectory(self.scenario, 1)
            return make_result(self.scenario, plan, method=self.entry.name, status=INFEASIBLE,
                               message=f"T = {horizon:.6g}: {err}",
                               stats={"wall_time_s": 0.0})
        started = time.perf_counter()
        self.solved += 1
        if self.refiner is not None and init is not None:
            if not isinstance(self.refiner, tuple):
                result = self.refiner.solve(trial, init=init)
            else:
                entry, n = self.refiner
                self.refiner = entry.prepare(self.scenario, entry.parse_options(
                    {"n_intervals": n}))
                result = self.refiner.solve(trial, init=init)
            start = "best plan"
            if not meets_demands(result):
                for fresh in self._fresh_starts():
                    self.retries += 1
                    try:
                        other = self._fresh_solve(trial, fresh)
                    except Exception:  # a failing start is skipped, never fatal
                        continue
                    if meets_demands(other) or (other.success and not result.success) or (
                            other.success and other.objective > result.objective):
                        result = other
                        start = fresh if isinstance(fresh, str) else "time-sharing tour"
                    if meets_demands(result):
                        break
            result = dataclasses.replace(result, method=self.entry.name,
                                         stats={**result.stats, "start": start})
        elif self.prepared is not None:
            result = self.prepared.solve(trial, init=init if self.takes_init else None)
        else:
            opts = dict(self.options)
            if init is not None and self.takes_init:
                opts["init"] = init
            result = self.entry.solve(trial, self.entry.parse_options(opts))
        # Only the wall time: the trials' own bounds are not used (a max-min bound per trial
        # was 40 % of the run).
        if "wall_time_s" not in result.stats:
            result = dataclasses.replace(result, stats={
                **result.stats, "wall_time_s": time.perf_counter() - started})
        return result


def solve_min_time(
    scenario: Scenario, method: str, options: Mapping[str, Any] | None = None,
    *, rtol: float = DEFAULT_RTOL,
) -> Result:
    """The shortest mission that meets every demand, by bisection (see module docstring).

    Parameters
    ----------
    scenario : Scenario
        With a ``min_time`` objective; its horizon is the upper limit of the search.
    method : str
        Any method that solves max-min with demand shares (``nlp``, ``auto``, ...).
    options : mapping, optional
        That method's options, used at every trial horizon.
    rtol : float
        Relative width of the final bracket.

    Returns
    -------
    Result
        Its scenario's horizon is the answer; ``stats["bracket"]`` is ``[lo, hi]``,
        ``stats["certified_lower_bound"]`` the proven lower bound (also ``upper_bound``,
        the bound in the direction of this minimised objective).
    """
    if not (isinstance(rtol, float | int) and math.isfinite(rtol) and 0 < rtol < 1):
        raise ValidationError("rtol", "must be a number in (0, 1)", rtol)
    objective = scenario.objective
    inner = scenario.with_objective(objective.surrogate(scenario))
    entry = get_method(method)
    check_accepts(entry, inner)
    options = dict(options or {})
    entry.parse_options(options)  # bad options fail before any solve
    started = time.perf_counter()
    limit = scenario.horizon
    lower = certified_lower_bound(scenario, rtol=rtol)
    solves: list[dict[str, Any]] = []
    trials = _Trials(inner, method, options)

    def attempt(horizon: float, init: Result | None) -> Result:
        result = trials.solve(horizon, init)
        solves.append({"horizon": horizon, "max_min": result.objective,
                       "status": result.status, "success": result.success})
        return result

    base = {"horizon_limit": limit, "certified_lower_bound": lower, "inner_method": method}
    if lower > limit:
        # Proven: the max-min bound with demand shares stays below 1 up to the limit.
        plan = straight_trajectory(scenario, 1)
        result = make_result(
            scenario, plan, method=method, status=INFEASIBLE,
            message=(f"min_time: proven infeasible: no plan shorter than {lower:.6g} meets "
                     f"every demand, and the horizon limit is T = {limit:.6g}"),
            stats={**base, "bracket": [limit, math.inf], "solves": solves,
                   "wall_time_s": time.perf_counter() - started})
        return dataclasses.replace(result, upper_bound=lower)
    if lower <= scenario.min_horizon * (1 + 1e-12):
        # The straight line at full speed is the only plan of the shortest horizon.
        shortest = attempt(scenario.min_horizon, None)
        if meets_demands(shortest):
            answer = scenario.with_horizon(scenario.min_horizon)
            result = make_result(
                answer, shortest.trajectory, method=method, status=shortest.status,
                message=("min_time: the shortest horizon |end - start| / V already meets "
                         "every demand (the straight line at full speed)"),
                stats={**base, "bracket": [scenario.min_horizon] * 2, "solves": solves,
                       "n_solves": len(solves), "wall_time_s": time.perf_counter() - started})
            return dataclasses.replace(result, upper_bound=scenario.min_horizon)
    best = attempt(limit, None)
    if not meets_demands(best):
        plan_scenario = scenario
        result = make_result(
            plan_scenario, best.trajectory, method=method, status=INFEASIBLE,
            message=(f"min_time: the demands cannot be met within the horizon limit "
                     f"T = {limit:.6g} by {method} (the scarcest user gets "
                     f"{100 * best.objective:.3g} % of its demand)"),
            stats={**base, "bracket": [limit, math.inf], "solves": solves,
                   "wall_time_s": time.perf_counter() - started})
        return dataclasses.replace(result, upper_bound=lower)
    lo, hi = max(lower, scenario.min_horizon), limit
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        trial = attempt(mid, best)
        if meets_demands(trial):
            hi, best = mid, trial
        else:
            lo = mid
    answer = scenario.with_horizon(hi)
    stats = {**base, "bracket": [lo, hi], "solves": solves, "n_solves": len(solves),
             "n_retries": trials.retries,
             "wall_time_s": time.perf_counter() - started}
    result = make_result(
        answer, best.trajectory, method=method, status=best.status,
        message=(f"min_time: T = {hi:.6g} meets every demand ({trials.describe(len(solves))}, "
                 f"bracket [{lo:.6g}, {hi:.6g}]; no plan is shorter than {lower:.6g})"),
        stats=stats, multipliers=best.multipliers)
    return dataclasses.replace(result, upper_bound=lower)


__all__ = ["DEFAULT_RTOL", "certified_lower_bound", "solve_min_time"]
