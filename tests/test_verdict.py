"""Status words that do not overclaim: Result.guarantee and Result.verdict (issue 19)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from uavap import solve
from uavap.io import load_result, result_to_dict, write_result
from uavap.result import CERTIFIED_GAP, _percent_up, objective_text


@pytest.fixture(scope="module")
def results(default_scenario):
    return {
        "straight": solve(default_scenario, "straight"),
        "nlp": solve(default_scenario, "nlp", {"n_intervals": 240}),
        "dp": solve(default_scenario, "dp", {"grid_step": 0.2, "progress": False}),
    }


def test_each_method_kind_gets_its_own_words(results):
    nlp, dp, straight = results["nlp"], results["dp"], results["straight"]
    assert {r.status for r in results.values()} == {"optimal", "heuristic"}
    assert nlp.guarantee == "local" and dp.guarantee == "lattice"
    assert straight.guarantee == "heuristic"
    # the NLP optimum is 0.86 % below the bound: certified, rounded up
    assert nlp.gap < CERTIFIED_GAP
    assert nlp.verdict == "locally optimal, certified within 0.87 % of the optimum"
    # the DP is optimal on its lattice only, 12 % below the bound: no certificate
    assert dp.verdict.startswith("lattice-optimal, within ")
    assert dp.verdict.endswith(" % of the upper bound")
    assert straight.verdict == f"heuristic, within {_percent_up(straight.gap)} of the upper bound"
    for result in results.values():
        assert "optimal" != result.verdict  # never the bare word


def test_percentages_round_up_so_within_stays_true():
    assert _percent_up(0.00863) == "0.87 %"
    assert _percent_up(0.11829) == "12 %"
    assert _percent_up(0.0999) == "10.0 %"
    for gap in (0.00863, 0.11829, 0.0401, 0.5):
        assert float(_percent_up(gap).split()[0]) >= 100 * gap


def test_failures_and_infeasible_plans_are_named(results):
    nlp = results["nlp"]
    assert dataclasses.replace(nlp, status="max_iterations").verdict.startswith(
        "not converged (iteration or time limit)")
    assert dataclasses.replace(nlp, status="error").guarantee == "none"
    bad = dataclasses.replace(nlp, feasibility=dataclasses.replace(nlp.feasibility,
                                                                   feasible=False))
    assert "infeasible plan" in bad.verdict and "certified" not in bad.verdict


def test_shortest_horizon_is_the_only_plan(default_scenario):
    result = solve(default_scenario.with_horizon(default_scenario.min_horizon), "straight")
    assert result.verdict == "optimal (the only feasible plan)"


def test_result_json_keeps_the_status_and_adds_the_words(results, tmp_path):
    dp = results["dp"]
    data = result_to_dict(dp)
    assert data["status"] == "optimal"
    assert data["guarantee"] == "lattice" and data["verdict"] == dp.verdict
    path = write_result(tmp_path / "dp.json", dp)
    assert json.loads(path.read_text())["verdict"] == dp.verdict
    assert load_result(path).verdict == dp.verdict


def test_objective_text_names_the_objective_and_its_unit(default_scenario, results):
    assert results["nlp"].objective_text() == f"J = {results['nlp'].throughput:.2f} bit/Hz"
    fair = default_scenario.with_objective("max_min").objective
    assert objective_text(fair, 5.234, 2) == "max-min = 5.23 bit/Hz"
    pf = default_scenario.with_objective("proportional_fair").objective
    assert objective_text(pf, 1.5, 1) == "proportional-fair = 1.5 log(bit/Hz)"
