"""The relaxed-lattice bound attached to an answer (the default ``auto`` solve).

:func:`with_lattice_bound`: a relaxed lattice (:mod:`uavap.analysis.cellbound`) within a fixed
work budget (:data:`DEFAULT_BUDGET` space-time nodes for up to 10 users, proportionally fewer
for more, at least 20,000: a fraction of a second, less than the solve itself), pruned with
the answer's own value; the result's bound becomes the smaller of the lens bound and the
lattice's. Deterministic: the budget counts nodes, not seconds. ``auto`` runs it beside its
full-N solves, pruned with a coarse plan's value; where the answer came out clearly better
and the gap is still wide, it is run once more with the answer's value
(:func:`repruned_lattice`; ``stats["bound"]["repruned"]``). Where the gap is then still
above :data:`ADAPTIVE_GAP`, a lattice with the adaptive refinement runs too, pruned with the
answer (:func:`adaptive_lattice`; ``stats["bound"]["adaptive"]``).
``stats["bound"]`` records which bound is attached (``method``: ``"lens"``, ``"relaxed
lattice"`` or ``"potential"``), the values and the lattice's resolution.

On thin lenses (T at most :data:`DEFAULT_POTENTIAL_STRETCH` times the direct flight's
time), where the lattice's relaxed speed is its whole slack, the default solve also fits a
potential with fixed work (:func:`default_potential`,
:func:`~uavap.analysis.potential_fit.quick_potential_bound`: about a second on one core,
beside the solve) and keeps the smaller bound (:func:`with_potential_bound`).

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
    ADAPTIVE,
    LatticeBound,
    lattice_applies,
    objective_lattice_bound,
    relaxed_lattice_bound,
)
from uavap.analysis.potential_fit import PotentialRun, quick_potential_bound, stretch
from uavap.model.objective import MaxMin, WeightedSumRate
from uavap.result import Result
from uavap.util import default_threads

#: Work budget of the default solve's lattice (space-time nodes over all levels), per run: the
#: re-pruned and the adaptive runs, where they happen, get the same.
DEFAULT_BUDGET = 600_000
#: The default solve's lattice is pruned with a coarse plan's value (it runs beside the
#: full-N solves). When the answer is better than that by more than this, relative, and the
#: gap is above :data:`REPRUNE_GAP`, the lattice is run once more, pruned with the answer:
#: the same budget then goes into a narrower tube, and deeper levels.
REPRUNE_RTOL = 1e-3
REPRUNE_GAP = 5e-3
#: Boxes and refine rounds of the default lattice's lens caps (half the rounds at every later
#: level, on the previous level's boxes). The caps are exact where the plan flies straight
#: from the start or to the end: 16 rounds instead of 8 took the default scenario's gap from
#: 0.59 to 0.45 % at T = 24 for about 0.06 s per command (docs/theory.md, "Use").
LENS_BOXES = (20_000, 16)
#: Options of the default solve's lattice. Halving the time step only where the level's
#: relaxed path says so (``refine_time_every=0``, up to ``V delta / g = 16``) was measured as
#: the default at the same node budget: on the 30 random cases of benchmarks/quality.py the
#: median gap went 2.68 -> 2.15 % (max 17.0 -> 11.7 %), but on the default scenario 3.15 ->
#: 3.39 % at T = 12 and 0.70 -> 0.82 % at T = 16. So it is the second run where the gap stays
#: wide (:data:`ADAPTIVE_GAP`): random median 2.68 -> 2.11 %, auto's median time 0.97 ->
#: 1.26 s (quality.py --speed --jobs 1).
DEFAULT_OPTIONS: dict[str, Any] = {"lens_boxes": LENS_BOXES}
#: Where the answer's gap is still above this after the default lattice (and its re-pruning),
#: the adaptive lattice (:data:`ADAPTIVE_OPTIONS`) runs too, pruned with the answer, on the
#: same budget; the smaller bound is kept (``stats["bound"]["adaptive"]``).
ADAPTIVE_GAP = 1e-2
ADAPTIVE_OPTIONS: dict[str, Any] = {**DEFAULT_OPTIONS, "refine_time_every": ADAPTIVE,
                                    "max_ratio": 16.0}
#: The default solve fits a potential where T is at most this times the direct flight's
#: time (certify's first potential uses the same: its POTENTIAL_MAX_STRETCH).
DEFAULT_POTENTIAL_STRETCH = 1.25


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
    return objective_lattice_bound(scenario, threshold, total_nodes=budget_nodes(scenario),
                                   **DEFAULT_OPTIONS)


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
    options.setdefault("workers", default_threads())
    for key, value in DEFAULT_OPTIONS.items():
        options.setdefault(key, value)
    lattice = relaxed_lattice_bound(plain, threshold=float(weights @ bits), weights=weights,
                                    **options)
    if not math.isfinite(lattice.value):
        return None
    return constant + lattice.value, lattice, (constant, weights)


def repruned_lattice(result: Result, lattice: LatticeBound | None,
                     budget: int = DEFAULT_BUDGET, known: float | None = None,
                     ) -> LatticeBound | None:
    """The default solve's lattice again, pruned with the answer, when that can pay off.

    Returns None unless ``lattice`` was pruned with a threshold more than
    :data:`REPRUNE_RTOL` below the answer's value and the answer's gap to the smaller of
    ``result``'s bound and the lattice's is above :data:`REPRUNE_GAP` (on the default
    scenario the threshold is within 3e-4 of the answer, so a default solve does not pay for
    it). Deterministic: both runs count nodes, and the thresholds are plan values.
    ``known``: a bound from elsewhere (the potential's) that counts in the gap too.
    """
    threshold = threshold_of(result)
    if lattice is None or threshold is None or not lattice.levels:
        return None
    if not math.isfinite(lattice.threshold):
        return None
    if threshold - lattice.threshold <= REPRUNE_RTOL * abs(threshold):
        return None
    bound = _smaller(combined(result, lattice), known)
    gap = None if bound is None else result.scenario.objective.gap(
        result.scenario, result.objective, bound)
    if gap is None or gap <= REPRUNE_GAP:
        return None
    return objective_lattice_bound(result.scenario, threshold,
                                   total_nodes=budget_nodes(result.scenario, budget),
                                   workers=default_threads(), **DEFAULT_OPTIONS)


def adaptive_lattice(result: Result, lattice: LatticeBound,
                     budget: int = DEFAULT_BUDGET, known: float | None = None,
                     ) -> LatticeBound | None:
    """The adaptive lattice pruned with the answer, when the gap is above :data:`ADAPTIVE_GAP`.

    None otherwise (and for a plan without a value). Deterministic like the first run: it
    counts nodes, and its refinements are decided by the level values, not by the clock.
    ``known``: a bound from elsewhere that counts in the gap too.
    """
    threshold = threshold_of(result)
    bound = _smaller(combined(result, lattice), known)
    if threshold is None or bound is None:
        return None
    gap = result.scenario.objective.gap(result.scenario, result.objective, bound)
    if gap is None or gap <= ADAPTIVE_GAP:
        return None
    return objective_lattice_bound(result.scenario, threshold,
                                   total_nodes=budget_nodes(result.scenario, budget),
                                   workers=default_threads(), **ADAPTIVE_OPTIONS)


def _smaller(bound: float | None, other: float | None) -> float | None:
    if other is None or not math.isfinite(other):
        return bound
    return other if bound is None else min(bound, other)


def with_lattice_bound(result: Result, budget: int = DEFAULT_BUDGET, *,
                       lattice: LatticeBound | None = None,
                       potential: PotentialRun | None = None) -> Result:
    """``result`` with the smaller of its bound and a relaxed lattice of ``budget`` nodes.

    ``lattice``: one computed already (:func:`default_lattice`); else it is computed here,
    pruned with the answer's value. Then :func:`repruned_lattice` and
    :func:`adaptive_lattice` where their conditions hold; the smallest bound is attached.
    ``stats["bound"]["repruned"]["used"]``: the re-pruned lattice beat the first;
    ``["adaptive"]["used"]``: the adaptive one beat both (it is the one attached). An
    objective that is not additive gets :func:`supporting_lattice_bound` where it has a
    plane above it. ``potential``: the default solve's potential bound
    (:func:`default_potential`): it counts in the gaps that decide the further runs, and
    is attached where it is the smallest (:func:`with_potential_bound`).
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
                                          total_nodes=budget_nodes(sc, budget),
                                          workers=default_threads(), **DEFAULT_OPTIONS)
    if lattice is None:
        return with_potential_bound(result, potential)
    known = None if potential is None else potential.value
    first = lattice
    again = repruned_lattice(result, lattice, budget, known)
    if again is not None and again.value < lattice.value:
        lattice = again
    plain = lattice
    adaptive = adaptive_lattice(result, lattice, budget, known)
    if adaptive is not None and adaptive.value < lattice.value:
        lattice = adaptive
    bound = combined(result, lattice)
    record = bound_stats(result, result.upper_bound, lattice, bound)
    if again is not None:
        record["repruned"] = {"first_threshold": first.threshold, "first_value": first.value,
                              "value": again.value, "used": plain is again}
    if adaptive is not None:
        record["adaptive"] = {"plain_value": plain.value, "value": adaptive.value,
                              "used": lattice is adaptive}
    stats = {**result.stats, "bound": record}
    return with_potential_bound(dataclasses.replace(result, upper_bound=bound, stats=stats),
                                potential)


def default_potential(scenario: Any) -> PotentialRun | None:
    """The default solve's potential bound of ``scenario``; None where it does not run.

    It runs for additive objectives on thin lenses (:data:`DEFAULT_POTENTIAL_STRETCH`),
    with fixed work (deterministic, like the lattice's node budget).
    """
    if not lattice_applies(scenario) or stretch(scenario) > DEFAULT_POTENTIAL_STRETCH:
        return None
    weights = np.asarray(scenario.objective.rate_weights(scenario), dtype=float)
    try:
        return quick_potential_bound(scenario, weights)
    except MemoryError:  # an extra bound: the solve goes on without it
        return None


def with_potential_bound(result: Result, run: PotentialRun | None) -> Result:
    """``result`` with the potential's bound where it is the smaller.

    ``stats["bound"]["potential"]`` records its value either way.
    """
    if run is None or not math.isfinite(run.value):
        return result
    record = dict(result.stats.get("bound") or {"lens": result.upper_bound,
                                                 "method": "lens"})
    record["potential"] = run.value
    bound = result.upper_bound
    record.setdefault("value", bound)
    if bound is None or run.value < bound:
        bound = run.value
        record.update(value=bound, method="potential")
    return dataclasses.replace(result, upper_bound=bound,
                               stats={**result.stats, "bound": record})


__all__ = ["ADAPTIVE_GAP", "DEFAULT_BUDGET", "REPRUNE_GAP", "REPRUNE_RTOL", "adaptive_lattice",
           "bound_stats", "budget_nodes",
           "combined", "default_lattice", "default_potential", "repruned_lattice",
           "supporting_lattice_bound", "threshold_of", "with_lattice_bound",
           "with_potential_bound"]
