"""Tests of successive convex approximation ``method="sca"`` (uavap.solvers.sca)."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from conftest import make_scenario
from uavap.errors import ValidationError
from uavap.model.channel import sum_rate
from uavap.model.evaluation import check_feasibility
from uavap.solvers import ERROR, MAX_ITERATIONS, OPTIMAL, SUCCESS_STATUSES, methods, solve
from uavap.solvers.baselines import flyhover_trajectory
from uavap.solvers.sca import (
    ScaOptions,
    SurrogateProblem,
    conic_solvers,
    linearise,
    quadrature_points,
    simpson_weights,
    surrogate_rate,
)
from uavap.solvers.sca import solver as sca_solver
from uavap.solvers.transcription import simpson_objective

REL = 1e-7  # SCA vs NLP optimum, relative


@pytest.fixture(scope="module")
def two_users():
    # Two users off the straight line, alpha = 3: the plan visits both.
    return make_scenario(
        [(2.0, 3.0), (6.0, -1.5)], weights=[1.0, 0.7], powers=[2.0, 1.0],
        start=(0.0, 0.0), end=(8.0, 0.0), horizon=16.0, alpha=3.0,
    )


def assert_feasible(result) -> None:
    report = check_feasibility(result.scenario, result.trajectory)
    assert report.feasible, report.summary()
    assert report.max_speed_ratio <= 1.0 + 1e-9


def test_registered():
    assert "sca" in methods()


# ----------------------------------------------------------------- the surrogate


@pytest.mark.parametrize("alpha", [2.0, 2.7, 4.0])
def test_surrogate_is_a_global_minoriser(alpha):
    rng = np.random.default_rng(7)
    sc = make_scenario(rng.uniform(-5, 5, (6, 2)), weights=rng.uniform(0.1, 1, 6),
                       powers=rng.uniform(0.1, 50, 6), horizon=30.0, alpha=alpha)
    q0 = rng.uniform(-6, 6, (200, 2))
    q = q0 + rng.normal(0, 3, q0.shape)
    assert np.all(surrogate_rate(sc, q0, q) <= sum_rate(sc, q) + 1e-12)
    assert np.allclose(surrogate_rate(sc, q0, q0), sum_rate(sc, q0), rtol=0, atol=1e-13)
    # Tangent: the minoriser's gradient is the gradient of C.
    from uavap.model.channel import sum_rate_gradient

    curvature, gradient = linearise(sc, q0)
    assert np.all(curvature > 0)
    np.testing.assert_allclose(gradient, sum_rate_gradient(sc, q0), rtol=1e-10, atol=1e-13)


def test_simpson_weights_reproduce_the_nlp_objective(two_users):
    n = 30
    p = flyhover_trajectory(two_users, n).waypoints
    delta = two_users.horizon / n
    ends = sum_rate(two_users, p[[0, -1]]).sum() / 6.0
    inner = simpson_weights(n) @ sum_rate(two_users, quadrature_points(p))
    assert delta * (ends + inner) == pytest.approx(simpson_objective(two_users, p), rel=1e-13)


# ----------------------------------------------------------------- DPP


def test_subproblem_is_dpp_and_compiles_once(two_users):
    n = 24
    sub = SurrogateProblem(n)
    assert sub.problem.is_dpp()
    assert sub.problem.is_dcp()
    p = flyhover_trajectory(two_users, n).waypoints
    limit = two_users.uav.max_speed * two_users.horizon / n
    sub.set_expansion(two_users, p, 1.0, limit)
    assert sub.solve("CLARABEL", False, {}) == cp.OPTIMAL
    program = sub.problem._cache.param_prog
    assert program is not None
    p2 = p.copy()
    p2[1:-1] += sub.displacement.value
    sub.set_expansion(two_users, p2, 1.0, limit)
    assert sub.solve("CLARABEL", False, {}) == cp.OPTIMAL
    assert sub.problem._cache.param_prog is program  # parameters substituted, not recompiled


def test_one_build_per_solve(two_users, monkeypatch):
    built = []

    class Counting(SurrogateProblem):
        def __init__(self, n_intervals):
            built.append(n_intervals)
            super().__init__(n_intervals)

    monkeypatch.setattr(sca_solver, "SurrogateProblem", Counting)
    r = solve(two_users, "sca", {"n_intervals": 40})
    assert built == [40]
    assert r.stats["iterations"] > 2
    assert r.stats["dpp"] is True
    assert len(r.stats["solve_times_s"]) == r.stats["iterations"]


# ----------------------------------------------------------------- agreement with the NLP


@pytest.mark.parametrize("init", ["flyhover", "straight"])
def test_same_optimum_as_nlp_one_user(one_user, init):
    opts = {"n_intervals": 100, "init": init}
    r_sca = solve(one_user, "sca", opts)
    r_nlp = solve(one_user, "nlp", opts)
    assert r_sca.status == OPTIMAL, r_sca.message
    assert r_sca.success
    assert_feasible(r_sca)
    assert r_sca.stats["objective"] == pytest.approx(r_nlp.stats["objective"], rel=REL)
    assert r_sca.throughput == pytest.approx(r_nlp.throughput, rel=REL)
    assert np.abs(r_sca.trajectory.waypoints - r_nlp.trajectory.waypoints).max() < 1e-2


def test_same_optimum_as_nlp_two_users(two_users):
    opts = {"n_intervals": 80, "init": "flyhover"}
    r_sca = solve(two_users, "sca", opts)
    r_nlp = solve(two_users, "nlp", opts)
    assert r_sca.status == OPTIMAL, r_sca.message
    assert_feasible(r_sca)
    assert r_sca.stats["objective"] == pytest.approx(r_nlp.stats["objective"], rel=REL)
    assert r_sca.upper_bound is not None and r_sca.throughput <= r_sca.upper_bound
    # Warm start from the NLP optimum: converges at once, no worse.
    warm = solve(two_users, "sca", {"n_intervals": 80, "init": r_nlp})
    assert warm.status == OPTIMAL
    assert warm.stats["iterations"] <= 3
    assert warm.stats["objective"] >= r_nlp.stats["objective"] * (1 - 1e-12)


# ----------------------------------------------------------------- monotonicity, feasibility


def test_objective_never_decreases(two_users):
    r = solve(two_users, "sca", {"n_intervals": 60, "init": "straight", "tol": 1e-12})
    history = np.array(r.stats["objective_history"])
    candidates = np.array(r.stats["candidate_history"])
    assert history.size >= 4
    assert np.all(np.diff(history) > 0)
    # The minoriser itself (not only the acceptance test): every candidate is no worse than
    # its expansion point, up to the conic solver's noise (its tolerance is 1e-8; clarabel
    # 0.11 leaves 1.5e-10 at the last step, earlier versions less).
    assert np.all(candidates >= history[: candidates.size] * (1 - 1e-8))
    assert r.stats["objective"] == history[-1]
    expected = simpson_objective(two_users, r.trajectory.waypoints)
    assert r.stats["objective"] == pytest.approx(expected)


def test_every_iterate_is_feasible(two_users):
    full = solve(two_users, "sca", {"n_intervals": 50, "init": "straight"})
    values = []
    for k in range(1, 5):
        r = solve(two_users, "sca", {"n_intervals": 50, "init": "straight", "max_iter": k})
        assert_feasible(r)
        assert r.stats["iterations"] == k
        values.append(r.stats["objective"])
    assert values == full.stats["objective_history"][1:5]


def test_max_iter_one_gives_max_iterations(two_users):
    r = solve(two_users, "sca", {"n_intervals": 40, "max_iter": 1, "init": "straight"})
    assert r.status == MAX_ITERATIONS
    assert not r.success
    assert_feasible(r)
    assert r.stats["iterations"] == 1
    assert len(r.stats["objective_history"]) == 2
    r0 = solve(two_users, "sca", {"n_intervals": 40, "max_iter": 0})
    assert r0.status == MAX_ITERATIONS and r0.stats["iterations"] == 0
    assert_feasible(r0)


def test_shortest_horizon_is_the_straight_line():
    sc = make_scenario([(2.0, 2.0)], start=(0.0, 0.0), end=(5.0, 0.0), horizon=5.0)
    r = solve(sc, "sca", {"n_intervals": 10})
    assert r.status == OPTIMAL and r.stats["iterations"] == 0
    assert_feasible(r)


# ----------------------------------------------------------------- failures never raise


def test_solver_exception_returns_best_iterate(two_users, monkeypatch):
    def boom(self, solver, verbose, options):
        raise cp.error.SolverError("simulated failure")

    monkeypatch.setattr(SurrogateProblem, "solve", boom)
    r = solve(two_users, "sca", {"n_intervals": 30})
    assert r.status == ERROR
    assert "simulated failure" in r.message
    assert_feasible(r)
    assert r.stats["objective_history"] == [r.stats["objective"]]


def test_failed_subproblem_status_is_error(two_users, monkeypatch):
    calls = []
    original = SurrogateProblem.solve

    def second_fails(self, solver, verbose, options):
        calls.append(1)
        status = original(self, solver, verbose, options)
        return status if len(calls) < 2 else cp.INFEASIBLE

    monkeypatch.setattr(SurrogateProblem, "solve", second_fails)
    r = solve(two_users, "sca", {"n_intervals": 30, "init": "straight"})
    assert r.status == ERROR and r.status not in SUCCESS_STATUSES
    assert r.stats["iterations"] == 2 and r.stats["accepted"] == 1
    assert_feasible(r)


# ----------------------------------------------------------------- options


@pytest.mark.parametrize(
    ("options", "name"),
    [
        ({"n_intervals": 1}, "n_intervals"),
        ({"n_intervals": 2.5}, "n_intervals"),
        ({"init": "zigzag"}, "init"),
        ({"init": 3}, "init"),
        ({"max_iter": -1}, "max_iter"),
        ({"max_iter": 1.5}, "max_iter"),
        ({"tol": 0.0}, "tol"),
        ({"tol": float("nan")}, "tol"),
        ({"solver": "NOPE"}, "solver"),
        ({"solver": "OSQP"}, "solver"),  # installed, but no second-order cones
        ({"solver": 3}, "solver"),
        ({"verbose": "yes"}, "verbose"),
        ({"solver_options": 3}, "solver_options"),
        ({"solver_options": {"solver": "SCS"}}, "solver_options.solver"),
        ({"max_iters": 3}, "options.max_iters"),
    ],
)
def test_bad_options_name_the_field(two_users, options, name):
    with pytest.raises(ValidationError) as info:
        solve(two_users, "sca", options)
    assert info.value.field == name


def test_options_defaults_and_normalisation():
    opts = ScaOptions(solver="clarabel")
    assert opts.solver == "CLARABEL"
    assert opts.init == "flyhover" and opts.n_intervals is None
    assert "CLARABEL" in conic_solvers()
    assert "OSQP" not in conic_solvers()
    with pytest.raises(AttributeError):
        opts.tol = 1.0  # type: ignore[misc]


def test_result_round_trips_through_json(two_users, tmp_path):
    from uavap.io.results import load_result, write_result

    r = solve(two_users, "sca", {"n_intervals": 30})
    path = write_result(tmp_path / "sca.json", r)
    back = load_result(path)
    assert back.method == "sca" and back.status == r.status
    assert back.stats["objective_history"] == r.stats["objective_history"]
    assert back.throughput == pytest.approx(r.throughput, rel=1e-12)
