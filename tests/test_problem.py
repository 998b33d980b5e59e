"""The problem description: objectives and constraints as model objects, read by every method.

The throwaway objective below is written here and nowhere else: the evaluator, nlp and auto
solve it without any change to a solver module, and the DP refuses it with the new error.
"""

from __future__ import annotations

import json
import math
import pickle
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pytest

from uavap.errors import UavapError, UnsupportedProblemError, ValidationError
from uavap.io import load_scenario
from uavap.model import Objective, Scenario, SmoothForm, evaluate, register_objective
from uavap.model.constraints import IMPLIED_CONSTRAINTS
from uavap.model.objective import WeightedSumRate, objective_from_dict
from uavap.result import Multipliers
from uavap.solvers import capable_methods, get_method, solve
from uavap.solvers.baselines import flyhover_trajectory, straight_trajectory


@dataclass(frozen=True)
class CappedSum(Objective):
    """Per-user capped sum: sum_k w_k min(b_k, cap) (an epigraph variable per user)."""

    cap: float = 1.0
    kind: ClassVar[str] = "test_capped_sum"

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        return float(scenario.weights @ np.minimum(bits, self.cap))

    def smooth_form(self, scenario: Any) -> SmoothForm:
        weights = [float(w) for w in scenario.weights]
        cap = self.cap

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> Any:
            return sum(w * z for w, z in zip(weights, aux, strict=True))

        def constraints(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> list[Any]:
            return [b - z for b, z in zip(bits, aux, strict=True)] + [cap - z for z in aux]

        return SmoothForm(len(weights), objective, constraints,
                          lambda bits: np.minimum(bits, cap) - 1e-6)


@pytest.fixture(scope="module")
def default() -> Scenario:
    return load_scenario("examples/scenarios/default.toml")


@pytest.fixture(scope="module")
def capped(default: Scenario) -> Scenario:
    # Caps at 4.5 bits: binding for the users the sum-rate plan serves best.
    return default.with_objective(CappedSum(cap=4.5))


def test_default_problem_is_the_papers(default: Scenario) -> None:
    assert default.objective == WeightedSumRate()
    assert default.constraints == ()
    assert default.all_constraints == IMPLIED_CONSTRAINTS
    assert "objective" not in default.to_dict() and "constraints" not in default.to_dict()
    assert default.uavs == (default.uav,)


def test_objective_table_round_trips(default: Scenario) -> None:
    data = default.to_dict()
    same = Scenario.from_dict({**data, "objective": {"kind": "weighted_sum"}})
    assert same == default


def test_unknown_objective_kind_gets_did_you_mean(default: Scenario) -> None:
    with pytest.raises(ValidationError, match=r"objective\.kind is not a known objective, got "
                                              r"'weighted_summ'; did you mean 'weighted_sum'\?"):
        Scenario.from_dict({**default.to_dict(), "objective": {"kind": "weighted_summ"}})
    with pytest.raises(ValidationError, match=r"objective\.weight is not a parameter"):
        objective_from_dict({"kind": "weighted_sum", "weight": 2})


def test_constraints_tables_are_checked(default: Scenario) -> None:
    with pytest.raises(ValidationError, match=r"constraints\[0\].kind is implied"):
        Scenario.from_dict({**default.to_dict(), "constraints": [{"kind": "speed_limit"}]})
    with pytest.raises(ValidationError, match=r"constraints\[0\].kind is not a known "
                                              "constraint"):
        Scenario.from_dict({**default.to_dict(), "constraints": [{"kind": "no_such"}]})
    with pytest.raises(ValidationError, match="constraints must be a list"):
        Scenario.from_dict({**default.to_dict(), "constraints": {"kind": "x"}})


def test_evaluator_scores_any_objective(capped: Scenario) -> None:
    plan = flyhover_trajectory(capped, 240)
    ev = evaluate(capped, plan)
    assert ev.objective == pytest.approx(float(capped.weights @ np.minimum(ev.per_user_bits,
                                                                            4.5)), rel=1e-15)
    assert ev.throughput == pytest.approx(float(capped.weights @ ev.per_user_bits), rel=1e-15)
    assert ev.objective < ev.throughput  # the caps bind somewhere


def test_nlp_solves_the_throwaway_objective(capped: Scenario) -> None:
    result = solve(capped, "nlp", {"n_intervals": 120})
    assert result.success, result.message
    # The plan meets the caps better than the sum-rate seed it started from.
    seed = evaluate(capped, flyhover_trajectory(capped, 120))
    assert result.objective > seed.objective + 1e-3
    assert result.objective == pytest.approx(
        float(capped.weights @ np.minimum(result.per_user_bits, 4.5)), rel=1e-12)
    assert result.multipliers is not None and result.multipliers.objective is not None
    assert result.multipliers.objective.size == 2 * capped.n_users
    # Rigorous bound from the per-user bounds of the bits, above the answer.
    assert result.upper_bound is not None and result.upper_bound >= result.objective
    assert result.gap is not None and 0 <= result.gap < 0.2


def test_auto_solves_the_throwaway_objective(capped: Scenario) -> None:
    result = solve(capped, "auto", {"n_intervals": 120, "max_tour_stops": 2})
    nlp = solve(capped, "nlp", {"n_intervals": 120})
    assert result.success and result.method == "auto"
    assert result.objective >= nlp.objective * (1 - 1e-9)
    seeds = {c["seed"] for c in result.stats["candidates"]}
    assert "dp" not in seeds  # dp cannot solve it, so auto does not seed with it


def test_dp_refuses_with_the_reason_and_the_capable_methods(capped: Scenario) -> None:
    with pytest.raises(UnsupportedProblemError) as info:
        solve(capped, "dp", {"grid_step": 0.5})
    text = str(info.value)
    assert "method 'dp' cannot solve this problem" in text
    assert "'test_capped_sum' is not" in text and "additive" in text
    assert "methods that can: auto, nlp, straight" in text
    assert isinstance(info.value, UavapError)
    assert capable_methods(capped) == ["auto", "nlp", "straight"]
    for name in ("dp", "sca", "flyhover"):
        assert get_method(name).accepts(capped) is not None


def test_registered_objective_is_read_from_files(default: Scenario) -> None:
    register_objective(CappedSum)
    data = {**default.to_dict(), "objective": {"kind": "test_capped_sum"}}
    scenario = Scenario.from_dict(data)
    assert scenario.objective == CappedSum()
    assert scenario.to_dict()["objective"] == {"kind": "test_capped_sum"}


def test_result_repr_is_short_and_stats_are_read_only(default: Scenario) -> None:
    result = solve(default, "flyhover", {"n_intervals": 240})
    text = repr(result)
    assert text.startswith("Result(method='flyhover', status='heuristic', success=True, "
                           "throughput=")
    assert "gap=" in text and "n_intervals=240" in text and "array" not in text
    with pytest.raises(TypeError, match="read-only"):
        result.stats["x"] = 1  # type: ignore[index]
    json.dumps(result.stats)  # still plain JSON
    assert pickle.loads(pickle.dumps(result.stats)) == result.stats
    assert result.objective == result.throughput


def test_nlp_multipliers_are_a_typed_field(default: Scenario) -> None:
    result = solve(default, "nlp", {"n_intervals": 60})
    assert isinstance(result.multipliers, Multipliers)
    assert result.multipliers.speed.shape == (60,)
    assert result.multipliers.objective is None
    assert "speed_multipliers" not in result.stats
    assert "Multipliers(speed=<60>)" == repr(result.multipliers)


def test_non_finite_objective_is_never_success(default: Scenario) -> None:
    @dataclass(frozen=True)
    class Broken(Objective):
        kind: ClassVar[str] = "test_broken"

        def value(self, scenario: Any, bits: np.ndarray) -> float:
            return math.nan

    broken = default.with_objective(Broken())
    result = solve(broken, "straight")
    assert not result.success


def test_prepared_solver_reuses_the_build(default: Scenario) -> None:
    from uavap.solvers.nlp import clear_solver_cache

    clear_solver_cache()  # built NLPs are shared within the process: start from none
    nlp = get_method("nlp")
    options = nlp.parse_options({"n_intervals": 60})
    assert nlp.structure_key(default, options) == nlp.structure_key(
        default.with_horizon(20.0), options)
    prepared = nlp.prepare(default, options)
    first = prepared.solve(default.with_horizon(20.0))
    second = prepared.solve(default, init=straight_trajectory(default, 1))
    assert first.stats["reused_build"] is False and second.stats["reused_build"] is True
    assert first.scenario.horizon == 20.0 and second.success
