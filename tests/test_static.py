"""The static optimum x* = argmax C and the local maxima of C."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from scipy.optimize import minimize

from conftest import make_scenario, scenarios
from uavap.analysis.static import static_optimum
from uavap.model.channel import sum_rate, sum_rate_gradient, sum_rate_hessian


def assert_local_maxima(s, opt) -> None:
    """Every returned maximum: gradient ~ 0, Hessian NSD, value = C(point), best first."""
    pts = np.array([m.point for m in opt.local_maxima])
    values = np.array([m.value for m in opt.local_maxima])
    np.testing.assert_allclose(values, sum_rate(s, pts), rtol=1e-14)
    assert np.all(np.diff(values) <= 0)
    assert opt.point == opt.local_maxima[0].point and opt.value == values[0]
    grad = np.linalg.norm(sum_rate_gradient(s, pts), axis=1)
    scale = float(s.weights.sum()) / s.uav.altitude  # C varies on the scale of h
    assert np.all(grad <= 1e-8 * scale), grad
    eig = np.linalg.eigvalsh(sum_rate_hessian(s, pts))
    assert np.all(eig[:, -1] <= 1e-7 * np.abs(eig).max(axis=1))


def dense_grid(s, n: int = 201, pad: float = 1.0) -> np.ndarray:
    lo = s.user_positions.min(axis=0) - pad * s.uav.altitude
    hi = s.user_positions.max(axis=0) + pad * s.uav.altitude
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    return np.column_stack([gx.ravel(), gy.ravel()])


def test_one_user_optimum_is_the_user(one_user):
    opt = static_optimum(one_user)
    np.testing.assert_allclose(opt.point, (3.0, 4.0), rtol=0, atol=1e-9)
    assert opt.value == pytest.approx(2.0 * np.log2(1 + 6.0), rel=1e-14)
    assert len(opt.local_maxima) == 1 and not opt.tie
    np.testing.assert_array_equal(opt.array, np.asarray(opt.point))


@pytest.mark.parametrize("alpha", [2.0, 3.0, 4.0])
def test_one_user_anywhere(alpha):
    s = make_scenario([[-123.25, 77.5]], altitude=2.5, alpha=alpha)
    opt = static_optimum(s)
    np.testing.assert_allclose(opt.point, (-123.25, 77.5), rtol=0, atol=1e-9)


def test_two_equal_far_users_tie():
    s = make_scenario([[0.0, 0.0], [10.0, 0.0]])
    opt = static_optimum(s)
    assert opt.tie is True
    assert len(opt.local_maxima) == 2
    pts = sorted(m.point for m in opt.local_maxima)
    # Each maximum is pulled a little towards the other user, symmetrically.
    assert 0.0 < pts[0][0] < 0.1 and pts[1][0] == pytest.approx(10.0 - pts[0][0], abs=1e-9)
    assert abs(pts[0][1]) <= 1e-9 and abs(pts[1][1]) <= 1e-9
    assert opt.local_maxima[0].value == pytest.approx(opt.local_maxima[1].value, rel=1e-12)
    assert_local_maxima(s, opt)


def test_unequal_weights_break_the_tie():
    s = make_scenario([[0.0, 0.0], [10.0, 0.0]], weights=[1.0, 1.01])
    opt = static_optimum(s)
    assert opt.tie is False and len(opt.local_maxima) == 2
    assert opt.point[0] > 9.9


def test_two_close_users_merge_into_one_maximum_between_them():
    s = make_scenario([[-0.3, 0.0], [0.3, 0.0]])
    opt = static_optimum(s)
    assert len(opt.local_maxima) == 1 and not opt.tie
    np.testing.assert_allclose(opt.point, (0.0, 0.0), rtol=0, atol=1e-9)
    assert_local_maxima(s, opt)


def test_close_users_unequal_weights_max_between_nearer_heavier():
    s = make_scenario([[0.0, 0.0], [0.5, 0.0]], weights=[1.0, 2.0])
    opt = static_optimum(s)
    assert len(opt.local_maxima) == 1
    assert 0.25 < opt.point[0] < 0.5 and abs(opt.point[1]) < 1e-9


@pytest.mark.parametrize("n", [3, 4, 6])
def test_symmetric_ring_gives_centre(n):
    # n equal users on a circle of radius 0.5 h: C has a single maximum at the centre.
    ang = 2 * np.pi * np.arange(n) / n
    s = make_scenario(np.column_stack([2 + 0.5 * np.cos(ang), -1 + 0.5 * np.sin(ang)]))
    opt = static_optimum(s)
    np.testing.assert_allclose(opt.point, (2.0, -1.0), rtol=0, atol=1e-9)


def test_mirrored_layout_gives_mirrored_optimum():
    rng = np.random.default_rng(4)
    pos = rng.uniform(0, 6, size=(7, 2))
    w = rng.uniform(0.2, 2.0, size=7)
    a = static_optimum(make_scenario(pos, w))
    b = static_optimum(make_scenario(pos * [-1.0, 1.0], w))
    np.testing.assert_allclose(b.point, (-a.point[0], a.point[1]), rtol=0, atol=1e-8)
    assert b.value == pytest.approx(a.value, rel=1e-13)
    assert len(a.local_maxima) == len(b.local_maxima)


def test_symmetric_pairs_give_symmetric_optimum():
    # Mirror-symmetric about x = 0 with a heavy user on the axis: x* on the axis.
    s = make_scenario([[-1, 0], [1, 0], [-2, 3], [2, 3], [0, 1]], weights=[1, 1, 1, 1, 3])
    opt = static_optimum(s)
    assert abs(opt.point[0]) <= 1e-9


def test_default_scenario_optimum(default_scenario):
    opt = static_optimum(default_scenario)
    assert_local_maxima(default_scenario, opt)
    grid = dense_grid(default_scenario)
    assert opt.value >= sum_rate(default_scenario, grid).max()
    # The best point lies in the cluster of three users (1.5,6.5), (2,5), (3,7).
    assert 1.5 < opt.point[0] < 3.0 and 5.0 < opt.point[1] < 7.0


@settings(deadline=None, max_examples=30)
@given(s=scenarios(max_users=6))
def test_optimum_beats_a_dense_grid(s):
    opt = static_optimum(s)
    assert_local_maxima(s, opt)
    grid = dense_grid(s, n=81)
    best_grid = float(sum_rate(s, grid).max())
    assert opt.value >= best_grid * (1 - 1e-12)
    assert opt.value >= float(sum_rate(s, s.user_positions).max()) * (1 - 1e-12)
    # Refining the best grid point by a local optimiser lands on no better value.
    i = int(np.argmax(sum_rate(s, grid)))
    res = minimize(
        lambda p: -float(sum_rate(s, p)), grid[i], jac=lambda p: -sum_rate_gradient(s, p),
        method="BFGS", options={"gtol": 1e-12},
    )
    assert opt.value >= -res.fun * (1 - 1e-10)


def test_finds_every_local_maximum_from_independent_climbs():
    # Independent BFGS climbs from every user; each end must be one of the returned maxima.
    rng = np.random.default_rng(11)
    pos = rng.uniform(0, 20, size=(40, 2))
    s = make_scenario(pos, rng.uniform(0.1, 1.0, size=40), altitude=0.7)
    opt = static_optimum(s)
    assert_local_maxima(s, opt)
    found = np.array([m.point for m in opt.local_maxima])
    for p in pos:
        res = minimize(
            lambda q: -float(sum_rate(s, q)), p, jac=lambda q: -sum_rate_gradient(s, q),
            method="BFGS", options={"gtol": 1e-11},
        )
        eig = np.linalg.eigvalsh(sum_rate_hessian(s, res.x))
        if eig[-1] < -1e-6:  # a proper maximum
            assert np.min(np.linalg.norm(found - res.x, axis=1)) < 1e-5


def test_many_users_global_optimum_against_grid():
    rng = np.random.default_rng(5)
    pos = rng.uniform(0, 30, size=(300, 2))
    s = make_scenario(pos, rng.uniform(0, 1, size=300))
    opt = static_optimum(s)
    grid = dense_grid(s, n=151, pad=0.0)
    values = sum_rate(s, grid)
    assert opt.value >= values.max()
    assert len(opt.local_maxima) > 5
    assert_local_maxima(s, opt)


def test_zero_weight_users_are_ignored():
    s = make_scenario([[0.0, 0.0], [5.0, 5.0]], weights=[0.0, 1.0])
    opt = static_optimum(s)
    np.testing.assert_allclose(opt.point, (5.0, 5.0), rtol=0, atol=1e-9)
    assert len(opt.local_maxima) == 1


def test_co_located_users():
    s = make_scenario([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    opt = static_optimum(s)
    np.testing.assert_allclose(opt.point, (1.0, 1.0), rtol=0, atol=1e-9)
    assert opt.value == pytest.approx(3.0, rel=1e-14)


def test_close_pairs_agree_with_the_kd_tree():
    from scipy.spatial import cKDTree

    from uavap.analysis import static

    rng = np.random.default_rng(3)
    points = rng.uniform(0, 10, (400, 2))
    ours = {tuple(p) for p in static._close_pairs(points, 0.3)}
    tree = {tuple(sorted(p)) for p in cKDTree(points).query_pairs(0.3, output_type="ndarray")}
    assert ours == tree and len(ours) > 10
