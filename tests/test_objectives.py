"""The field's objectives: values, smooth forms, NLP answers, the minimum mission time."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavap.checks import check_result, equivalent_weights
from uavap.cli import main
from uavap.errors import UnsupportedProblemError, ValidationError
from uavap.io import load_result, load_scenario, write_result
from uavap.model import Scenario, evaluate
from uavap.model.objective import (
    NUMPY_OPS,
    CappedSum,
    MaxMin,
    MinTime,
    ProportionalFair,
    objective_kinds,
)
from uavap.solvers import get_method, solve
from uavap.solvers.baselines import flyhover_trajectory, straight_trajectory
from uavap.solvers.mission import certified_lower_bound

DEFAULT = "examples/scenarios/default.toml"


def with_demands(scenario: Scenario, demand: float | list[float]) -> Scenario:
    values = demand if isinstance(demand, list) else [demand] * scenario.n_users
    users = tuple(dataclasses.replace(u, demand=d) for u, d in zip(scenario.users, values,
                                                                     strict=True))
    return dataclasses.replace(scenario, users=users)


@pytest.fixture(scope="module")
def default() -> Scenario:
    return load_scenario(DEFAULT)


def test_registered_kinds() -> None:
    assert set(objective_kinds()) >= {"weighted_sum", "max_min", "proportional_fair",
                                      "capped_sum", "min_time"}


def test_values_from_bits(default: Scenario) -> None:
    sc = with_demands(default.with_weights([1, 2, 0, 1, 1]), [3.0, 3.0, 3.0, 1.0, 9.0])
    bits = np.array([4.0, 2.0, 0.5, 2.0, 10.0])
    assert MaxMin().value(sc, bits) == 1.0  # user 1: 2 / 2; user 2 (w = 0) not counted
    assert MaxMin(shares="demand").value(sc, bits) == pytest.approx(2.0 / 3.0)
    assert ProportionalFair().value(sc, bits) == pytest.approx(
        math.log(4) + 2 * math.log(2) + math.log(2) + math.log(10))
    assert CappedSum().value(sc, bits) == pytest.approx(3 + 2 * 2 + 1 + 9)
    assert MinTime().value(sc, bits) == math.inf  # user 0 short of its demand of 3
    assert MinTime().value(sc, np.array([3.0, 3.0, 0.0, 1.0, 9.0])) == sc.horizon


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.01, 50.0), min_size=5, max_size=5))
def test_smooth_forms_agree_with_values_at_their_start(bits: list[float]) -> None:
    sc = with_demands(load_scenario(DEFAULT), [2.0, 4.0, 6.0, 8.0, 10.0])
    b = np.array(bits)
    for objective in (MaxMin(), MaxMin(shares="demand"), ProportionalFair(), CappedSum()):
        form = objective.smooth_form(sc)
        aux = form.aux_start(b)
        assert all(c >= 0 for c in form.constraints(list(b), list(aux), NUMPY_OPS))
        smooth = float(form.objective(list(b), list(aux), NUMPY_OPS))
        assert smooth == pytest.approx(objective.value(sc, b), rel=1e-5, abs=1e-5)
        assert smooth <= objective.value(sc, b) + 1e-12  # a feasible start, never above


def test_demands_are_validated(default: Scenario) -> None:
    with pytest.raises(ValidationError, match=r"users\[0\]\.demand is required by objective "
                                              r"'capped_sum' \(a number > 0\)$"):
        default.with_objective("capped_sum")
    with pytest.raises(ValidationError, match=r"users\[1\]\.demand must be > 0"):
        Scenario.from_dict({**default.to_dict(), "users": [
            {"position": [0, 0], "demand": 1.0}, {"position": [1, 1], "demand": -2.0}]})
    with pytest.raises(ValidationError, match="shares must be 'weight' or 'demand'"):
        default.with_objective({"kind": "max_min", "shares": "equal"})


def test_max_min_plan_is_fairer_than_the_sum_rate_plan(default: Scenario) -> None:
    fair = default.with_objective("max_min")
    answer = solve(fair, "nlp")
    sum_rate = solve(default, "nlp")
    assert answer.success
    assert answer.per_user_bits.min() > 5 * sum_rate.per_user_bits.min()
    for plan in (straight_trajectory(fair, 240), flyhover_trajectory(fair, 240),
                 sum_rate.trajectory):
        assert answer.objective > evaluate(fair, plan).objective
    # Epigraph multipliers: one per served user, summing to 1 (stationarity in z).
    weights = answer.multipliers.objective
    assert weights.shape == (5,) and np.all(weights >= -1e-9)
    assert weights.sum() == pytest.approx(1.0, rel=1e-6)
    assert answer.upper_bound >= answer.objective


def test_proportional_fair_answer_lies_between(default: Scenario) -> None:
    pf = default.with_objective("proportional_fair")
    answer = solve(pf, "nlp")
    assert answer.success and math.isfinite(answer.objective)
    assert answer.objective > evaluate(pf, solve(default, "nlp").trajectory).objective
    assert answer.objective <= answer.upper_bound


def test_capped_sum_meets_small_demands_and_stops_counting(default: Scenario) -> None:
    capped = with_demands(default, 4.0).with_objective("capped_sum")
    answer = solve(capped, "nlp")
    assert answer.success
    assert answer.objective == pytest.approx(20.0, rel=1e-6)  # every demand of 4 is met
    assert np.all(answer.per_user_bits >= 4.0 * (1 - 1e-6))


def test_min_time_brackets_the_shortest_mission(default: Scenario) -> None:
    mission = with_demands(default.with_horizon(40.0), 5.0).with_objective("min_time")
    result = solve(mission, "nlp", {"n_intervals": 160})
    lo, hi = result.stats["bracket"]
    assert result.success and result.status == "optimal"
    assert result.scenario.horizon == hi == result.objective
    assert (hi - lo) <= 1e-3 * hi
    assert np.all(result.per_user_bits >= 5.0 * (1 - 1e-9))  # the evaluator's bits
    assert result.feasibility.feasible
    # Certified: no plan is shorter than the lens bound, which is below the answer.
    assert result.upper_bound == result.stats["certified_lower_bound"] <= lo
    assert 0 < result.gap < 1
    # The trial just below the bracket did not meet the demands.
    misses = [s for s in result.stats["solves"] if s["horizon"] <= lo * (1 + 1e-12)]
    assert misses and all(s["max_min"] < 1 for s in misses)


def test_min_time_reports_demands_out_of_reach(default: Scenario) -> None:
    # Demands of 5 need T = 23.53 (above); a limit of 22.5 is too short, but only the solves
    # show it: the certified bound (21.79) is below the limit.
    mission = with_demands(default.with_horizon(22.5), 5.0).with_objective("min_time")
    assert certified_lower_bound(mission) < 22.5
    result = solve(mission, "nlp", {"n_intervals": 80})
    assert result.status == "infeasible" and not result.success
    assert "cannot be met within the horizon limit" in result.message


def test_min_time_is_refused_by_methods_that_cannot_solve_its_surrogate(default) -> None:
    mission = with_demands(default, 2.0).with_objective("min_time")
    with pytest.raises(UnsupportedProblemError, match="'dp' cannot"):
        solve(mission, "dp")


def test_result_json_carries_the_objective(default: Scenario, tmp_path) -> None:
    answer = solve(default.with_objective("max_min"), "nlp", {"n_intervals": 60})
    path = write_result(tmp_path / "r.json", answer)
    data = json.loads(path.read_text())
    assert data["objective"] == {"kind": "max_min", "value": answer.objective}
    assert data["throughput"] == answer.throughput
    assert data["scenario"]["objective"] == {"kind": "max_min"}
    back = load_result(path)
    assert back.objective == pytest.approx(answer.objective, rel=1e-14)
    np.testing.assert_array_equal(back.multipliers.objective, answer.multipliers.objective)


def test_cli_objective_flag(tmp_path, capsys) -> None:
    out = tmp_path / "r.json"
    code = main(["solve", DEFAULT, "--method", "nlp", "--objective", "max_min",
                 "--intervals", "60", "--out", str(out)])
    assert code == 0
    assert "objective   max-min = 5.1" in capsys.readouterr().out
    assert json.loads(out.read_text())["objective"]["kind"] == "max_min"
    assert main(["solve", DEFAULT, "--objective", "capped_sum"]) == 2
    assert "users[0].demand is required" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["max_min", "proportional_fair"])
def test_fair_plans_pass_pontryagin_with_their_equivalent_weights(default, kind) -> None:
    answer = solve(default.with_objective(kind), "nlp")
    weights = equivalent_weights(answer)
    assert weights is not None and np.all(weights > 0)
    if kind == "proportional_fair":
        np.testing.assert_allclose(weights, default.weights / answer.per_user_bits)
    report = check_result(answer)
    assert report.objective == kind and report.weights == tuple(weights)
    assert report.passed, [c.name for c in report.failed]
    by_name = {c.name: c for c in report.checks}
    assert by_name["multipliers_kkt_costate"].value < 1e-8
    assert not by_name["prop1_distance"].applicable
    # A max-min plan without multipliers has no weighted-sum view: only feasibility.
    if kind == "max_min":
        bare = solve(default.with_objective(kind), "straight")
        assert equivalent_weights(bare) is None
        assert [c.name for c in check_result(bare).checks if c.applicable] == ["feasible"]


def test_auto_max_min_beats_the_sum_rate_plan_and_every_seed(default: Scenario) -> None:
    fair = default.with_objective("max_min")
    answer = solve(fair, "auto")
    sum_rate = solve(default, "auto")
    assert answer.success and answer.per_user_bits.min() > sum_rate.per_user_bits.min()
    for record in answer.stats["candidates"]:
        for key in ("coarse_objective", "final_objective"):
            if key in record:
                assert answer.objective >= record[key] * (1 - 1e-9), (record["seed"], key)
    assert 0 < answer.gap < 0.15  # the max-min bound (time sharing, lens) proves it


def test_min_time_at_the_shortest_horizon_and_proven_infeasible(default: Scenario) -> None:
    tiny = with_demands(default, 0.5).with_objective("min_time")  # the straight line meets it
    result = solve(tiny, "nlp", {"n_intervals": 60})
    assert result.success and result.scenario.horizon == default.min_horizon
    assert "already meets every demand" in result.message and result.stats["n_solves"] == 1
    hopeless = with_demands(default, 20.0).with_objective("min_time")  # bound: T >= 67
    result = solve(hopeless, "nlp", {"n_intervals": 60})
    assert result.status == "infeasible" and "proven infeasible" in result.message
    assert result.stats["solves"] == []  # refused by the bound, no solve spent


def test_prepared_nlp_refuses_new_weights_for_a_compiled_objective(default: Scenario) -> None:
    nlp = get_method("nlp")
    fair = default.with_objective("max_min")
    prepared = nlp.prepare(fair, nlp.parse_options({"n_intervals": 40}))
    with pytest.raises(ValidationError, match="weights and demands a non-additive objective"):
        prepared.solve(weights=[1, 1, 1, 1, 10])
    # The weighted sum takes new weights without a rebuild (a parameter).
    plain = nlp.prepare(default, nlp.parse_options({"n_intervals": 40}))
    assert plain.solve(weights=[1, 1, 1, 1, 10]).success


def test_proportional_fair_gap_is_a_ratio_of_geometric_means(default: Scenario) -> None:
    answer = solve(default.with_objective("proportional_fair"), "nlp", {"n_intervals": 60})
    total = float(default.weights.sum())
    assert answer.gap == pytest.approx(math.expm1((answer.upper_bound - answer.objective)
                                                  / total))
    assert answer.gap > 0  # the bound sum w log UB_k is loose: its gap is a factor


def test_cli_labels_the_bound_of_a_minimised_objective(tmp_path, capsys) -> None:
    data = load_scenario(DEFAULT).to_dict()
    for user in data["users"]:
        user["demand"] = 5.0
    data["horizon"] = 40.0
    path = tmp_path / "demands.json"
    path.write_text(json.dumps(data))
    assert main(["solve", str(path), "--objective", "min_time", "--method", "nlp",
                 "--intervals", "80"]) == 0
    out = capsys.readouterr().out
    assert "lower bound" in out and "upper bound" not in out


def test_nlp_iteration_limit_of_a_non_additive_objective(default: Scenario) -> None:
    # Max-min case 4 of benchmarks/quality.py (K = 39) from the sum-rate fly-hover start
    # ran 3000 IPOPT iterations (5 min) without converging: an objective that is not
    # additive gets FAIR_MAX_ITER by default, the weighted sum keeps 3000, and an explicit
    # max_iter wins. The answer of a capped run is still feasible and says why it stopped.
    from uavap.solvers.nlp import DirectSolver
    from uavap.solvers.nlp.options import DEFAULT_MAX_ITER, FAIR_MAX_ITER

    fair = default.with_objective("max_min")
    assert DirectSolver(fair, 40).max_iter == FAIR_MAX_ITER < DEFAULT_MAX_ITER
    assert DirectSolver(default, 40).max_iter == DEFAULT_MAX_ITER
    assert DirectSolver(fair, 40, options={"max_iter": 7}).max_iter == 7
    capped = solve(fair, "nlp", {"n_intervals": 40, "max_iter": 3, "init": "straight"})
    assert capped.status == "max_iterations" and capped.stats["iterations"] == 3
    assert capped.feasibility.feasible


def test_auto_has_an_sca_candidate_for_fair_objectives(default: Scenario) -> None:
    # Max-min case 7 of benchmarks/quality.py (49 users): every NLP start of auto stopped
    # at its iteration limit near 0.53 while SCA reached 2.049; auto now runs SCA at full
    # N and the NLP from its plan, and is never worse than either.
    fair = default.with_objective("max_min")
    answer = solve(fair, "auto", {"n_intervals": 60})
    sca = solve(fair, "sca", {"n_intervals": 60, "init": "flyhover"})
    record = next(r for r in answer.stats["candidates"] if r["seed"] == "sca")
    assert record["sca_objective"] == pytest.approx(sca.objective, rel=1e-6)
    assert answer.objective >= max(sca.objective, record["final_objective"]) * (1 - 1e-9)
    assert not [r for r in solve(default, "auto", {"n_intervals": 60}).stats["candidates"]
                if r["seed"] == "sca"]  # the weighted sum has no need of it


def test_a_min_time_trial_of_auto_retries_from_fresh_starts(default, monkeypatch) -> None:
    # Auto's trials polish the best plan so far; when that polish misses the demands the
    # trial is solved again from the straight line (and the time-sharing tour) before the
    # bisection gives the horizon up (quality.py --objectives min_time, case 2: the polish
    # chain stopped at 7.72, nlp from straight reached 5.74). A start is kept only if its
    # own solve at the horizon limit meets the demands.
    from uavap.solvers.mission import _Trials, meets_demands
    from uavap.solvers.nlp.solver import DirectSolver

    mission = with_demands(default.with_horizon(40.0), 5.0).with_objective("min_time")
    inner = mission.with_objective(mission.objective.surrogate(mission))
    best = solve(inner.with_horizon(30.0), "nlp", {"n_intervals": 80})
    assert meets_demands(best)
    original = DirectSolver.solve
    starts = []

    def stalling_polish(self, scenario=None, *, init=None, **kwargs):
        result = original(self, scenario, init=init, **kwargs)
        starts.append((init if isinstance(init, str) else type(init).__name__,
                       result.scenario.horizon))
        if not isinstance(init, str):  # the polish from a plan: pretend IPOPT stalled
            return dataclasses.replace(result, status="iteration_limit")
        return result

    monkeypatch.setattr(DirectSolver, "solve", stalling_polish)
    trials = _Trials(inner, "auto", {"n_intervals": 80})
    trial = trials.solve(26.0, best)
    # The polish, then each fresh start at the limit (the tour, a Result, "stalls" there
    # and is dropped), then the straight line at the trial's horizon.
    assert starts == [("Result", 26.0), ("straight", 40.0), ("Result", 40.0),
                      ("straight", 26.0)]
    assert meets_demands(trial) and trial.stats["start"] == "straight"
    assert trial.scenario.horizon == 26.0
    # Below the shortest mission (23.53) no start meets the demands: every kept one is tried.
    starts.clear()
    low = trials.solve(22.0, best)
    assert not meets_demands(low)
    assert starts == [("Result", 22.0), ("straight", 22.0)]
    # SCA (its own solve, not an NLP start) met the demands at the limit: it was tried
    # last at 22 too. Validations 3, retries 1 at 26 and 2 at 22.
    assert trials._fresh == ["straight", "sca"]
    assert trials.retries == 6
