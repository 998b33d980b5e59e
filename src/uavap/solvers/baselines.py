"""Constructed plans: ``straight`` and the paper's large-T ``flyhover`` plan (Props. 1-2).

For max-min fairness ``flyhover`` is the fly-hover tour through the time-sharing hover
points (:mod:`uavap.solvers.tours`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uavap.analysis.airspace import reachable
from uavap.analysis.static import StaticOptimum, reachable_optimum, static_optimum
from uavap.errors import ValidationError
from uavap.model.airspace import AIRSPACE_KINDS, has_airspace, plan_admissible
from uavap.model.evaluation import per_user_bits
from uavap.model.objective import MaxMin
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import HEURISTIC, Result, make_result
from uavap.solvers.airspace_plans import exact_tour, grid_tour
from uavap.solvers.base import problem_filter, register
from uavap.solvers.tours import TourPlan, plan_time_sharing_tour
from uavap.solvers.zone_tours import plan_zone_tour, zone_tour_trajectory

MIN_INTERVALS = 20
MAX_INTERVALS = 5000


def default_n_intervals(scenario: Scenario) -> int:
    """Smallest N with ``max_speed * T / N <= altitude / 10``, clipped to [20, 5000].

    The altitude sets the length scale of C's features, so one step per tenth of it
    resolves them.
    """
    needed = math.ceil(10.0 * scenario.uav.max_speed * scenario.horizon / scenario.uav.altitude)
    return int(min(MAX_INTERVALS, max(MIN_INTERVALS, needed)))


def check_intervals(n_intervals: int | None) -> int | None:
    """None, or an integer >= 1 (a number of intervals), else a ValidationError."""
    if n_intervals is None:
        return None
    if isinstance(n_intervals, bool) or not isinstance(n_intervals, (int, np.integer)):
        raise ValidationError("n_intervals", "must be an integer", n_intervals)
    if n_intervals < 1:
        raise ValidationError("n_intervals", "must be >= 1", n_intervals)
    return int(n_intervals)


def straight_trajectory(scenario: Scenario, n_intervals: int = 1) -> Trajectory:
    """Constant speed along the segment start -> end on ``n_intervals`` uniform steps.

    With no-fly zones or an area that the segment violates: constant speed along the
    shortest admissible route (:mod:`uavap.solvers.airspace_plans`), on ``n_intervals``
    uniform steps when ``n_intervals > 1`` and such a plan exists, else the exact route
    (its own breakpoints). Should no admissible plan fit (a horizon at the shortest
    admissible one, where arcs would have to be flown exactly), the segment is returned and
    the evaluator reports it infeasible.
    """
    fractions = np.linspace(0.0, 1.0, n_intervals + 1)[:, None]
    points = scenario.start + fractions * (scenario.end - scenario.start)
    line = Trajectory.uniform(points, scenario.horizon)
    if not has_airspace(scenario) or plan_admissible(scenario, points[[0, -1]]):
        return line
    plan = grid_tour(scenario, n_intervals, [], constant_speed=True) if n_intervals > 1 \
        else None
    if plan is None:
        plan = exact_tour(scenario, [], speed="fit")
    return line if plan is None else plan


def scenario_line(scenario: Scenario) -> np.ndarray:
    """The segment start -> end as two waypoints."""
    return np.array([scenario.start, scenario.end])


def default_hover_point(scenario: Scenario, optimum: StaticOptimum | None = None) -> np.ndarray:
    """x* if it can be visited within the horizon, else the best reachable point of C."""
    optimum = static_optimum(scenario) if optimum is None else optimum
    point = optimum.array
    if has_airspace(scenario):  # x* over the free space, reached along admissible paths
        if not reachable(scenario, point):
            point = np.asarray(reachable_optimum(scenario, optimum).point)
        return point
    detour = np.linalg.norm(point - scenario.start) + np.linalg.norm(scenario.end - point)
    if detour > scenario.uav.max_speed * scenario.horizon:
        point = np.asarray(reachable_optimum(scenario, optimum).point)
    return point


def flyhover_trajectory(
    scenario: Scenario,
    n_intervals: int | None = None,
    *,
    hover_point: np.ndarray | None = None,
    optimum: StaticOptimum | None = None,
) -> Trajectory:
    """Fly at max speed to the hover point, hover, fly at max speed to the end.

    Parameters
    ----------
    scenario : Scenario
    n_intervals : int, optional
        Sample the plan on this many uniform intervals (each a chord of the exact path, so
        still within the speed limit). By default the exact plan with 3 segments.
    hover_point : array_like, optional
        Where to hover; default x*, or, when x* cannot be visited in time, the best point
        of C inside the reachable ellipse ``|p - start| + |p - end| <= max_speed * T``.
        A given point must itself be reachable.
    optimum : StaticOptimum, optional
        A precomputed static optimum, to avoid recomputing it.
    """
    if hover_point is None:
        point = default_hover_point(scenario, optimum)
    else:
        point = np.asarray(hover_point, dtype=float)
    try:
        return tour_trajectory(scenario, [point], n_intervals=n_intervals)
    except ValidationError as err:
        raise ValidationError("hover_point", err.rule, point.tolist()) from None


def tour_trajectory(
    scenario: Scenario,
    stops: Sequence[np.ndarray],
    hover_times: Sequence[float] | None = None,
    *,
    n_intervals: int | None = None,
) -> Trajectory:
    """Visit ``stops`` in order at max speed, hovering at each, then fly to the end.

    Parameters
    ----------
    scenario : Scenario
    stops : sequence of points
        Where to hover, in order.
    hover_times : sequence of float, optional
        Hover duration at each stop; by default the spare time is shared equally. Their
        sum must not exceed the spare time ``T - tour length / V``.
    n_intervals : int, optional
        Sample on this many uniform intervals (chords: still within the speed limit).

    Raises
    ------
    ValidationError
        If the tour is longer than the UAV can fly within the horizon.
    """
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    nodes = [scenario.start, *[np.asarray(p, dtype=float) for p in stops], scenario.end]
    # A leg shorter than this is rounding-sized: its duration would be lost in the clock's
    # ulps, so such a stop is snapped onto its neighbour (it moves by < 1e-6 of the reach).
    sliver = 1e-6 * speed * horizon
    for i in range(1, len(nodes) - 1):
        if np.linalg.norm(nodes[i] - nodes[i - 1]) < sliver:
            nodes[i] = nodes[i - 1]
        elif np.linalg.norm(nodes[-1] - nodes[i]) < sliver:
            nodes[i] = nodes[-1]
    legs = [float(np.linalg.norm(b - a)) / speed for a, b in itertools.pairwise(nodes)]
    slack = horizon - sum(legs)
    # Far from the origin a leg's length is known only to the rounding of its end points.
    rounding = 8.0 * float(np.finfo(float).eps) * float(np.abs(np.array(nodes)).max()) \
        * len(legs) / speed
    if slack < -(1e-9 * max(1.0, horizon) + rounding):
        raise ValidationError(
            "stops", f"must be reachable within the horizon (the tour needs {sum(legs):.6g})",
            [p.tolist() for p in nodes[1:-1]],
        )
    if slack < 0:  # over by rounding only: shorten every leg to fit the horizon exactly
        legs = [leg * horizon / sum(legs) for leg in legs]
    slack = max(slack, 0.0)
    # Give each flight leg a few ulps of the spare time so that rounding in the running
    # clock can never make a leg (however short, however late) faster than V.
    pad = 4.0 * float(np.spacing(horizon))
    flights = sum(1 for leg in legs if leg > 0)
    if slack >= pad * flights:
        legs = [leg + pad if leg > 0 else leg for leg in legs]
        slack -= pad * flights
    if hover_times is None:
        hover_times = [slack / max(len(stops), 1)] * len(stops)
    hover_times = [float(h) for h in hover_times]
    if (len(hover_times) != len(stops) or min(hover_times, default=0.0) < 0
            or sum(hover_times) > slack * (1 + 1e-12) + 1e-12):
        raise ValidationError("hover_times", f"must be {len(stops)} values >= 0 summing to <= "
                              f"{slack:.6g}", list(hover_times))
    if sum(hover_times) > slack:  # within rounding of the spare time: trim to fit exactly
        hover_times = [h * slack / sum(hover_times) for h in hover_times]
    # Breakpoints of the exact plan; zero-length pieces are dropped (times must increase).
    times, points = [0.0], [scenario.start]
    clock = 0.0
    for leg, stop, hover in zip(legs, nodes[1:], [*hover_times, 0.0], strict=True):
        for duration in (leg, hover):
            clock += duration
            if clock > times[-1]:
                times.append(clock)
                points.append(stop)
            else:
                points[-1] = stop
    # Spare time not spent hovering is spent at the end point.
    if horizon > times[-1]:
        times.append(horizon)
        points.append(scenario.end)
    times[-1] = horizon
    points[-1] = scenario.end
    exact = Trajectory(np.array(times), np.array(points))
    plan = exact if n_intervals is None else exact.resample(n_intervals)
    if has_airspace(scenario) and not plan_admissible(scenario, plan.waypoints):
        return _airspace_tour(scenario, stops, hover_times, n_intervals)
    return plan


def _airspace_tour(scenario: Scenario, stops: Sequence[np.ndarray],
                   hover_times: Sequence[float] | None, n_intervals: int | None) -> Trajectory:
    """The tour along shortest admissible routes (grid plan if asked and possible)."""
    plan = None
    if n_intervals is not None and n_intervals > 1:
        plan = grid_tour(scenario, n_intervals, stops, hover_times)
    if plan is None:
        plan = exact_tour(scenario, stops, hover_times)
    if plan is None:
        raise ValidationError("stops", "must be reachable within the horizon along "
                              "admissible paths (around the no-fly zones, inside the area)",
                              [np.asarray(p).tolist() for p in stops])
    return plan


@dataclass(frozen=True)
class BaselineOptions:
    """Options of ``straight`` and ``flyhover``.

    Attributes
    ----------
    n_intervals : int or None
        Return the plan sampled on this many uniform intervals; None: the exact plan
        (``straight``: 1 segment; ``flyhover``: up to 3 segments).
    """

    n_intervals: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_intervals", check_intervals(self.n_intervals))


@register(
    "straight", BaselineOptions,
    accepts=problem_filter(constraints=AIRSPACE_KINDS, method="straight"),
    summary="constant speed along the segment start -> end",
)
def solve_straight(scenario: Scenario, options: BaselineOptions) -> Result:
    """Constant speed along the straight segment from start to end."""
    trajectory = straight_trajectory(scenario, options.n_intervals or 1)
    message = "straight line at constant speed (not optimised)"
    if has_airspace(scenario) and not plan_admissible(scenario, scenario_line(scenario)):
        message = ("the shortest admissible route around the no-fly zones at constant speed "
                   "(not optimised)")
    return make_result(
        scenario, trajectory, method="straight", status=HEURISTIC,
        message=message,
        stats={"iterations": 0},
    )


_additive_only = problem_filter(additive=True, constraints=AIRSPACE_KINDS, method="flyhover")


def _flyhover_accepts(scenario: Scenario) -> str | None:
    """Additive objectives (through x*) and max-min fairness (through the time sharing)."""
    if isinstance(scenario.objective, MaxMin):  # with zones: uavap.solvers.zone_tours
        return problem_filter(constraints=AIRSPACE_KINDS, method="flyhover")(scenario)
    reason = _additive_only(scenario)
    if reason is not None and "additive" in reason:
        return (f"flyhover needs an objective that is additive over time or max_min; "
                f"objective {scenario.objective.kind!r} is neither")
    return reason


def time_sharing_tour(
    scenario: Scenario, n_intervals: int | None = None
) -> tuple[Trajectory, TourPlan]:
    """The fly-hover tour through the time-sharing hover points (max-min's large-T plan).

    With no-fly zones or an area: the tour of :mod:`uavap.solvers.zone_tours` (hover points
    of the time sharing over the free space, shortest admissible routes between them), or
    the straight plan when no such tour fits.
    """
    if has_airspace(scenario):
        plan = plan_zone_tour(scenario)
        found = None if not plan.stops.size and not np.isfinite(plan.value) else \
            zone_tour_trajectory(scenario, plan, n_intervals)
        return (found if found is not None
                else straight_trajectory(scenario, n_intervals or 1)), plan
    plan = plan_time_sharing_tour(scenario)
    return tour_trajectory(scenario, plan.stops, plan.hover_times,
                           n_intervals=n_intervals), plan


def _solve_flyhover_max_min(scenario: Scenario, options: BaselineOptions) -> Result:
    trajectory, plan = time_sharing_tour(scenario, options.n_intervals)
    sharing = plan.sharing
    visited = plan.stops.shape[0]
    if plan.source == "straight":
        what = ("the straight line at V, waiting at an end (no tour through the "
                "time-sharing points does better)")
    else:
        what = f"a tour through {visited} point(s) of the {plan.source}"
        if plan.dropped:
            what += f" ({plan.dropped} of its {sharing.points.shape[0]} points out of time)"
    message = f"fly-hover {what}, hover times by LP (not optimised)"
    # At short horizons the straight line at constant speed can beat every tour.
    line = straight_trajectory(scenario, options.n_intervals or 1)
    line_value = scenario.objective.value(scenario, per_user_bits(scenario, line))
    source = plan.source
    # The plan's own value (on a grid, or around zones, it can differ from the prediction).
    tour_value = scenario.objective.value(scenario, per_user_bits(scenario, trajectory))
    if line_value > tour_value:
        trajectory, source = line, "straight at constant speed"
        message = ("the straight line at constant speed: no tour through the time-sharing "
                   "points does better (not optimised)")
    return make_result(
        scenario, trajectory, method="flyhover", status=HEURISTIC,
        message=message,
        stats={
            "iterations": 0,
            "plan_source": source,
            "hover_points": plan.stops.tolist(),
            "hover_times": plan.hover_times.tolist(),
            "travel_time": plan.travel_time,
            "predicted_objective": plan.value,
            "time_sharing_points": sharing.points.tolist(),
            "time_sharing_fractions": sharing.fractions.tolist(),
            "time_sharing_value": sharing.value,
        },
    )


@register(
    "flyhover", BaselineOptions,
    accepts=_flyhover_accepts,
    summary="the large-T construction: fly at V to x*, hover, fly at V to the end "
            "(max_min: a tour through the time-sharing hover points)",
)
def solve_flyhover(scenario: Scenario, options: BaselineOptions) -> Result:
    """The large-T plan: to x* at max speed, hover, to the end at max speed."""
    if isinstance(scenario.objective, MaxMin):
        return _solve_flyhover_max_min(scenario, options)
    optimum = static_optimum(scenario)
    hover = default_hover_point(scenario, optimum)
    trajectory = flyhover_trajectory(scenario, options.n_intervals, hover_point=hover)
    reached = bool(np.array_equal(hover, optimum.array))
    where = "x*" if reached else "the best reachable point (x* is out of reach)"
    hover_time, miss = _time_at(trajectory, hover)
    # Below this a hover is rounding (of the clock, and of coordinates far from the origin).
    instant = max(1e-9 * scenario.horizon, 16.0 * float(np.finfo(float).eps)
                  * float(np.abs(trajectory.waypoints).max()) / scenario.uav.max_speed)
    hover_time = hover_time if hover_time > instant else 0.0
    return make_result(
        scenario, trajectory, method="flyhover", status=HEURISTIC,
        message=_describe_flyhover(trajectory, where, hover_time, miss, options.n_intervals),
        stats={
            "iterations": 0,
            "hover_point": [float(v) for v in hover],
            "static_optimum": list(optimum.point),
            "static_value": optimum.value,
            "reaches_static_optimum": reached and hover_time > 0,
            "hover_time": hover_time,
        },
    )


def _time_at(trajectory: Trajectory, point: np.ndarray) -> tuple[float, float]:
    """Time the plan spends at ``point`` (hover segments there) and its closest approach."""
    tol = 16.0 * float(np.finfo(float).eps) * max(1.0, float(np.abs(point).max()))
    near = np.hypot(*(trajectory.waypoints - point).T) <= tol
    hover = float(trajectory.durations[near[:-1] & near[1:]].sum())
    # Closest approach of the straight segments to the point.
    a, d = trajectory.waypoints[:-1], trajectory.steps
    sq = np.einsum("ij,ij->i", d, d)
    frac = np.clip(np.einsum("ij,ij->i", point - a, d) / np.where(sq > 0, sq, 1.0), 0.0, 1.0)
    miss = float(np.hypot(*(a + frac[:, None] * d - point).T).min())
    return hover, miss


def _describe_flyhover(trajectory: Trajectory, where: str, hover_time: float, miss: float,
                       n_intervals: int | None) -> str:
    """The message of ``flyhover``: what the returned plan does, not only what was aimed at."""
    if hover_time > 0:
        return (f"fly-hover-fly through {where}, hovering there {hover_time:.6g} of "
                f"{trajectory.horizon:.6g} (not optimised)")
    sampled = ("(the exact plan)" if n_intervals is None
               else f"sampled on {n_intervals} interval{'s' * (n_intervals != 1)}")
    if trajectory.n_segments == 1:
        return (f"fly-hover-fly {sampled}: the straight line start -> end, which misses "
                f"{where} by {miss:.3g} (use more intervals; not optimised)")
    if miss <= max(1e-9 * trajectory.length, 64.0 * float(np.finfo(float).eps)
                   * max(1.0, float(np.abs(trajectory.waypoints).max()))):
        return f"fly-hover-fly {sampled}: passes {where} without hovering (not optimised)"
    return (f"fly-hover-fly {sampled}: misses {where} by {miss:.3g} and never hovers there "
            "(use more intervals; not optimised)")
