"""The relaxed-lattice bound attached to an answer (the default ``auto`` solve).

:func:`with_lattice_bound`: a relaxed lattice (:mod:`uavap.analysis.cellbound`) within a fixed
work budget (:data:`DEFAULT_BUDGET` space-time nodes for up to 10 users, proportionally fewer
for more, at least 20,000: a fraction of a second, less than the solve itself), pruned with
the answer's own value; the result's bound becomes the smaller of the lens bound and the
lattice's. Deterministic: the budget counts nodes, not seconds.
``stats["bound"]`` records which bound is attached (``method``: ``"lens"`` or ``"relaxed
lattice"``), both values and the lattice's resolution.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from uavap.analysis.cellbound import LatticeBound, lattice_applies, objective_lattice_bound
from uavap.result import Result

#: Work budget of the default solve's lattice (space-time nodes over all levels).
DEFAULT_BUDGET = 600_000


def bound_stats(result: Result, lens: float | None, lattice: LatticeBound | None,
                 bound: float | None) -> dict[str, Any]:
    """``stats["bound"]``: both bounds, which one is attached, the lattice's resolution."""
    stats: dict[str, Any] = {"lens": lens, "value": bound}
    # Not additive (fair objectives, min_time): the objective's own bound (uavap.analysis).
    method = "lens" if lattice_applies(result.scenario) else "objective bound"
    if lattice is not None and lattice.levels:
        stats["lattice"] = lattice.value
        stats["lattice_resolution"] = {
            "grid_step": lattice.grid_step, "n_steps": lattice.n_steps,
            "levels": len(lattice.levels),
            "nodes": [level.nodes for level in lattice.levels],
            "values": [level.value for level in lattice.levels],
        }
        if bound is not None and math.isfinite(lattice.value) and (
                lens is None or lattice.value < lens):
            method = "relaxed lattice"
    stats["method"] = method
    return stats


def combined(result: Result, lattice: LatticeBound | None) -> float | None:
    """The smaller of ``result``'s bound and the lattice's."""
    lens = result.upper_bound
    if lattice is None or not math.isfinite(lattice.value):
        return lens
    return lattice.value if lens is None else min(lens, lattice.value)


def threshold_of(result: Result) -> float | None:
    """The pruning threshold: the answer's value when its plan is feasible."""
    feasible = result.feasibility is None or result.feasibility.feasible
    if feasible and math.isfinite(result.objective):
        return float(result.objective)
    return None


def budget_nodes(scenario: Any, budget: int = DEFAULT_BUDGET) -> int:
    """The lattice's nodes for ``scenario``: the rewards cost ~K per cell, fewer for many users."""
    return max(20_000, int(budget * min(1.0, 10.0 / max(scenario.n_users, 1))))


def default_lattice(scenario: Any,
                    threshold: float | Callable[[], float | None] | None,
                    ) -> LatticeBound | None:
    """The default solve's lattice of ``scenario`` pruned at ``threshold`` (None: no pruning).

    ``threshold`` may be the value of any feasible plan: ``auto`` computes this with its
    best coarse plan's value while its full-N solves run (the bound then costs no wall time),
    and starts it before that value is known, with a function that waits for it (called
    after the first level's passes).
    """
    if not lattice_applies(scenario):
        return None
    return objective_lattice_bound(scenario, threshold, total_nodes=budget_nodes(scenario))


def with_lattice_bound(result: Result, budget: int = DEFAULT_BUDGET, *,
                       lattice: LatticeBound | None = None) -> Result:
    """``result`` with the smaller of its bound and a relaxed lattice of ``budget`` nodes.

    ``lattice``: one computed already (:func:`default_lattice`); else it is computed here,
    pruned with the answer's value.
    """
    sc = result.scenario
    if not lattice_applies(sc):
        return result
    if lattice is None:
        lattice = objective_lattice_bound(sc, threshold_of(result),
                                          total_nodes=budget_nodes(sc, budget))
    if lattice is None:
        return result
    bound = combined(result, lattice)
    stats = {**result.stats, "bound": bound_stats(result, result.upper_bound, lattice, bound)}
    return dataclasses.replace(result, upper_bound=bound, stats=stats)


__all__ = ["DEFAULT_BUDGET", "bound_stats", "budget_nodes", "combined", "default_lattice",
           "threshold_of", "with_lattice_bound"]
