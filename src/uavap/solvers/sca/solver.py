"""The SCA iteration of ``method="sca"``: expand, solve, project, accept.

Surrogates
----------
An objective additive over time (the paper's weighted sum) gets the sum-rate minoriser of
:mod:`~uavap.solvers.sca.surrogate`; ``max_min``, ``proportional_fair``, ``capped_sum`` and
objectives with an ``sca_form`` get a concave form of the per-user minorisers
(:mod:`~uavap.solvers.sca.fair`). ``stats["surrogate"]`` says which. Everything below is
the same for both; J is the true discretised objective (:func:`simpson_objective`: the
objective of the Simpson bits).

Feasibility and monotonicity
----------------------------
The conic solver's answer may exceed the cones by ~1e-10 relative. Every candidate is
therefore projected with :func:`uavap.solvers.nlp.project_to_feasible` (a blend with the
straight line of ~1e-10) and its true J evaluated; the candidate is accepted only if J
increased. In exact arithmetic the minoriser guarantees ``J(new) >= S(new) >= S(old) =
J(old)``; the test only guards against solver noise, and a rejected candidate means the
iteration has converged to noise level. So every iterate is feasible (it passes
:func:`~uavap.model.evaluation.check_feasibility`) and ``stats["objective_history"]``
never decreases.

Termination and status
----------------------
Stop when the relative improvement of J is below ``tol`` (for proportional fairness the
improvement over ``sum_k w_k``: the relative growth of the weighted geometric mean of the
bits, since the value itself may be near zero) or a candidate brings none (``optimal``;
``optimal_inaccurate`` when that last sub-problem was solved inaccurately), after
``max_iter`` sub-problems (``max_iterations``), or when the conic solver fails (``error``).
A failed solve never raises: the best iterate so far is returned.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from uavap.model.airspace import AIRSPACE_KINDS, has_airspace, plan_admissible
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import ERROR, MAX_ITERATIONS, OPTIMAL, OPTIMAL_INACCURATE, Result, make_result
from uavap.solvers.airspace_plans import blend_to_admissible, solve_with_airspace
from uavap.solvers.base import problem_filter, register
from uavap.solvers.baselines import default_n_intervals, straight_trajectory
from uavap.solvers.sca.fair import FairSurrogateProblem, concave_form
from uavap.solvers.sca.options import ScaOptions
from uavap.solvers.sca.surrogate import SurrogateProblem
from uavap.solvers.sca.zones import ZoneRestriction
from uavap.solvers.transcription import (
    SHORTEST_HORIZON_MESSAGE,
    admissible_seeds,
    init_label,
    initial_waypoints,
    is_shortest_horizon,
    project_to_feasible,
    rate_reference,
    simpson_objective,
)

_ADDITIVE_OR_CONSTRAINTS = problem_filter(additive=True, constraints=AIRSPACE_KINDS,
                                          method="sca")
_CONSTRAINTS = problem_filter(constraints=AIRSPACE_KINDS, method="sca")


def is_additive(scenario: Scenario) -> bool:
    """The objective is a non-negative weighted sum of the bits (the sum-rate surrogate)."""
    objective = scenario.objective
    weights = objective.rate_weights(scenario) if objective.additive else None
    return weights is not None and bool((weights >= 0).all())


def accepts(scenario: Scenario) -> str | None:
    """None when sca can solve the problem (additive, or a concave form), else why not."""
    objective = scenario.objective
    if objective.horizon_free:
        return (f"sca maximises over a fixed horizon; objective {objective.kind!r} is "
                "horizon-free (the horizon is the answer: a bisection on T over max_min with "
                "the demands as shares solves it)")
    if is_additive(scenario):
        return _ADDITIVE_OR_CONSTRAINTS(scenario)
    if concave_form(scenario) is None:
        return (f"sca needs an objective that is additive over time (a non-negative weighted "
                f"sum of the users' bits) or a concave non-decreasing function of the bits "
                f"with a CVXPY form (max_min, proportional_fair, capped_sum, or an objective "
                f"with an sca_form method); objective {objective.kind!r} is neither")
    return _CONSTRAINTS(scenario)


@register(
    "sca", ScaOptions,
    accepts=accepts,
    summary="successive convex approximation (CVXPY + Clarabel) of the Simpson objective",
)
def solve_sca(scenario: Scenario, options: ScaOptions) -> Result:
    """Successive convex approximation with a tangent minoriser (see module docstring)."""
    if has_airspace(scenario):  # without the zones first: if admissible, that is the answer
        return solve_with_airspace(scenario, lambda sc: _solve_sca(sc, options))
    return _solve_sca(scenario, options)


def _solve_sca(scenario: Scenario, options: ScaOptions) -> Result:
    import cvxpy as cp  # heavy: loaded only when sca is used

    form = None if is_additive(scenario) else concave_form(scenario)
    if form is None:
        weights = scenario.objective.rate_weights(scenario)
        # The surrogate is built for C with the objective's rate weights.
        sc = scenario if weights is scenario.weights else scenario.with_weights(weights)
    else:
        sc = scenario
    n = options.n_intervals or default_n_intervals(sc)
    delta = sc.horizon / n
    limit = sc.uav.max_speed * delta
    init = options.init
    base_stats: dict[str, Any] = {
        "n_intervals": n,
        "init": init_label(init),
        "solver": options.solver,
        "surrogate": "weighted_sum" if form is None else scenario.objective.kind,
    }
    if is_shortest_horizon(sc):
        plan = straight_trajectory(sc, n)
        value = simpson_objective(sc, plan.waypoints)
        return make_result(
            scenario, plan, method="sca", status=OPTIMAL, message=SHORTEST_HORIZON_MESSAGE,
            stats={**base_stats, "iterations": 0, "objective": value,
                   "objective_history": [value], "solve_times_s": [], "solve_time_s": 0.0,
                   "build_time_s": 0.0, "dpp": True, "subproblem_statuses": []},
        )

    current, init_blend = project_to_feasible(
        initial_waypoints(sc, init, n), sc.start, sc.end, limit
    )
    airspace = has_airspace(sc)
    if airspace and not plan_admissible(sc, current):
        # Every iterate must be admissible: start from an admissible plan on the grid.
        current = next(admissible_seeds(sc, init, n), current)
    value = simpson_objective(sc, current)
    started = time.perf_counter()
    sub: SurrogateProblem | FairSurrogateProblem
    if form is None:
        sub = SurrogateProblem(n)
        scale = 1.0 / rate_reference(sc)

        def expand(points: np.ndarray) -> None:
            sub.set_expansion(sc, points, scale, limit)

        def gain_scale(old: float) -> float:
            return max(abs(old), 1e-300)
    else:
        sub = FairSurrogateProblem(n, sc, form)

        def expand(points: np.ndarray) -> None:
            sub.set_expansion(sc, points, limit)

        gain_scale = form.gain_scale
    zones = None
    if airspace:  # the convex restriction: a half-plane per zone and step (sca.zones)
        zones = ZoneRestriction(sc, n, sub.displacement)
        sub.problem = cp.Problem(sub.problem.objective,
                                 [*sub.problem.constraints, *zones.constraints])
    build_time = time.perf_counter() - started
    extra = dict(options.solver_options or {})

    history = [value]
    candidates: list[float] = []
    solve_times: list[float] = []
    solver_times: list[float | None] = []
    statuses: list[str] = []
    blends: list[float] = []
    compile_time: float | None = None
    status, message = MAX_ITERATIONS, f"no convergence within max_iter = {options.max_iter}"
    for _ in range(options.max_iter):
        expand(current)
        if zones is not None:
            zones.set_expansion(current)
        tick = time.perf_counter()
        try:
            sub_status = sub.solve(options.solver, options.verbose, extra)
        except Exception as err:  # a solver failure must never escape: keep the best iterate
            solve_times.append(time.perf_counter() - tick)
            statuses.append(f"exception: {type(err).__name__}")
            status = ERROR
            message = f"{options.solver} raised {type(err).__name__}: {err}"
            break
        solve_times.append(time.perf_counter() - tick)
        if compile_time is None:
            compile_time = float(getattr(sub.problem, "compilation_time", None) or 0.0)
        stats = sub.problem.solver_stats
        solver_times.append(float(stats.solve_time) if stats and stats.solve_time else None)
        statuses.append(sub_status)
        move = sub.displacement.value
        if sub_status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or move is None or not np.all(
            np.isfinite(move)
        ):
            status = ERROR
            message = f"{options.solver}: sub-problem {sub_status}"
            break
        raw = current.copy()
        raw[1:-1] += move
        if zones is not None:
            # Solver noise across a half-plane or a cone: back into the half-planes, then
            # towards the admissible iterate for the speed (the straight line of
            # project_to_feasible may cross a zone).
            candidate, blend = zones.repair(raw, current, limit)
        else:
            candidate, blend = project_to_feasible(raw, sc.start, sc.end, limit)
        if airspace and not plan_admissible(sc, candidate):
            found = blend_to_admissible(sc, candidate, current)
            candidate = found[0] if found is not None else current
        blends.append(blend)
        new_value = simpson_objective(sc, candidate)
        candidates.append(new_value)
        inaccurate = sub_status == cp.OPTIMAL_INACCURATE
        if not new_value > value:
            status = OPTIMAL_INACCURATE if inaccurate else OPTIMAL
            message = "converged: the last sub-problem brought no improvement"
            break
        gain = (new_value - value) / gain_scale(value)
        current, value = candidate, new_value
        history.append(value)
        if gain < options.tol:
            status = OPTIMAL_INACCURATE if inaccurate else OPTIMAL
            message = f"converged: relative improvement {gain:.2e} < tol = {options.tol:g}"
            break
    if statuses:
        message += f" ({len(statuses)} sub-problems)"
    plan = Trajectory.uniform(current, sc.horizon)
    stats_out = {
        **base_stats,
        "iterations": len(statuses),
        "accepted": len(history) - 1,
        "objective": value,
        "objective_history": history,
        "candidate_history": candidates,
        "subproblem_statuses": statuses,
        "solve_times_s": solve_times,
        "solver_times_s": solver_times,
        "solve_time_s": float(sum(solve_times)),
        "build_time_s": build_time,
        "compile_time_s": compile_time,
        "dpp": bool(sub.problem.is_dpp()),
        "subproblem_retries": getattr(sub, "retries", 0),
        "projection_blend": max(blends, default=0.0),
        "init_projection_blend": init_blend,
    }
    return make_result(scenario, plan, method="sca", status=status, message=message,
                       stats=stats_out)


__all__ = ["accepts", "is_additive", "solve_sca"]
