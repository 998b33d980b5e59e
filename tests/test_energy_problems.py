"""Energy in the problem: energy_budget, energy_efficiency, min_energy, seeds and refusals."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from conftest import ROOT
from uavap import solve
from uavap.errors import UnsupportedProblemError, ValidationError
from uavap.io import load_scenario
from uavap.model import Scenario
from uavap.model.energy import realise_slow_segments, trajectory_energy
from uavap.model.energy_problems import EnergyBudget, scenario_cheapest_flight
from uavap.model.trajectory import Trajectory
from uavap.result import make_result
from uavap.solvers import get_method
from uavap.solvers.energy_plans import energy_seeds, loiter_plan

ENERGY_TOML = ROOT / "examples" / "scenarios" / "energy-1km.toml"
N = 120
NLP = {"n_intervals": N}


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(ENERGY_TOML)


def with_budget(scenario: Scenario, joules: float) -> Scenario:
    return replace(scenario, constraints=(EnergyBudget(joules),))


def test_budget_table_round_trip_and_validation(scenario: Scenario) -> None:
    data = copy.deepcopy(scenario.to_dict())
    data["constraints"] = [{"kind": "energy_budget", "joules": 30000.0}]
    sc = Scenario.from_dict(data)
    assert sc.constraints == (EnergyBudget(30000.0),)
    assert Scenario.from_dict(sc.to_dict()) == sc
    data["constraints"] = [{"kind": "energy_budget", "joules": -1.0}]
    with pytest.raises(ValidationError, match=r"constraints\[0\].joules.*> 0"):
        Scenario.from_dict(data)
    data["constraints"] = [{"kind": "energy_budget", "joule": 1.0}]
    with pytest.raises(ValidationError, match=r"constraints\[0\].joule\b"):
        Scenario.from_dict(data)
    # the horizon check: below the cheapest admissible flight, with the minimum named
    least = scenario_cheapest_flight(scenario).energy
    data["constraints"] = [{"kind": "energy_budget", "joules": 0.99 * least}]
    with pytest.raises(ValidationError, match=rf"must be >= {least:.6g} J"):
        Scenario.from_dict(data)
    # a budget needs a propulsion model
    plain = load_scenario(ROOT / "examples" / "scenarios" / "urban-1km.toml").to_dict()
    plain["constraints"] = [{"kind": "energy_budget", "joules": 30000.0}]
    with pytest.raises(ValidationError, match=r"uav.propulsion.*required"):
        Scenario.from_dict(plain)


def test_budget_margin_is_exact(scenario: Scenario) -> None:
    plan = loiter_plan(scenario, (500.0, 500.0), 30.0, 0.0)
    energy = trajectory_energy(scenario.propulsion, plan)
    inside = make_result(with_budget(scenario, energy * (1 + 1e-12)), plan, method="x",
                         status="heuristic")
    outside = make_result(with_budget(scenario, energy * (1 - 1e-6)), plan, method="x",
                          status="heuristic")
    assert inside.feasibility.feasible and inside.success
    assert not outside.feasibility.feasible and not outside.success
    assert "energy_budget violated" in outside.feasibility.summary()


def test_methods_that_cannot_honour_a_budget_refuse(scenario: Scenario) -> None:
    sc = with_budget(scenario, 30000.0)
    for method in ("flyhover", "straight", "sca"):
        reason = get_method(method).accepts(sc)
        assert reason is not None and "energy_budget" in reason
    with pytest.raises(UnsupportedProblemError):
        solve(sc, method="sca")
    assert get_method("dp").accepts(sc) is None  # the priced DP (tests/test_dp_energy.py)
    assert get_method("nlp").accepts(sc) is None
    assert get_method("auto").accepts(sc) is None


def test_realised_slow_segments_cost_the_min_power(scenario: Scenario) -> None:
    prop = scenario.propulsion
    v_mp = prop.min_power_speed()
    plan = Trajectory(np.array([0.0, 10.0, 20.0, 30.0]),
                      np.array([[0.0, 0.0], [0.0, 0.0], [50.0, 0.0], [350.0, 0.0]]))
    out = realise_slow_segments(plan, v_mp)
    # the hover and the 5 m/s segment are flown at v_mp; the 30 m/s one is kept
    expected = 20.0 * prop.power(v_mp) + 10.0 * prop.power(30.0)
    assert trajectory_energy(prop, out) == pytest.approx(expected, rel=1e-12)
    assert out.waypoints[-1] == pytest.approx([350.0, 0.0])
    assert np.all(out.speeds >= v_mp * (1 - 1e-9))
    assert trajectory_energy(prop, out) < trajectory_energy(prop, plan)


def test_nlp_budget_sweep(scenario: Scenario) -> None:
    """Generous budget: today's answer; tighter: within budget, throughput decreasing."""
    free = solve(scenario, method="nlp", options=NLP)
    generous = solve(with_budget(scenario, 2 * free.energy_j), method="nlp", options=NLP)
    assert generous.success
    assert generous.throughput == pytest.approx(free.throughput, rel=1e-8)
    least = scenario_cheapest_flight(scenario).energy
    values = []
    for budget in (0.8 * free.energy_j, 0.7 * free.energy_j, 1.04 * least):
        result = solve(with_budget(scenario, budget), method="nlp", options=NLP)
        assert result.success, result.message
        assert result.energy_j <= budget
        values.append(result.throughput)
    assert values[0] < free.throughput
    assert values[0] > values[1] > values[2]
    # the stats report the smoothing of the parasite term and its bound
    assert result.stats["energy_smoothing_error_bound_j"] < 1e-6 * result.energy_j


def test_energy_efficiency_beats_every_seed(scenario: Scenario) -> None:
    sc = scenario.with_objective("energy_efficiency")
    result = solve(sc, method="nlp", options=NLP)
    assert result.success
    assert result.objective == pytest.approx(result.throughput / result.energy_j, rel=1e-12)
    for name, plan in energy_seeds(sc):
        seed = make_result(sc, plan, method="seed", status="heuristic")
        assert result.objective > seed.objective, name
    straight = solve(sc, method="straight")
    assert result.objective > straight.objective
    assert result.upper_bound is not None and result.upper_bound >= result.objective


def test_min_energy_meets_demands(scenario: Scenario) -> None:
    users = tuple(replace(u, demand=1050.0) for u in scenario.users)
    sc = replace(scenario, users=users).with_objective("min_energy")
    result = solve(sc, method="nlp", options=NLP)
    assert result.success, result.message
    assert np.all(result.per_user_bits >= 1050.0 * (1 - 1e-9))
    assert result.objective == pytest.approx(result.energy_j)
    assert result.upper_bound <= result.objective  # a lower bound for this minimised kind
    for name, plan in energy_seeds(sc):
        seed = make_result(sc, plan, method="seed", status="heuristic")
        if seed.success:
            assert result.objective <= seed.objective, name
    # easy demands: the cheapest admissible flight is optimal
    easy = replace(sc, users=tuple(replace(u, demand=100.0) for u in scenario.users))
    cheap = solve(easy, method="nlp", options=NLP)
    assert cheap.objective == pytest.approx(scenario_cheapest_flight(easy).energy, rel=1e-6)


def test_auto_minimises_min_energy(scenario: Scenario) -> None:
    """auto ranks a minimised objective the right way (never worse than plain nlp)."""
    users = tuple(replace(u, demand=1050.0) for u in scenario.users)
    sc = replace(scenario, users=users).with_objective("min_energy")
    options = {"n_intervals": 80, "coarse_intervals": 40, "dp": False, "max_tour_stops": 0,
               "max_hover_seeds": 1}
    auto = solve(sc, method="auto", options=options)
    plain = solve(sc, method="nlp", options={"n_intervals": 80})
    assert auto.success and plain.success
    assert auto.objective <= plain.objective * (1 + 1e-9)
    assert any(c["seed"].startswith("energy:") for c in auto.stats["candidates"])


def test_normalise_refuses_propulsion(scenario: Scenario) -> None:
    from uavap.model.units import normalise

    with pytest.raises(ValueError, match="propulsion"):
        normalise(scenario)


def test_auto_honours_a_budget(scenario: Scenario) -> None:
    sc = with_budget(scenario, 30000.0)
    options = {"n_intervals": 80, "coarse_intervals": 40, "dp": False, "max_tour_stops": 0,
               "max_hover_seeds": 1}
    result = solve(sc, method="auto", options=options)
    assert result.success and result.energy_j <= 30000.0
    plain = solve(sc, method="nlp", options={"n_intervals": 80})
    assert result.throughput >= plain.throughput * (1 - 1e-9)


def test_min_time_with_a_budget(scenario: Scenario) -> None:
    """The bisection on T survives trial horizons whose cheapest flight exceeds the budget.

    At T = 80 s the cheapest flight cruises near v_mr (about 12.6 kJ); near the shortest
    horizon it must fly near V (16.8 kJ), so a 13 kJ budget makes those trials invalid.
    """
    users = tuple(replace(u, demand=150.0) for u in scenario.users)
    sc = replace(scenario, users=users, horizon=80.0,
                 constraints=(EnergyBudget(13000.0),)).with_objective("min_time")
    result = solve(sc, method="nlp", options={"n_intervals": 40})
    assert result.success, result.message
    assert result.energy_j <= 13000.0
    assert np.all(result.per_user_bits >= 150.0 * (1 - 1e-9))
    assert any("energy" in str(s.get("status")) or not s["success"]
               for s in result.stats["solves"])
