"""Propulsion energy: the rotary-wing model, exact plan energy, results and the CLI."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from conftest import ROOT
from uavap import solve
from uavap.cli import main
from uavap.errors import ValidationError
from uavap.io import load_scenario
from uavap.io.results import load_result, result_to_dict, write_result
from uavap.model import Scenario
from uavap.model.energy import (
    RotaryWing,
    bent_path,
    cheapest_flight,
    fly_path,
    power_model_summary,
    propulsion_from_dict,
    trajectory_energy,
)
from uavap.model.objective import NUMPY_OPS as NUMPY_OPS_SQRT
from uavap.model.trajectory import Trajectory

ENERGY_TOML = ROOT / "examples" / "scenarios" / "energy-1km.toml"
URBAN_TOML = ROOT / "examples" / "scenarios" / "urban-1km.toml"


@pytest.fixture(scope="module")
def energy_scenario() -> Scenario:
    return load_scenario(ENERGY_TOML)


def test_table_one_closed_forms() -> None:
    """P0 and Pi from their closed forms at Table I (the paper: 79.86 W and 88.63 W)."""
    r = RotaryWing()
    p0 = 0.012 / 8 * 1.225 * 0.05 * 0.503 * 300.0**3 * 0.4**3
    pi = 1.1 * 20.0**1.5 / math.sqrt(2 * 1.225 * 0.503)
    assert r.blade_profile_power == pytest.approx(p0, rel=1e-14)
    assert r.induced_power == pytest.approx(pi, rel=1e-14)
    assert round(p0, 2) == 79.86 and round(pi, 2) == 88.63
    assert r.power(0.0) == pytest.approx(p0 + pi, rel=1e-14)


def test_power_matches_eq_12_literally() -> None:
    """The cancellation-free induced term equals the paper's form of eq. (12)."""
    r = RotaryWing()
    v = np.linspace(0.0, 60.0, 121)
    v0 = 4.03
    literal = (r.blade_profile_power * (1 + 3 * v**2 / 120.0**2)
               + r.induced_power * np.sqrt(np.sqrt(1 + v**4 / (4 * v0**4)) - v**2 / (2 * v0**2))
               + 0.5 * 0.6 * 1.225 * 0.05 * 0.503 * v**3)
    np.testing.assert_allclose(r.power(v), literal, rtol=1e-9)


def test_characteristic_speeds_are_numerical_minima() -> None:
    """v_mp minimises P and v_mr minimises P / v (brute force on a fine grid)."""
    r = RotaryWing()
    v = np.linspace(1e-3, 60.0, 600_001)
    p = r.power(v)
    assert r.min_power_speed() == pytest.approx(v[np.argmin(p)], abs=2e-4)
    assert r.max_range_speed() == pytest.approx(v[np.argmin(p / v)], abs=2e-4)
    assert r.power(r.min_power_speed()) <= p.min() + 1e-9
    # Zeng, Xu, Zhang 2019 (Sec. III): about 10.2 m/s and 18.3 m/s at Table I.
    assert round(r.min_power_speed(), 1) == 10.2
    assert round(r.max_range_speed(), 1) == 18.3
    # Stationarity: P'(v_mp) = 0 and P'(v_mr) = P(v_mr) / v_mr (the tangent from the origin).
    h = 1e-5
    vmr = r.max_range_speed()
    slope = (r.power(vmr + h) - r.power(vmr - h)) / (2 * h)
    assert slope == pytest.approx(r.power(vmr) / vmr, rel=1e-6)


def test_summary_and_clipping() -> None:
    r = RotaryWing()
    s = power_model_summary(r, 15.0)
    assert s["power_at_max_speed_w"] == pytest.approx(float(r.power(15.0)))
    assert s["admissible_max_range_speed_m_s"] == 15.0
    assert s["admissible_min_power_speed_m_s"] == pytest.approx(s["min_power_speed_m_s"])
    heavier = RotaryWing(weight=40.0)
    assert heavier.induced_power == pytest.approx(r.induced_power * 2**1.5)


def test_smooth_power_is_an_upper_bound_with_bounded_error() -> None:
    r = RotaryWing()
    v = np.concatenate([[0.0], np.geomspace(1e-6, 30.0, 2000)])
    for eps in (1e-3, 1e-2, 1.0):
        smooth = r.smooth_power(v * v, NUMPY_OPS_SQRT, eps)
        diff = smooth - r.power(v)
        assert np.all(diff >= -1e-12)
        assert np.all(diff <= r.smoothing_error_bound(30.0, eps) * (1 + 1e-9) + 1e-12)
        # the bound is attained in the limit v >> eps
        assert diff.max() >= 0.5 * r.smoothing_error_bound(30.0, eps)


def test_smooth_power_derivatives_finite_at_hover() -> None:
    """CasADi derivatives of the smooth energy of a step are finite at zero speed."""
    ca = pytest.importorskip("casadi")
    r = RotaryWing()
    d = ca.SX.sym("d", 2)
    dt = 2.0
    ops = type("Ops", (), {"sqrt": staticmethod(ca.sqrt)})()
    energy = dt * r.smooth_power(ca.sumsqr(d) / dt**2, ops)
    grad = ca.Function("g", [d], [ca.gradient(energy, d)])
    hess = ca.Function("h", [d], [ca.hessian(energy, d)[0]])
    for point in ([0.0, 0.0], [1e-12, 0.0], [3.0, 4.0]):
        assert np.all(np.isfinite(np.asarray(grad(point))))
        assert np.all(np.isfinite(np.asarray(hess(point))))
    # at hover the gradient vanishes and the Hessian is the induced + profile curvature
    assert np.allclose(np.asarray(grad([0.0, 0.0])), 0.0)


def test_exact_energy_of_a_piecewise_linear_plan() -> None:
    r = RotaryWing()
    # 100 m in 10 s (10 m/s), hover 5 s, 200 m in 10 s (20 m/s)
    plan = Trajectory(np.array([0.0, 10.0, 15.0, 25.0]),
                      np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 0.0], [100.0, 200.0]]))
    expected = 10 * r.power(10.0) + 5 * r.power(0.0) + 10 * r.power(20.0)
    assert trajectory_energy(r, plan) == pytest.approx(expected, rel=1e-14)
    # resampling a constant-speed straight flight keeps its energy
    line = Trajectory.uniform(np.array([[0.0, 0.0], [300.0, 400.0]]), 50.0)
    assert trajectory_energy(r, line.resample(37)) == pytest.approx(50 * r.power(10.0),
                                                                    rel=1e-12)


def test_cheapest_flight() -> None:
    r = RotaryWing()
    vmp = r.min_power_speed()
    # a long horizon: cruise at the min-power speed (cheaper than hovering)
    slow = cheapest_flight(r, 1000.0, 200.0, 30.0)
    assert slow.speeds == pytest.approx((vmp,))
    assert slow.energy == pytest.approx(200 * r.power(vmp), rel=1e-9)
    assert slow.energy < 200 * r.power(0.0)
    # a short one: straight at D / T
    fast = cheapest_flight(r, 1000.0, 40.0, 30.0)
    assert fast.energy == pytest.approx(40 * r.power(25.0), rel=1e-12)
    for c, d in ((slow, 1000.0), (fast, 1000.0), (cheapest_flight(r, 0.0, 60.0, 30.0), 0.0)):
        plan = c.trajectory((0.0, 0.0), (d, 0.0))
        assert trajectory_energy(r, plan) == pytest.approx(c.energy, rel=1e-9)
        assert plan.waypoints[-1] == pytest.approx([d, 0.0])
        assert plan.horizon == pytest.approx(c.horizon)
        assert np.all(plan.speeds <= 30.0 * (1 + 1e-12))
        assert c.lower_bound <= c.energy
    # no plan of random speeds covering the distance beats it
    rng = np.random.default_rng(1)
    for _ in range(200):
        durations = rng.dirichlet(np.ones(5)) * 200.0
        speeds = rng.uniform(0.0, 30.0, 5)
        if speeds @ durations < 1000.0:
            continue
        assert durations @ r.power(speeds) >= slow.lower_bound


def test_bent_path_and_fly_path() -> None:
    path = bent_path((0.0, 0.0), (300.0, 0.0), 500.0)
    assert np.hypot(*np.diff(path, axis=0).T).sum() == pytest.approx(500.0)
    plan = fly_path(path, [20.0, 10.0], [15.0, 20.0])
    assert plan.length == pytest.approx(500.0)
    assert sorted(set(np.round(plan.speeds, 9))) == [10.0, 20.0]


def test_propulsion_table_validation(energy_scenario: Scenario) -> None:
    data = energy_scenario.to_dict()
    assert Scenario.from_dict(data) == energy_scenario
    bad = copy.deepcopy(data)
    bad["uav"]["propulsion"] = {"model": "rotary_wing", "weight": -1.0}
    with pytest.raises(ValidationError, match=r"uav.propulsion.weight.*> 0"):
        Scenario.from_dict(bad)
    bad["uav"]["propulsion"] = {"model": "rotary_wing", "wieght": 1.0}
    with pytest.raises(ValidationError, match=r"uav.propulsion.wieght.*did you mean"):
        Scenario.from_dict(bad)
    bad["uav"]["propulsion"] = {"model": "jet"}
    with pytest.raises(ValidationError, match=r"uav.propulsion.model"):
        Scenario.from_dict(bad)
    assert propulsion_from_dict({"tip_speed": 100.0}).tip_speed == 100.0
    for huge in ({"weight": 1e300}, {"blade_angular_velocity": 1e200}):
        bad["uav"]["propulsion"] = {"model": "rotary_wing", **huge}
        with pytest.raises(ValidationError, match=r"uav.propulsion gives a power"):
            Scenario.from_dict(bad)
    bad["uav"]["propulsion"] = "rotary_wing"
    with pytest.raises(ValidationError, match=r"uav.propulsion must be a table"):
        Scenario.from_dict(bad)


def test_normalised_scenario_refuses_propulsion() -> None:
    data = load_scenario(ROOT / "examples" / "scenarios" / "default.toml").to_dict()
    data["uav"]["propulsion"] = {"model": "rotary_wing"}
    with pytest.raises(ValidationError, match=r"uav.propulsion.*physical units"):
        Scenario.from_dict(data)


def test_results_report_exact_energy(energy_scenario: Scenario, tmp_path) -> None:
    result = solve(energy_scenario, method="flyhover")
    assert result.energy_j == pytest.approx(
        trajectory_energy(energy_scenario.propulsion, result.trajectory), rel=1e-14)
    data = result_to_dict(result)
    assert data["energy_j"] == pytest.approx(result.energy_j)
    assert data["bits_per_joule"] == pytest.approx(result.throughput * 1e6 / result.energy_j)
    path = write_result(tmp_path / "r.json", result)
    assert load_result(path).energy_j == pytest.approx(result.energy_j, rel=1e-14)
    # the same plan without a propulsion model has no energy and no key
    urban = load_scenario(URBAN_TOML)
    plain = solve(urban, method="flyhover")
    assert plain.energy_j is None and "energy_j" not in result_to_dict(plain)
    assert plain.throughput == pytest.approx(result.throughput, rel=1e-14)


def test_cli_power_model(capsys, tmp_path) -> None:
    assert main(["power-model", str(ENERGY_TOML), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    r = RotaryWing()
    assert data["P0_w"] == pytest.approx(r.blade_profile_power)
    assert data["Pi_w"] == pytest.approx(r.induced_power)
    assert data["hover_power_w"] == pytest.approx(r.blade_profile_power + r.induced_power)
    assert data["power_at_max_speed_w"] == pytest.approx(float(r.power(30.0)))
    assert data["min_power_speed_m_s"] == pytest.approx(10.2125, abs=1e-3)
    assert data["max_range_speed_m_s"] == pytest.approx(18.2951, abs=1e-3)
    figure = tmp_path / "p.png"
    assert main(["power-model", str(ENERGY_TOML), "--plot", str(figure)]) == 0
    out = capsys.readouterr().out
    assert "max range" in out and figure.stat().st_size > 0
    assert main(["power-model", str(URBAN_TOML)]) == 2
    assert "uav.propulsion is missing" in capsys.readouterr().err


def test_cli_plot_power(tmp_path, capsys) -> None:
    out = tmp_path / "r.json"
    assert main(["solve", str(ENERGY_TOML), "--method", "straight", "--out", str(out)]) == 0
    assert "energy      " in capsys.readouterr().out
    figure = tmp_path / "power.png"
    assert main(["plot", str(out), "--kind", "power", "--out", str(figure)]) == 0
    assert figure.stat().st_size > 0


def test_cli_validate_reports_the_least_energy(capsys) -> None:
    assert main(["validate", str(ENERGY_TOML)]) == 0
    out = capsys.readouterr().out
    least = cheapest_flight(RotaryWing(), math.hypot(1000.0, 1000.0), 200.0, 30.0).energy
    assert f"needs {least:.6g} J" in out
