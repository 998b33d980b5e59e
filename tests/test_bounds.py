"""Upper bounds: rigorous (never below any feasible plan nor the exact lens integral)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from catalogue import BEST_KNOWN_T24, case
from uavap import Channel, Scenario, Trajectory, Uav, User, solve, static_optimum, throughput
from uavap.analysis.lens import (
    _distance_to_lens,
    _first_fits,
    _stable_order_after_split,
    upper_bound,
)
from uavap.model.channel import sum_rate
from uavap.solvers.baselines import flyhover_trajectory


def brute_force_lens_integral(scenario: Scenario, n_times: int = 300, n_grid: int = 161) -> float:
    """Integral over t of the max of C over a point grid inside the lens (a lower estimate)."""
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    centre = (scenario.start + scenario.end) / 2
    half = speed * horizon / 2
    axis = np.linspace(-half, half, n_grid)
    gx, gy = np.meshgrid(centre[0] + axis, centre[1] + axis)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    values = sum_rate(scenario, points)
    to_start = np.linalg.norm(points - scenario.start, axis=1)
    to_end = np.linalg.norm(points - scenario.end, axis=1)
    times = (np.arange(n_times) + 0.5) * horizon / n_times
    best = [
        values[(to_start <= speed * t) & (to_end <= speed * (horizon - t))].max(initial=0.0)
        for t in times
    ]
    return float(np.sum(best) * horizon / n_times)


@st.composite
def scenarios(draw):
    k = draw(st.integers(1, 6))
    width = draw(st.floats(2.0, 12.0))
    users = [
        User((draw(st.floats(0, width)), draw(st.floats(0, width))),
             weight=draw(st.floats(0.1, 2.0)), power=draw(st.floats(0.2, 5.0)))
        for _ in range(k)
    ]
    start = (draw(st.floats(0, width)), draw(st.floats(0, width)))
    end = (draw(st.floats(0, width)), draw(st.floats(0, width)))
    speed = draw(st.floats(0.5, 2.0))
    altitude = draw(st.floats(0.5, 2.0))
    distance = float(np.hypot(end[0] - start[0], end[1] - start[1]))
    horizon = max(distance / speed, 0.5) * draw(st.floats(1.0, 3.0))
    alpha = draw(st.floats(2.0, 4.0))
    return Scenario(users, Channel(1.0, alpha), Uav(start, end, altitude, speed), horizon)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_bound_dominates_brute_force_and_baselines(scenario):
    bound = upper_bound(scenario)
    assert bound.value <= bound.trivial
    assert bound.value >= brute_force_lens_integral(scenario) * (1 - 1e-12)
    for method in ("straight", "flyhover"):
        result = solve(scenario, method)
        assert result.upper_bound == pytest.approx(bound.value, rel=1e-12)
        assert result.throughput <= bound.value * (1 + 1e-12)
        assert 0.0 <= result.gap <= 1.0


def test_bound_is_tight_on_the_default_scenario(default_scenario):
    # The lens bound is 32.29 at T = 24, within 1.2 % of our best plan (tests/catalogue.py).
    bound = upper_bound(default_scenario)
    best = case(BEST_KNOWN_T24).value
    assert best < bound.value < best * 1.012
    assert bound.trivial == pytest.approx(24 * static_optimum(default_scenario).value, rel=1e-9)


def test_one_user_long_horizon_bound_is_near_the_closed_form(one_user):
    # Hovering above the user is optimal up to the legs; the bound sits between.
    s = one_user
    best_plan = throughput(s, flyhover_trajectory(s))
    bound = upper_bound(s).value
    assert best_plan <= bound <= best_plan * 1.02


def test_distance_to_lens_against_sampling():
    rng = np.random.default_rng(3)
    for _ in range(60):
        a, b = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        gap = np.linalg.norm(a - b)
        ra = rng.uniform(0.01, 3)
        rb = max(gap - ra, 0) + rng.uniform(0.05, 3)
        points = rng.uniform(-5, 5, (6, 2))
        exact = _distance_to_lens(points, a, np.array([ra]), b, np.array([rb]))[0]
        angle = rng.uniform(0, 2 * np.pi, 40_000)
        radius = np.sqrt(rng.uniform(0, 1, 40_000)) * ra
        disk = a + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
        lens = disk[np.linalg.norm(disk - b, axis=1) <= rb]
        if len(lens) < 100:
            continue
        sampled = np.linalg.norm(points[:, None] - lens[None], axis=-1).min(axis=1)
        assert np.all(exact <= sampled + 1e-12)
        assert np.all(sampled - exact <= 0.08)


def test_hover_plan_bound_at_minimum_horizon():
    # T = |end - start| / V: the only plan is the straight line; bound >= its throughput.
    s = Scenario([User((1.0, 1.0))], Channel(), Uav((0, 0), (3, 0), 1.0, 1.0), 3.0)
    plan = Trajectory.uniform(np.linspace([0, 0], [3, 0], 31), 3.0)
    assert upper_bound(s).value >= throughput(s, plan)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_bound_dominates_every_method(scenario):
    cheap = {
        "nlp": {"n_intervals": 40},
        "dp": {"grid_step": max(scenario.uav.max_speed * scenario.horizon / 40, 0.05),
               "stencil": "disk:2", "progress": False},
        "auto": {"n_intervals": 40, "dp_cells": 30},
    }
    for method, options in cheap.items():
        result = solve(scenario, method, options)
        assert result.throughput <= result.upper_bound * (1 + 1e-12), method


def assert_caps_above_sampled_positions(sc: Scenario, edges: np.ndarray, caps: np.ndarray,
                                        seed: int) -> None:
    """C at sampled reachable positions (within V t of the start, V (T - t) of the end) of
    each interval ``[edges[i], edges[i + 1]]`` is at most its cap."""
    rng = np.random.default_rng(seed)
    speed = sc.uav.max_speed
    for index in range(edges.size - 1):
        t = rng.uniform(edges[index], edges[index + 1], 400)
        angle = rng.uniform(0, 2 * np.pi, 400)
        points = sc.start + (speed * t * np.sqrt(rng.uniform(size=400)))[:, None] * np.column_stack(
            [np.cos(angle), np.sin(angle)])
        ok = np.linalg.norm(points - sc.end, axis=1) <= speed * (sc.horizon - t)
        if ok.any():
            assert sum_rate(sc, points[ok]).max() <= caps[index]


def test_lens_caps_from_a_refined_tiling_are_tighter_and_still_valid(default_scenario):
    # The relaxed lattice passes the lens caps' boxes from level to level: a tiling refined
    # for coarse intervals, refined again for finer ones, bounds them at least as tightly
    # as a fresh uniform start, and never below C at any position reachable in the interval.
    from uavap.analysis.lens import lens_interval_bounds, lens_interval_bounds_from

    sc = default_scenario.with_horizon(12.0)
    coarse = np.linspace(0.0, sc.horizon, 25)
    _, tiling = lens_interval_bounds_from(sc, coarse[:-1], coarse[1:], target_boxes=2000,
                                          refine_rounds=4)
    fine = np.linspace(0.0, sc.horizon, 97)
    fresh = lens_interval_bounds(sc, fine[:-1], fine[1:], target_boxes=2000, refine_rounds=2)
    reused, _ = lens_interval_bounds_from(sc, fine[:-1], fine[1:], target_boxes=2000,
                                          refine_rounds=2, boxes=tiling)
    assert np.all(reused <= fresh * (1 + 1e-12)) and np.any(reused < fresh * (1 - 1e-4))
    assert_caps_above_sampled_positions(sc, fine, reused, seed=3)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_boxes=st.integers(0, 700), n_rows=st.integers(1, 60),
       ties=st.booleans())
def test_first_fits_is_the_plain_first_fit(seed, n_boxes, n_rows, ties):
    """The box scan's shortcut picks, per interval, the first box (in value order) that fits."""
    rng = np.random.default_rng(seed)
    values = rng.normal(size=n_boxes)
    if ties:  # equal values: the stable order decides
        values = np.round(values, 1)
    to_start, to_end = rng.uniform(0, 10, (2, n_boxes))
    limit_start = np.sort(rng.uniform(0, 10, n_rows))
    limit_end = np.sort(rng.uniform(0, 10, n_rows))[::-1].copy()
    order = np.argsort(-values, kind="stable")
    fits = (to_start[order][None] <= limit_start[:, None]) & (
        to_end[order][None] <= limit_end[:, None])
    want = np.where(fits.any(axis=1), order[np.argmax(fits, axis=1)] if n_boxes else -1, -1)
    assert np.array_equal(_first_fits(order, to_start, to_end, limit_start, limit_end), want)
    by_start, by_end = np.argsort(to_start, kind="stable"), np.argsort(to_end, kind="stable")
    assert np.array_equal(_first_fits(order, to_start, to_end, limit_start, limit_end,
                                      by_start, by_end), want)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_boxes=st.integers(1, 400),
       n_children=st.integers(0, 120), ties=st.booleans())
def test_the_merged_order_after_a_split_is_a_fresh_stable_sort(seed, n_boxes, n_children, ties):
    """The refine rounds merge the children into the sorted boxes instead of re-sorting."""
    rng = np.random.default_rng(seed)
    key = rng.normal(size=n_boxes)
    child_key = rng.normal(size=n_children)
    if ties:  # many equal keys, also between survivors and children
        key, child_key = np.round(key, 0), np.round(child_key, 0)
    rest = rng.uniform(size=n_boxes) < 0.7
    order = np.argsort(key, kind="stable")
    want = np.argsort(np.concatenate([key[rest], child_key]), kind="stable")
    assert np.array_equal(_stable_order_after_split(order, rest, key, child_key), want)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=scenarios(), seed=st.integers(0, 2**32 - 1), rho=st.floats(1e-3, 3.0))
def test_taylor_disk_bound_is_above_c_over_the_disk(scenario, seed, rho):
    """The second-order bound of the lens caps' boxes never falls below C on its disk."""
    from uavap.analysis.taylor import taylor_disk_bounds

    rng = np.random.default_rng(seed)
    centre = scenario.user_positions[rng.integers(scenario.n_users)] + rng.normal(0, 1, 2)
    bound = taylor_disk_bounds(scenario, centre[None], np.array([rho]))[0]
    radius = rho * np.sqrt(rng.uniform(size=2000))
    angle = rng.uniform(0, 2 * np.pi, 2000)
    points = centre + radius[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    points = np.vstack([points, centre])
    assert sum_rate(scenario, points).max() <= bound


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=scenarios(), seed=st.integers(0, 2**32 - 1), half=st.floats(1e-3, 2.0))
def test_taylor_box_bound_is_above_c_over_the_box_and_within_the_disks(scenario, seed, half):
    """The lens boxes' bound with the square's own linear term: above C on the square (its
    corners and edges, where the linear term peaks, included), never above the disk's."""
    from uavap.analysis.taylor import taylor_box_bounds, taylor_disk_bounds

    rng = np.random.default_rng(seed)
    centre = scenario.user_positions[rng.integers(scenario.n_users)] + rng.normal(0, 1, 2)
    bound = taylor_box_bounds(scenario, centre[None], np.array([half]))[0]
    inside = rng.uniform(-half, half, (2000, 2))
    edge = np.linspace(-half, half, 101)
    rim = np.concatenate([np.column_stack([edge, np.full(101, s * half)]) for s in (-1, 1)]
                         + [np.column_stack([np.full(101, s * half), edge]) for s in (-1, 1)])
    points = centre + np.vstack([inside, rim, [[0.0, 0.0]]])
    assert sum_rate(scenario, points).max() <= bound
    disk = taylor_disk_bounds(scenario, centre[None], np.array([half * np.sqrt(2.0)]))[0]
    assert bound <= disk * (1 + 1e-12)


@settings(max_examples=200, deadline=None)
@given(alpha=st.floats(2.0, 6.0), z=st.floats(1.0, 1e4), near=st.floats(0.0, 1.0),
       far=st.floats(0.0, 3.0), altitude=st.floats(0.2, 1.0))
def test_power_bounds_bracket_the_powers(alpha, z, near, far, altitude):
    """Below z_near^b and above z_far^b, for any z_near <= z <= z_far (z_near >= h^2), and
    within third order of them for 2 <= alpha <= 4 (the powers themselves otherwise)."""
    from uavap.analysis.taylor import power_bounds

    h2 = altitude**2
    z = max(z, h2)
    z_near, z_far = h2 + (z - h2) * near, z * (1.0 + far)
    sc = Scenario([User((0.0, 0.0))], Channel(1.0, alpha), Uav((0.0, 0.0), (0.0, 0.0),
                                                                altitude, 1.0), 1.0)
    b = alpha / 2.0
    low, high = power_bounds(sc, np.array(z), np.array(z**b), np.array(z_near), np.array(z_far))
    exact_near, exact_far = z_near**b, z_far**b
    assert low <= exact_near * (1 + 1e-13) and high >= exact_far * (1 - 1e-13)
    if 1.0 <= b <= 2.0:
        u_near, u_far = 1.0 - z_near / z, z_far / z - 1.0
        assert exact_near - low <= z**b * (u_near**3 + 1e-12)
        assert high - exact_far <= z**b * (u_far**3 + 1e-12)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=scenarios(), seed=st.integers(0, 2**32 - 1), half=st.floats(1e-3, 0.5))
def test_cell_bounds_stay_at_the_exact_powers_and_the_full_minimum(scenario, seed, half):
    """The relaxed lattice's cell bounds (powers bounded from the centre's, the separable
    bound where a sample says it may win) are never below the bound with the exact powers
    and both bounds everywhere, and above it by little (1e-5 in the median, 1e-3 at most: the
    polynomial's error is third order in the disk's radius, here up to 1.7 altitudes)."""
    from uavap.analysis.cellvalues import _cell_bounds
    from uavap.analysis.taylor import centre_terms, curvature_terms, taylor_bound
    from uavap.model.channel import user_rate_profile

    rng = np.random.default_rng(seed)
    centres = scenario.user_positions[rng.integers(scenario.n_users, size=200)] + rng.normal(
        0, 2, (200, 2))
    radii = np.array([0.0, 0.5, 2.0]) * half
    got = _cell_bounds(scenario, centres, half, radii)
    diff = centres[:, None, :] - scenario.user_positions[None]
    gap = np.maximum(np.abs(diff) - half, 0.0)
    to_cell = np.hypot(gap[..., 0], gap[..., 1])
    to_centre, value_k, grad_k = centre_terms(scenario, diff)
    grad = grad_k.sum(1)
    for i, radius in enumerate(radii):
        rho = (half * np.sqrt(2.0) + radius) * (1 + 1e-12)
        # The linear term over the dilated square: its support function.
        linear = (half * np.abs(grad).sum(1) + np.hypot(*grad.T) * radius) * (1 + 1e-12)
        taylor = taylor_bound(value_k.sum(1), np.hypot(*grad.T),
                              curvature_terms(scenario, to_centre, rho).sum(1), rho, linear)
        separable = user_rate_profile(scenario, np.maximum(to_cell - radius, 0.0)) @ (
            scenario.weights)
        want = np.minimum(taylor, separable)
        assert np.all(got[:, i] >= want * (1 - 1e-12))
        excess = got[:, i] / want - 1.0
        assert np.median(excess) <= 1e-5 and excess.max() <= 1e-3


def test_taylor_disk_bound_is_second_order_where_c_is_flat():
    # Two equal users 2 apart, h = 1: C has a zero gradient at their midpoint. The
    # separable bound there exceeds C by a multiple of rho, the Taylor bound by rho^2.
    from uavap.analysis.taylor import taylor_disk_bounds
    from uavap.model.channel import user_rate_profile

    sc = Scenario([User((-1.0, 0.0)), User((1.0, 0.0))], Channel(1.0, 2.0),
                  Uav((0.0, 0.0), (0.0, 0.0), 1.0, 1.0), 1.0)
    centre = np.zeros((1, 2))
    c0 = float(sum_rate(sc, centre)[0])
    for rho in (1e-1, 1e-2, 1e-3):
        taylor = taylor_disk_bounds(sc, centre, np.array([rho]))[0] - c0
        separable = float(user_rate_profile(sc, np.array([1.0 - rho])).sum()) - c0
        assert 0.0 <= taylor <= 2.0 * rho**2 and separable >= 0.5 * rho


def test_second_order_lens_caps_are_tighter_and_still_valid(default_scenario):
    # The same rounds of box refinement with each box also bounded to second order: every
    # cap stays above C at sampled reachable positions, and their sum is smaller.
    from uavap.analysis.lens import lens_interval_bounds_from

    sc = default_scenario.with_horizon(12.0)
    edges = np.linspace(0.0, sc.horizon, 97)
    caps = {order: lens_interval_bounds_from(sc, edges[:-1], edges[1:], target_boxes=2000,
                                             refine_rounds=6, second_order=order)[0]
            for order in (False, True)}
    width = np.diff(edges)
    assert width @ caps[True] < width @ caps[False] * (1 - 1e-3)
    # A child box's bound is never above its parent's (a child's own second-order bound can
    # be, by up to 0.1 %): one more round from a tiling never raises a box's value.
    _, tiling = lens_interval_bounds_from(sc, edges[:-1], edges[1:], target_boxes=2000,
                                          refine_rounds=3, second_order=True)
    _, finer = lens_interval_bounds_from(sc, edges[:-1], edges[1:], target_boxes=2000,
                                         refine_rounds=1, second_order=True, boxes=tiling)
    inside = np.all(np.abs(finer.centres[:, None, :] - tiling.centres[None])
                    <= tiling.sides[None, :, None] / 2, axis=2)
    inside &= finer.sides[:, None] <= tiling.sides[None, :]
    parent_value = np.where(inside, tiling.values[None, :], np.inf).min(axis=1)
    assert np.all(finer.values <= parent_value)
    assert_caps_above_sampled_positions(sc, edges, caps[True], seed=5)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(1, 70), n_ranges=st.integers(0, 40))
def test_range_tables_are_the_brute_force_maxima_and_minima(seed, size, n_ranges):
    from uavap.analysis.lens import _range_max_scatter, _range_min

    rng = np.random.default_rng(seed)
    # As searchsorted gives them: lo in [0, size] (size: past every interval), hi in
    # [-1, size - 1] (-1: before every one); hi < lo is an empty range.
    lo_c = rng.integers(0, size + 1, n_ranges)
    hi_c = np.minimum(lo_c + rng.integers(-3, size, n_ranges), size - 1)
    hi_c = np.maximum(hi_c, -1)
    values = rng.normal(size=n_ranges)
    want = np.full(size, -np.inf)
    for a, b, v in zip(lo_c, hi_c, values, strict=True):
        if b >= a:
            want[a : b + 1] = np.maximum(want[a : b + 1], v)
    assert np.array_equal(_range_max_scatter(size, lo_c, hi_c, values), want)
    table = rng.normal(size=size)
    minima = np.array([table[a : b + 1].min() if b >= a else np.inf
                       for a, b in zip(lo_c, hi_c, strict=True)])
    assert np.array_equal(_range_min(table, lo_c, hi_c), minima)


@pytest.mark.parametrize("zones", [None, "area", "over a user"])
def test_pruned_boxes_change_neither_the_caps_nor_the_tiling(default_scenario, zones,
                                                             monkeypatch):
    # Boxes below every lower bound of the intervals they fit wait aside during the rounds:
    # the caps are the same numbers, and the tiling passed on holds the same boxes. The
    # zone over the user at (2, 5) holds box centres that would raise a lower bound (0.0296
    # of a cap, a review measured) if they counted as points a plan can reach.
    from uavap.analysis import lens

    sc = default_scenario.with_horizon(14.0)
    if zones == "area":
        sc = Scenario.from_dict({**sc.to_dict(), "constraints": [
            {"kind": "no_fly_zone", "circle": {"center": [3.0, 4.0], "radius": 1.2}},
            {"kind": "area", "box": [[-0.5, -0.5], [8.5, 8.5]]}]})
    elif zones == "over a user":
        sc = Scenario.from_dict({**sc.to_dict(), "constraints": [
            {"kind": "no_fly_zone", "circle": {"center": [2.05, 4.97], "radius": 0.8}}]})

    def chained(second_order):
        out, tiling = [], None
        for n in (24, 96):
            edges = np.linspace(0.0, sc.horizon, n + 1)
            caps, tiling = lens.lens_interval_bounds_from(
                sc, edges[:-1], edges[1:], target_boxes=2000, refine_rounds=6,
                boxes=tiling, second_order=second_order)
            out.append(caps)
        key = np.lexsort((tiling.sides, tiling.centres[:, 1], tiling.centres[:, 0]))
        return out, tiling.centres[key], tiling.values[key]

    live_fractions = []

    def recorded(*args):
        out = live_boxes(*args)
        live_fractions.append(out[0].mean())
        return out

    live_boxes = lens._live_boxes
    for second_order in (False, True):
        with monkeypatch.context() as patch:
            patch.setattr(lens, "_live_boxes", recorded)
            pruned = chained(second_order)
        with monkeypatch.context() as patch:
            patch.setattr(lens, "_live_boxes", lambda *args: None)
            plain = chained(second_order)
        for a, b in zip(pruned[0], plain[0], strict=True):
            assert np.array_equal(a, b)
        assert np.array_equal(pruned[1], plain[1]) and np.array_equal(pruned[2], plain[2])
    assert min(live_fractions) < 0.5  # the rounds did leave boxes aside
