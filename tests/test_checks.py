"""uavap.checks (Props. 1-3, Pontryagin) on real plans, and ``uavap check``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from uavap import solvers
from uavap.analysis.static import static_optimum
from uavap.checks import (
    bounded_verdict,
    check_result,
    distance_to_point,
    format_report,
    integrated_costate,
    time_away_vs_horizon,
    time_within,
)
from uavap.cli import main
from uavap.io import write_result
from uavap.model import Trajectory, sum_rate, sum_rate_gradient
from uavap.solvers import make_result, solve
from uavap.solvers.baselines import flyhover_trajectory

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = str(ROOT / "examples" / "scenarios" / "default.toml")

PROPS = ("feasible", "prop1_distance", "prop2_slow_time", "prop3_loss")
PONTRYAGIN = (
    "pontryagin_max_angle", "pontryagin_rms_angle", "pontryagin_speed",
    "pontryagin_hover_costate", "pontryagin_hamiltonian",
)


def needs_nlp() -> None:
    if "nlp" not in solvers.methods():
        pytest.skip("method 'nlp' is not registered yet")


def verdicts(report) -> dict[str, str]:
    return {c.name: c.verdict for c in report.checks}


def check(report, name):
    return next(c for c in report.checks if c.name == name)


@pytest.fixture(scope="module")
def optimum(default_scenario):
    return static_optimum(default_scenario)


@pytest.fixture(scope="module")
def nlp_results(default_scenario):
    needs_nlp()
    return {
        t: solve(default_scenario.with_horizon(t), "nlp",
                 {"n_intervals": int(10 * t), "init": "flyhover"})
        for t in (24.0, 40.0)
    }


# --------------------------------------------------------------------------- geometry


def test_distance_and_time_within_are_exact():
    plan = Trajectory(np.array([0.0, 2.0, 5.0]), np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 3.0]]))
    dist, when = distance_to_point(plan, np.array([1.0, 0.5]))
    assert dist == pytest.approx(0.5) and when == pytest.approx(1.0)
    # Circle of radius 1 around (2, 0): the last unit of leg 1 and the first of leg 2.
    assert time_within(plan, np.array([2.0, 0.0]), 1.0) == pytest.approx(2.0)
    assert time_within(plan, np.array([10.0, 0.0]), 1.0) == 0.0


# --------------------------------------------------------------------------- good plans


@pytest.mark.parametrize("horizon", [24.0, 40.0])
def test_flyhover_passes_props_but_is_not_an_extremal(default_scenario, optimum, horizon):
    sc = default_scenario.with_horizon(horizon)
    report = check_result(solve(sc, "flyhover"), optimum=optimum)
    v = verdicts(report)
    assert all(v[name] == "PASS" for name in PROPS), format_report(report)
    assert report.prop1.distance == 0.0
    assert report.prop2.fraction_at_max_speed == pytest.approx(1.0)
    assert report.prop3.deficit == 0.0
    assert report.prop1.time_away == pytest.approx(12.8745, abs=1e-3)
    # Straight legs to x* are not Pontryagin extremals with several users: the costate
    # integrated back from the hover arc turns away from the heading (NLP gains 0.26 bit/Hz).
    assert report.costate.max_angle_deg > 30.0
    assert report.costate.hamiltonian_spread > 0.1
    assert v["pontryagin_hover_costate"] == "PASS"  # x* is a critical point of C
    assert not report.passed


@pytest.mark.parametrize("horizon", [24.0, 40.0])
def test_nlp_passes_every_check(nlp_results, optimum, horizon):
    result = nlp_results[horizon]
    assert result.status == "optimal"
    report = check_result(result, optimum=optimum)
    assert report.passed, format_report(report)
    assert report.prop1.distance < 1e-9
    assert report.prop3.deficit < -0.25  # beats fly-hover-fly by ~0.26 bit/Hz
    assert report.costate.max_angle_deg < 1e-3
    assert report.costate.hamiltonian_spread < 1e-3
    assert report.costate.hamiltonian_mean == pytest.approx(optimum.value, rel=1e-3)
    assert report.multipliers is not None and report.multipliers.kkt_residual < 1e-9


def test_multipliers_match_integrated_costate(nlp_results, optimum):
    result = nlp_results[24.0]
    report = check_result(result, optimum=optimum)
    a, b = report.multipliers.costates, report.costate.costates
    assert a.shape == b.shape == (240, 2)
    assert np.max(np.linalg.norm(a - b, axis=1)) < 1e-4 * report.costate.lambda_ref
    # The discrete costate equation with the NLP's Simpson weights, by hand.
    p, delta = result.trajectory.waypoints, 24.0 / 240
    mu = result.multipliers.speed
    lam = 2.0 * mu[:, None] * np.diff(p, axis=0)
    mids = sum_rate_gradient(result.scenario, (p[1:] + p[:-1]) / 2)
    dj = delta / 3 * (sum_rate_gradient(result.scenario, p[1:-1]) + mids[:-1] + mids[1:])
    assert np.abs(lam[1:] - lam[:-1] + dj).max() < 1e-9 * np.abs(lam).max()


def test_short_horizon_props_not_applicable(default_scenario, optimum):
    needs_nlp()
    sc = default_scenario.with_horizon(12.0)  # x* needs T >= 12.97
    report = check_result(solve(sc, "nlp", {"init": "flyhover"}), optimum=optimum)
    v = verdicts(report)
    assert not report.asymptotic
    assert [v[n] for n in PROPS[1:]] == ["n/a"] * 3
    assert report.passed, format_report(report)


def test_shortest_horizon_pontryagin_not_applicable(default_scenario, optimum):
    sc = default_scenario.with_horizon(default_scenario.min_horizon)
    report = check_result(solve(sc, "straight"), optimum=optimum)
    assert all(verdicts(report)[n] == "n/a" for n in PONTRYAGIN)
    assert report.passed


# --------------------------------------------------------------------------- bad plans


def _plan(scenario, times, points, name):
    return make_result(scenario, Trajectory(np.array(times, float), np.array(points, float)),
                       method=name, status="heuristic")


def test_detects_detour(default_scenario, optimum):
    sc = default_scenario
    x, poor = optimum.array, np.array([8.0, 0.0])
    t1 = np.linalg.norm(poor - sc.start)
    t2 = t1 + np.linalg.norm(x - poor)
    t3 = sc.horizon - np.linalg.norm(sc.end - x)
    result = _plan(sc, [0, t1, t2, t3, sc.horizon], [sc.start, poor, x, x, sc.end], "detour")
    report = check_result(result, optimum=optimum)
    v = verdicts(report)
    assert result.success and v["prop1_distance"] == "PASS"  # it does visit x*
    assert v["prop3_loss"] == "FAIL" and report.prop3.deficit > 10
    assert v["pontryagin_max_angle"] == "FAIL" and report.costate.max_angle_deg > 90
    assert v["pontryagin_hamiltonian"] == "FAIL"
    assert not report.passed


def test_detects_slow_leg(default_scenario, optimum):
    sc = default_scenario
    x = optimum.array
    e = (x - sc.start) / np.linalg.norm(x - sc.start)
    slow_end = sc.start + 2.0 * e  # 4 s at half speed
    t2 = 4.0 + np.linalg.norm(x - slow_end)
    t3 = sc.horizon - np.linalg.norm(sc.end - x)
    exact = _plan(sc, [0, 4.0, t2, t3, sc.horizon], [sc.start, slow_end, x, x, sc.end], "slow")
    gridded = make_result(sc, exact.trajectory.resample(240), method="slow", status="heuristic")
    for result in (exact, gridded):
        report = check_result(result, optimum=optimum)
        v = verdicts(report)
        assert v["prop2_slow_time"] == "FAIL", format_report(report)
        assert report.prop2.slow_time_away > 3.5
        assert v["pontryagin_speed"] == "FAIL"
        assert v["prop3_loss"] == "FAIL"


def test_detects_plan_that_never_hovers_at_x_star(default_scenario, optimum):
    sc = default_scenario
    second = np.asarray(optimum.local_maxima[1].point)
    report = check_result(
        make_result(sc, flyhover_trajectory(sc, hover_point=second), method="other",
                    status="heuristic"), optimum=optimum)
    v = verdicts(report)
    assert v["prop1_distance"] == "FAIL" and report.prop1.distance > 3
    assert v["prop3_loss"] == "FAIL"
    assert report.prop1.time_within == 0.0
    assert not report.passed


def test_straight_line_fails(default_scenario, optimum):
    report = check_result(solve(default_scenario, "straight"), optimum=optimum)
    v = verdicts(report)
    assert v["prop1_distance"] == v["prop2_slow_time"] == v["prop3_loss"] == "FAIL"


def test_nlp_local_optimum_at_other_maximum_is_extremal_but_fails_prop1(default_scenario,
                                                                          optimum):
    needs_nlp()
    sc = default_scenario
    second = np.asarray(optimum.local_maxima[1].point)
    init = flyhover_trajectory(sc, 240, hover_point=second)
    report = check_result(solve(sc, "nlp", {"n_intervals": 240, "init": init}), optimum=optimum)
    v = verdicts(report)
    assert v["prop1_distance"] == "FAIL" and v["prop3_loss"] == "FAIL"
    assert all(v[n] == "PASS" for n in PONTRYAGIN)  # a local extremal, hovering at a maximum


# --------------------------------------------------------------------------- one user


def test_one_user_closed_form(one_user):
    user = np.asarray(one_user.users[0].position)
    result = solve(one_user, "flyhover")
    report = check_result(result)
    assert report.passed, format_report(report)
    assert np.allclose(report.static_point, user, atol=1e-9)
    assert report.costate.anchor == "hover"
    assert report.costate.hover_costate_ratio < 1e-12
    assert report.costate.max_angle_deg < 1e-9
    assert report.costate.hamiltonian_spread < 1e-9
    # H = C(user) everywhere, so V |lambda| = C* - C(s) (radial C, straight legs).
    assert report.costate.hamiltonian_mean == pytest.approx(float(sum_rate(one_user, user)),
                                                            rel=1e-12)
    # Pointwise: V |lambda| = C* - C on every piece (H = C* with lambda = 0 on the hover).
    rep = integrated_costate(one_user, result.trajectory)
    nodes, weights = np.polynomial.legendre.leggauss(8)
    t = rep.times[:, :1] + (rep.times[:, 1:] - rep.times[:, :1]) * (nodes + 1) / 2
    mean_c = sum_rate(one_user, result.trajectory.sample(t)) @ (weights / 2)
    gap = float(sum_rate(one_user, user)) - mean_c
    speed = one_user.uav.max_speed
    assert np.allclose(speed * np.linalg.norm(rep.costates, axis=1), gap, atol=1e-9)


def test_one_user_nlp_agrees(one_user):
    needs_nlp()
    report = check_result(solve(one_user, "nlp", {"n_intervals": 200, "init": "flyhover"}))
    assert report.passed, format_report(report)
    assert report.costate.hover_costate_ratio < 1e-9


# --------------------------------------------------------------------------- Prop. 3 sweep

HORIZONS = [16.0, 24.0, 40.0, 80.0]


def test_time_away_bounded_flyhover(default_scenario):
    sweep = time_away_vs_horizon(default_scenario, HORIZONS, method="flyhover")
    away = [p.time_away for p in sweep.points]
    assert np.ptp(away) < 1e-9 and away[0] == pytest.approx(12.8745, abs=1e-3)
    assert sweep.verdict.bounded and sweep.verdict.spans_doubling
    assert sweep.verdict.reference_horizon == 40.0
    json.dumps(sweep.to_dict())


def test_time_away_bounded_nlp(default_scenario):
    needs_nlp()
    sweep = time_away_vs_horizon(default_scenario, HORIZONS, method="nlp",
                                 options={"init": "flyhover"})
    assert all(p.status == "optimal" for p in sweep.points)
    away = [p.time_away for p in sweep.points]
    assert np.ptp(away) < 0.2
    losses = [p.loss for p in sweep.points]
    assert np.ptp(losses) < 1e-6  # the loss C* T - J is the same constant for every T >= 16
    assert sweep.verdict.bounded


def test_bounded_verdict_flags_growth():
    grows = bounded_verdict(HORIZONS, [5.0 + 0.3 * t for t in HORIZONS])
    assert not grows.bounded and grows.increase == pytest.approx(12.0)
    sqrt_growth = bounded_verdict(HORIZONS, [2.0 * np.sqrt(t) for t in HORIZONS])
    assert not sqrt_growth.bounded
    flat = bounded_verdict(HORIZONS, [13.0, 13.01, 12.99, 13.0], abs_tol=0.2)
    assert flat.bounded
    short = bounded_verdict([16.0, 24.0], [13.0, 13.0])
    assert not short.spans_doubling and short.reference_horizon == 16.0
    with pytest.raises(ValueError):
        bounded_verdict([16.0], [13.0])


# --------------------------------------------------------------------------- report and CLI


def test_report_to_dict_is_json(default_scenario, optimum):
    report = check_result(solve(default_scenario, "flyhover"), optimum=optimum)
    data = json.loads(json.dumps(report.to_dict(include_costates=True)))
    assert data["passed"] is False
    assert {c["name"] for c in data["checks"]} >= set(PROPS) | set(PONTRYAGIN)
    assert len(data["costate"]["costates"]) == len(data["costate"]["times"])
    text = format_report(report)
    assert "overall: FAIL" in text and "prop1_distance" in text and "PASS" in text


def test_cli_check_pass_fail_and_bad_input(tmp_path, capsys, default_scenario, optimum):
    needs_nlp()
    good = tmp_path / "nlp.json"
    assert main(["solve", DEFAULT, "--method", "nlp", "--init", "flyhover",
                 "--out", str(good)]) == 0
    capsys.readouterr()
    assert main(["check", str(good)]) == 0
    out = capsys.readouterr().out
    assert "overall: PASS" in out and "multipliers_kkt_costate" in out
    assert main(["check", str(good), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["passed"] is True

    bad = tmp_path / "straight.json"
    assert main(["solve", DEFAULT, "--method", "straight", "--out", str(bad)]) == 0
    assert main(["check", str(bad)]) == 1
    assert "overall: FAIL" in capsys.readouterr().out

    second = np.asarray(optimum.local_maxima[1].point)
    other = tmp_path / "other.json"
    write_result(other, make_result(default_scenario,
                                    flyhover_trajectory(default_scenario, 240, hover_point=second),
                                    method="flyhover", status="heuristic"))
    assert main(["check", str(other), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert {c["name"]: c["verdict"] for c in data["checks"]}["prop1_distance"] == "FAIL"

    broken = tmp_path / "broken.json"
    broken.write_text('{"method": "nlp", "times": [0, 1]')
    assert main(["check", str(broken)]) == 2
    assert "error" in capsys.readouterr().err
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"method": "nlp", "status": "optimal"}))
    assert main(["check", str(partial)]) == 2
    assert main(["check", str(tmp_path / "missing.json")]) == 2
