"""The registered ``method="nlp"``: :func:`solve_nlp`.

With zones the zone-free solve comes first
(:func:`uavap.solvers.airspace_plans.solve_with_airspace`).
"""

from __future__ import annotations

from uavap.model.airspace import AIRSPACE_KINDS, has_airspace
from uavap.model.scenario import Scenario
from uavap.result import (
    Result,
)
from uavap.solvers.airspace_plans import solve_with_airspace
from uavap.solvers.base import problem_filter, register
from uavap.solvers.baselines import default_n_intervals
from uavap.solvers.nlp.levels import structure_key
from uavap.solvers.nlp.options import NlpOptions
from uavap.solvers.nlp.solver import DirectSolver


def _prepare(scenario: Scenario, options: NlpOptions) -> DirectSolver:
    return DirectSolver(scenario, options=options)


def _key(scenario: Scenario, options: NlpOptions) -> tuple:
    n = options.n_intervals or default_n_intervals(scenario)
    return (structure_key(scenario), n)


@register(
    "nlp", NlpOptions,
    accepts=problem_filter(smooth=True, constraints=(*AIRSPACE_KINDS, "energy_budget"),
                           method="nlp"),
    prepare=_prepare,
    structure_key=_key,
    summary="the direct method: N waypoints, Simpson quadrature, CasADi + IPOPT",
)
def solve_nlp(scenario: Scenario, options: NlpOptions) -> Result:
    """The direct method: the discretised problem (11) solved by IPOPT (see module docstring)."""
    if has_airspace(scenario):
        return solve_with_airspace(scenario, lambda sc: DirectSolver(sc, options=options).solve())
    return DirectSolver(scenario, options=options).solve()
