"""The front door ``solve(scenario, method, options)`` and the common ``Result``."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from uavap.errors import ValidationError
from uavap.model.evaluation import check_feasibility, per_user_bits, throughput
from uavap.model.trajectory import Trajectory
from uavap.solvers import (
    ERROR,
    HEURISTIC,
    INFEASIBLE,
    MAX_ITERATIONS,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    STATUSES,
    SUCCESS_STATUSES,
    Result,
    make_result,
    methods,
    options_type,
    solve,
)
from uavap.solvers.baselines import BaselineOptions


def test_unknown_method_lists_valid_methods(default_scenario):
    with pytest.raises(ValueError, match="unknown method 'nope'") as info:
        solve(default_scenario, "nope")
    text = str(info.value)
    assert "valid methods:" in text
    for name in methods():
        assert name in text
    assert not isinstance(info.value, ValidationError)
    with pytest.raises(ValueError, match="unknown method"):
        options_type("nope")


def test_methods_registry():
    names = methods()
    assert names == sorted(names)
    assert {"straight", "flyhover"} <= set(names)
    assert options_type("straight") is BaselineOptions
    assert options_type("flyhover") is BaselineOptions


def test_unknown_option_key_has_a_hint(default_scenario):
    with pytest.raises(ValidationError) as info:
        solve(default_scenario, "flyhover", {"n_interval": 10})
    err = info.value
    assert err.field == "options.n_interval"
    assert "is not an option of 'flyhover'" in str(err)
    assert "did you mean 'n_intervals'?" in str(err)
    with pytest.raises(ValidationError) as info:
        solve(default_scenario, "straight", {"zzz": 1})
    assert "valid: n_intervals" in str(info.value)


def test_options_must_be_a_mapping_or_the_options_type(default_scenario):
    with pytest.raises(ValidationError, match="must be a mapping"):
        solve(default_scenario, "straight", [("n_intervals", 3)])  # type: ignore[arg-type]
    r = solve(default_scenario, "straight", BaselineOptions(n_intervals=3))
    assert r.trajectory.n_segments == 3


def test_scenario_must_be_a_scenario(default_scenario):
    with pytest.raises(ValidationError) as info:
        solve(default_scenario.to_dict(), "straight")  # type: ignore[arg-type]
    assert info.value.field == "scenario" and "must be a Scenario" in str(info.value)


@pytest.mark.parametrize("method", ["straight", "flyhover"])
def test_result_contents(default_scenario, method):
    s = default_scenario
    r = solve(s, method, {"n_intervals": 48})
    assert isinstance(r, Result)
    assert r.method == method
    assert r.scenario is s
    assert r.status == HEURISTIC and r.status in STATUSES and r.success
    assert r.throughput == throughput(s, r.trajectory)
    np.testing.assert_array_equal(r.per_user_bits, per_user_bits(s, r.trajectory))
    assert r.per_user_bits @ s.weights == pytest.approx(r.throughput, rel=1e-14)
    assert r.feasibility == check_feasibility(s, r.trajectory)
    assert r.stats["iterations"] == 0
    assert r.stats["wall_time_s"] >= 0.0
    json.dumps(r.stats)  # JSON-serialisable
    assert isinstance(r.message, str) and r.message


def test_result_is_frozen(default_scenario):
    r = solve(default_scenario, "straight")
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.throughput = 0.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.status = OPTIMAL  # type: ignore[misc]


def test_status_words():
    assert {OPTIMAL, OPTIMAL_INACCURATE, MAX_ITERATIONS, INFEASIBLE, ERROR, HEURISTIC} == STATUSES
    assert (OPTIMAL, OPTIMAL_INACCURATE, MAX_ITERATIONS, INFEASIBLE, ERROR, HEURISTIC) == (
        "optimal", "optimal_inaccurate", "max_iterations", "infeasible", "error", "heuristic"
    )
    assert {OPTIMAL, OPTIMAL_INACCURATE, HEURISTIC} == SUCCESS_STATUSES


def test_make_result_rejects_unknown_status(default_scenario):
    tr = Trajectory([0.0, 24.0], [[0, 0], [8, 8]])
    with pytest.raises(ValueError, match="unknown status 'done'"):
        make_result(default_scenario, tr, method="x", status="done")


def test_make_result_downgrades_infeasible_success(default_scenario):
    s = default_scenario
    fast = Trajectory([0.0, 1.0, 24.0], [[0, 0], [8, 8], [8, 8]])  # speed 11.3 > 1
    r = make_result(s, fast, method="custom", status=OPTIMAL, message="converged")
    assert r.status == OPTIMAL_INACCURATE
    assert r.message.startswith("converged; infeasible: ")
    assert "over the speed limit" in r.message
    assert not r.success
    assert r.throughput == throughput(s, fast)
    # Non-success statuses are left alone.
    r = make_result(s, fast, method="custom", status=MAX_ITERATIONS)
    assert r.status == MAX_ITERATIONS and r.message == "" and not r.success
    # A feasible plan keeps its status.
    ok = Trajectory([0.0, 24.0], [[0, 0], [8, 8]])
    r = make_result(s, ok, method="custom", status=OPTIMAL, stats={"iterations": 3})
    assert r.status == OPTIMAL and r.success and r.stats == {"iterations": 3}


def test_gap(default_scenario):
    r = make_result(
        default_scenario, Trajectory([0.0, 24.0], [[0, 0], [8, 8]]), method="x", status=OPTIMAL
    )
    assert r.gap is None
    bounded = dataclasses.replace(r, upper_bound=2.0 * r.throughput)
    assert bounded.gap == pytest.approx(0.5, rel=1e-14)
    assert dataclasses.replace(r, upper_bound=0.0).gap is None


def test_flyhover_with_a_longer_horizon(default_scenario):
    r = solve(default_scenario.with_horizon(30.0), "flyhover")
    assert r.success and r.trajectory.horizon == 30.0
