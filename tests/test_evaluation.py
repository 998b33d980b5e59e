"""The solver-independent evaluator: throughput quadrature, per-user bits, feasibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from conftest import make_scenario
from uavap.model import evaluation
from uavap.model.channel import sum_rate
from uavap.model.evaluation import (
    POSITION_TOLERANCE,
    SPEED_TOLERANCE,
    check_feasibility,
    evaluate,
    per_user_bits,
    quadrature_nodes,
    throughput,
)
from uavap.model.trajectory import Trajectory


def reference_throughput(s, tr: Trajectory) -> float:
    """Adaptive quadrature per segment, split at the closest approach to every user."""
    total = 0.0
    for i in range(tr.n_segments):
        a, b = tr.waypoints[i], tr.waypoints[i + 1]
        dt = tr.durations[i]
        d = b - a
        length2 = float(d @ d)
        if length2 == 0.0:
            total += dt * float(sum_rate(s, a))
            continue
        closest = np.clip((s.user_positions - a) @ d / length2, 0.0, 1.0)
        breaks = sorted({float(c) for c in closest if 0.0 < c < 1.0})
        value, _ = quad(
            lambda u, a=a, d=d: float(sum_rate(s, a + u * d)),
            0.0, 1.0, points=breaks or None, epsabs=0.0, epsrel=2e-13, limit=2000,
        )
        total += dt * value
    return total


def test_hover_is_exactly_T_times_C(default_scenario, one_user):
    for s, p in ((default_scenario, [3.0, 4.0]), (one_user, [3.0, 4.0]), (one_user, [-7, 2])):
        tr = Trajectory.hover(p, s.horizon)
        want = s.horizon * float(sum_rate(s, np.array(p, dtype=float)))
        assert throughput(s, tr) == pytest.approx(want, rel=1e-12)


def test_hover_then_move_then_hover_segments_add(default_scenario):
    s = default_scenario
    tr = Trajectory([0.0, 3.0, 13.0, 24.0], [[0, 0], [0, 0], [8, 8], [8, 8]])
    line = Trajectory([0.0, 10.0], [[0, 0], [8, 8]])
    want = 3.0 * float(sum_rate(s, np.zeros(2))) + throughput(s, line)
    want += 11.0 * float(sum_rate(s, np.array([8.0, 8.0])))
    assert throughput(s, tr) == pytest.approx(want, rel=1e-13)


CASES = {
    # default scenario, straight line
    "default-straight": (
        dict(positions=[[1.5, 6.5], [2, 5], [3, 7], [6.5, 2], [5, 3.5]], end=(8.0, 8.0),
             horizon=24.0),
        [[0, 0], [8, 8]],
    ),
    # one long segment over many users, low altitude (sharp peaks)
    "long-low": (
        dict(positions=[[x, 0.3 * x] for x in range(-20, 31, 5)], start=(-20.0, -20.0),
             end=(30.0, 25.0), altitude=0.3, horizon=100.0, alpha=2.0),
        [[-20, -20], [30, 25]],
    ),
    # passes right over a user at alpha = 4, several segments incl. a hover
    "over-user-alpha4": (
        dict(positions=[[2.0, 2.0], [5.0, -1.0], [0.0, 6.0]], end=(6.0, 0.0), horizon=30.0,
             alpha=4.0, altitude=0.5),
        [[0, 0], [2, 2], [2, 2], [5, -1], [6, 0]],
    ),
    # a very long segment with a high altitude
    "long-high": (
        dict(positions=[[0.0, 50.0], [100.0, -30.0], [250.0, 10.0]], start=(0.0, 0.0),
             end=(300.0, 0.0), altitude=5.0, horizon=300.0, alpha=2.7),
        [[0, 0], [300, 0]],
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_adaptive_reference_within_1e10(name):
    kwargs, points = CASES[name]
    s = make_scenario(**kwargs)
    points = np.asarray(points, dtype=float)
    n = len(points) - 1
    times = np.linspace(0.0, s.horizon, n + 1)
    tr = Trajectory(times, points)
    got = throughput(s, tr)
    want = reference_throughput(s, tr)
    assert abs(got - want) <= 1e-10 * abs(want)


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_own_rule_refined_16x(name, monkeypatch):
    kwargs, points = CASES[name]
    s = make_scenario(**kwargs)
    points = np.asarray(points, dtype=float)
    tr = Trajectory(np.linspace(0.0, s.horizon, len(points)), points)
    got = throughput(s, tr)
    monkeypatch.setattr(evaluation, "PIECES_PER_ALTITUDE", 64)
    fine = throughput(s, tr)
    assert quadrature_nodes(s, tr)[0].shape[0] > 10 * (len(points) - 1)
    assert abs(got - fine) <= 1e-10 * abs(fine)


def test_quadrature_weights_sum_to_durations(default_scenario):
    tr = Trajectory([0.0, 2.0, 5.0, 24.0], [[0, 0], [1, 1], [1, 1], [8, 8]])
    pts, w = quadrature_nodes(default_scenario, tr)
    assert pts.shape == (w.size, 2)
    assert w.sum() == pytest.approx(24.0, rel=1e-14)
    assert np.all(w > 0)
    # Length 8*sqrt(2)*... pieces per segment: ceil(L / (h/4)); a hover is one piece.
    pieces = (
        math.ceil(math.sqrt(2) / 0.25) + 1 + math.ceil(math.hypot(7, 7) / 0.25)
    )
    assert w.size == pieces * evaluation.GAUSS_ORDER


def test_per_user_bits_sum_to_throughput(default_scenario):
    s = default_scenario.with_weights([0.5, 2.0, 0.0, 1.0, 3.0])
    tr = Trajectory([0.0, 6.0, 18.0, 24.0], [[0, 0], [2, 5], [5, 3.5], [8, 8]])
    bits = per_user_bits(s, tr)
    assert bits.shape == (5,)
    assert np.all(bits > 0)  # unweighted: user 2 still gets bits
    assert bits @ s.weights == pytest.approx(throughput(s, tr), rel=1e-14)
    ev = evaluate(s, tr)
    assert ev.throughput == pytest.approx(throughput(s, tr), rel=1e-15)
    np.testing.assert_allclose(ev.per_user_bits, bits, rtol=1e-15)
    assert ev.feasibility == check_feasibility(s, tr)
    # Hovering on one user: that user's bits are T * log2(1 + P / (sigma^2 h^2)) = 24.
    hover = per_user_bits(s, Trajectory.hover(s.user_positions[1], 24.0))
    assert hover[1] == pytest.approx(24.0, rel=1e-13)


def test_feasibility_report_on_crafted_plan(default_scenario):
    s = default_scenario  # V = 1, start (0,0), end (8,8), T = 24
    tr = Trajectory(
        [0.0, 2.0, 4.0, 10.0, 24.0],
        [[0.1, 0.0], [3.1, 0.0], [4.1, 0.0], [4.1, 10.0], [8.0, 8.3]],
    )
    rep = check_feasibility(s, tr)
    assert rep.start_error == pytest.approx(0.1, rel=1e-12)
    assert rep.end_error == pytest.approx(0.3, rel=1e-12)
    assert rep.horizon_error == 0.0
    # Ratios: 3/2, 1/2, 10/6, |(3.9, -1.7)| / 14.
    assert rep.max_speed_ratio == pytest.approx(10 / 6, rel=1e-14)
    assert rep.violating_segments == (0, 2)
    assert rep.feasible is False
    text = rep.summary()
    assert text.startswith("infeasible: ")
    assert "start off by 0.1" in text and "end off by 0.3" in text
    assert "2 segment(s) over the speed limit" in text


def test_wrong_horizon_reported(default_scenario):
    tr = Trajectory([0.0, 20.0], [[0, 0], [8, 8]])
    rep = check_feasibility(default_scenario, tr)
    assert rep.horizon_error == pytest.approx(4.0)
    assert not rep.feasible
    assert "ends at the wrong time (off by 4)" in rep.summary()


def test_feasible_summary(default_scenario):
    tr = Trajectory([0.0, 24.0], [[0, 0], [8, 8]])
    rep = check_feasibility(default_scenario, tr)
    assert rep.feasible and rep.violating_segments == ()
    assert rep.max_speed_ratio == pytest.approx(8 * math.sqrt(2) / 24, rel=1e-14)
    assert rep.summary().startswith("feasible (max speed ratio 0.4714")


@pytest.mark.parametrize(("factor", "ok"), [(0.5, True), (2.0, False)])
def test_speed_tolerance_boundary(factor, ok):
    s = make_scenario([[1.0, 1.0]], end=(10.0, 0.0), horizon=10.0)  # min horizon 10
    ratio = 1.0 + factor * SPEED_TOLERANCE
    # Segment 0 flies at ratio * V, segment 1 is slow enough to end on time.
    t1 = 5.0
    x1 = ratio * t1
    tr = Trajectory([0.0, t1, 10.0], [[0.0, 0.0], [x1, 0.0], [10.0, 0.0]])
    rep = check_feasibility(s, tr)
    assert rep.max_speed_ratio == pytest.approx(ratio, rel=1e-14)
    assert rep.feasible is ok
    assert rep.violating_segments == (() if ok else (0,))


@pytest.mark.parametrize(("factor", "ok"), [(0.5, True), (2.0, False)])
@pytest.mark.parametrize("where", ["start", "end"])
def test_position_tolerance_boundary(where, factor, ok):
    s = make_scenario([[1.0, 1.0]], end=(3.0, 0.0), horizon=10.0)
    off = factor * POSITION_TOLERANCE
    start = [0.0, off] if where == "start" else [0.0, 0.0]
    end = [3.0, off] if where == "end" else [3.0, 0.0]
    rep = check_feasibility(s, Trajectory([0.0, 10.0], [start, end]))
    assert getattr(rep, f"{where}_error") == pytest.approx(off, rel=1e-12)
    assert rep.feasible is ok


@pytest.mark.parametrize(("factor", "ok"), [(0.5, True), (2.0, False)])
def test_horizon_tolerance_boundary(factor, ok):
    t = 1.0 + factor * POSITION_TOLERANCE
    s = make_scenario([[1.0, 1.0]], end=(0.5, 0.0), horizon=1.0)
    rep = check_feasibility(s, Trajectory([0.0, t], [[0, 0], [0.5, 0]]))
    assert rep.horizon_error == pytest.approx(factor * POSITION_TOLERANCE, rel=1e-6)
    assert rep.feasible is ok
