"""The seeds of ``method="auto"``: plans the coarse NLP polishes (:func:`_seeds`)."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from uavap.analysis.airspace import reachable
from uavap.analysis.cellbound import lattice_applies
from uavap.analysis.static import StaticOptimum
from uavap.model.airspace import has_airspace
from uavap.model.energy_problems import energy_budgets
from uavap.model.objective import MaxMin
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.solvers.auto.options import AutoOptions
from uavap.solvers.base import get_method
from uavap.solvers.baselines import (
    default_hover_point,
    straight_trajectory,
    time_sharing_tour,
    tour_trajectory,
)
from uavap.solvers.energy_plans import energy_seeds


def _reachable(scenario: Scenario, point: np.ndarray) -> bool:
    if has_airspace(scenario):  # free, and reachable around the zones
        return reachable(scenario, point, 1e-9 * scenario.uav.max_speed * scenario.horizon)
    detour = np.linalg.norm(point - scenario.start) + np.linalg.norm(scenario.end - point)
    return bool(detour <= scenario.uav.max_speed * scenario.horizon * (1 - 1e-9))


def _seeds(
    scenario: Scenario, options: AutoOptions, optimum: StaticOptimum
) -> list[tuple[str, Any]]:
    """(name, factory) pairs; each factory returns a Trajectory (may raise)."""
    seeds: list[tuple[str, Any]] = [("straight", lambda: straight_trajectory(scenario, 1))]
    seeds.append(("flyhover", lambda: tour_trajectory(
        scenario, [default_hover_point(scenario, optimum)])))
    threshold = options.significance * optimum.value
    maxima = [np.asarray(m.point) for m in optimum.local_maxima if m.value >= threshold]
    maxima = maxima[: options.max_hover_seeds]
    for index, point in enumerate(maxima[1:], start=1):
        if _reachable(scenario, point):
            seeds.append((f"flyhover:max{index}", lambda p=point: tour_trajectory(scenario, [p])))
    best = maxima[: options.tour_candidates]
    dp_seed = options.dp and get_method("dp").accepts(scenario) is None
    most_stops = 1 if _tours_redundant(scenario, dp_seed) else options.max_tour_stops
    for stops in range(2, most_stops + 1):
        for order in itertools.permutations(range(len(best)), stops):
            points = [best[i] for i in order]
            nodes = [scenario.start, *points, scenario.end]
            length = sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(nodes))
            if length <= scenario.uav.max_speed * scenario.horizon * (1 - 1e-9):
                label = "tour:" + "-".join(f"max{i}" for i in order)
                seeds.append((label, lambda p=points: tour_trajectory(scenario, p)))
    if isinstance(scenario.objective, MaxMin):
        seeds.append(("timeshare", lambda: time_sharing_tour(scenario)[0]))
    if dp_seed:
        seeds.append(("dp", lambda: _dp_seed(scenario, options)))
    if scenario.propulsion is not None and (scenario.objective.uses_energy
                                            or energy_budgets(scenario)):
        # Energy in the problem: legs at V or v_mr, hover or circle at v_mp, the plan that
        # spends the budget best, the cheapest flight (uavap.solvers.energy_plans).
        for name, plan in energy_seeds(scenario):
            seeds.append((f"energy:{name}", lambda p=plan: p))
    # numpy.random costs ~40 ms to import: only when random seeds are asked for.
    rng = np.random.default_rng(options.seed) if options.n_random else None
    for index in range(options.n_random):
        point = _random_reachable_point(scenario, rng)
        seeds.append((f"random{index}", lambda p=point: tour_trajectory(scenario, [p])))
    return seeds


def _tours_redundant(scenario: Scenario, dp_seed: bool) -> bool:
    """True when the DP seed makes the tours of local maxima redundant.

    For an additive objective (the weighted sum) the lattice DP is the exact optimum over
    every lattice path, tours through the maxima included; on the 30 random scenarios of
    benchmarks/quality.py no tour reached a coarse optimum that a fly-hover or DP seed did
    not also reach, and on the default scenario they were 12 of 17 seeds. Fair objectives
    need tours (time sharing); zones and energy keep them too.
    """
    return (dp_seed and lattice_applies(scenario) and not has_airspace(scenario)
            and not energy_budgets(scenario))


def _random_reachable_point(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    centre = (scenario.start + scenario.end) / 2
    half = scenario.uav.max_speed * scenario.horizon / 2
    for _ in range(1000):
        point = centre + rng.uniform(-half, half, 2)
        if _reachable(scenario, point):
            return point
    return centre



def _dp_seed(scenario: Scenario, options: AutoOptions) -> Trajectory:
    reach = scenario.uav.max_speed * scenario.horizon
    grid_step = reach / options.dp_cells
    # The method itself, not run(): a seed needs no upper bound (the lens bound would be
    # computed here, beside the bound's own thread).
    dp = get_method("dp")
    result = dp.solve(scenario, dp.parse_options(
        {"grid_step": grid_step, "stencil": ("disk", options.dp_radius), "progress": False,
         "duality_gap": 1e-3}))  # a budget's price: a seed needs no tighter lattice optimum
    if not result.success:
        raise RuntimeError(f"DP seed failed: {result.status}: {result.message}")
    return result.trajectory


