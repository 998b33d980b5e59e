"""Time sharing for max-min fairness: closed forms, Caratheodory, duality, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from conftest import DEFAULT_TOML, make_scenario, scenarios
from uavap import static_optimum
from uavap.analysis.timesharing import in_ellipse, max_min_lp, time_sharing
from uavap.cli import main
from uavap.model.channel import rates, sum_rate


def test_two_symmetric_users_far_apart_share_the_time_half_and_half():
    # Users at (-10, 0) and (10, 0), 20 altitudes apart: by symmetry lambda = (1/2, 1/2),
    # so the hover points maximise R_1 + R_2 (x* and its mirror image, a hair inside the
    # users) and the value is C* / 2, each user getting the mean of R(0+) and R(20-).
    s = make_scenario([(-10.0, 0.0), (10.0, 0.0)], horizon=30.0, end=(0.0, 0.0))
    sharing = time_sharing(s)
    assert sharing.fractions == pytest.approx([0.5, 0.5], abs=1e-6)
    points = sharing.points[np.argsort(sharing.points[:, 0])]
    x_star = np.asarray(static_optimum(s).point)
    assert abs(x_star[0]) == pytest.approx(10.0, abs=0.01)  # nearly over a user
    assert points[1] == pytest.approx(np.abs(x_star), abs=1e-5)
    assert points[0] == pytest.approx(-np.abs(x_star), abs=1e-5)
    assert sharing.value == pytest.approx(static_optimum(s).value / 2, rel=1e-8)
    assert sharing.rates == pytest.approx([sharing.value] * 2, rel=1e-8)
    assert sharing.dual == pytest.approx([0.5, 0.5], abs=1e-6)


def test_one_user_hovers_above_it_all_the_time():
    s = make_scenario([(3.0, 4.0)], powers=[3.0], altitude=1.5, horizon=20.0, alpha=2.5)
    sharing = time_sharing(s)
    assert sharing.points.shape == (1, 2)
    assert sharing.fractions == pytest.approx([1.0])
    assert sharing.points[0] == pytest.approx([3.0, 4.0], abs=1e-7)
    assert sharing.value == pytest.approx(math.log2(1 + 3.0 * 1.5**-2.5), rel=1e-12)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_users=6))
def test_caratheodory_and_duality(scenario):
    sharing = time_sharing(scenario)
    served = np.flatnonzero(scenario.weights > 0)
    # Caratheodory: a vertex of the LP has at most as many hover points as served users.
    assert 1 <= sharing.points.shape[0] <= served.size
    assert sharing.fractions.sum() == pytest.approx(1.0, abs=1e-12)
    assert (sharing.fractions > 0).all()
    # The value is the smallest average rate per share, recomputed from the rates.
    average = sharing.fractions @ rates(scenario, sharing.points)
    assert sharing.value == pytest.approx(np.min(average[served] / scenario.weights[served]),
                                          rel=1e-12)
    # Duality: lambda is a distribution; the hover points maximise C_lambda at the value,
    # and no local maximum of C_lambda beats it (column generation converged).
    assert sharing.dual.sum() == pytest.approx(1.0, abs=1e-9) and (sharing.dual >= 0).all()
    scale = float(np.max(sharing.dual_weights))  # shares may span hundreds of decades
    weighted = scenario.with_weights((sharing.dual_weights / scale).tolist())
    assert sum_rate(weighted, sharing.points) * scale == pytest.approx(sharing.value, rel=1e-5)
    assert static_optimum(weighted).value * scale <= sharing.value * (1 + 1e-5)
    assert sharing.gap <= 1e-5


def test_the_default_scenario_uses_five_points(default_scenario):
    # Measured: 0.3282626 bit/s/Hz per user, five hover points near the users.
    sharing = time_sharing(default_scenario.with_objective("max_min"))
    assert sharing.value == pytest.approx(0.3282626, abs=2e-7)
    assert sharing.points.shape == (5, 2)
    gaps = np.linalg.norm(sharing.points[:, None] - default_scenario.user_positions[None], axis=-1)
    assert gaps.min(axis=1).max() < 0.6  # measured 0.08 .. 0.55
    assert sharing.rates == pytest.approx([sharing.value] * 5, rel=1e-6)


def test_demand_shares_scale_the_value(default_scenario):
    users = tuple(dataclasses.replace(u, demand=d)
                  for u, d in zip(default_scenario.users, [1, 2, 1, 2, 1], strict=True))
    s = dataclasses.replace(default_scenario, users=users).with_objective(
        {"kind": "max_min", "shares": "demand"})
    sharing = time_sharing(s)
    assert sharing.share_kind == "demand"
    assert sharing.rates / s.demands == pytest.approx([sharing.value] * 5, rel=1e-6)
    # Doubling every demand halves the value and keeps the plan.
    doubled = dataclasses.replace(s, users=tuple(dataclasses.replace(u, demand=2 * u.demand)
                                                 for u in users))
    assert time_sharing(doubled).value == pytest.approx(sharing.value / 2, rel=1e-7)
    # The shares can also be asked for explicitly.
    assert time_sharing(s, shares="weight").value == pytest.approx(
        time_sharing(default_scenario).value, rel=1e-9)


def test_users_without_weight_are_not_served():
    s = make_scenario([(0.0, 0.0), (6.0, 0.0), (50.0, 50.0)], weights=[1.0, 1.0, 0.0],
                      horizon=20.0)
    sharing = time_sharing(s)
    assert sharing.dual[2] == 0 and math.isnan(sharing.shares[2])
    two = make_scenario([(0.0, 0.0), (6.0, 0.0)], horizon=20.0)
    assert sharing.value == pytest.approx(time_sharing(two).value, rel=1e-8)


def test_reachable_time_sharing_stays_in_the_ellipse(default_scenario):
    s = default_scenario.with_objective("max_min")
    free = time_sharing(s)
    short_scenario = s.with_horizon(12.0)
    short = time_sharing(short_scenario, reachable=True)
    assert in_ellipse(short_scenario, short.points).all()
    assert short.value < free.value * 0.8  # measured 0.2380 against 0.3283
    # With a long horizon every hover point is reachable: the same optimum.
    assert time_sharing(s, reachable=True).value == pytest.approx(free.value, rel=1e-7)


def test_max_min_lp_small_case():
    # Two columns (1, 0) and (0, 2): mu = (2/3, 1/3), value 2/3, lambda = (2/3, 1/3).
    solution = max_min_lp(np.array([[1.0, 0.0], [0.0, 2.0]]))
    assert solution.value == pytest.approx(2 / 3)
    assert solution.mu == pytest.approx([2 / 3, 1 / 3])
    assert solution.dual == pytest.approx([2 / 3, 1 / 3])


def test_max_min_lp_restricted_master_matches_the_direct_lp():
    rng = np.random.default_rng(3)
    matrix = rng.uniform(0.0, 1.0, (6, 5000)) ** 4
    solution = max_min_lp(matrix)
    assert np.count_nonzero(solution.mu) <= 6
    # Optimal over all 5000 columns: no column beats the value for the dual weights.
    assert np.max(solution.dual @ matrix) <= solution.value * (1 + 1e-6)
    assert np.min(matrix @ solution.mu) == pytest.approx(solution.value, rel=1e-7)


def test_cli_optimum_max_min(capsys):
    assert main(["optimum", str(DEFAULT_TOML), "--objective", "max_min"]) == 0
    out = capsys.readouterr().out
    assert "5 hover points" in out and "value = 0.328263" in out
    assert main(["optimum", str(DEFAULT_TOML), "--objective", "max_min", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert sum(data["fractions"]) == pytest.approx(1.0)
    assert len(data["points"]) == 5 and data["share_kind"] == "weight"
    # Without the flag the static optimum, as before.
    assert main(["optimum", str(DEFAULT_TOML)]) == 0
    assert capsys.readouterr().out.startswith("x*  = ")
