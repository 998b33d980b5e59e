"""Tests of the direct method ``method="nlp"`` (uavap.solvers.nlp)."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from catalogue import BEST_KNOWN_T24, case, solve_case
from uavap.errors import ValidationError
from uavap.model.channel import sum_rate_gradient
from uavap.model.evaluation import check_feasibility, throughput
from uavap.model.scenario import Channel, Scenario, Uav, User
from uavap.model.trajectory import Trajectory
from uavap.solvers import MAX_ITERATIONS, OPTIMAL, SUCCESS_STATUSES, methods, nlp, solve
from uavap.solvers.baselines import flyhover_trajectory, straight_trajectory
from uavap.solvers.nlp import (
    IPOPT_STATUS,
    DirectSolver,
    NlpOptions,
    interpolate_multipliers,
    multilevel_sizes,
)
from uavap.solvers.nlp.options import _status_word
from uavap.solvers.transcription import project_to_feasible

DEFAULT_TOML = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "default.toml"
REFERENCE_N240 = "default-T24-nlp-N240"  # tests/catalogue.py


@pytest.fixture(scope="module")
def default() -> Scenario:
    with DEFAULT_TOML.open("rb") as handle:
        return Scenario.from_dict(tomllib.load(handle))


@pytest.fixture(scope="module")
def solver240(default: Scenario) -> DirectSolver:
    return DirectSolver(default, 240)


@pytest.fixture(scope="module")
def one_user() -> Scenario:
    # The user is well off the straight line (0,0)-(8,8); 12.65 s of flight, 27.35 s hover.
    return Scenario(
        users=(User((6.0, 2.0)),),
        channel=Channel(1.0, 2.0),
        uav=Uav((0.0, 0.0), (8.0, 8.0), altitude=1.0, max_speed=1.0),
        horizon=40.0,
    )


def assert_feasible(result) -> None:
    report = check_feasibility(result.scenario, result.trajectory)
    assert report.feasible, report.summary()
    assert report.max_speed_ratio <= 1.0 + 1e-9


def test_registered() -> None:
    assert "nlp" in methods()


# ------------------------------------------------------------------- one user: Props. 1-2


@pytest.mark.parametrize("n_intervals", [100, 400])
def test_one_user_fly_hover_fly(one_user: Scenario, n_intervals: int) -> None:
    result = solve(one_user, "nlp", {"n_intervals": n_intervals})
    assert result.status == OPTIMAL
    assert_feasible(result)
    delta = one_user.horizon / n_intervals
    user = one_user.user_positions[0]
    t = result.trajectory.times
    # Distance to the user under the fly-hover-fly plan: the fastest approach, latest departure.
    d_in = np.linalg.norm(user - one_user.start)
    d_out = np.linalg.norm(one_user.end - user)
    expected = np.maximum.reduce([np.zeros_like(t), d_in - t, d_out - (one_user.horizon - t)])
    dist = np.linalg.norm(result.trajectory.waypoints - user, axis=1)
    assert np.max(np.abs(dist - expected)) <= 1.5 * delta
    # Hover: inside the hover window the plan sits on the user (the discrete optimum settles
    # geometrically within a few steps of the off-grid switching times).
    hovering = (t > d_in + 2 * delta) & (t < one_user.horizon - d_out - 2 * delta)
    assert hovering.sum() > 0.6 * n_intervals
    assert np.max(dist[hovering]) <= 0.05 * delta
    assert np.median(dist[hovering]) <= 1e-6
    # Max speed on the legs (away from the two switching intervals).
    speeds = result.trajectory.speeds
    mid = (t[:-1] + t[1:]) / 2
    legs = (mid < d_in - 2 * delta) | (mid > one_user.horizon - d_out + 2 * delta)
    assert np.min(speeds[legs]) >= 1.0 - 1e-6
    # Its throughput approaches the exact plan's from below at O(delta^2).
    exact = throughput(one_user, flyhover_trajectory(one_user))
    assert result.throughput <= exact + 1e-9
    assert exact - result.throughput <= 2.0 * delta**2


# ------------------------------------------------------------------- default scenario


def test_beats_flyhover_and_matches_reference(default: Scenario, solver240: DirectSolver) -> None:
    baseline = solve(default, "flyhover", {"n_intervals": 240})
    result = solver240.solve(init="flyhover")
    assert result.status == OPTIMAL
    assert_feasible(result)
    assert result.throughput > baseline.throughput + 0.1
    assert result.throughput == case(REFERENCE_N240).approx()
    # The NLP's own Simpson objective agrees with the evaluator to O(delta^4).
    assert result.stats["objective"] == pytest.approx(result.throughput, abs=1e-5)


def test_convergence_in_n(default: Scenario) -> None:
    ns = [30, 60, 120, 240, 480]
    values = [solve(default, "nlp", {"n_intervals": n}).throughput for n in ns]
    diffs = np.diff(values)
    # Doubling N nests the grids, so the optimum can only rise ...
    assert np.all(diffs > 0)
    # ... toward a limit, at second order in delta (observed order fitted over 4 differences).
    order = -np.polyfit(np.log2(ns[1:]), np.log2(diffs), 1)[0]
    assert 1.5 <= order <= 3.5, (values, order)
    assert values[ns.index(240)] == case(REFERENCE_N240).approx()
    assert values[-1] == pytest.approx(case(BEST_KNOWN_T24).value, abs=1e-3)


@pytest.mark.parametrize("init", ["straight", "flyhover"])
def test_not_worse_than_initial_guess(default: Scenario, solver240, init: str) -> None:
    result = solver240.solve(init=init)
    assert result.status in SUCCESS_STATUSES
    assert_feasible(result)
    guess = (
        straight_trajectory(default, 240) if init == "straight"
        else flyhover_trajectory(default, 240)
    )
    assert result.throughput >= throughput(default, guess) - 1e-9
    assert result.stats["init"] == init


def test_initial_guess_from_trajectory_and_result(default: Scenario, solver240) -> None:
    coarse = solve(default, "nlp", {"n_intervals": 60})
    from_result = solver240.solve(init=coarse)
    from_plan = solver240.solve(init=coarse.trajectory)
    assert from_result.status == from_plan.status == OPTIMAL
    assert from_result.throughput == pytest.approx(from_plan.throughput, rel=1e-12)
    assert from_result.throughput >= coarse.throughput
    # An infeasible guess (far too fast) is projected first and still solves.
    wild = Trajectory.uniform(np.array([[0.0, 0.0], [40.0, -30.0], [8.0, 8.0]]), 24.0)
    result = solver240.solve(init=wild)
    assert result.stats["init_projection_blend"] > 0
    assert result.success
    assert_feasible(result)


def test_large_n_is_exactly_feasible(default: Scenario) -> None:
    reference = case(BEST_KNOWN_T24)
    assert reference.scenario() == default and dict(reference.options) == {"n_intervals": 2000}
    result = solve_case(reference.name)  # solve(default, "nlp", {"n_intervals": 2000}), shared
    assert result.status == OPTIMAL
    assert_feasible(result)
    assert result.throughput == reference.approx()
    assert result.stats["n_intervals"] == 2000


def test_stats(default: Scenario, solver240: DirectSolver) -> None:
    result = solver240.solve()
    stats = result.stats
    json.dumps(stats)  # plain Python types only
    for key in ("iterations", "ipopt_status", "build_time_s", "solve_time_s",
                "max_constraint_violation", "objective", "n_intervals", "init"):
        assert key in stats
    assert stats["ipopt_status"] == "Solve_Succeeded"
    assert stats["iterations"] > 0
    lam = result.multipliers.speed
    assert lam.shape == (240,)
    assert np.all(lam >= -1e-9)
    # Flying legs are at full speed (positive multipliers), hovering ones are not.
    steps = result.trajectory.step_lengths
    limit = default.uav.max_speed * default.horizon / 240
    assert np.all(lam[steps < 0.5 * limit] < 1e-6)
    assert lam.max() > 1e-3
    assert stats["max_constraint_violation"] <= 1e-9


def test_multipliers_satisfy_kkt(default: Scenario, solver240: DirectSolver) -> None:
    # grad J = sum_i lambda_i grad |p_{i+1} - p_i|^2 at the optimum (J: the Simpson integral).
    result = solver240.solve()
    p = result.trajectory.waypoints
    delta = default.horizon / 240
    grad_nodes = sum_rate_gradient(default, p[1:-1])
    grad_mids = sum_rate_gradient(default, (p[1:] + p[:-1]) / 2)
    grad_j = delta / 6 * (2 * grad_nodes + 2 * grad_mids[:-1] + 2 * grad_mids[1:])
    lam = result.multipliers.speed
    d = np.diff(p, axis=0)
    grad_g = 2 * lam[:-1, None] * d[:-1] - 2 * lam[1:, None] * d[1:]
    np.testing.assert_allclose(grad_g, grad_j, atol=1e-6 * np.abs(grad_j).max())


def test_max_iter_one_still_returns_a_result(default: Scenario) -> None:
    result = solve(default, "nlp", {"n_intervals": 100, "max_iter": 1, "init": "straight"})
    assert result.status == MAX_ITERATIONS
    assert not result.success
    assert result.stats["ipopt_status"] == "Maximum_Iterations_Exceeded"
    assert result.trajectory.n_segments == 100
    assert math.isfinite(result.throughput)
    assert_feasible(result)  # the returned iterate is projected even when not converged


def test_a_wall_time_limit_ends_like_an_iteration_limit(default: Scenario) -> None:
    """``ipopt_options={"max_wall_time": S}`` (certify's NLP re-starts): not converged, the
    projected last iterate, the status of an iteration limit."""
    result = solve(default, "nlp", {"n_intervals": 2000, "init": "straight",
                                    "multilevel": False,
                                    "ipopt_options": {"max_wall_time": 1e-3}})
    assert result.stats["ipopt_status"] == "Maximum_WallTime_Exceeded"
    assert result.status == MAX_ITERATIONS and not result.success
    assert result.verdict.startswith("not converged (iteration or time limit)")
    assert_feasible(result)


def test_status_mapping() -> None:
    assert _status_word("Solve_Succeeded") == "optimal"
    assert _status_word("Solved_To_Acceptable_Level") == "optimal_inaccurate"
    assert _status_word("Maximum_Iterations_Exceeded") == "max_iterations"
    assert _status_word("Infeasible_Problem_Detected") == "infeasible"
    assert _status_word("Restoration_Failed") == "error"
    assert set(IPOPT_STATUS.values()) <= {"optimal", "optimal_inaccurate", "max_iterations",
                                          "infeasible"}


def test_shortest_horizon_is_the_straight_line(default: Scenario) -> None:
    tight = default.with_horizon(default.min_horizon)
    result = solve(tight, "nlp", {"n_intervals": 50})
    assert result.status == OPTIMAL
    assert_feasible(result)
    np.testing.assert_allclose(result.trajectory.waypoints,
                               straight_trajectory(tight, 50).waypoints, atol=1e-12)


# ------------------------------------------------------------------- build once, solve many


def test_reuse_across_horizons_matches_fresh_builds(default: Scenario) -> None:
    solver = DirectSolver(default, 120)
    for horizon in (16.0, 24.0, 30.0, 20.0):
        reused = solver.solve(horizon=horizon)
        fresh = DirectSolver(default.with_horizon(horizon), 120).solve()
        assert reused.status == fresh.status == OPTIMAL
        assert reused.scenario.horizon == horizon
        assert reused.throughput == pytest.approx(fresh.throughput, rel=1e-10)
        np.testing.assert_allclose(reused.trajectory.waypoints, fresh.trajectory.waypoints,
                                   atol=1e-7)
        assert_feasible(reused)
    assert solver.n_solves == 4
    assert reused.stats["reused_build"] is True


def test_reuse_across_weights_matches_fresh_builds(default: Scenario) -> None:
    solver = DirectSolver(default, 120)
    for weights in ([3.0, 1.0, 1.0, 1.0, 1.0], [1.0, 0.0, 2.0, 0.5, 4.0]):
        reused = solver.solve(weights=weights)
        fresh = DirectSolver(default.with_weights(weights), 120).solve()
        assert reused.status == fresh.status == OPTIMAL
        np.testing.assert_array_equal(reused.scenario.weights, weights)
        assert reused.throughput == pytest.approx(fresh.throughput, rel=1e-10)
        np.testing.assert_allclose(reused.trajectory.waypoints, fresh.trajectory.waypoints,
                                   atol=1e-7)
    # A scenario object of the same structure is accepted too.
    again = solver.solve(default.with_horizon(20.0).with_weights([3.0, 1.0, 1.0, 1.0, 1.0]))
    assert again.status == OPTIMAL


def test_reuse_rejects_other_structure(default: Scenario) -> None:
    solver = DirectSolver(default, 40)
    moved = Scenario(users=(User((1.0, 1.0)),), uav=default.uav, horizon=24.0)
    with pytest.raises(ValidationError) as err:
        solver.solve(moved)
    assert err.value.field == "scenario"
    with pytest.raises(ValidationError) as err:
        solver.solve(horizon=1.0)  # shorter than |end - start| / V
    assert err.value.field == "horizon"


# ------------------------------------------------------------------- options


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"n_intervals": 0}, "n_intervals"),
        ({"n_intervals": 1}, "n_intervals"),
        ({"n_intervals": 2.5}, "n_intervals"),
        ({"init": "zigzag"}, "init"),
        ({"init": 3}, "init"),
        ({"tol": float("nan")}, "tol"),
        ({"tol": 0.0}, "tol"),
        ({"max_iter": -1}, "max_iter"),
        ({"verbose": "yes"}, "verbose"),
        ({"ipopt_options": {"linear_solver": "ma27"}}, "ipopt_options.linear_solver"),
        ({"n_interval": 10}, "options.n_interval"),
    ],
)
def test_bad_options_raise(default: Scenario, options: dict, field: str) -> None:
    with pytest.raises(ValidationError) as err:
        solve(default, "nlp", options)
    assert err.value.field == field


def test_options_defaults_and_direct_construction(default: Scenario) -> None:
    opts = NlpOptions()
    assert opts.n_intervals is None and opts.init == "flyhover" and opts.max_iter is None
    with pytest.raises(ValidationError) as err:
        NlpOptions(tol=float("nan"))
    assert err.value.field == "tol"
    solver = DirectSolver(default)  # default N: V T / N <= h / 10  ->  240
    assert solver.n_intervals == 240
    with pytest.raises(ValidationError) as err:
        solver.solve(init="nope")
    assert err.value.field == "init"


def test_project_to_feasible() -> None:
    start, end = np.array([0.0, 0.0]), np.array([3.0, 0.0])
    points = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, -2.0], [3.0, 0.0]])
    projected, lam = project_to_feasible(points, start, end, 1.5)
    assert 0 < lam < 1
    assert np.max(np.linalg.norm(np.diff(projected, axis=0), axis=1)) <= 1.5 * (1 + 1e-12)
    same, lam0 = project_to_feasible(projected, start, end, 1.5)
    assert lam0 == 0.0
    np.testing.assert_array_equal(same, projected)


def test_accurate_where_rates_are_far_below_their_bound():
    # benchmarks/quality.py case 8: a wide, low-SNR map flown in a short horizon; the rates
    # along the path are ~3e-5 of the bound C_ref. Scaling by C_ref there stopped IPOPT
    # 3.4e-6 (relative) short of the optimum that SCA and a tight tolerance find.
    data = json.loads((Path(__file__).parent / "data" / "wide_low_snr.json").read_text())
    scenario = Scenario.from_dict(data)
    default = solve(scenario, "nlp", {"n_intervals": 200})
    tight = solve(scenario, "nlp", {"n_intervals": 200, "tol": 1e-12, "max_iter": 5000})
    assert default.success
    assert default.throughput >= tight.throughput * (1 - 1e-7)


def test_many_users_solve_with_the_mapped_graph():
    # The graph is never expanded (an expanded K = 1000, N = 200 NLP took 74 s to build).
    rng = np.random.default_rng(0)
    users = [User(tuple(p)) for p in rng.uniform(0, 20, (400, 2))]
    scenario = Scenario(users, Channel(), Uav((0, 0), (20, 20), 1.0, 1.0), 40.0)
    solver = DirectSolver(scenario, 40)
    assert not solver.expanded
    result = solver.solve()
    assert result.success and check_feasibility(result.scenario, result.trajectory).feasible
    assert result.throughput >= solve(scenario, "flyhover", {"n_intervals": 40}).throughput


def test_built_nlps_are_shared_within_the_process(default_scenario):
    # A second solver of the same structure, N and options builds nothing and answers the
    # same; other weights build their own NLP, whose answer is that of a fresh process's.
    nlp.clear_solver_cache()
    first = DirectSolver(default_scenario, 60)
    assert first.n_builds == 1
    second = DirectSolver(default_scenario.with_horizon(20.0), 60)
    assert second.n_builds == 0 and second.build_time_s < first.build_time_s
    r1, r2 = first.solve(horizon=20.0), second.solve()
    assert r2.stats["reused_build"] and not r1.stats["reused_build"]
    np.testing.assert_array_equal(r1.trajectory.waypoints, r2.trajectory.waypoints)
    weights = [3.0, 1.0, 1.0, 0.5, 2.0]
    reweighted = second.solve(weights=weights)
    assert second.n_builds == 1
    nlp.clear_solver_cache()
    fresh = DirectSolver(default_scenario.with_horizon(20.0).with_weights(weights), 60).solve()
    np.testing.assert_allclose(reweighted.trajectory.waypoints, fresh.trajectory.waypoints,
                               atol=1e-12)
    assert reweighted.throughput == pytest.approx(fresh.throughput, rel=1e-12)
    # Other IPOPT options are another NLP.
    assert DirectSolver(default_scenario, 60, options={"tol": 1e-7}).n_builds == 1


# ------------------------------------------------------------------- multilevel solves


def _levels(result) -> list[tuple[int, bool]]:
    return [(lv["n_intervals"], lv["warm_start"]) for lv in result.stats["levels"]]


def test_multilevel_sizes() -> None:
    assert multilevel_sizes(240) == [240]
    assert multilevel_sizes(479) == [479]
    assert multilevel_sizes(480) == [120, 480]
    assert multilevel_sizes(1001) == [251, 1001]
    assert multilevel_sizes(2000) == [125, 500, 2000]


def test_multilevel_matches_the_single_level_solve(default: Scenario) -> None:
    multi = DirectSolver(default, 600).solve()
    single = DirectSolver(default, 600, options={"multilevel": False}).solve()
    assert multi.status == single.status == OPTIMAL
    assert _levels(multi) == [(150, False), (600, True)]
    assert _levels(single) == [(600, False)]
    assert multi.throughput == pytest.approx(single.throughput, rel=1e-8)
    assert_feasible(multi)
    levels = multi.stats["levels"]
    assert multi.stats["iterations"] == sum(lv["iterations"] for lv in levels)
    # The warm start is what makes it pay: a few Newton steps on the finest grid
    # (7 measured; the cold start at N = 600 takes 20).
    assert levels[-1]["iterations"] <= 12
    assert multi.multipliers.speed.size == 600


def test_interpolated_multipliers(default: Scenario) -> None:
    coarse = DirectSolver(default, 150).solve()
    fine = DirectSolver(default, 600, options={"multilevel": False}).solve()
    points = fine.trajectory.waypoints
    exact = fine.multipliers.speed
    guess = interpolate_multipliers(
        coarse.trajectory.waypoints, coarse.multipliers.speed, points
    )
    # The costate 2 mu d does not depend on N: 150 -> 600 is within 0.3 % (measured).
    assert np.abs(guess - exact).max() <= 0.01 * exact.max()
    same = interpolate_multipliers(points, exact, points)
    assert np.abs(same - exact).max() <= 1e-6 * exact.max()


def test_failing_warm_level_is_resolved_cold(default: Scenario, monkeypatch) -> None:
    monkeypatch.setitem(nlp.WARM_START_OPTIONS, "max_iter", 0)
    result = DirectSolver(default, 480).solve()
    assert _levels(result) == [(120, False), (480, True), (480, False)]
    assert result.stats["levels"][1]["ipopt_status"] == "Maximum_Iterations_Exceeded"
    assert result.status == OPTIMAL
    assert_feasible(result)


@pytest.mark.parametrize("init", ["straight", "flyhover"])
def test_failing_coarsest_level_falls_back_to_the_plain_solve(default: Scenario,
                                                              init: str) -> None:
    # flyhover: the guesses of both grids come from one cache, which must key them by N.
    result = solve(default, "nlp", {"n_intervals": 480, "max_iter": 1, "init": init})
    assert _levels(result) == [(120, False), (480, False)]
    assert result.status == MAX_ITERATIONS
    assert result.trajectory.n_segments == 480
    assert_feasible(result)


def test_threads_give_the_same_answer(default_scenario):
    # K (2N + 1) = 5 * 1601 is above THREADS_MIN_SIZE: the map runs on threads when asked.
    one = solve(default_scenario, "nlp", {"n_intervals": 800, "threads": 1})
    two = solve(default_scenario, "nlp", {"n_intervals": 800, "threads": 2})
    assert one.stats["threads"] == 1 and two.stats["threads"] == 2
    np.testing.assert_allclose(two.trajectory.waypoints, one.trajectory.waypoints, atol=1e-9)
    small = solve(default_scenario, "nlp", {"n_intervals": 40, "threads": 2})
    assert small.stats["threads"] == 1  # below THREADS_MIN_SIZE


@pytest.mark.parametrize("bad", [0, -1, 65, 1.5, "2", True])
def test_threads_are_validated(default_scenario, bad):
    with pytest.raises(ValidationError, match="threads"):
        solve(default_scenario, "nlp", {"threads": bad})


@pytest.mark.parametrize("n", [2, 3, 9])
def test_assembled_derivatives_equal_casadis_own(n):
    # The hand-assembled gradient and Hessian of the Lagrangian (nlp.derivatives) against
    # CasADi's automatic ones on the same NLP: alpha = 3, unit length 2.5, random point.
    import casadi as ca

    from uavap.solvers.nlp.derivatives import weighted_sum_derivatives

    rng = np.random.default_rng(n)
    users, weights, gains = rng.uniform(-3, 3, (4, 2)), rng.uniform(0.1, 2, 4), rng.uniform(1, 9, 4)
    length, h2 = 2.5, 2.5**2
    s = ca.SX.sym("s", 2)
    z = h2 + (s[0] - ca.DM(users[:, 0])) ** 2 + (s[1] - ca.DM(users[:, 1])) ** 2
    rate = ca.dot(ca.DM(weights), ca.log1p(ca.DM(gains) * z ** (-1.5)))
    start, end = ca.DM([0.3, -0.2]), ca.DM([4.0, 1.0])
    derived = weighted_sum_derivatives(s, rate, n, start, end, length,
                                       lambda function, size: function.map(size, "serial"))
    one = ca.Function("rate", [s], [rate])
    x, scale = ca.SX.sym("x", 2 * (n - 1)), ca.SX.sym("p")
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n)
    path = ca.horzcat(start, ca.reshape(x, 2, n - 1) * length, end)
    mids = (path[:, 1:] + path[:, :-1]) / 2
    f = -scale * (sum(one(path[:, i]) * (1 if i in (0, n) else 2) for i in range(n + 1))
                  + 4 * sum(one(mids[:, i]) for i in range(n))) / 6
    g = ca.transpose(ca.sum1((path[:, 1:] - path[:, :-1]) ** 2)) / length**2
    lagrangian = lam_f * f + ca.dot(lam_g, g)
    reference = ca.Function("ref", [x, scale, lam_f, lam_g],
                            [f, ca.gradient(f, x), ca.triu(ca.hessian(lagrangian, x)[0])])
    point = rng.uniform(-2, 2, 2 * (n - 1))
    args = (point, 0.7, 1.3, rng.uniform(0, 2, n))
    f_ref, grad_ref, hess_ref = (np.asarray(ca.densify(v)) for v in reference(*args))
    f_ours, grad_ours = (np.asarray(v) for v in derived["grad_f"](*args[:2]))
    hess_ours = np.asarray(ca.densify(derived["hess_lag"](*args)))
    np.testing.assert_allclose(f_ours, f_ref, rtol=1e-14)
    np.testing.assert_allclose(grad_ours, grad_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(hess_ours, hess_ref, rtol=1e-12, atol=1e-13)
