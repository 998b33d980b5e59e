"""Constructed plans: straight and fly-hover-fly, the reachable optimum, the upper bound T*C*."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from conftest import make_scenario, scenarios
from uavap.analysis.static import reachable_optimum, static_optimum
from uavap.errors import ValidationError
from uavap.model.channel import sum_rate
from uavap.model.evaluation import check_feasibility, throughput
from uavap.model.trajectory import Trajectory
from uavap.solvers import solve
from uavap.solvers.baselines import (
    MAX_INTERVALS,
    MIN_INTERVALS,
    BaselineOptions,
    default_hover_point,
    default_n_intervals,
    flyhover_trajectory,
    solve_flyhover,
    solve_straight,
    straight_trajectory,
)

# The method functions themselves (no upper bound attached: that is tested elsewhere and
# would dominate the run time of the hypothesis tests).
BASELINES = {"straight": solve_straight, "flyhover": solve_flyhover}


def in_ellipse(s, p, slack: float = 1e-12) -> bool:
    reach = s.uav.max_speed * s.horizon
    d = np.linalg.norm(p - s.start) + np.linalg.norm(p - s.end)
    return bool(d <= reach * (1 + slack) + 1e-12)


def ellipse_samples(s, n_boundary: int = 20000, n_interior: int = 60) -> np.ndarray:
    """Dense points of the reachable ellipse: its boundary and an interior polar grid."""
    start, end = s.start, s.end
    a = s.uav.max_speed * s.horizon / 2
    c = np.linalg.norm(end - start) / 2
    b = math.sqrt(max(a * a - c * c, 0.0))
    axis = (end - start) / (2 * c) if c > 0 else np.array([1.0, 0.0])
    normal = np.array([-axis[1], axis[0]])
    centre = (start + end) / 2
    th = np.linspace(0, 2 * np.pi, n_boundary, endpoint=False)
    rho = np.linspace(0, 1, n_interior)[:, None]
    th_i = np.linspace(0, 2 * np.pi, 4 * n_interior, endpoint=False)[None, :]
    pts = [
        centre + np.outer(np.cos(th), axis) * a + np.outer(np.sin(th), normal) * b,
        centre
        + (rho * np.cos(th_i)).reshape(-1, 1) * a * axis
        + (rho * np.sin(th_i)).reshape(-1, 1) * b * normal,
    ]
    return np.vstack(pts)


# ----- straight ------------------------------------------------------------------------------


def test_straight_constant_speed(default_scenario):
    s = default_scenario
    for n in (1, 7, 40):
        tr = straight_trajectory(s, n)
        assert tr.n_segments == n
        np.testing.assert_allclose(tr.speeds, 8 * math.sqrt(2) / 24, rtol=1e-13)
        np.testing.assert_allclose(tr.durations, 24 / n, rtol=1e-13)
        np.testing.assert_array_equal(tr.waypoints[[0, -1]], [[0, 0], [8, 8]])
        assert check_feasibility(s, tr).feasible
    # Sampling does not change the throughput of a straight line.
    assert throughput(s, straight_trajectory(s, 40)) == pytest.approx(
        throughput(s, straight_trajectory(s, 1)), rel=1e-12
    )


def test_straight_result(default_scenario):
    r = solve(default_scenario, "straight")
    assert r.trajectory.n_segments == 1 and r.status == "heuristic" and r.success
    assert solve(default_scenario, "straight", {"n_intervals": 5}).trajectory.n_segments == 5


# ----- flyhover, x* reachable ------------------------------------------------------------------


def test_flyhover_reaches_x_star(default_scenario):
    s = default_scenario
    opt = static_optimum(s)
    x = opt.array
    tr = flyhover_trajectory(s)
    d_in, d_out = np.linalg.norm(x - s.start), np.linalg.norm(s.end - x)
    assert d_in + d_out < s.horizon  # V = 1
    assert tr.n_segments == 3
    np.testing.assert_allclose(tr.times, [0.0, d_in, s.horizon - d_out, s.horizon], rtol=1e-14)
    np.testing.assert_allclose(tr.waypoints, [s.start, x, x, s.end], rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.speeds, [1.0, 0.0, 1.0], rtol=1e-13, atol=1e-15)
    assert check_feasibility(s, tr).feasible
    # Throughput at least the hover part's T_hover * C*, at most T * C*.
    thr = throughput(s, tr)
    assert (s.horizon - d_in - d_out) * opt.value < thr <= s.horizon * opt.value
    # And better than flying straight.
    assert thr > throughput(s, straight_trajectory(s))


def test_flyhover_result_stats(default_scenario):
    r = solve(default_scenario, "flyhover")
    assert r.stats["reaches_static_optimum"] is True
    assert r.stats["hover_point"] == list(static_optimum(default_scenario).point)
    assert "x*" in r.message and r.success


def test_flyhover_exactly_enough_time():
    # x* = the user at (4, 3); |s-x*| + |x*-e| = 5 + 5 = 10 = V T: no hover segment.
    s = make_scenario([[4.0, 3.0]], end=(8.0, 0.0), horizon=10.0)
    tr = flyhover_trajectory(s)
    assert check_feasibility(s, tr).feasible
    assert tr.length == pytest.approx(10.0, rel=1e-9)
    assert np.min(np.linalg.norm(tr.waypoints - [4.0, 3.0], axis=1)) <= 1e-8


def test_flyhover_start_at_x_star():
    s = make_scenario([[0.0, 0.0]], end=(0.0, 0.0), horizon=5.0)
    tr = flyhover_trajectory(s)
    assert check_feasibility(s, tr).feasible
    assert throughput(s, tr) == pytest.approx(5.0 * float(sum_rate(s, np.zeros(2))), rel=1e-12)


# ----- flyhover, x* out of reach ------------------------------------------------------------


@pytest.mark.parametrize("slack", [1.0, 1.05, 1.3])
def test_flyhover_best_reachable_point(slack):
    # x* near (0, 6) is far from the segment (0,0)-(10,0).
    s = make_scenario(
        [[0.0, 6.0], [0.5, 6.5], [7.0, 2.0]], weights=[1.0, 1.0, 0.4], end=(10.0, 0.0),
        horizon=10.0 * slack,
    )
    opt = static_optimum(s)
    assert not in_ellipse(s, opt.array)
    p = default_hover_point(s, opt)
    assert in_ellipse(s, p)
    samples = ellipse_samples(s)
    best_sample = float(sum_rate(s, samples).max())
    assert float(sum_rate(s, p)) >= best_sample * (1 - 1e-9)
    tr = flyhover_trajectory(s)
    rep = check_feasibility(s, tr)
    assert rep.feasible, rep.summary()
    r = solve(s, "flyhover")
    assert r.stats["reaches_static_optimum"] is False and "out of reach" in r.message


def test_hover_point_must_be_reachable(default_scenario):
    with pytest.raises(ValidationError) as info:
        flyhover_trajectory(default_scenario, hover_point=np.array([30.0, 30.0]))
    assert info.value.field == "hover_point" and "reachable" in str(info.value)
    tr = flyhover_trajectory(default_scenario, hover_point=np.array([4.0, 4.0]), n_intervals=10)
    assert check_feasibility(default_scenario, tr).feasible


@settings(deadline=None, max_examples=30)
@given(s=scenarios(max_users=5, max_slack=1.6))
def test_reachable_optimum_is_best_in_ellipse(s):
    opt = static_optimum(s)
    best = reachable_optimum(s, opt)
    p = np.asarray(best.point)
    assert in_ellipse(s, p)
    assert best.value == pytest.approx(float(sum_rate(s, p)), rel=1e-14)
    samples = ellipse_samples(s, n_boundary=4000, n_interior=30)
    assert best.value >= float(sum_rate(s, samples).max()) * (1 - 1e-9)
    assert best.value <= opt.value * (1 + 1e-12)


# ----- feasibility of every baseline, and the bound T * C* -----------------------------------


def test_tiny_last_leg_keeps_speed_limit():
    # x* = the user, 1e-7 from start = end; T = 2: the last leg lasts 1e-7 = 5e-8 T.
    s = make_scenario([[0.0, 1e-7]], horizon=2.0)
    tr = flyhover_trajectory(s)
    rep = check_feasibility(s, tr)
    assert rep.feasible, rep.summary()


def test_reachable_point_at_the_end_focus_is_the_end():
    # T = |end - start| / V and the user beyond the end: the best reachable point is the end.
    s = make_scenario([[0.0, 2.0]], end=(0.0, 1.0), max_speed=3.0, horizon=1.0 / 3.0)
    best = reachable_optimum(s)
    assert best.point == (0.0, 1.0)
    tr = flyhover_trajectory(s)
    assert check_feasibility(s, tr).feasible, check_feasibility(s, tr).summary()



@settings(deadline=None, max_examples=40)
@given(s=scenarios(max_users=5), n=st.one_of(st.none(), st.integers(1, 120)))
def test_baselines_always_feasible(s, n):
    for method, function in BASELINES.items():
        r = function(s, BaselineOptions(n))
        rep = check_feasibility(s, r.trajectory)
        assert rep.feasible, (method, rep.summary())
        assert r.success and r.status == "heuristic"
        assert r.throughput == throughput(s, r.trajectory)
        if n is not None:
            assert r.trajectory.n_segments == n
            np.testing.assert_allclose(r.trajectory.durations, s.horizon / n, rtol=1e-9)


@settings(deadline=None, max_examples=30)
@given(s=scenarios(max_users=4, min_slack=1.0, max_slack=1.0))
def test_baselines_feasible_at_minimum_horizon(s):
    assume(s.uav.travel_distance > 1e-6)  # else the strategy draws T freely
    assert s.horizon == pytest.approx(s.min_horizon, rel=1e-12)
    for n in (None, 1, 17):
        tr = flyhover_trajectory(s, n)
        assert check_feasibility(s, tr).feasible, check_feasibility(s, tr).summary()
        assert check_feasibility(s, straight_trajectory(s, n or 1)).feasible


@st.composite
def feasible_plans(draw, s):
    """Random feasible plans: wiggly paths shrunk to fit, random speeds and hovers."""
    m = draw(st.integers(0, 6))
    fractions = np.sort(np.array(draw(st.lists(st.floats(0, 1), min_size=m, max_size=m))))
    offsets = np.array(
        draw(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=m, max_size=m))
    ).reshape(m, 2)
    base = s.start + fractions[:, None] * (s.end - s.start)
    reach = s.uav.max_speed * s.horizon
    scale = 1.0
    for _ in range(80):  # shrink the wiggles until the path fits in time
        pts = np.vstack([s.start, base + scale * offsets, s.end])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        if length <= reach:
            break
        scale *= 0.7
    else:
        pts = np.vstack([s.start, base, s.end])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    # Merge nodes closer than a sliver (a leg lasting ~an ulp of T is not a real plan).
    tiny = 1e-6 * max(reach, s.uav.altitude)
    nodes = [pts[0]]
    for q in pts[1:-1]:
        if np.linalg.norm(q - nodes[-1]) > tiny and np.linalg.norm(q - pts[-1]) > tiny:
            nodes.append(q)
    nodes.append(pts[-1])
    pts = np.array(nodes)
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    length = float(lengths.sum())
    # Travel at a random fraction of V (at least what the path needs), hover the rest.
    speed = s.uav.max_speed * draw(st.floats(0.05, 1.0))
    speed = max(speed, length / s.horizon)
    move = lengths / speed
    spare = max(s.horizon - move.sum(), 0.0)
    k = len(pts)
    shares = np.array(draw(st.lists(st.floats(0, 1), min_size=k, max_size=k))) + 1e-3
    hover = spare * shares / shares.sum()
    durations, points = [], [pts[0]]
    for i in range(k):
        if hover[i] > 1e-9 * s.horizon:
            durations.append(hover[i])
            points.append(pts[i])
        if i + 1 < k and move[i] > 1e-12 * s.horizon:
            durations.append(move[i])
            points.append(pts[i + 1])
        elif i + 1 < k:  # a rounding-sized move: fold it into the previous piece
            points[-1] = pts[i + 1]
    if not durations:  # start == end and no hover long enough: hover all the time
        durations, points = [s.horizon], [pts[0], pts[0]]
    times = np.concatenate([[0.0], np.cumsum(durations)])
    # Dropped sliver hovers leave times[-1] <= T: the last piece takes the rest (slower).
    times[-1] = s.horizon
    return Trajectory(times, np.array(points))


@settings(deadline=None, max_examples=40)
@given(data=st.data(), s=scenarios(max_users=5, max_slack=2.5))
def test_no_feasible_plan_beats_T_times_C_star(data, s):
    bound = s.horizon * static_optimum(s).value
    tr = data.draw(feasible_plans(s))
    rep = check_feasibility(s, tr)
    assert rep.max_speed_ratio <= 1 + 1e-9 and rep.feasible, rep.summary()
    assert throughput(s, tr) <= bound * (1 + 1e-9)
    for function in BASELINES.values():
        assert function(s, BaselineOptions()).throughput <= bound * (1 + 1e-9)


# ----- sampling on uniform grids -------------------------------------------------------------


@settings(deadline=None, max_examples=40)
@given(s=scenarios(max_users=4, max_slack=3.0), n=st.integers(1, 300))
def test_flyhover_sampled_keeps_speed_limit(s, n):
    tr = flyhover_trajectory(s, n)
    assert tr.n_segments == n
    assert np.all(tr.speeds <= s.uav.max_speed * (1 + 1e-9))
    rep = check_feasibility(s, tr)
    assert rep.feasible, rep.summary()
    # The samples lie on the exact plan.
    exact = flyhover_trajectory(s)
    np.testing.assert_allclose(tr.waypoints, exact.sample(tr.times), rtol=0, atol=1e-9)


def test_default_n_intervals(default_scenario):
    # 10 V T / h = 240 for the default scenario.
    assert default_n_intervals(default_scenario) == 240
    assert default_n_intervals(default_scenario.with_horizon(12.0)) == 120
    tiny = make_scenario([[0, 0]], horizon=0.1)
    assert default_n_intervals(tiny) == MIN_INTERVALS
    huge = make_scenario([[0, 0]], horizon=1e4)  # the longest reach: 1e4 altitudes
    assert default_n_intervals(huge) == MAX_INTERVALS


@pytest.mark.parametrize(
    ("value", "rule"),
    [(0, "must be >= 1"), (-3, "must be >= 1"), (2.5, "must be an integer"),
     (True, "must be an integer"), ("10", "must be an integer")],
)
def test_n_intervals_validation(default_scenario, value, rule):
    with pytest.raises(ValidationError) as info:
        solve(default_scenario, "flyhover", {"n_intervals": value})
    assert info.value.field == "n_intervals" and rule in str(info.value)
    assert str(info.value).endswith(f"got {value!r}")


def test_n_intervals_numpy_integer(default_scenario):
    r = solve(default_scenario, "straight", {"n_intervals": np.int64(3)})
    assert r.trajectory.n_segments == 3
