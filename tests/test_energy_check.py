"""Pontryagin's conditions with the propulsion energy in the Hamiltonian (checks.energy_costate)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavap import solve
from uavap.checks import check_result
from uavap.checks.energy_costate import optimal_speeds
from uavap.io import load_scenario
from uavap.model.energy import RotaryWing
from uavap.model.energy_problems import EnergyBudget
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import make_result

ROOT = Path(__file__).resolve().parents[1]
BUDGET = 29600.0  # J: binding (the free answer spends 42.6 kJ)
PONTRYAGIN = ("pontryagin_max_angle", "pontryagin_rms_angle", "pontryagin_speed",
              "pontryagin_hover_costate", "pontryagin_hamiltonian")


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(ROOT / "examples" / "scenarios" / "energy-1km.toml")


def budgeted(scenario: Scenario, joules: float = BUDGET) -> Scenario:
    return replace(scenario, constraints=(EnergyBudget(joules),))


def values(report) -> dict[str, float | None]:
    return {c.name: c.value for c in report.checks}


def test_power_slope_is_the_derivative() -> None:
    prop = RotaryWing()
    v = np.array([0.5, 3.0, 10.0, 18.3, 29.0])
    h = 1e-5
    numeric = (prop.power(v + h) - prop.power(v - h)) / (2 * h)
    assert np.allclose(prop.power_slope(v), numeric, rtol=1e-7, atol=1e-7)
    v_mp = prop.min_power_speed(30.0)
    assert abs(prop.power_slope(v_mp)) < 1e-5  # P'(v_mp) = 0
    assert np.all(prop.envelope_slope(np.array([0.0, 5.0, v_mp * 0.99]), v_mp) == 0.0)


def test_optimal_speed_maximises_the_hamiltonian(scenario: Scenario) -> None:
    """v* against a brute-force argmax of |lambda| v - nu P(v) on [0, V] (non-convex P)."""
    nu = 0.04
    grid = np.linspace(0.0, 30.0, 300_001)
    power = scenario.propulsion.power(grid)
    norms = np.array([0.0, 0.05, 0.3, 0.8, 5.0])
    best = optimal_speeds(scenario, norms, nu)
    for norm, v in zip(norms, best, strict=True):
        assert v == pytest.approx(grid[np.argmax(norm * grid - nu * power)], abs=2e-4)
    assert best[0] == pytest.approx(scenario.propulsion.min_power_speed(30.0), abs=1e-6)
    assert best[-1] == 30.0  # |lambda| > nu P'(V): full speed
    assert np.all(optimal_speeds(scenario, norms, 0.0) == 30.0)  # no price: V


def test_budget_answer_passes_and_residuals_shrink_with_n(scenario: Scenario) -> None:
    sc = budgeted(scenario)
    coarse, fine = (solve(sc, "nlp", {"n_intervals": n}) for n in (60, 240))
    reports = [check_result(r) for r in (coarse, fine)]
    fine_report = reports[1]
    assert fine_report.passed, [c.name for c in fine_report.failed]
    assert fine_report.costate.price_source == "multiplier"
    for name in ("pontryagin_max_angle", "pontryagin_speed", "pontryagin_hover_costate",
                 "pontryagin_hamiltonian"):
        assert values(reports[1])[name] < 0.5 * values(reports[0])[name], name
    assert values(fine_report)["pontryagin_max_angle"] < 2.0
    assert values(fine_report)["pontryagin_speed"] < 5e-4
    # the NLP's price = the least-squares price of the plan alone = dJ/dB
    nu = fine_report.costate.energy_price
    alone = check_result(make_result(sc, fine.trajectory, method="seed", status="heuristic"))
    assert alone.costate.price_source == "fit"
    assert alone.costate.energy_price == pytest.approx(nu, rel=0.01)
    assert alone.passed, [c.name for c in alone.failed]
    up, down = (solve(budgeted(scenario, BUDGET + d), "nlp", {"n_intervals": 240})
                for d in (100.0, -100.0))
    assert (up.objective - down.objective) / 200.0 == pytest.approx(nu, rel=0.02)


def test_a_perturbed_plan_fails(scenario: Scenario) -> None:
    sc = budgeted(scenario)
    result = solve(sc, "nlp", {"n_intervals": 240})
    t = result.trajectory.times
    bump = np.sin(np.pi * t / t[-1])[:, None] * np.array([15.0, -15.0])
    plan = Trajectory(t, result.trajectory.waypoints + bump)
    report = check_result(make_result(sc, plan, method="seed", status="heuristic"))
    failed = {c.name for c in report.failed}
    assert {"pontryagin_max_angle", "pontryagin_speed", "pontryagin_hamiltonian"} <= failed
    assert values(report)["pontryagin_max_angle"] > 30.0


def test_energy_efficiency_at_the_dinkelbach_price(scenario: Scenario) -> None:
    sc = replace(scenario, horizon=80.0).with_objective("energy_efficiency")
    result = solve(sc, "nlp", {"n_intervals": 240})
    report = check_result(result)
    assert report.passed, [c.name for c in report.failed]
    q = float(result.per_user_bits @ sc.weights) / result.energy_j
    assert report.costate.energy_price == pytest.approx(q, rel=1e-12)
    assert report.costate.price_source == "dinkelbach"
    # the NLP's multipliers (of J / E, times E) satisfy the discrete costate equation
    assert report.multipliers is not None
    assert report.multipliers.kkt_residual < 1e-8
    # The plan maximises J - q* E, so it maximises J on the budget E* = its energy: as a
    # plan of that budget its fitted price is q*.
    tight = replace(scenario, horizon=80.0, constraints=(EnergyBudget(result.energy_j),))
    other = check_result(make_result(tight, result.trajectory, method="seed",
                                     status="heuristic"))
    assert other.costate.price_source == "fit"
    assert other.costate.energy_price == pytest.approx(q, rel=0.01)
    assert other.passed, [c.name for c in other.failed]


def test_min_energy_fitted_multipliers_match_the_nlp(scenario: Scenario) -> None:
    users = tuple(replace(u, demand=1050.0) for u in scenario.users)
    sc = replace(scenario, users=users).with_objective("min_energy")
    result = solve(sc, "nlp", {"n_intervals": 120})
    report = check_result(result)
    assert report.passed, [c.name for c in report.failed]
    assert report.multipliers is not None and report.multipliers.kkt_residual < 1e-8
    alone = check_result(make_result(sc, result.trajectory, method="seed",
                                     status="heuristic"))
    assert alone.passed, [c.name for c in alone.failed]
    mu = np.array(report.weights)
    fitted = np.array(alone.costate.fitted_weights)
    assert np.allclose(fitted, mu, rtol=1e-4, atol=1e-4 * mu.max())
    assert np.count_nonzero(mu > 1e-3 * mu.max()) == 3  # three demands bind


def test_a_slack_budget_is_the_plain_check(scenario: Scenario) -> None:
    sc = budgeted(scenario, 1e6)
    result = solve(sc, "nlp", {"n_intervals": 120})
    plain = make_result(scenario, result.trajectory, method=result.method,
                        status=result.status, stats=result.stats,
                        multipliers=result.multipliers)
    ours, theirs = check_result(result), check_result(plain)
    assert ours.passed
    assert [c.name for c in ours.checks] == [c.name for c in theirs.checks]
    assert values(ours) == values(theirs)
    assert ours.costate.energy_price is None
