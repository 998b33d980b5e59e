"""Plans for max-min fairness: the time-sharing tour (flyhover), auto's seeds, large T."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from uavap import solve
from uavap.analysis.timesharing import time_sharing
from uavap.errors import UnsupportedProblemError
from uavap.model.evaluation import check_feasibility, per_user_bits
from uavap.solvers.tours import path_length, plan_time_sharing_tour, shortest_path_order


@pytest.fixture(scope="module")
def fair(default_scenario):
    return default_scenario.with_objective("max_min")


def test_shortest_path_order_is_exact_up_to_seven_points():
    rng = np.random.default_rng(5)
    start, end = np.zeros(2), np.array([5.0, 5.0])
    points = rng.uniform(0.0, 5.0, (6, 2))
    order, length = shortest_path_order(start, points, end)
    brute = min(path_length(start, points[list(p)], end)
                for p in itertools.permutations(range(6)))
    assert length == pytest.approx(brute, rel=1e-12)
    assert path_length(start, points[list(order)], end) == pytest.approx(length)
    # Beyond: nearest neighbour + 2-opt, a permutation no longer than nearest neighbour.
    many = rng.uniform(0.0, 5.0, (12, 2))
    order, length = shortest_path_order(start, many, end)
    assert sorted(order) == list(range(12))
    assert length == pytest.approx(path_length(start, many[list(order)], end))
    assert length <= path_length(start, many, end)


def test_flyhover_for_max_min_is_the_time_sharing_tour(fair, default_scenario):
    result = solve(fair, "flyhover")
    assert result.status == "heuristic"
    assert check_feasibility(fair, result.trajectory).feasible
    # Measured at T = 24: 5.1558 against 0.9065 for the sum-rate flyhover through x*.
    assert result.objective == pytest.approx(5.15578, abs=1e-4)
    sum_rate_plan = solve(default_scenario, "flyhover")
    assert per_user_bits(fair, sum_rate_plan.trajectory).min() < 0.2 * result.objective
    assert result.stats["plan_source"] == "time sharing"
    assert len(result.stats["hover_points"]) == 5
    assert result.stats["predicted_objective"] == pytest.approx(result.objective, rel=1e-9)
    assert "tour through 5 point(s) of the time sharing" in result.message
    assert result.objective <= result.upper_bound


def test_flyhover_for_max_min_at_short_horizons(fair):
    # T = 16: only some hover points fit (measured: 2 of 5, value 1.5787); T = 12: no tour
    # through them does better than the straight line at constant speed (0.8070; flying
    # it at V and waiting at an end gives 0.7824).
    for horizon, visited, value in ((16.0, 2, 1.57875), (12.0, 0, 0.80703)):
        scenario = fair.with_horizon(horizon)
        result = solve(scenario, "flyhover")
        assert check_feasibility(scenario, result.trajectory).feasible
        assert result.objective == pytest.approx(value, abs=1e-4)
        straight = solve(scenario, "straight")
        assert result.objective >= straight.objective
        if visited:
            assert f"tour through {visited} point(s)" in result.message
            assert "out of time" in result.message
        else:
            assert "straight line at constant speed" in result.message
            assert result.objective == straight.objective


def test_flyhover_tour_with_demand_shares(default_scenario):
    users = tuple(dataclasses.replace(u, demand=d)
                  for u, d in zip(default_scenario.users, [1, 3, 1, 3, 1], strict=True))
    s = dataclasses.replace(default_scenario, users=users).with_objective(
        {"kind": "max_min", "shares": "demand"}).with_horizon(60.0)
    plan = plan_time_sharing_tour(s)
    ratios = per_user_bits(s, solve(s, "flyhover").trajectory) / s.demands
    assert np.min(ratios) == pytest.approx(plan.value, rel=1e-9)
    # Measured: users 1 and 3 (demand 3) bind at 8.2621 (0.814 of T times the time-sharing
    # value; the others are served beyond their share on the way).
    assert ratios[[1, 3]] == pytest.approx([plan.value] * 2, rel=1e-6)
    assert plan.value / (60.0 * time_sharing(s).value) > 0.8


def test_flyhover_still_refuses_other_non_additive_objectives(default_scenario):
    with pytest.raises(UnsupportedProblemError, match="additive over time or max_min"):
        solve(default_scenario.with_objective("proportional_fair"), "flyhover")


def test_auto_for_max_min_is_at_least_nlp_and_the_tour_polish(fair):
    # Measured at T = 24: auto 5.19451 and plain nlp 5.19451 (from the sum-rate fly-hover
    # through x*; 5.18551 before the max-min scale used the binding users), flyhover 5.15578.
    result = solve(fair, "auto")
    seeds = {c["seed"] for c in result.stats["candidates"]}
    assert {"timeshare", "timeshare:full", "nlp"} <= seeds
    plain = solve(fair, "nlp")
    tour = solve(fair, "flyhover")
    polished = solve(fair, "nlp", {"init": tour})
    assert result.objective >= plain.objective * (1 - 1e-9)
    assert result.objective >= polished.objective * (1 - 1e-9)
    assert result.objective == pytest.approx(5.19451, abs=2e-4)
    assert result.objective <= result.upper_bound


def test_auto_is_never_worse_than_plain_nlp_for_proportional_fairness(default_scenario):
    # The case of issue 13: at T = 24 auto used to return 8.3432 against nlp's 8.3978.
    s = default_scenario.with_objective("proportional_fair")
    plain = solve(s, "nlp")
    result = solve(s, "auto")
    # From the sum-rate fly-hover start the NLP ends in one of two local optima (8.3432 or
    # 8.3978, depending on its scaling); auto finds the better one (a tour seed) either way.
    assert plain.objective == pytest.approx(8.3432, abs=1e-3) or plain.objective == (
        pytest.approx(8.39781, abs=1e-4))
    assert result.objective >= plain.objective * (1 - 1e-12)
    assert result.objective == pytest.approx(8.39781, abs=1e-4)


def test_large_horizon_max_min_approaches_the_time_sharing_value(fair):
    # At T = 200 a plan's max-min value per unit time tends to the time-sharing optimum
    # z = 0.3282626 from below, short by the travel between hover points (a constant loss,
    # the analogue of Prop. 3). Measured: the NLP at N = 400 from the time-sharing tour
    # reaches 63.053 = 0.9604 T z (loss 2.60, as at T = 100: 2.60); the tour itself 62.935
    # (0.9586); the rigorous bound 63.578 (0.9685) says no plan loses less than 2.07.
    scenario = fair.with_horizon(200.0)
    z = time_sharing(scenario).value
    tour = solve(scenario, "flyhover")
    result = solve(scenario, "nlp", {"n_intervals": 400, "init": tour})
    assert check_feasibility(scenario, result.trajectory).feasible
    ratio = result.objective / (200.0 * z)
    assert 0.958 < ratio < 1.0
    assert result.objective >= tour.objective
    assert result.upper_bound / (200.0 * z) == pytest.approx(0.9685, abs=1e-3)
    loss = 200.0 * z - result.objective
    shorter = fair.with_horizon(100.0)
    loss_100 = 100.0 * z - solve(shorter, "nlp", {"n_intervals": 200,
                                                  "init": solve(shorter, "flyhover")}).objective
    assert loss == pytest.approx(loss_100, abs=0.1)
