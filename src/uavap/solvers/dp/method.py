"""The registered ``method="dp"``: the plain lattice DP, with zones, or with the energy priced.

Dispatch: ``energy_efficiency`` -> :func:`uavap.solvers.dp.priced.solve_ratio`; an
``energy_budget`` -> :func:`uavap.solvers.dp.priced.solve_budget`; zones or an area ->
the plain DP's path if admissible, else the masked DP (:mod:`uavap.solvers.dp.zones`);
else :func:`uavap.solvers.dp.solver.solve_lattice`.
"""

from __future__ import annotations

import dataclasses
import time

from uavap.model.airspace import AIRSPACE_KINDS, has_airspace, plan_admissible
from uavap.model.scenario import Scenario
from uavap.result import OPTIMAL, Result, make_result
from uavap.solvers.base import problem_filter, register
from uavap.solvers.dp.lattice import build_problem
from uavap.solvers.dp.options import DpOptions
from uavap.solvers.dp.priced import solve_budget, solve_ratio
from uavap.solvers.dp.reconstruct import lattice_trajectory
from uavap.solvers.dp.solver import solve_lattice
from uavap.solvers.dp.zones import solve_zone_lattice

_DP_FILTER = problem_filter(additive=True, constraints=AIRSPACE_KINDS, method="dp")
_BUDGET_FILTER = problem_filter(additive=True, constraints=("energy_budget",), method="dp")


def _dp_accepts(scenario: Scenario) -> str | None:
    """Additive objectives (zones allowed), an energy budget, or bits per joule.

    A budget or bits per joule is solved with the energy priced on the moves
    (:mod:`uavap.solvers.dp.priced`); not together with zones or with each other.
    """
    budget = any(c.kind == "energy_budget" for c in scenario.constraints)
    if scenario.objective.kind == "energy_efficiency":
        if scenario.constraints:
            return ("dp solves energy_efficiency (Dinkelbach on the lattice) without "
                    "constraints; with an energy budget or zones use nlp or auto")
        return None
    if budget:
        if has_airspace(scenario):
            return ("dp does not honour an energy_budget together with no-fly zones or an "
                    "area (the priced DP has no masked lattice); use nlp or auto")
        return _BUDGET_FILTER(scenario)
    return _DP_FILTER(scenario)


@register(
    "dp", DpOptions,
    accepts=_dp_accepts,
    summary="dynamic programming on a lattice: the exact optimum of the lattice problem",
)
def solve_dp(scenario: Scenario, options: DpOptions) -> Result:
    """Exact DP on the lattice (see :mod:`uavap.solvers.dp`); the plan is the lattice path."""
    if scenario.objective.kind == "energy_efficiency":
        return solve_ratio(scenario, options)
    if any(c.kind == "energy_budget" for c in scenario.constraints):
        return solve_budget(scenario, options)
    if has_airspace(scenario):
        return _solve_dp_airspace(scenario, options)
    solution = solve_lattice(scenario, options)
    trajectory = lattice_trajectory(solution.problem, solution.nodes, solution.hover_at_end)
    stats = dict(solution.stats)
    stats["iterations"] = int(solution.problem.n_steps)
    return make_result(
        scenario, trajectory, method="dp", status=OPTIMAL,
        message=(  # lattice steps count moves and hovers; the plan merges the hovers
            f"optimal on the lattice (grid_step {solution.problem.grid_step:g}, "
            f"stencil {solution.problem.stencil.label}): {solution.problem.n_steps} lattice "
            f"steps of {solution.problem.step_duration:.4g} and a final leg, consecutive "
            f"hovers merged into {trajectory.n_segments} segments"
        ),
        stats=stats,
    )


def _solve_dp_airspace(scenario: Scenario, options: DpOptions) -> Result:
    """The lattice problem with zones: the plain DP first, else the masked DP.

    The plain DP's path, if admissible, is the optimum of the masked problem too; else the
    masked DP (:mod:`uavap.solvers.dp.zones`) solves it.
    """
    relaxed = dataclasses.replace(scenario, constraints=tuple(
        c for c in scenario.constraints if c.kind not in AIRSPACE_KINDS))
    solution = solve_lattice(relaxed, options)
    plain = lattice_trajectory(solution.problem, solution.nodes, solution.hover_at_end)
    if plan_admissible(scenario, plain.waypoints):
        stats = {**solution.stats, "iterations": int(solution.problem.n_steps),
                 "airspace_active": False}
        return make_result(scenario, plain, method="dp", status=OPTIMAL,
                           message=(f"optimal on the lattice (grid_step "
                                    f"{solution.problem.grid_step:g}, stencil "
                                    f"{solution.problem.stencil.label}); no zone or area "
                                    "constraint is active"), stats=stats)
    started = time.perf_counter()
    problem, nodes, value, at_end = solve_zone_lattice(build_problem(scenario, options))
    trajectory = lattice_trajectory(problem, nodes, at_end)
    stats = {"lattice_value": value, "dp_time_s": time.perf_counter() - started,
             "n_steps": int(problem.n_steps), "step_duration": problem.step_duration,
             "leg_duration": problem.leg_duration, "grid_step": problem.grid_step,
             "stencil": problem.stencil.label, "n_moves": problem.stencil.n_moves,
             "kernel": "masked (airspace)", "quadrature": problem.quadrature,
             "iterations": int(problem.n_steps), "airspace_active": True,
             "n_terminal_nodes": int(problem.terminal_nodes.shape[0])}
    return make_result(
        scenario, trajectory, method="dp", status=OPTIMAL,
        message=(f"optimal on the lattice without the nodes and moves the no-fly zones and "
                 f"the area exclude (grid_step {problem.grid_step:g}, stencil "
                 f"{problem.stencil.label}): {problem.n_steps} lattice steps and a final leg"),
        stats=stats)


__all__ = ["solve_dp"]
