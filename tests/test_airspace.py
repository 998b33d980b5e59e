"""No-fly zones and the area: parsing, validation, exact segment checks, shortest paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavap import solve
from uavap.analysis.static import static_optimum
from uavap.errors import ValidationError
from uavap.model.airspace import (
    Area,
    NoFlyZone,
    airspace_margins,
    parse_polygon,
    points_free,
)
from uavap.model.channel import sum_rate
from uavap.model.evaluation import check_feasibility
from uavap.model.geodesic import Airspace, exact_airspace
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory


def _scenario(constraints: list[dict], horizon: float = 12.0, start=(-4.0, 0.0),
              end=(4.0, 0.0), users=((0.0, 2.0), (1.0, -1.0))) -> Scenario:
    return Scenario.from_dict({
        "horizon": horizon,
        "uav": {"start": list(start), "end": list(end), "altitude": 1.0, "max_speed": 1.0},
        "users": [{"position": list(u)} for u in users],
        "constraints": constraints,
    })


CIRCLE = {"kind": "no_fly_zone", "circle": {"center": [0.0, 0.0], "radius": 1.0}}
SQUARE = {"kind": "no_fly_zone", "polygon": [[-1, -1], [1, -1], [1, 1], [-1, 1]]}


# ------------------------------------------------------------------ parsing and validation


@pytest.mark.parametrize(("table", "field", "rule"), [
    ({"kind": "no_fly_zone", "circle": {"center": [0, 0], "radius": 0}},
     "constraints[0].circle.radius", "must be > 0"),
    ({"kind": "no_fly_zone", "circle": {"center": [0, 0], "radius": -1.0}},
     "constraints[0].circle.radius", "must be > 0"),
    ({"kind": "no_fly_zone", "polygon": [[0, 0], [1, 0]]},
     "constraints[0].polygon", "at least 3 vertices"),
    ({"kind": "no_fly_zone", "polygon": [[0, 0], [2, 2], [2, 0], [0, 2]]},
     "constraints[0].polygon", "simple"),
    ({"kind": "no_fly_zone", "polygon": [[0, 0], [1, 0], [float("nan"), 1]]},
     "constraints[0].polygon[2][0]", "finite"),
    ({"kind": "no_fly_zone", "polygon": [[0, 0], [1, 0], [2, 0]]},
     "constraints[0].polygon", "simple"),
    ({"kind": "no_fly_zone"}, "constraints[0]", "exactly one of"),
    ({"kind": "no_fly_zone", "circle": {"center": [0, 0], "radius": 1}, "polygon": [[0, 0]]},
     "constraints[0]", "exactly one of"),
    ({"kind": "no_fly_zone", "circle": {"centre": [0, 0], "radius": 1}},
     "constraints[0].circle.centre", "not a known field"),
    ({"kind": "area", "box": [[1, 1], [0, 0]]}, "constraints[0].box", "xmin < xmax"),
    ({"kind": "no_fly_zone", "circle": {"center": [1e15, 0], "radius": 1}},
     "constraints[0].circle", "within 1e+10 altitudes"),
    ({"kind": "no_fly_zone", "polygon": [[0, 0], [1e200, 0], [0, 1e200]]},
     "constraints[0].polygon[1]", "at most 1e+100"),
])
def test_bad_tables_name_the_field_and_the_rule(table, field, rule) -> None:
    with pytest.raises(ValidationError) as info:
        _scenario([table], start=(-4.0, 3.0), end=(4.0, 3.0))
    assert info.value.field == field
    assert rule in info.value.rule


def test_start_and_end_must_be_outside_every_zone_and_inside_the_area() -> None:
    with pytest.raises(ValidationError) as info:
        _scenario([CIRCLE], start=(0.5, 0.0))
    assert info.value.field == "uav.start" and "no_fly_zone" in info.value.rule
    with pytest.raises(ValidationError) as info:
        _scenario([{"kind": "area", "box": [[-3, -3], [3, 3]]}])
    assert info.value.field == "uav.start" and "area" in info.value.rule
    # On the border is allowed.
    _scenario([CIRCLE], start=(-1.0, 0.0))


def test_the_horizon_must_allow_the_shortest_admissible_path() -> None:
    d, r = 4.0, 1.0
    shortest = 2 * math.sqrt(d * d - r * r) + r * (math.pi - 2 * math.acos(r / d))
    with pytest.raises(ValidationError) as info:
        _scenario([CIRCLE], horizon=8.2)
    assert info.value.field == "horizon"
    assert f"{shortest:.6g}" in info.value.rule  # the length and (V = 1) the horizon
    sc = _scenario([CIRCLE], horizon=shortest * 1.0001)
    assert sc.min_horizon == pytest.approx(shortest, rel=1e-12)


def test_zones_enclosing_the_start_are_refused() -> None:
    ring = [{"kind": "no_fly_zone", "polygon": [[-6, -2], [-2, -2], [-2, 2], [-6, 2],
                                                 [-6, 1.5], [-2.5, 1.5], [-2.5, -1.5],
                                                 [-5.5, -1.5], [-5.5, 1.5], [-6, 1.5]]}]
    with pytest.raises(ValidationError):  # not simple (a repeated vertex)
        _scenario(ring)
    walls = [{"kind": "area", "box": [[-5, -5], [5, 5]]},
             {"kind": "no_fly_zone", "polygon": [[-1, -6], [1, -6], [1, 6], [-1, 6]]}]
    with pytest.raises(ValidationError) as info:
        _scenario(walls, horizon=100.0)
    assert "no admissible path" in info.value.rule


def test_round_trip_and_one_area_only() -> None:
    sc = _scenario([CIRCLE, SQUARE | {"name": "tower"},
                    {"kind": "area", "polygon": [[-6, -6], [6, -6], [6, 6], [-6, 6]]}],
                   horizon=20.0, start=(-4.0, 3.0), end=(4.0, 3.0))
    assert Scenario.from_dict(sc.to_dict()) == sc
    assert sc.constraints[1].name == "no_fly_zone tower"
    with pytest.raises(ValidationError) as info:
        _scenario([{"kind": "area", "box": [[-9, -9], [9, 9]]},
                   {"kind": "area", "box": [[-8, -8], [8, 8]]}])
    assert "at most one" in info.value.rule


def test_clockwise_polygons_are_stored_counter_clockwise() -> None:
    poly = parse_polygon([[0, 0], [0, 1], [1, 1], [1, 0]], "p")
    x, y = poly.array.T
    assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


# ------------------------------------------------------------------ exact segment checks


def test_circle_margin_is_the_distance_of_the_chord() -> None:
    sc = _scenario([CIRCLE], start=(-4.0, 3.0), end=(4.0, 3.0))
    zone = sc.constraints[0]
    assert isinstance(zone, NoFlyZone)
    rng = np.random.default_rng(1)
    a, b = rng.uniform(-3, 3, (200, 2)), rng.uniform(-3, 3, (200, 2))
    margins = airspace_margins(sc, a, b)
    # Reference: the distance of 20001 points of each segment to the centre.
    t = np.linspace(0.0, 1.0, 20001)[:, None, None]
    points = a[None] + t * (b - a)[None]
    reference = np.hypot(points[..., 0], points[..., 1]).min(axis=0) - 1.0
    assert np.allclose(margins, reference, atol=1e-7)


def test_a_chord_between_two_free_waypoints_can_cut_a_zone() -> None:
    sc = _scenario([SQUARE], horizon=12.0, start=(-4.0, 3.0), end=(4.0, 3.0))
    plan = Trajectory.uniform(np.array([[-4, 3], [-2, 0], [2, 0.5], [4, 3]]), 12.0)
    report = check_feasibility(sc, plan)
    assert not report.feasible
    check = next(c for c in report.checks if c.name.startswith("no_fly_zone"))
    assert check.violating == (1,)
    assert check.worst_margin < -0.4  # the middle segment reaches ~0.5 deep
    assert "no_fly_zone" in report.summary()


def test_the_border_is_allowed_and_a_hair_inside_is_not() -> None:
    sc = _scenario([SQUARE], horizon=12.0, start=(-4.0, 3.0), end=(4.0, 3.0))
    along = np.array([[-1.0, 1.0], [1.0, 1.0]])
    assert airspace_margins(sc, along[:1], along[1:])[0] >= 0
    inside = along - [0.0, 1e-6]
    assert airspace_margins(sc, inside[:1], inside[1:])[0] < -1e-9
    # A hover on a corner.
    assert points_free(sc, np.array([[1.0, 1.0]]))[0]


def test_non_convex_area_and_zone() -> None:
    ell = [[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]]
    sc = _scenario([{"kind": "area", "polygon": ell}], horizon=20.0,
                   start=(3.5, 0.5), end=(0.5, 3.5))
    area = sc.constraints[0]
    assert isinstance(area, Area) and not area.shape.convex
    cut = airspace_margins(sc, np.array([[3.5, 0.5]]), np.array([[0.5, 3.5]]))[0]
    # The straight line leaves the L through its notch, 1 deep at (2, 2) (margins are in
    # units of the area's scale, its largest coordinate 4).
    assert cut * area.shape.scale == pytest.approx(-1.0, abs=0.02)
    corner = airspace_margins(sc, np.array([[3.5, 0.5]]), np.array([[1.0, 1.0]]))[0]
    assert corner >= 0
    route = exact_airspace(sc).shortest_route(sc.start, sc.end)
    expected = 2 * math.hypot(2.5, 0.5)  # via the reflex corner (1, 1)
    assert route.length == pytest.approx(expected, rel=1e-12)
    parts = area.shape.convex_parts
    assert all(p.convex for p in parts)
    assert sum(p.shape.area for p in parts) == pytest.approx(area.shape.shape.area)


# ------------------------------------------------------------------ shortest admissible paths


@pytest.mark.parametrize(("d", "r"), [(4.0, 1.0), (2.0, 1.5), (10.0, 0.1)])
def test_shortest_path_around_a_circle_has_the_closed_form(d: float, r: float) -> None:
    sc = _scenario([{"kind": "no_fly_zone", "circle": {"center": [0, 0], "radius": r}}],
                   horizon=4 * d, start=(-d, 0.0), end=(d, 0.0))
    route = exact_airspace(sc).shortest_route(sc.start, sc.end)
    expected = 2 * math.sqrt(d * d - r * r) + r * (math.pi - 2 * math.acos(r / d))
    assert route.length == pytest.approx(expected, rel=1e-12)
    line = route.polyline()
    assert (airspace_margins(sc, line[:-1], line[1:]) >= -1e-12).all()


def test_shortest_path_around_a_square_and_between_two_circles() -> None:
    sc = _scenario([SQUARE], horizon=20.0, start=(-2.0, 0.0), end=(2.0, 0.0))
    assert exact_airspace(sc).shortest_length(sc.start, sc.end) == pytest.approx(
        2 + 2 * math.sqrt(2), rel=1e-12)
    # Two equal circles side by side: the path runs along their common outer tangent.
    two = _scenario([{"kind": "no_fly_zone", "circle": {"center": [-1.5, 0], "radius": 1}},
                     {"kind": "no_fly_zone", "circle": {"center": [1.5, 0], "radius": 1}}],
                    horizon=40.0, start=(-2.5, 0.0), end=(2.5, 0.0))
    # From the border point (-2.5, 0): a quarter arc, the tangent of length 3, a quarter arc.
    assert exact_airspace(two).shortest_length(two.start, two.end) == pytest.approx(
        math.pi + 3.0, rel=1e-12)


def test_inflated_airspace_contains_the_exact_one() -> None:
    sc = _scenario([CIRCLE, {"kind": "no_fly_zone", "polygon": [[2, 2], [3, 2], [3, 3]]}],
                   horizon=20.0, start=(-4.0, 3.0), end=(4.0, -3.0))
    inflated = Airspace(sc, 0.5)
    rng = np.random.default_rng(0)
    points = rng.uniform(-4, 4, (4000, 2))
    free_inflated = inflated.points_free(points)
    assert np.all(points_free(sc, points[free_inflated]))


# ------------------------------------------------------------------ optimum and baselines


def test_static_optimum_over_the_free_space_lies_on_the_zone_border() -> None:
    users = ((0.0, 0.0), (0.3, 0.2))
    free = _scenario([], users=users, start=(-4.0, 3.0), end=(4.0, 3.0))
    x_star = np.asarray(static_optimum(free).point)
    zone = {"kind": "no_fly_zone", "circle": {"center": x_star.tolist(), "radius": 0.7}}
    sc = _scenario([zone], users=users, start=(-4.0, 3.0), end=(4.0, 3.0))
    optimum = static_optimum(sc)
    point = np.asarray(optimum.point)
    assert np.linalg.norm(point - x_star) == pytest.approx(0.7, abs=1e-12)
    theta = np.linspace(0, 2 * np.pi, 100001)
    ring = x_star + 0.7 * np.column_stack([np.cos(theta), np.sin(theta)])
    assert optimum.value >= sum_rate(sc, ring).max() * (1 - 1e-12)


def test_baselines_are_admissible_exactly() -> None:
    sc = _scenario([CIRCLE, {"kind": "no_fly_zone", "polygon": [[1.5, 1], [3, 1], [2, 2.5]]},
                    {"kind": "area", "box": [[-5, -3], [5, 4]]}], horizon=14.0)
    for method in ("straight", "flyhover"):
        for options in ({}, {"n_intervals": 60}):
            result = solve(sc, method, options)
            assert result.feasibility.feasible, (method, options, result.message)
            assert result.success
    line = solve(sc, "straight")
    assert "admissible route" in line.message
    speeds = line.trajectory.step_lengths / line.trajectory.durations
    assert np.allclose(speeds, speeds[0], rtol=1e-9)  # constant speed along the route


def test_a_plan_through_a_zone_is_no_success() -> None:
    from uavap.result import HEURISTIC, INFEASIBLE, make_result

    sc = _scenario([CIRCLE], horizon=14.0)
    plan = Trajectory.uniform(np.array([sc.start, sc.end]), sc.horizon)
    result = make_result(sc, plan, method="straight", status=HEURISTIC)
    assert result.status == INFEASIBLE and not result.success


# ------------------------------------------------------------------ sizes (issue 20)


def test_too_many_zones_are_refused_quickly():
    import time

    zones = [{"kind": "no_fly_zone", "circle": {"center": [-3.0 + 0.09 * i, 3.0],
                                                 "radius": 0.03}} for i in range(65)]
    started = time.perf_counter()
    with pytest.raises(ValidationError, match="at most 64 no-fly zones"):
        _scenario(zones)
    assert time.perf_counter() - started < 2.0


def test_too_many_polygon_vertices_are_refused():
    ring = [[0.5 * math.cos(2 * math.pi * i / 501), 3 + 0.5 * math.sin(2 * math.pi * i / 501)]
            for i in range(501)]
    with pytest.raises(ValidationError, match="at most 500 polygon vertices"):
        _scenario([{"kind": "no_fly_zone", "polygon": ring}])


def test_the_fast_segment_test_agrees_with_the_margins():
    # Airspace.segments_free answers without measuring depths; it must agree with the
    # margins on random segments around a circle, a square and a non-convex polygon.
    sc = _scenario([CIRCLE, {"kind": "no_fly_zone",
                             "polygon": [[2, 1], [3, 1], [3, 3], [2.5, 2], [2, 3]]}])
    space = exact_airspace(sc)
    rng = np.random.default_rng(5)
    a, b = rng.uniform(-3, 4, (4000, 2)), rng.uniform(-3, 4, (4000, 2))
    fast = space.segments_free(a, b)
    slow = space.segment_margins(a, b) >= -space.tol
    assert np.array_equal(fast, slow) and 100 < fast.sum() < 3900
