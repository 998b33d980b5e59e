"""Max-min fairness with no-fly zones: the time sharing over the free space, its tour, sca."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from uavap import solve
from uavap.analysis.timesharing import time_sharing
from uavap.model.airspace import airspace_margins, plan_admissible, points_free
from uavap.model.scenario import Scenario
from uavap.solvers.baselines import time_sharing_tour

USERS = ((1.5, 6.5), (2.0, 5.0), (3.0, 7.0), (6.5, 2.0), (5.0, 3.5))
POLYGONS = [
    {"kind": "no_fly_zone", "circle": {"center": [4.0, 4.0], "radius": 1.0}},
    {"kind": "no_fly_zone", "polygon": [[1, 5], [2.5, 5.5], [2.2, 7.0], [1.9, 6.0],
                                        [1.2, 7.2]]},  # non-convex
    {"kind": "area", "polygon": [[-1, -1], [9, -1], [9, 9], [4.5, 9], [4.5, 6.5],
                                 [3.5, 6.5], [3.5, 9], [-1, 9]]},  # non-convex
]
RADIUS = 0.5


def _scenario(constraints: list[dict], horizon: float) -> Scenario:
    return Scenario.from_dict({
        "horizon": horizon,
        "uav": {"start": [0.0, 0.0], "end": [8.0, 8.0]},
        "users": [{"position": list(u)} for u in USERS],
        "constraints": constraints,
        "objective": {"kind": "max_min"},
    })


def _covering() -> list[dict]:
    """A circle over the time-sharing hover point with the largest fraction."""
    point = time_sharing(_scenario([], 30.0)).points[0]
    return [{"kind": "no_fly_zone", "circle": {"center": point.tolist(), "radius": RADIUS}}]


def test_time_sharing_keeps_to_the_free_space() -> None:
    plane = time_sharing(_scenario([], 30.0))
    sc = _scenario(_covering(), 30.0)
    free = time_sharing(sc)
    assert points_free(sc, free.points).all()
    assert free.value < plane.value  # the covered point was worth something
    assert free.value >= 0.95 * plane.value
    # The zone's border replaces the covered point.
    centre = plane.points[0]
    assert np.min(np.abs(np.linalg.norm(free.points - centre, axis=1) - RADIUS)) < 1e-6
    assert free.fractions.sum() == pytest.approx(1.0)


@pytest.mark.parametrize(("zones", "horizon"), [("covering", 12.0), ("covering", 30.0),
                                                ("polygons", 30.0)])
def test_flyhover_max_min_with_zones_is_admissible_and_meets_the_time(
        zones: str, horizon: float) -> None:
    sc = _scenario(_covering() if zones == "covering" else POLYGONS, horizon)
    result = solve(sc, "flyhover")
    assert result.success and result.feasibility.feasible
    plan = result.trajectory
    assert plan_admissible(sc, plan.waypoints)
    assert airspace_margins(sc, plan.waypoints[:-1], plan.waypoints[1:]).min() >= -1e-9
    assert plan.horizon == pytest.approx(horizon, rel=1e-12)
    assert np.array_equal(plan.waypoints[0], sc.start)
    assert np.array_equal(plan.waypoints[-1], sc.end)
    assert result.objective <= result.upper_bound
    if result.stats["plan_source"] != "straight at constant speed":
        # The LP's prediction is the evaluator's value of the plan flown.
        assert result.objective == pytest.approx(result.stats["predicted_objective"], rel=1e-9)
    sampled = solve(sc, "flyhover", {"n_intervals": 90})
    assert sampled.success and sampled.feasibility.feasible
    assert sampled.trajectory.n_segments == 90


@pytest.mark.parametrize("horizon", [30.0, 60.0])
def test_a_zone_over_a_hover_point_costs_at_most_the_time_sharing_loss(horizon: float) -> None:
    # At large T the tours tend to T times the time-sharing values: the zone's tour may
    # lose against the tour without it what the free-space time sharing loses, no more.
    free_sc, zoned_sc = _scenario([], horizon), _scenario(_covering(), horizon)
    free, zoned = solve(free_sc, "flyhover"), solve(zoned_sc, "flyhover")
    loss = horizon * (time_sharing(free_sc).value - time_sharing(zoned_sc).value)
    assert loss > 0
    assert zoned.objective >= free.objective - loss
    assert zoned.objective < free.objective  # the zone is in the way
    assert zoned.stats["plan_source"] == "time sharing"


def test_auto_max_min_with_zones_is_at_least_the_tour() -> None:
    sc = _scenario(_covering(), 30.0)
    tour, _ = time_sharing_tour(sc)
    tour_value = sc.objective.value(sc, solve(sc, "flyhover").per_user_bits)
    options = {"n_intervals": 60, "max_tour_stops": 0, "max_hover_seeds": 1, "dp": False}
    auto = solve(sc, "auto", options)
    assert auto.success and auto.feasibility.feasible
    assert auto.objective >= tour_value * (1 - 1e-12)
    seeds = {c["seed"] for c in auto.stats["candidates"]}
    assert {"timeshare", "timeshare:full", "flyhover:exact"} <= seeds
    assert plan_admissible(sc, tour.waypoints)


def test_sca_max_min_with_zones_does_not_stop_at_the_first_subproblem() -> None:
    # The start hovers on the polygon's border; the conic solver's answer came back 2e-8
    # inside it, and no blend with the iterate repaired that: sca stopped after one
    # sub-problem at 0.845 (nlp: 1.235).
    sc = _scenario(POLYGONS, 20.0)
    result = solve(sc, "sca", {"n_intervals": 60})
    assert result.success and result.feasibility.feasible
    assert result.stats["airspace_active"]
    history = result.stats["objective_history"]
    assert len(history) > 3
    assert history[-1] > 1.1 * history[0]
    assert all(b >= a for a, b in itertools.pairwise(history))


def _assert_separating(part, a, b, nu, beta) -> None:
    vertices = np.asarray(part.shape.exterior.coords)
    assert np.isfinite(nu).all() and np.isfinite(beta).all()
    assert np.allclose(np.linalg.norm(nu, axis=1), 1.0)
    for i in range(a.shape[0]):
        # The row holds at both ends of the step (to rounding), the zone is on its far side.
        assert min(nu[i] @ a[i], nu[i] @ b[i]) >= beta[i] - 1e-12
        assert np.max(vertices @ nu[i]) <= beta[i] + 1e-12


def test_a_step_that_touches_a_zone_vertex_gets_a_separating_row() -> None:
    from uavap.solvers.sca.zones import _polygon_planes, convex_obstacles

    # From a vertex: 2e-16 from the zone, and shapely's shortest line is a single point
    # (a NaN row, which cvxpy 1.9 rejects).
    _, parts, _ = convex_obstacles(_scenario(POLYGONS, 20.0))
    a = np.array([[1.0000000000000002, 5.0], [0.5, 0.5]])
    b = np.array([[0.7040458937733249, 4.950896364619614], [0.6, 0.4]])
    nu, beta = _polygon_planes(parts[0], a, b)
    _assert_separating(parts[0], a, b, nu, beta)
    # Past a vertex, 7e-13 outside the square: no edge line separates the step; the step's
    # own line does.
    square = [{"kind": "no_fly_zone", "polygon": [[3, 3], [4, 3], [4, 4], [3, 4]]}]
    _, (part,), _ = convex_obstacles(_scenario(square, 20.0))
    a = np.array([[3.0, 5.0]]) + 5e-13
    b = np.array([[5.0, 3.0]]) + 5e-13
    nu, beta = _polygon_planes(part, a, b)
    _assert_separating(part, a, b, nu, beta)


def test_the_repair_puts_a_noisy_candidate_back_into_the_restriction() -> None:
    import cvxpy as cp

    from uavap.solvers.sca.zones import ZoneRestriction

    centre, radius = np.array([4.0, 2.0]), 1.0
    sc = Scenario.from_dict({
        "horizon": 12.0, "uav": {"start": [0.0, 0.0], "end": [8.0, 0.0]},
        "users": [{"position": [4.0, 2.0]}],
        "constraints": [{"kind": "no_fly_zone",
                         "circle": {"center": centre.tolist(), "radius": radius}}],
    })
    n = 12
    limit = sc.uav.max_speed * sc.horizon / n
    # Fly at V to the border point below the centre, hover there, fly on at V.
    border = centre - np.array([0.0, radius])
    out = [np.array([0.0, 0.0]) + k * (border / np.linalg.norm(border)) * limit
           for k in range(5)]
    out = [p for p in out if np.linalg.norm(p) < np.linalg.norm(border)]
    back = [sc.end + k * ((border - sc.end) / np.linalg.norm(border - sc.end)) * limit
            for k in range(5)]
    back = [p for p in back if np.linalg.norm(p - sc.end) < np.linalg.norm(border - sc.end)]
    hover = n + 1 - len(out) - len(back)
    current = np.vstack([*out, *[border] * hover, *back[::-1]])
    assert current.shape[0] == n + 1 and plan_admissible(sc, current)
    zones = ZoneRestriction(sc, n, cp.Variable((n - 1, 2)))
    zones.set_expansion(current)
    rng = np.random.default_rng(3)
    raw = current + rng.normal(scale=2e-8, size=current.shape)
    raw[len(out):len(out) + hover] += np.array([0.0, 3e-8])  # into the zone
    assert not plan_admissible(sc, raw)
    repaired, lam = zones.repair(raw, current, limit)
    assert lam == 0.0  # no blend needed: the moves are of the noise's size
    assert np.abs(repaired - raw).max() < 1e-6
    assert plan_admissible(sc, repaired)
    assert np.linalg.norm(np.diff(repaired, axis=0), axis=1).max() <= limit
