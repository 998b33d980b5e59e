"""SCA for the fair objectives: max_min, proportional_fair, capped_sum (uavap.solvers.sca.fair).

The reference is the NLP on the same grid from the same start: both maximise the same
Simpson objective, so their local optima must agree.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import cvxpy as cp
import numpy as np
import pytest

from conftest import load_default, make_scenario
from uavap.model import Objective, Scenario, SmoothForm
from uavap.model.evaluation import check_feasibility
from uavap.model.trajectory import Trajectory
from uavap.solvers import OPTIMAL, capable_methods, get_method, solve
from uavap.solvers.baselines import flyhover_trajectory, straight_trajectory
from uavap.solvers.sca import (
    ConcaveForm,
    FairSurrogateProblem,
    concave_form,
    minorised_bits,
)
from uavap.solvers.transcription import simpson_bits, simpson_objective

REL = 1e-6  # SCA vs NLP, relative (measured: <= 2e-8 on the default scenario, N = 240)
FAIR = ["max_min", "proportional_fair", "capped_sum"]


def with_demands(scenario: Scenario, demands: Sequence[float]) -> Scenario:
    users = tuple(dataclasses.replace(u, demand=float(d))
                  for u, d in zip(scenario.users, demands, strict=True))
    return dataclasses.replace(scenario, users=users)


@pytest.fixture(scope="module")
def default_24() -> Scenario:
    # Demands that bind for three of the five users under the capped sum.
    return with_demands(load_default(), [8.0, 7.0, 6.0, 7.0, 8.0])


@pytest.fixture(scope="module")
def two_users() -> Scenario:
    sc = make_scenario(
        [(2.0, 3.0), (6.0, -1.5)], weights=[1.0, 0.7], powers=[2.0, 1.0],
        start=(0.0, 0.0), end=(8.0, 0.0), horizon=16.0, alpha=3.0,
    )
    return with_demands(sc, [6.0, 5.0])  # the capped sum caps user 0 only


def assert_feasible(result) -> None:
    report = check_feasibility(result.scenario, result.trajectory)
    assert report.feasible, report.summary()
    assert report.max_speed_ratio <= 1.0 + 1e-9


# ----------------------------------------------------------------- the per-user minoriser


@pytest.mark.parametrize("alpha", [2.0, 2.7, 4.0])
def test_minorised_bits_are_tangent_lower_bounds(alpha):
    rng = np.random.default_rng(11)
    sc = make_scenario(rng.uniform(-4, 4, (4, 2)), powers=rng.uniform(0.5, 20, 4),
                       start=(-5.0, 0.0), end=(5.0, 1.0), horizon=30.0, alpha=alpha)
    n = 30
    p0 = flyhover_trajectory(sc, n).waypoints
    assert np.allclose(minorised_bits(sc, p0, p0), simpson_bits(sc, p0), rtol=1e-14)
    for scale in (0.05, 0.5, 3.0):
        p = p0.copy()
        p[1:-1] += rng.normal(0, scale, p[1:-1].shape)
        assert np.all(minorised_bits(sc, p0, p) <= simpson_bits(sc, p) + 1e-12)
    # Tangent: the same directional derivative as the bits.
    direction = np.zeros_like(p0)
    direction[1:-1] = rng.normal(0, 1, (n - 1, 2))
    eps = 1e-5
    true = (simpson_bits(sc, p0 + eps * direction) - simpson_bits(sc, p0 - eps * direction))
    minor = (minorised_bits(sc, p0, p0 + eps * direction)
             - minorised_bits(sc, p0, p0 - eps * direction))
    np.testing.assert_allclose(minor / (2 * eps), true / (2 * eps), rtol=1e-6, atol=1e-9)


def test_subproblem_is_the_minoriser_and_compiles_once(two_users):
    sc = two_users.with_objective("proportional_fair")
    n = 20
    sub = FairSurrogateProblem(n, sc, concave_form(sc))
    assert sub.problem.is_dcp() and sub.problem.is_dpp()
    p0 = flyhover_trajectory(sc, n).waypoints
    limit = sc.uav.max_speed * sc.horizon / n
    sub.set_expansion(sc, p0, limit)
    # The factorised CVXPY expression, at a move with tight v, is the numpy minoriser.
    move = np.random.default_rng(3).normal(0, 0.3, (n - 1, 2))
    p = p0.copy()
    p[1:-1] += move
    q0 = np.vstack([p0[1:-1], (p0[1:] + p0[:-1]) / 2])
    d = np.vstack([p[1:-1], (p[1:] + p[:-1]) / 2]) - q0
    lifted = next(v for v in sub.problem.variables() if v.name() == "v")
    sub.displacement.value = move
    lifted.value = (d * d).sum(1) + 2 * ((q0 - sub.origin) * d).sum(1)
    np.testing.assert_allclose(sub.normalised_bits.value * sub.normalisers,
                               minorised_bits(sc, p0, p), rtol=1e-12)
    assert sub.solve("CLARABEL", False, {}) == cp.OPTIMAL
    program = sub.problem._cache.param_prog
    p1 = p0.copy()
    p1[1:-1] += sub.displacement.value
    sub.set_expansion(sc, p1, limit)
    assert sub.solve("CLARABEL", False, {}) == cp.OPTIMAL
    assert sub.problem._cache.param_prog is program  # parameters substituted, not recompiled
    assert sub.retries == 0


def test_failed_subproblem_is_solved_again(two_users, monkeypatch):
    sc = two_users.with_objective("max_min")
    sub = FairSurrogateProblem(10, sc, concave_form(sc))
    sub.set_expansion(sc, straight_trajectory(sc, 10).waypoints, sc.horizon / 10)
    real = sub.problem.solve
    calls: list[dict] = []

    def flaky(**kwargs):
        calls.append(kwargs)
        if len(calls) < 3:
            raise cp.error.SolverError("simulated stall")
        return real(**kwargs)

    monkeypatch.setattr(sub.problem, "solve", flaky)
    assert sub.solve("CLARABEL", False, {}) == cp.OPTIMAL
    assert sub.retries == 2
    assert calls[1]["warm_start"] is False
    assert calls[2]["equilibrate_enable"] is False
    # A user's own equilibration setting is kept: one fresh retry, then the error.
    calls.clear()
    with pytest.raises(cp.error.SolverError):
        sub.solve("CLARABEL", False, {"equilibrate_enable": True})
    assert len(calls) == 2


# ----------------------------------------------------------------- what sca accepts


def test_accepts_the_fair_objectives_and_refuses_min_time(default_24):
    sca = get_method("sca")
    for kind in [*FAIR, "weighted_sum"]:
        sc = default_24.with_objective(kind)
        assert sca.accepts(sc) is None
        assert "sca" in capable_methods(sc)
    reason = sca.accepts(default_24.with_objective("min_time"))
    assert reason is not None and "'min_time' is horizon-free" in reason
    assert "sca" not in capable_methods(default_24.with_objective("min_time"))


@dataclass(frozen=True)
class SqrtSum(Objective):
    """``sum_k w_k sqrt(b_k)``: concave and non-decreasing, but no form for sca."""

    kind: ClassVar[str] = "test_sqrt_sum"

    def smooth_form(self, scenario: Any) -> SmoothForm:
        weights = [float(w) for w in scenario.weights]

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> Any:
            return sum(w * ops.sqrt(b) for w, b in zip(weights, bits, strict=True))

        return SmoothForm(0, objective, lambda bits, aux, ops: [], lambda bits: np.zeros(0))


@dataclass(frozen=True)
class DeclaredSqrtSum(SqrtSum):
    """The same objective with an ``sca_form``."""

    kind: ClassVar[str] = "test_sqrt_sum_declared"

    def sca_form(self, scenario: Any) -> ConcaveForm:
        # Fixed normalisers (the horizon), so that the outer function has constant
        # coefficients: sum_k w_k sqrt(b_k) = sum_k w_k sqrt(T) sqrt(b_k / T).
        scale = np.full(scenario.n_users, scenario.horizon)
        coefficients = scenario.weights * np.sqrt(scale)

        def outer(y: Any, cvx: Any) -> tuple[Any, list[Any]]:
            return cvx.sum(cvx.multiply(coefficients, cvx.sqrt(y))), []

        return ConcaveForm(tuple(range(scenario.n_users)), lambda bits: scale, outer)


@dataclass(frozen=True)
class DeclaredLinear(Objective):
    """``sum_k w_k b_k`` declared as a concave form instead of as additive."""

    kind: ClassVar[str] = "test_linear_declared"

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        return float(scenario.weights @ np.asarray(bits, dtype=float))

    def sca_form(self, scenario: Any) -> ConcaveForm:
        scale = np.full(scenario.n_users, scenario.horizon)
        coefficients = scenario.weights * scale

        def outer(y: Any, cvx: Any) -> tuple[Any, list[Any]]:
            return cvx.sum(cvx.multiply(coefficients, y)), []

        return ConcaveForm(tuple(range(scenario.n_users)), lambda bits: scale, outer)


def test_a_custom_objective_needs_a_form(two_users):
    refused = two_users.with_objective(SqrtSum())
    reason = get_method("sca").accepts(refused)
    assert reason is not None and "'test_sqrt_sum' is neither" in reason
    assert "sca" not in capable_methods(refused)
    declared = two_users.with_objective(DeclaredSqrtSum())
    assert get_method("sca").accepts(declared) is None
    r_sca = solve(declared, "sca", {"n_intervals": 40})
    r_nlp = solve(declared, "nlp", {"n_intervals": 40})
    assert r_sca.status == OPTIMAL and r_sca.stats["surrogate"] == "test_sqrt_sum_declared"
    assert r_sca.stats["objective"] == pytest.approx(r_nlp.stats["objective"], rel=REL)


# ----------------------------------------------------------------- agreement with the NLP


@pytest.fixture(scope="module")
def nlp_default(default_24):
    """The NLP optimum (N = 240, from flyhover) of every fair objective, solved once."""
    cache: dict[str, Any] = {}

    def get(kind: Any):
        key = str(kind)
        if key not in cache:
            cache[key] = solve(default_24.with_objective(kind), "nlp", {"n_intervals": 240})
        return cache[key]

    return get


@pytest.mark.parametrize("kind", [*FAIR, {"kind": "max_min", "shares": "demand"}], ids=str)
def test_default_scenario_agrees_with_nlp(default_24, nlp_default, kind):
    sc = default_24.with_objective(kind)
    r_nlp = nlp_default(kind)
    assert r_nlp.success, r_nlp.message
    r_sca = solve(sc, "sca", {"n_intervals": 240, "init": r_nlp})
    assert r_sca.status == OPTIMAL, r_sca.message
    assert r_sca.stats["surrogate"] == sc.objective.kind
    assert r_sca.stats["dpp"] is True
    assert r_sca.stats["iterations"] <= 5
    value, reference = r_sca.stats["objective"], r_nlp.stats["objective"]
    assert value == pytest.approx(reference, rel=REL)
    assert value >= reference - 1e-9 * abs(reference)  # from the optimum: no worse
    assert np.all(np.diff(r_sca.stats["objective_history"]) > 0)
    assert_feasible(r_sca)
    # The evaluator's objective (exact integral) is the Simpson one to O(delta^4).
    assert r_sca.objective == pytest.approx(value, rel=1e-6)
    assert np.abs(r_sca.trajectory.waypoints - r_nlp.trajectory.waypoints).max() < 0.05


def test_from_a_coarse_answer_reaches_the_fine_optimum(default_24, nlp_default):
    # Start in the NLP's answer region (its N = 120 optimum), not at the answer itself.
    kind = "max_min"
    sc = default_24.with_objective(kind)
    coarse = solve(sc, "nlp", {"n_intervals": 120})
    r_sca = solve(sc, "sca", {"n_intervals": 240, "init": coarse})
    assert r_sca.status == OPTIMAL, r_sca.message
    assert r_sca.stats["iterations"] > 2
    # The fine optimum of that region (the NLP from the default start reaches 5.1945, a
    # better optimum elsewhere; SCA and the NLP from the coarse answer both stop at 5.1855).
    fine = solve(sc, "nlp", {"n_intervals": 240, "init": coarse})
    assert r_sca.stats["objective"] == pytest.approx(fine.stats["objective"], rel=REL)


@pytest.mark.parametrize("init", ["flyhover", "straight"])
@pytest.mark.parametrize("kind", FAIR)
def test_small_scenario_agrees_with_nlp_from_the_same_start(two_users, kind, init):
    sc = two_users.with_objective(kind)
    opts = {"n_intervals": 80, "init": init}
    r_sca = solve(sc, "sca", opts)
    r_nlp = solve(sc, "nlp", opts)
    assert r_sca.status == OPTIMAL, r_sca.message
    assert r_sca.stats["objective"] == pytest.approx(r_nlp.stats["objective"], rel=REL)
    assert_feasible(r_sca)
    bits = r_sca.per_user_bits
    if kind == "max_min":
        shares = sc.weights  # b_k / w_k equal: the epigraph binds for both users
        assert bits[0] / shares[0] == pytest.approx(bits[1] / shares[1], rel=1e-5)
    if kind == "capped_sum":
        assert bits[0] == pytest.approx(6.0, rel=1e-5) and bits[1] < 5.0


# ----------------------------------------------------------------- monotone and feasible


@pytest.mark.parametrize("kind", FAIR)
def test_every_iterate_is_feasible_and_no_worse(two_users, kind):
    sc = two_users.with_objective(kind)
    opts = {"n_intervals": 40, "init": "straight"}
    full = solve(sc, "sca", opts)
    history = np.array(full.stats["objective_history"])
    candidates = np.array(full.stats["candidate_history"])
    assert history.size >= 4
    assert np.all(np.diff(history) > 0)
    # The minoriser itself: each candidate is no worse than its expansion point (noise).
    scale = max(1.0, abs(history[-1]))
    assert np.all(candidates >= history[: candidates.size] - 1e-9 * scale)
    assert full.stats["objective"] == pytest.approx(
        simpson_objective(sc, full.trajectory.waypoints), rel=1e-14)
    for k in (1, 2, 3):
        r = solve(sc, "sca", {**opts, "max_iter": k})
        assert_feasible(r)
        assert r.stats["iterations"] == k
        assert r.stats["objective"] == history[k]


def test_weighted_sum_keeps_the_sum_rate_surrogate(two_users):
    r = solve(two_users, "sca", {"n_intervals": 30})
    assert r.stats["surrogate"] == "weighted_sum"
    assert r.stats["subproblem_retries"] == 0
    # The fair machinery on the weighted sum, declared as a (linear) concave form: the
    # same optimum from the same start.
    linear = solve(two_users.with_objective(DeclaredLinear()), "sca", {"n_intervals": 30})
    assert linear.status == OPTIMAL
    assert linear.stats["surrogate"] == "test_linear_declared"
    assert linear.stats["objective"] == pytest.approx(r.stats["objective"], rel=1e-7)
    assert linear.stats["compile_time_s"] > 0


def test_trajectory_input_is_accepted(two_users):
    sc = two_users.with_objective("max_min")
    plan = Trajectory.uniform(flyhover_trajectory(sc, 20).waypoints, sc.horizon)
    r = solve(sc, "sca", {"n_intervals": 40, "init": plan, "max_iter": 2})
    assert r.stats["init"] == "Trajectory" and r.stats["iterations"] == 2
    assert_feasible(r)
