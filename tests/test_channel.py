"""Rates, the weighted sum-rate C and its analytic derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import make_scenario, point, scenarios
from uavap.model import channel
from uavap.model.channel import (
    rates,
    snr,
    sum_rate,
    sum_rate_gradient,
    sum_rate_grid,
    sum_rate_hessian,
    user_rate_profile,
)


def scalar_sum_rate(s, x: float, y: float) -> float:
    """C(x, y) straight from the paper's formula, one user at a time."""
    total = 0.0
    h = s.uav.altitude
    alpha = s.channel.path_loss_exponent
    for u in s.users:
        d2 = h * h + (x - u.position[0]) ** 2 + (y - u.position[1]) ** 2
        snr_k = u.power / (s.channel.noise_power * d2 ** (alpha / 2))
        total += u.weight * math.log2(1 + snr_k)
    return total


def test_sum_rate_matches_scalar_formula_default(default_scenario):
    rng = np.random.default_rng(0)
    pts = rng.uniform(-2, 10, size=(50, 2))
    got = sum_rate(default_scenario, pts)
    want = [scalar_sum_rate(default_scenario, *p) for p in pts]
    np.testing.assert_allclose(got, want, rtol=1e-13)


def test_one_user_closed_form(one_user):
    # At the user: SNR = P / (sigma^2 h^2) = 3 / 0.5 = 6, rate log2(7), weight 2.
    assert sum_rate(one_user, np.array([3.0, 4.0])) == pytest.approx(2 * math.log2(7), rel=1e-15)
    # Two units away: z = 1 + 4 = 5, SNR = 6 / 5.
    assert sum_rate(one_user, np.array([3.0, 6.0])) == pytest.approx(
        2 * math.log2(1 + 6 / 5), rel=1e-15
    )
    assert snr(one_user, np.array([3.0, 6.0]))[0] == pytest.approx(1.2, rel=1e-15)


@settings(deadline=None, max_examples=40)
@given(s=scenarios(max_users=5), x0=st.floats(-20, 20), y0=st.floats(-20, 20),
       step=st.floats(0.01, 2.0), nx=st.integers(1, 9), ny=st.integers(1, 7))
def test_sum_rate_grid_equals_sum_rate(s, x0, y0, step, nx, ny):
    xs = x0 + step * np.arange(nx)
    ys = y0 + step * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    grid = sum_rate_grid(s, xs, ys)
    assert grid.shape == (ny, nx)
    np.testing.assert_allclose(grid, sum_rate(s, np.stack([gx, gy], axis=-1)), rtol=1e-13,
                               atol=1e-300)


@settings(deadline=None, max_examples=40)
@given(s=scenarios(max_users=5), p=point)
def test_sum_rate_matches_scalar_formula(s, p):
    assert float(sum_rate(s, np.array(p))) == pytest.approx(scalar_sum_rate(s, *p), rel=1e-12)


@settings(deadline=None, max_examples=40)
@given(
    s=scenarios(max_users=5),
    p=point,
    alpha=st.floats(2.0, 4.0),
)
def test_gradient_and_hessian_match_finite_differences(s, p, alpha):
    s = make_scenario(
        s.user_positions, s.weights, [u.power for u in s.users], altitude=s.uav.altitude,
        noise=s.channel.noise_power, alpha=alpha,
    )
    x = np.array(p)
    step = 1e-5 * s.uav.altitude
    e = np.eye(2) * step
    c = lambda q: float(sum_rate(s, q))  # noqa: E731
    fd_grad = np.array([(c(x + e[i]) - c(x - e[i])) / (2 * step) for i in range(2)])
    grad = sum_rate_gradient(s, x)
    # Curvature scale: C varies on the length scale of the altitude.
    scale = max(1.0, float(s.weights.sum())) / s.uav.altitude
    np.testing.assert_allclose(grad, fd_grad, atol=1e-6 * scale, rtol=1e-6)
    g = lambda q: sum_rate_gradient(s, q)  # noqa: E731
    fd_hess = np.column_stack([(g(x + e[i]) - g(x - e[i])) / (2 * step) for i in range(2)])
    hess = sum_rate_hessian(s, x)
    np.testing.assert_allclose(hess, hess.T, rtol=1e-13, atol=1e-15 * scale)
    np.testing.assert_allclose(hess, fd_hess, atol=1e-6 * scale / s.uav.altitude, rtol=1e-6)


def test_gradient_vanishes_at_lone_user_and_hessian_is_analytic(one_user):
    # One user: C(s) = w log2(1 + g / (h^2 + r^2)); at r = 0 the gradient is 0 and
    # d^2C/dx^2 = w * (-2 g / h^4) / ((1 + g/h^2) ln 2).
    w, g, h2 = 2.0, 6.0, 1.0
    at = np.array([3.0, 4.0])
    np.testing.assert_array_equal(sum_rate_gradient(one_user, at), [0.0, 0.0])
    expected = w * (-2 * g / h2**2) / ((1 + g / h2) * math.log(2))
    np.testing.assert_allclose(sum_rate_hessian(one_user, at), expected * np.eye(2), rtol=1e-14)


@pytest.mark.parametrize("lead", [(), (3,), (4, 5), (2, 3, 1)])
def test_shapes(default_scenario, lead):
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 8, size=(*lead, 2))
    k = default_scenario.n_users
    assert sum_rate(default_scenario, pts).shape == lead
    assert sum_rate_gradient(default_scenario, pts).shape == (*lead, 2)
    assert sum_rate_hessian(default_scenario, pts).shape == (*lead, 2, 2)
    assert snr(default_scenario, pts).shape == (*lead, k)
    assert rates(default_scenario, pts).shape == (*lead, k)
    # Batched values equal the values point by point.
    flat = pts.reshape(-1, 2)
    np.testing.assert_allclose(
        sum_rate(default_scenario, pts).reshape(-1),
        [float(sum_rate(default_scenario, q)) for q in flat],
        rtol=1e-15,
    )


def test_bad_point_shape_raises(default_scenario):
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        sum_rate(default_scenario, np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        sum_rate_gradient(default_scenario, np.zeros(3))


def test_rates_weighted_sum_is_sum_rate(default_scenario):
    s = default_scenario.with_weights([0.5, 1.0, 0.0, 2.0, 3.0])
    pts = np.random.default_rng(2).uniform(0, 8, size=(20, 2))
    np.testing.assert_allclose(rates(s, pts) @ s.weights, sum_rate(s, pts), rtol=1e-14)


def test_blocking_does_not_change_results(default_scenario, monkeypatch):
    pts = np.random.default_rng(3).uniform(0, 8, size=(37, 2))
    want = (
        sum_rate(default_scenario, pts),
        sum_rate_gradient(default_scenario, pts),
        sum_rate_hessian(default_scenario, pts),
        snr(default_scenario, pts),
    )
    monkeypatch.setattr(channel, "_CHUNK_ENTRIES", 7)  # blocks of one point
    got = (
        sum_rate(default_scenario, pts),
        sum_rate_gradient(default_scenario, pts),
        sum_rate_hessian(default_scenario, pts),
        snr(default_scenario, pts),
    )
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)


def test_user_rate_profile(default_scenario):
    # ``distance`` broadcasts against the users (last axis): user k at distance r_k.
    s = default_scenario
    assert user_rate_profile(s, 0.0).shape == (5,)
    np.testing.assert_allclose(user_rate_profile(s, 0.0), np.full(5, 1.0), rtol=1e-15)
    r = np.array([[0.0, 1.0, 2.0, 3.0, 5.0], [1.0, 1.0, 1.0, 1.0, 1.0]])
    prof = user_rate_profile(s, r)
    assert prof.shape == (2, 5)
    np.testing.assert_allclose(prof[0], np.log2(1 + 1 / (1 + r[0] ** 2)), rtol=1e-14)
    # The rate of user k at distance r equals rates() at a point that far from it.
    u = s.user_positions[2]
    np.testing.assert_allclose(
        rates(s, u + np.array([3.0, 4.0]))[2], user_rate_profile(s, np.full(5, 5.0))[2],
        rtol=1e-14,
    )
    assert np.all(np.diff(user_rate_profile(s, np.linspace(0, 9, 10)[:, None]), axis=0) < 0)


def test_higher_alpha_lower_rate_away_from_users():
    a2 = make_scenario([[0.0, 0.0]], alpha=2.0, altitude=2.0)
    a3 = make_scenario([[0.0, 0.0]], alpha=3.0, altitude=2.0)
    p = np.array([1.0, 1.0])  # distance^2 = 6 > 1, so z^(-3/2) < z^(-1)
    assert sum_rate(a3, p) < sum_rate(a2, p)
    assert float(sum_rate(a3, p)) == pytest.approx(math.log2(1 + 6**-1.5), rel=1e-14)
