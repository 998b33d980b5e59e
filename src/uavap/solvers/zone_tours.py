"""Max-min fairness with no-fly zones: the time-sharing tour along shortest admissible routes.

The large-T plan of max-min (:mod:`uavap.solvers.tours`) with an airspace:

* the hover points are those of the time sharing over the **free space**
  (:func:`uavap.analysis.timesharing.time_sharing` keeps only free candidates, and the
  maxima of C_lambda it adds are those over the free space, zone borders included);
* the legs between them are the shortest admissible routes (:mod:`uavap.model.geodesic`),
  flown at V as the polylines :func:`uavap.solvers.airspace_plans.exact_tour` flies (arcs by
  circumscribed polygons); the visit order minimises the total route length;
* the hover times are the LP of :func:`uavap.solvers.tours.allocate_hovers` over the time
  left after those routes, with the bits collected along them;
* every subset of the points whose routes fit into the horizon is tried (the greedy chain
  beyond :data:`~uavap.solvers.tours.EXACT_STOPS` points), and the time sharing restricted
  to the reachable ellipse when a point cannot be visited in time; the straight line (the
  shortest admissible route at V, waiting at the end) is always a candidate.

The prediction is the evaluator's value of the plan :func:`zone_tour_trajectory` builds.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from uavap.analysis.airspace import reachable
from uavap.analysis.timesharing import TimeSharing, shares_of, time_sharing
from uavap.model.airspace import plan_admissible
from uavap.model.evaluation import per_user_bits
from uavap.model.geodesic import ARC_PIECE, exact_airspace
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.solvers.airspace_plans import exact_tour, grid_tour
from uavap.solvers.tours import TourPlan, better_tour, order_by_gaps, stop_subsets


def _route_lines(scenario: Scenario, nodes: np.ndarray,
                 cache: dict[tuple[float, ...], np.ndarray | None]) -> list[np.ndarray] | None:
    """The polylines of the shortest admissible routes between consecutive ``nodes``."""
    space = exact_airspace(scenario)
    lines = []
    for a, b in itertools.pairwise(nodes):
        key = (*a.tolist(), *b.tolist())
        if key not in cache:  # the subsets share their legs
            route = space.shortest_route(a, b)
            cache[key] = None if route is None else route.polyline(ARC_PIECE)
        if cache[key] is None:
            return None
        lines.append(cache[key])
    return lines


def _flight(scenario: Scenario, lines: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The bits collected flying ``lines`` at V without hovering, and the flight time."""
    vertices = np.vstack([lines[0][:1], *[line[1:] for line in lines]])
    steps = np.linalg.norm(np.diff(vertices, axis=0), axis=1)
    moving = steps > 0
    travel = float(steps.sum()) / scenario.uav.max_speed
    if not moving.any():
        return np.zeros(scenario.n_users), travel
    kept = np.vstack([vertices[:1], vertices[1:][moving]])
    times = np.concatenate([[0.0], np.cumsum(steps[moving] / scenario.uav.max_speed)])
    return per_user_bits(scenario, Trajectory(times, kept)), travel


def plan_zone_tour(scenario: Scenario, sharing: TimeSharing | None = None, *,
                   shares: str | None = None) -> TourPlan:
    """The best fly-hover tour of max-min with zones (module docstring).

    Parameters
    ----------
    scenario : Scenario
        With no-fly zones or an area (works without, with straight routes).
    sharing : TimeSharing, optional
        A precomputed time sharing of the scenario (over the free space).
    shares : {"weight", "demand"}, optional
        Default from the scenario's objective.
    """
    share = shares_of(scenario, shares)
    sharing = time_sharing(scenario, shares=shares) if sharing is None else sharing
    reach = scenario.uav.max_speed * scenario.horizon
    space = exact_airspace(scenario)
    sources = [("time sharing", sharing)]
    if not all(reachable(scenario, p) for p in sharing.points):
        sources.append(("reachable time sharing",
                        time_sharing(scenario, shares=shares, reachable=True)))
    best: TourPlan | None = None
    cache: dict[tuple[float, ...], np.ndarray | None] = {}

    def consider(stops: np.ndarray, source: str, dropped: int, ts: TimeSharing) -> None:
        nonlocal best
        nodes = np.vstack([scenario.start[None], stops, scenario.end[None]])
        lines = _route_lines(scenario, nodes, cache)
        if lines is None:
            return
        bits, travel = _flight(scenario, lines)
        if travel > scenario.horizon * (1 - 1e-12):
            return  # the polygons of the arcs are a hair longer than the arcs
        best = better_tour(scenario, best, stops, bits, travel, share, source, dropped, ts)

    for source, ts in sources:
        points = ts.points
        nodes = np.vstack([points, scenario.start[None], scenario.end[None]])
        m = nodes.shape[0]
        gaps = np.zeros((m, m))
        for i, j in itertools.combinations(range(m), 2):
            gaps[i, j] = gaps[j, i] = space.shortest_length(nodes[i], nodes[j])
        for subset in stop_subsets(points, ts.fractions):
            index = [*subset, m - 2, m - 1]
            order, length = order_by_gaps(gaps[np.ix_(index, index)])
            if not length <= reach * (1 + 1e-12):
                continue
            chosen = points[list(subset)]
            consider(chosen[list(order)], source, points.shape[0] - len(subset), ts)
    consider(np.empty((0, 2)), "straight", sharing.points.shape[0], sharing)
    if best is None:  # the shortest route is a hair too long as polygons: no tour at all
        best = TourPlan(np.empty((0, 2)), np.empty(0), math.inf, -math.inf, "straight",
                        sharing.points.shape[0], sharing)
    return best


def zone_tour_trajectory(scenario: Scenario, plan: TourPlan,
                         n_intervals: int | None = None) -> Trajectory | None:
    """The admissible plan of ``plan``: exact (its own breakpoints), or on ``n_intervals``.

    The hover times are rescaled to the time left when the routes come out longer (arc
    polygons refined, or the grid's whole steps). On a grid, the better of the walk of
    :func:`~uavap.solvers.airspace_plans.grid_tour` and the exact plan resampled (when
    admissible): the walk spends a whole step on every short edge near a border. None when
    no such plan fits.
    """
    exact = exact_tour(scenario, list(plan.stops), list(plan.hover_times))
    if n_intervals is None:
        return exact
    found: list[Trajectory] = []
    if n_intervals > 1:
        total = float(np.sum(plan.hover_times))
        shares = plan.hover_times / total if total > 0 else None
        walked = grid_tour(scenario, n_intervals, list(plan.stops), shares)
        if walked is not None:
            found.append(walked)
    if exact is not None:
        sampled = exact.resample(n_intervals)
        if plan_admissible(scenario, sampled.waypoints):
            found.append(sampled)
    if not found:
        return exact
    return max(found, key=lambda t: scenario.objective.value(scenario,
                                                             per_user_bits(scenario, t)))


__all__ = ["plan_zone_tour", "zone_tour_trajectory"]
