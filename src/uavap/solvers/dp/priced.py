"""The lattice DP with the propulsion energy priced: energy budgets and bits per joule.

Energy on the lattice
---------------------
Every lattice move k (displacement ``g m_k`` in one step of ``delta``) is flown at the
constant speed ``g |m_k| / delta``, so it costs exactly ``e_k = P(g |m_k| / delta) delta``
(a hover P(0) delta); the final leg from terminal node q costs ``P(0) s_q + P(V) f_q`` (it
hovers ``s_q`` and flies ``f_q = |end - n_N| / V``). The energy of a lattice path is the sum,
and it is the exact energy of its plan (:func:`uavap.model.energy.trajectory_energy`: the
same segments at the same constant speeds).

Budget: a Lagrangian price
--------------------------
With a price ``lambda >= 0`` the DP maximises ``J - lambda E`` (the move costs
``lambda e_k`` subtracted in the max over moves, the leg's from the terminal values). The
energy of the maximiser falls as lambda grows, so a bisection on lambda finds the smallest
tried price whose plan meets the budget B; the answer is the best such plan. By weak
duality every tried price gives an upper bound of the budgeted lattice problem,

    max_{E(path) <= B} J(path) <= max_path [J - lambda (E - B)] = V_lambda + lambda B,

and ``stats["dual_bound"]`` is the least of them, ``stats["duality_gap"]`` its relative
distance to the answer's lattice value (the lattice problem is discrete: the gap need not
close). At lambda = 0 a plan within the budget is the plain DP's answer.

Bits per joule: Dinkelbach
--------------------------
``energy_efficiency`` maximises ``J / E`` over the lattice paths: Dinkelbach's iteration
``q_{k+1} = J(path_k) / E(path_k)``, ``path_k = argmax J - q_k E`` increases q strictly
until ``F(q) = max_path (J - q E) = 0``, which proves q the lattice optimum (a finite set
of paths: it ends in a few iterations). Any q bounds the ratio by ``q + F(q) / E_min`` (E_min
the least energy of any admissible flight, :func:`uavap.model.energy_problems.
scenario_cheapest_flight`): ``stats["dual_bound"]``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from uavap.model.energy_problems import energy_budgets, scenario_cheapest_flight
from uavap.model.scenario import Scenario
from uavap.result import HEURISTIC, INFEASIBLE, OPTIMAL, Result, make_result
from uavap.solvers.dp.lattice import LatticeProblem
from uavap.solvers.dp.options import DpOptions
from uavap.solvers.dp.reconstruct import DpSolution, lattice_trajectory, path_value
from uavap.solvers.dp.solver import plan_lattice, run_lattice

#: Bisection stops when the bracket of the price is this narrow (relative), or when the
#: duality gap is at most the ``duality_gap`` option (default GAP_RTOL).
PRICE_RTOL = 1e-4
GAP_RTOL = 1e-6
#: At most this many doublings of the price to find a plan within the budget.
MAX_DOUBLINGS = 60
#: At most this many Dinkelbach iterations.
MAX_DINKELBACH = 50


def move_energies(problem: LatticeProblem) -> np.ndarray:
    """``e_k = P(g |m_k| / delta) delta`` for every stencil move k, shape (M,)."""
    prop = problem.scenario.propulsion
    delta = problem.step_duration
    speeds = problem.grid_step * np.hypot(*problem.stencil.moves.T.astype(float)) / delta
    return np.asarray(prop.power(speeds), dtype=float).reshape(-1) * delta


def leg_energies(problem: LatticeProblem) -> np.ndarray:
    """The final leg's energy from every terminal node: hover the spare time, fly at V."""
    sc = problem.scenario
    prop = sc.propulsion
    fly = np.hypot(*(sc.end - problem.points(problem.terminal_nodes)).T) / sc.uav.max_speed
    spare = np.maximum(problem.leg_duration - fly, 0.0)
    return float(prop.power(0.0)) * spare + float(prop.power(sc.uav.max_speed)) * fly


def path_energy(problem: LatticeProblem, nodes: np.ndarray) -> float:
    """The energy of a lattice path (its moves and its final leg); inf off the terminals."""
    nodes = np.asarray(nodes, dtype=np.int64)
    moves = problem.stencil.moves
    steps = np.diff(nodes, axis=0)
    index = [int(np.flatnonzero(np.all(moves == d, axis=1))[0]) for d in steps]
    last = np.flatnonzero(np.all(problem.terminal_nodes == nodes[-1], axis=1))
    if not last.size:
        return math.inf
    return float(move_energies(problem)[index].sum() + leg_energies(problem)[last[0]])


@dataclasses.dataclass(frozen=True)
class _Priced:
    """One priced DP run: the price, the path, its J and E, and ``V = max (J - price E)``."""

    price: float
    solution: DpSolution
    value: float
    energy: float
    priced_value: float


class _PricedLattice:
    """The lattice planned once, solved at any price."""

    def __init__(self, scenario: Scenario, options: DpOptions) -> None:
        self.options = options
        # The compiled kernel where its load pays over the bisection's runs, else numpy.
        self.problem, self.plan = plan_lattice(scenario, options, "priced")
        self.moves = move_energies(self.problem)
        self.legs = leg_energies(self.problem)
        self.runs: list[_Priced] = []
        self.time_s = 0.0

    def at(self, price: float) -> _Priced:
        started = time.perf_counter()
        problem = self.problem
        if price > 0:
            problem = dataclasses.replace(
                problem, terminal_values=problem.terminal_values - price * self.legs)
        solution = run_lattice(problem, self.plan, self.options,
                               move_costs=price * self.moves if price > 0 else None)
        run = _Priced(price, solution, path_value(self.problem, solution.nodes),
                      path_energy(self.problem, solution.nodes), solution.value)
        self.runs.append(run)
        self.time_s += time.perf_counter() - started
        return run

    def result(self, scenario: Scenario, run: _Priced, status: str, message: str,
               stats: dict[str, Any]) -> Result:
        problem = self.problem
        trajectory = lattice_trajectory(problem, run.solution.nodes, run.solution.hover_at_end)
        out = {**run.solution.stats, "lattice_value": run.value, "lattice_energy_j": run.energy,
               "energy_price": run.price, "n_priced_runs": len(self.runs),
               "priced_time_s": self.time_s, "iterations": len(self.runs), **stats}
        return make_result(scenario, trajectory, method="dp", status=status,
                           message=message, stats=out)


def solve_budget(scenario: Scenario, options: DpOptions) -> Result:
    """The budgeted lattice problem by bisection on the energy price (module docstring)."""
    budget = min(b.joules for b in energy_budgets(scenario))
    lattice = _PricedLattice(scenario, options)
    free = lattice.at(0.0)
    if free.energy <= budget:
        return lattice.result(scenario, free, OPTIMAL, (
            "optimal on the lattice: its plain optimum fits the energy budget "
            f"({free.energy:.6g} J <= {budget:.6g} J)"),
            {"dual_bound": free.value, "duality_gap": 0.0, "energy_budget_j": budget})
    lo, hi = 0.0, max(free.value / free.energy, 1e-300)
    # First the (nearly) least-energy lattice plan: if even it does not fit, none does.
    cheapest = lattice.at(hi * 2.0**MAX_DOUBLINGS)
    feasible = None
    while cheapest.energy <= budget:
        run = lattice.at(hi)
        if run.energy <= budget:
            feasible = run
            break
        lo, hi = hi, 2.0 * hi
    if feasible is None:
        least = min(lattice.runs, key=lambda r: r.energy)
        return lattice.result(scenario, least, INFEASIBLE, (
            f"no lattice plan found within the energy budget of {budget:.6g} J: the "
            f"cheapest priced plan spends {least.energy:.6g} J (returned); use a finer "
            "grid_step or a disk stencil (slower moves), or nlp"),
            {"energy_budget_j": budget})
    def bounds() -> tuple[_Priced, float, float]:
        best = max((r for r in lattice.runs if r.energy <= budget), key=lambda r: r.value)
        dual = min(r.priced_value + r.price * budget for r in lattice.runs)
        return best, dual, (dual - best.value) / abs(dual) if dual else 0.0

    best, dual, gap = bounds()
    while hi - lo > PRICE_RTOL * hi and gap > options.duality_gap:
        mid = 0.5 * (lo + hi)
        run = lattice.at(mid)
        if run.energy <= budget:
            hi = mid
        else:
            lo = mid
        best, dual, gap = bounds()
    closed = gap <= 1e-9
    return lattice.result(scenario, best, OPTIMAL if closed else HEURISTIC, (
        f"priced lattice DP: energy price {best.price:.6g} per J, "
        f"{best.energy:.6g} J within the budget of {budget:.6g} J; lattice value "
        f"{best.value:.6g}, dual bound {dual:.6g} (gap {100 * gap:.3g} %)"
        + ("" if not closed else ": optimal on the lattice")),
        {"dual_bound": dual, "duality_gap": gap, "energy_budget_j": budget})


def solve_ratio(scenario: Scenario, options: DpOptions) -> Result:
    """``energy_efficiency`` on the lattice by Dinkelbach's iteration (module docstring)."""
    lattice = _PricedLattice(scenario.with_objective("weighted_sum"), options)
    q = 0.0
    run = lattice.at(q)
    least = scenario_cheapest_flight(scenario).lower_bound
    for _ in range(MAX_DINKELBACH):
        ratio = run.value / run.energy
        if ratio <= q * (1 + 1e-12):
            break
        q = ratio
        run = lattice.at(q)
    best = max(lattice.runs, key=lambda r: r.value / r.energy)
    q_best = best.value / best.energy
    slack = max(run.priced_value, 0.0)  # F(q) = max_path (J - q E) at the last price q
    bound = q + slack / least if least > 0 else math.inf
    converged = slack <= 1e-9 * max(abs(run.value), 1e-300)
    return lattice.result(scenario, best, OPTIMAL if converged else HEURISTIC, (
        f"Dinkelbach on the lattice: {q_best:.6g} per J after {len(lattice.runs)} DP runs"
        + (" (F(q) = 0: optimal on the lattice)" if converged else " (not converged)")),
        {"energy_price": q_best, "dual_bound": max(bound, q_best),
         "duality_gap": (max(bound, q_best) - q_best) / max(bound, q_best)})


__all__ = [
    "GAP_RTOL",
    "MAX_DINKELBACH",
    "MAX_DOUBLINGS",
    "PRICE_RTOL",
    "leg_energies",
    "move_energies",
    "path_energy",
    "solve_budget",
    "solve_ratio",
]
