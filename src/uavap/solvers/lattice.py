"""The relaxed-lattice bound attached to an answer (the default ``auto`` solve).

:func:`with_lattice_bound`: a relaxed lattice (:mod:`uavap.analysis.cellbound`) within a fixed
work budget (:data:`DEFAULT_BUDGET` space-time nodes for up to 10 users, proportionally fewer
for more, at least 20,000: a fraction of a second, less than the solve itself), pruned with
the answer's own value; the result's bound becomes the smaller of the lens bound and the
lattice's. Deterministic: the budget counts nodes, not seconds.
``stats["bound"]`` records which bound is attached (``method``: ``"lens"`` or ``"relaxed
lattice"``), both values and the lattice's resolution.

An objective that is not additive but lies below a plane ``a + c . b`` of the bits
(:meth:`~uavap.model.objective.Objective.linear_majorant`: max-min, proportional fairness,
the capped sum; the plane chosen at the answer's bits) is bounded by ``a`` plus the relaxed
lattice of the weighted sum with weights ``c`` (:func:`supporting_lattice_bound`): rigorous
whatever the plane, tight when the answer is a weighted-sum optimum with those weights.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from uavap.analysis.bounds import max_min_upper_bound
from uavap.analysis.cellbound import (
    LatticeBound,
    lattice_applies,
    objective_lattice_bound,
    relaxed_lattice_bound,
)
from uavap.model.objective import MaxMin, WeightedSumRate
from uavap.result import Result

#: Work budget of the default solve's lattice (space-time nodes over all levels).
DEFAULT_BUDGET = 600_000


def bound_stats(result: Result, lens: float | None, lattice: LatticeBound | None,
                 bound: float | None, *,
                 plane: tuple[float, np.ndarray] | None = None) -> dict[str, Any]:
    """``stats["bound"]``: both bounds, which one is attached, the lattice's resolution.

    ``plane``: ``(a, c)`` when the lattice bounds the weighted sum ``c . b`` of a plane
    above the objective (:func:`supporting_lattice_bound`); its bound is ``a + lattice``.
    """
    stats: dict[str, Any] = {"lens": lens, "value": bound}
    # Not additive (fair objectives, min_time): the objective's own bound (uavap.analysis).
    additive = lattice_applies(result.scenario)
    method = "lens" if additive else "objective bound"
    if lattice is not None and lattice.levels:
        value = lattice.value if plane is None else plane[0] + lattice.value
        stats["lattice"] = value
        if plane is not None:
            stats["plane"] = {"constant": float(plane[0]),
                              "weights": [float(c) for c in plane[1]]}
        stats["lattice_resolution"] = {
            "grid_step": lattice.grid_step, "n_steps": lattice.n_steps,
            "levels": len(lattice.levels),
            "nodes": [level.nodes for level in lattice.levels],
            # In the objective's units (with a plane, a + each level's weighted sum).
            "values": [level.value + (0.0 if plane is None else float(plane[0]))
                       for level in lattice.levels],
        }
        if bound is not None and math.isfinite(value) and (lens is None or value < lens):
            method = "relaxed lattice" if additive else "relaxed lattice, supporting plane"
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


def supporting_lattice_bound(result: Result, budget: int = DEFAULT_BUDGET, **options: Any,
                             ) -> tuple[float, LatticeBound, tuple[float, np.ndarray]] | None:
    """``a + max c . b`` (the relaxed lattice) for a plane ``a + c . b`` above the objective.

    Returns the bound, the lattice and the plane ``(a, c)``.

    The plane is the objective's :meth:`linear_majorant` at the answer's bits (and its NLP
    multipliers); the lattice is pruned with the answer's own ``c . b``. None when the
    objective has no such plane, the answer's plan is infeasible or its bits are not finite.
    ``options`` go to :func:`~uavap.analysis.cellbound.relaxed_lattice_bound`.
    """
    sc = result.scenario
    objective = sc.objective
    if objective.horizon_free or objective.uses_energy or objective.sense != "max":
        return None
    bits = np.asarray(result.per_user_bits, dtype=float)
    if result.feasibility is not None and not result.feasibility.feasible:
        return None
    if bits.size != sc.n_users or not np.isfinite(bits).all():
        return None
    extra = None if result.multipliers is None else result.multipliers.objective
    if isinstance(objective, MaxMin):
        # The weights of max-min's own bound (its relaxation's dual, cached), not the
        # answer's epigraph multipliers: the plane that touches the answer may lie far
        # above the optimum elsewhere (default scenario, T = 24: 6.15 against 5.73).
        dual = max_min_upper_bound(sc).dual
        extra = dual[sc.weights > 0] if dual is not None and dual.sum() > 0 else extra
    plane = objective.linear_majorant(sc, bits, extra)
    if plane is None:
        return None
    constant, weights = plane
    weights = np.asarray(weights, dtype=float)
    if not (math.isfinite(constant) and np.isfinite(weights).all()
            and np.all(weights >= 0) and weights.sum() > 0):
        return None
    plain = dataclasses.replace(sc, objective=WeightedSumRate())
    options.setdefault("total_nodes", budget_nodes(sc, budget))
    lattice = relaxed_lattice_bound(plain, threshold=float(weights @ bits), weights=weights,
                                    **options)
    if not math.isfinite(lattice.value):
        return None
    return constant + lattice.value, lattice, (constant, weights)


def with_lattice_bound(result: Result, budget: int = DEFAULT_BUDGET, *,
                       lattice: LatticeBound | None = None) -> Result:
    """``result`` with the smaller of its bound and a relaxed lattice of ``budget`` nodes.

    ``lattice``: one computed already (:func:`default_lattice`); else it is computed here,
    pruned with the answer's value. An objective that is not additive gets
    :func:`supporting_lattice_bound` where it has a plane above it.
    """
    sc = result.scenario
    if not lattice_applies(sc):
        found = supporting_lattice_bound(result, budget)
        if found is None:
            return result
        value, planes, plane = found
        bound = value if result.upper_bound is None else min(result.upper_bound, value)
        stats = {**result.stats, "bound": bound_stats(result, result.upper_bound, planes,
                                                      bound, plane=plane)}
        return dataclasses.replace(result, upper_bound=bound, stats=stats)
    if lattice is None:
        lattice = objective_lattice_bound(sc, threshold_of(result),
                                          total_nodes=budget_nodes(sc, budget))
    if lattice is None:
        return result
    bound = combined(result, lattice)
    stats = {**result.stats, "bound": bound_stats(result, result.upper_bound, lattice, bound)}
    return dataclasses.replace(result, upper_bound=bound, stats=stats)


__all__ = ["DEFAULT_BUDGET", "bound_stats", "budget_nodes", "combined", "default_lattice",
           "supporting_lattice_bound", "threshold_of", "with_lattice_bound"]
