"""Rigorous bounds of the fair objectives: max-min, capped sum, proportional fairness,
and the certified lower bound of the minimum mission time."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import make_scenario
from uavap import Channel, Scenario, Uav, User, solve
from uavap.analysis.bounds import (
    max_min_upper_bound,
    max_over_ellipse,
    min_time_lower_bound,
    objective_upper_bound,
    per_user_bits_bound,
)
from uavap.analysis.timesharing import time_sharing
from uavap.model.channel import sum_rate
from uavap.model.evaluation import per_user_bits
from uavap.model.objective import MaxMin
from uavap.model.trajectory import Trajectory


@pytest.fixture(scope="module")
def max_min_24(default_scenario):
    return default_scenario.with_objective("max_min")


def test_max_min_bound_on_the_default_scenario(max_min_24):
    # Measured at T = 24: bound 5.7280 (per-user lens 14.0149, cells 7.8783, lens at the
    # relaxation's weights 5.7280); auto 5.1945, nlp 5.1945, flyhover's tour 5.1558: the
    # gap of auto is 9.3 % (it was 63 % with the per-user bound alone).
    bound = max_min_upper_bound(max_min_24)
    assert bound.value == pytest.approx(5.72797, abs=1e-4)
    assert bound.per_user == pytest.approx(14.01485, abs=1e-4)
    assert bound.cells == pytest.approx(24 * time_sharing(max_min_24).value, rel=1e-6)
    assert bound.value == min(bound.per_user, bound.cells, bound.lens)
    assert bound.dual.sum() == pytest.approx(1.0)
    assert objective_upper_bound(max_min_24) == bound.value
    result = solve(max_min_24, "nlp")
    assert result.upper_bound == bound.value
    assert result.objective <= bound.value
    assert result.gap < 0.1


@st.composite
def small_scenarios(draw):
    k = draw(st.integers(1, 4))
    width = draw(st.floats(2.0, 10.0))
    users = [User((draw(st.floats(0, width)), draw(st.floats(0, width))),
                  weight=draw(st.floats(0.2, 2.0)), power=draw(st.floats(0.3, 5.0)))
             for _ in range(k)]
    start = (draw(st.floats(0, width)), draw(st.floats(0, width)))
    end = (draw(st.floats(0, width)), draw(st.floats(0, width)))
    speed = draw(st.floats(0.5, 2.0))
    distance = math.dist(start, end)
    horizon = max(distance / speed, 1.0) * draw(st.floats(1.0, 3.0))
    return Scenario(users, Channel(1.0, draw(st.floats(2.0, 4.0))),
                    Uav(start, end, draw(st.floats(0.5, 2.0)), speed), horizon,
                    objective=MaxMin())


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_scenarios())
def test_max_min_bound_dominates_plans_on_random_scenarios(scenario):
    bound = max_min_upper_bound(scenario)
    assert bound.value <= bound.per_user
    for method, options in (("flyhover", None), ("straight", None),
                            ("nlp", {"n_intervals": 20})):
        result = solve(scenario, method, options)
        assert result.objective <= bound.value * (1 + 1e-9), method


def test_max_over_ellipse_is_an_upper_bound_and_tight(default_scenario):
    s = default_scenario.with_horizon(12.0)  # x* is out of reach: the maximum is on the rim
    value = max_over_ellipse(s)
    reach = s.uav.max_speed * s.horizon
    rng = np.random.default_rng(0)
    centre = (s.start + s.end) / 2
    points = centre + rng.uniform(-reach / 2, reach / 2, (200_000, 2))
    inside = (np.linalg.norm(points - s.start, axis=1)
              + np.linalg.norm(points - s.end, axis=1)) <= reach
    sampled = float(np.max(sum_rate(s, points[inside])))
    assert sampled <= value <= sampled * (1 + 1e-3)
    # A long horizon: the maximum is C* itself.
    assert max_over_ellipse(default_scenario) == pytest.approx(1.8970480768833984, rel=1e-6)


def test_the_bound_of_max_min_tends_to_the_time_sharing_value(default_scenario):
    # UB(T) / T from below the time-sharing value: travel costs a bounded time.
    s = default_scenario.with_objective("max_min")
    value = time_sharing(s).value
    ratios = [max_min_upper_bound(s.with_horizon(T)).value / (T * value) for T in (24, 50, 200)]
    assert ratios == sorted(ratios) and ratios[-1] < 1.0
    assert ratios[-1] > 0.96  # measured 0.7274, 0.8701, 0.9684


def test_capped_sum_and_proportional_fair_use_the_per_user_bounds(default_scenario):
    users = tuple(dataclasses.replace(u, demand=d)
                  for u, d in zip(default_scenario.users, [4, 30, 4, 30, 4], strict=True))
    s = dataclasses.replace(default_scenario, users=users)
    per_user = per_user_bits_bound(s)
    capped = s.with_objective("capped_sum")
    assert objective_upper_bound(capped) == pytest.approx(
        float(s.weights @ np.minimum(per_user, s.demands)), rel=1e-15)
    fair = s.with_objective("proportional_fair")
    assert objective_upper_bound(fair) == pytest.approx(
        float(s.weights @ np.log(per_user)), rel=1e-15)


def _demand_scenario(default_scenario, demand: float) -> Scenario:
    users = tuple(dataclasses.replace(u, demand=demand) for u in default_scenario.users)
    return dataclasses.replace(default_scenario, users=users).with_objective("min_time")


def test_min_time_lower_bound_is_certified(default_scenario):
    s = _demand_scenario(default_scenario, 5.0)
    low = min_time_lower_bound(s)
    # Measured: 21.787; the demands cannot be met before it ...
    assert low == pytest.approx(21.787, abs=0.05)
    demand_max_min = s.with_objective({"kind": "max_min", "shares": "demand"})
    assert max_min_upper_bound(demand_max_min.with_horizon(low)).value < 1.0
    # ... and a plan meets them at T = 24: the time-sharing tour reaches 1.0312 (the NLP
    # 1.0371, auto 1.0389).
    result = solve(demand_max_min.with_horizon(24.0), "flyhover")
    assert result.objective >= 1.0
    assert low < 24.0


def test_min_time_lower_bound_trivial_cases():
    # One user straight above the segment: b <= T R(0) gives T >= D / R(0).
    s = make_scenario([(1.0, 0.0)], start=(0.0, 0.0), end=(2.0, 0.0), horizon=5.0)
    s = dataclasses.replace(s, users=(dataclasses.replace(s.users[0], demand=10.0),))
    low = min_time_lower_bound(s.with_objective("min_time"))
    assert low >= 10.0 / math.log2(2.0) * (1 - 1e-9)  # R(0) = log2(1 + 1) = 1
    # The optimum flies to the user at V, hovers until the demand is met and flies on:
    # T* = 2 + 10 - (bits of the two legs).
    legs = per_user_bits(s, Trajectory(np.array([0.0, 1.0, 2.0]),
                                       np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])))[0]
    optimum = 2.0 + 10.0 - legs
    assert low <= optimum < low * (1 + 2e-3)  # measured 10.3302 against 10.3394
    # A tiny demand: the shortest horizon |end - start| / V.
    tiny = dataclasses.replace(s, users=(dataclasses.replace(s.users[0], demand=1e-6),))
    assert min_time_lower_bound(tiny) == pytest.approx(2.0, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(
    ["max_min", "proportional_fair", "capped_sum"]), with_multipliers=st.booleans())
def test_the_linear_majorant_lies_above_the_objective(default_scenario, seed, kind,
                                                      with_multipliers):
    """value(b) <= a + c . b for every b >= 0, whatever the bits and multipliers it is built at."""
    rng = np.random.default_rng(seed)
    k = default_scenario.n_users
    users = tuple(dataclasses.replace(u, demand=float(d), weight=float(w)) for u, d, w in zip(
        default_scenario.users, rng.uniform(0.5, 5, k), rng.choice([0.0, 0.5, 1, 2], k),
        strict=True))
    if not any(u.weight > 0 for u in users):
        users = (dataclasses.replace(users[0], weight=1.0), *users[1:])
    sc = dataclasses.replace(default_scenario, users=users).with_objective(kind)
    objective = sc.objective
    at = rng.uniform(0.1, 6, k)
    served = int(np.sum(sc.weights > 0))
    extra = None
    if with_multipliers:
        extra = rng.uniform(-0.1, 1, served if kind == "max_min" else 2 * served)
    plane = objective.linear_majorant(sc, at, extra)
    assert plane is not None
    constant, weights = plane
    assert np.all(weights >= 0) and np.all(weights[sc.weights == 0] == 0)
    for b in (at, *rng.uniform(0.01, 8, (200, k)), np.full(k, 1e-3), at * 10):
        assert objective.value(sc, b) <= constant + weights @ b + 1e-9 * (1 + abs(constant))
    if kind == "proportional_fair":  # the tangent plane touches at its point
        assert constant + weights @ at == pytest.approx(objective.value(sc, at), rel=1e-12)


def test_linear_majorant_edge_cases(default_scenario):
    k = default_scenario.n_users
    demands = tuple(dataclasses.replace(u, demand=2.0) for u in default_scenario.users)
    sc = dataclasses.replace(default_scenario, users=demands)
    fair = sc.with_objective("proportional_fair")
    # A served user without bits: log has no tangent plane there.
    assert fair.objective.linear_majorant(fair, np.array([1.0, 0.0, 1, 1, 1])) is None
    capped = sc.with_objective("capped_sum")
    at = np.full(k, 2.0)  # every user exactly at its demand: theta = 1/2 without multipliers
    constant, weights = capped.objective.linear_majorant(capped, at)
    assert np.allclose(weights, sc.weights / 2) and constant == pytest.approx(
        float(sc.weights @ np.full(k, 1.0)))
    # The multipliers pick theta: all on the bits rows, then all on the demand rows.
    on_bits = capped.objective.linear_majorant(capped, at, np.r_[np.ones(k), np.zeros(k)])
    assert np.allclose(on_bits[1], sc.weights) and on_bits[0] == 0.0
    on_caps = capped.objective.linear_majorant(capped, at, np.r_[np.zeros(k), np.ones(k)])
    assert np.allclose(on_caps[1], 0.0) and on_caps[0] == pytest.approx(2 * sc.weights.sum())
    # Max-min without multipliers: equal weight on the users at the minimum.
    max_min = sc.with_objective("max_min")
    constant, weights = max_min.objective.linear_majorant(max_min, np.array([1.0, 3, 1, 5, 2]))
    share = max_min.objective.share_vector(max_min)
    assert constant == 0.0 and np.allclose(weights * share, [0.5, 0, 0.5, 0, 0])


def test_auto_bounds_max_min_with_the_lattice_of_its_dual_plane(max_min_24):
    # T = 24: the lattice at the max-min bound's dual weights gives 5.7166 (5.7173 before
    # the cells' linear term used their squares; 5.7185 with first-order lens caps, 5.7288
    # with 8 rounds of them), the lens at the same weights
    # 5.7280: what remains of the gap
    # to 5.1945 is the duality gap, not the lattice.
    from uavap.solvers.lattice import supporting_lattice_bound

    answer = solve(max_min_24, "nlp")
    value, lattice, (constant, weights) = supporting_lattice_bound(answer)
    assert constant == 0.0 and weights @ max_min_24.weights == pytest.approx(1.0)
    assert value == pytest.approx(5.7166, abs=2e-4)
    assert answer.objective <= value <= answer.upper_bound
    assert lattice.value == value


def test_auto_bounds_fair_objectives_with_the_lattice_of_a_supporting_plane(default_scenario):
    # Proportional fairness at T = 24: the per-user bound alone gave 13.466 (a gap of 175 %
    # in the geometric mean of the bits); the relaxed lattice of the tangent plane at the
    # nlp answer's bits gives 8.972 (8.978 with first-order lens caps; at auto's, 8.994:
    # a gap of 12.7 %).
    from uavap.solvers.lattice import supporting_lattice_bound

    fair = default_scenario.with_objective("proportional_fair")
    plain = solve(fair, "nlp")
    assert plain.upper_bound == pytest.approx(13.4662, abs=1e-3)
    value, _, (constant, weights) = supporting_lattice_bound(plain)
    assert plain.objective <= value < plain.upper_bound
    assert value == pytest.approx(8.972, abs=1e-3)
    # Rigorous: above every plan (each plan's bits lie under the same plane).
    for method, options in (("straight", None), ("sca", {"n_intervals": 60}),
                            ("nlp", {"init": "straight", "n_intervals": 80})):
        other = solve(fair, method, options)
        assert other.objective <= value + 1e-9
        assert other.objective <= constant + weights @ other.per_user_bits + 1e-9
    auto = solve(fair, "auto", {"n_intervals": 60, "direct": False})  # the default solve's path
    record = auto.stats["bound"]
    assert record["method"] == "relaxed lattice, supporting plane"
    assert auto.objective <= auto.upper_bound == record["lattice"] < record["lens"]
    assert len(record["plane"]["weights"]) == fair.n_users
