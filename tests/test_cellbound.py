"""The relaxed-lattice bound (analysis/cellbound.py) and ``solve(..., certify=TOL)``."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import make_scenario
from uavap import solve
from uavap.analysis import cellkernel
from uavap.analysis.bounds import upper_bound
from uavap.analysis.cellbound import (
    LatticeLevel,
    _predicted_time,
    lattice_applies,
    objective_lattice_bound,
    relaxed_lattice_bound,
)
from uavap.analysis.cellgrid import _max_filter, _stencil_widths, _transfer, _Window
from uavap.analysis.cellvalues import _cell_bounds
from uavap.errors import ValidationError
from uavap.io import default_scenario
from uavap.model.channel import sum_rate
from uavap.model.scenario import Channel, Scenario, Uav, User


def _scenario(users, start, end, horizon, alpha=2.0, gamma=1.0, weights=None) -> Scenario:
    weights = weights or [1.0] * len(users)
    return Scenario(
        users=tuple(User(tuple(p), weight=w, power=gamma) for p, w in zip(users, weights,
                                                                           strict=True)),
        channel=Channel(noise_power=1.0, path_loss_exponent=alpha),
        uav=Uav(tuple(start), tuple(end), altitude=1.0, max_speed=1.0),
        horizon=horizon,
    )


def _brute_max_filter(x: np.ndarray, ratio: float) -> np.ndarray:
    """The max over every allowed offset, one shifted copy each (outside: -inf / False)."""
    empty = False if x.dtype == bool else -np.inf
    want = np.full_like(x, empty)
    reach = math.ceil(ratio) + 1
    for di in range(-reach, reach + 1):
        for dk in range(-reach, reach + 1):
            if math.hypot(max(abs(di) - 1, 0), max(abs(dk) - 1, 0)) > ratio * (1 + 1e-9):
                continue
            shifted = np.full_like(x, empty)
            src = x[max(0, -di): max(x.shape[0] - max(0, di), 0),
                    max(0, -dk): max(x.shape[1] - max(0, dk), 0)]
            if src.size:
                shifted[max(0, di): max(0, di) + src.shape[0],
                        max(0, dk): max(0, dk) + src.shape[1]] = src
            want = np.maximum(want, shifted)
    return want


def test_max_filter_is_the_max_over_the_stencil():
    """The box-plus-disk filter equals the brute-force max over every allowed offset."""
    rng = np.random.default_rng(1)
    for ratio in (0.5, 1.0, 2.0, 2.7):
        rows = _stencil_widths(ratio)
        pad = max(w for _, w in rows) + 2
        core = rng.normal(size=(9, 7))
        core[rng.uniform(size=core.shape) < 0.3] = -np.inf
        x = np.full((9 + 2 * pad, 7 + 2 * pad), -np.inf)
        x[pad:-pad, pad:-pad] = core
        np.testing.assert_array_equal(_max_filter(x, rows), _brute_max_filter(x, ratio))


@pytest.mark.parametrize("ratio", [0.3, 1.5, 4.0, 8.6, 16.0])
@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (12, 1), (2, 3), (17, 40), (33, 21)])
def test_max_filter_matches_brute_force_at_any_shape(ratio, shape):
    """Unpadded arrays (the outside counts as -inf), narrow ones, wide stencils, booleans."""
    rng = np.random.default_rng(int(10 * ratio) + shape[0] * 100 + shape[1])
    rows = _stencil_widths(ratio)
    values = rng.normal(size=shape)
    values[rng.uniform(size=shape) < 0.4] = -np.inf
    np.testing.assert_array_equal(_max_filter(values, rows), _brute_max_filter(values, ratio))
    cells = rng.uniform(size=shape) < 0.1
    np.testing.assert_array_equal(_max_filter(cells, rows), _brute_max_filter(cells, ratio))


def test_cell_bounds_are_above_c_on_the_dilated_cells():
    """B(cell, r) >= C at sampled points of the cell dilated by r (random cells and maps)."""
    rng = np.random.default_rng(7)
    for alpha in (2.0, 3.3):
        sc = _scenario(rng.uniform(0, 6, (5, 2)), [0, 0], [6, 6], 20.0, alpha=alpha,
                       gamma=float(rng.uniform(0.5, 20)),
                       weights=list(rng.uniform(0.1, 1, 5)))
        centres = rng.uniform(-1, 7, (40, 2))
        half = 0.2
        radii = np.array([0.0, 0.1, 0.4])
        bounds = _cell_bounds(sc, centres, half, radii)
        for i, radius in enumerate(radii):
            pts = rng.uniform(-half - radius, half + radius, (40, 300, 2))
            gap = np.maximum(np.abs(pts) - half, 0.0)
            inside = np.hypot(gap[..., 0], gap[..., 1]) <= radius
            values = sum_rate(sc, centres[:, None, :] + pts)
            sampled = np.where(inside, values, -np.inf).max(axis=1)
            assert np.all(bounds[:, i] >= sampled)
            # The rim, where the linear term peaks: each corner plus r in every direction.
            angle = np.linspace(0, 2 * np.pi, 64, endpoint=False)
            ring = radius * np.column_stack([np.cos(angle), np.sin(angle)])
            corners = np.array([[sx, sy] for sx in (-half, half) for sy in (-half, half)])
            rim = (corners[:, None, :] + ring[None]).reshape(-1, 2)
            rim_values = sum_rate(sc, (centres[:, None, :] + rim[None]).reshape(-1, 2))
            assert np.all(bounds[:, i] >= rim_values.reshape(centres.shape[0], -1).max(1))
        # Larger sets, larger bounds (the dilations are nested).
        assert np.all(np.diff(bounds, axis=1) >= 0)


@pytest.mark.parametrize("horizon", [12.0, 24.0])
def test_bound_above_the_best_known_answers_on_the_default_scenario(horizon):
    """The lattice bound is above auto's answer, a fine NLP's and the DP's."""
    sc = default_scenario().with_horizon(horizon)
    answers = [solve(sc).throughput, solve(sc, "nlp", {"n_intervals": 400}).throughput,
               solve(sc, "dp", {"grid_step": 0.1, "stencil": "paper"}).throughput]
    bound = relaxed_lattice_bound(sc, max_levels=3)
    assert bound.value >= max(answers)
    assert bound.value <= horizon * 2.0  # C* < 2 on this map


def test_tiny_instance_near_the_shortest_horizon():
    """At T = 1.02 T_min only plans near the straight line exist: the bound is above the
    fine NLP optimum (brute force over the whole family) and within a few per cent of it."""
    sc = _scenario([[2.0, 1.0]], [0, 0], [4, 0], 4.08)
    best = max(solve(sc, "nlp", {"n_intervals": n}).throughput for n in (100, 300))
    bound = relaxed_lattice_bound(sc, max_levels=5, threshold=best)
    assert bound.value >= best
    assert bound.value - best <= 0.05 * best


def test_one_user_exhaustive_hover():
    """One user on the segment, long T: the optimum flies there, hovers, flies on. The
    bound sits between that plan's value (also the NLP's) and T C*."""
    sc = _scenario([[3.0, 0.0]], [0, 0], [6, 0], 30.0)
    plan = solve(sc, "flyhover")
    nlp = solve(sc, "nlp", {"n_intervals": 300})
    bound = relaxed_lattice_bound(sc, max_levels=5, threshold=nlp.throughput)
    c_star = float(sum_rate(sc, np.array([3.0, 0.0])))
    assert max(plan.throughput, nlp.throughput) <= bound.value <= 30.0 * c_star
    assert bound.value - nlp.throughput <= 0.01 * nlp.throughput


def test_refinement_decreases_and_converges_on_the_default_scenario():
    """Nested grids (g and delta halved each level): the level values decrease, and the
    distance to the best known answer shrinks by at least a fifth per level."""
    sc = default_scenario()
    best = solve(sc).throughput
    bound = relaxed_lattice_bound(sc, threshold=best, max_levels=4)
    values = [level.value for level in bound.levels]
    assert all(b <= a for a, b in itertools.pairwise(values))
    excess = [v - best for v in values]
    assert all(e > 0 for e in excess)
    assert all(b <= 0.8 * a for a, b in itertools.pairwise(excess))
    assert bound.value == min(values)
    assert [level.grid_step for level in bound.levels] == [
        bound.levels[0].grid_step / 2**i for i in range(4)]


def test_pruning_keeps_the_bound_valid_and_does_not_loosen_it():
    """With the answer as threshold, level 0 is unchanged; a threshold above every plan is
    returned as the bound (every relaxed plan was pruned), a valid bound all the same."""
    sc = default_scenario().with_horizon(16.0)
    best = solve(sc).throughput
    free = relaxed_lattice_bound(sc, max_levels=3)
    pruned = relaxed_lattice_bound(sc, max_levels=3, threshold=best)
    assert pruned.levels[0].value == free.levels[0].value
    assert best <= pruned.value <= free.value * (1 + 1e-12)
    assert pruned.levels[-1].nodes < free.levels[-1].nodes
    high = relaxed_lattice_bound(sc, max_levels=6, threshold=2.0 * free.value)
    assert high.value == 2.0 * free.value


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.integers(1, 3), rho=st.floats(1.05, 4.0),
       alpha=st.floats(2.0, 4.0), gamma=st.floats(0.3, 30.0))
def test_bound_above_every_method_on_random_scenarios(seed, k, rho, alpha, gamma):
    rng = np.random.default_rng(seed)
    users = rng.uniform(0, 6, (k, 2))
    start, end = rng.uniform(0, 6, (2, 2))
    distance = max(float(np.linalg.norm(end - start)), 1.0)
    end = start + (end - start) * distance / max(float(np.linalg.norm(end - start)), 1e-9)
    sc = _scenario(users, start, end, rho * distance, alpha=alpha, gamma=gamma,
                   weights=list(rng.uniform(0.1, 1, k)))
    answers = [solve(sc, m, {"n_intervals": 60}).throughput for m in ("straight", "flyhover")]
    answers.append(solve(sc, "nlp", {"n_intervals": 60}).throughput)
    answers.append(solve(sc, "dp", {"grid_step": distance * rho / 40}).throughput)
    best = max(answers)
    for threshold in (None, best):
        bound = relaxed_lattice_bound(sc, threshold=threshold, max_levels=3)
        assert bound.value >= best * (1 - 1e-12)
    adaptive = relaxed_lattice_bound(sc, threshold=best, max_levels=4, refine_time_every=0)
    assert adaptive.value >= best * (1 - 1e-12)
    assert bound.value <= upper_bound(sc).trivial * (1 + 1e-9) or bound.value <= 2 * best


def test_other_additive_objectives_use_their_rate_weights():
    sc = default_scenario().with_horizon(14.0)
    weights = np.array([0.2, 1.0, 0.5, 0.0, 2.0])
    direct = relaxed_lattice_bound(sc.with_weights(list(weights)), max_levels=2)
    via = relaxed_lattice_bound(sc, weights=weights, max_levels=2)
    assert via.value == pytest.approx(direct.value, rel=1e-12)
    assert lattice_applies(sc)
    assert not lattice_applies(sc.with_objective("max_min"))
    assert objective_lattice_bound(sc.with_objective("max_min")) is None


def test_certify_ranks_the_probes_by_their_bound_at_equal_time():
    """The finals' order: each probe's smallest value by the end of the shortest probe."""
    from types import SimpleNamespace

    from uavap.solvers.certify import _ranked

    def probe(*levels):
        return SimpleNamespace(levels=[SimpleNamespace(time_s=t, value=v) for t, v in levels])

    quick = probe((0.2, 10.0), (0.2, 9.0))  # ended at 0.4 s with 9.0
    longer = probe((0.1, 12.0), (0.2, 9.5), (0.5, 8.9))  # 9.5 by 0.4 s, 8.9 at 0.8 s
    assert _ranked({0: longer, 1: quick}, 3) == [1, 0, 2]  # no probe for 2: last
    # A probe whose first level took longer than the shortest probe: that level's value.
    slow_start = probe((1.0, 9.2))
    assert _ranked({0: slow_start, 1: quick, 2: longer}, 3) == [1, 0, 2]
    assert _ranked({}, 2) == [0, 1]


def test_solve_certify_reports_the_gap_and_whether_it_was_met():
    sc = default_scenario().with_horizon(20.0)
    loose = solve(sc, certify=0.05, time_limit=20)
    record = loose.stats["certify"]
    assert record["met"] and record["gap"] <= 0.05 and record["tol"] == 0.05
    assert loose.gap == pytest.approx(record["gap"])
    tight = solve(sc, certify=1e-6, time_limit=4)
    record = tight.stats["certify"]
    assert not record["met"] and record["gap"] > 1e-6
    assert tight.stats["bound"]["method"] in ("lens", "relaxed lattice")
    assert tight.upper_bound <= loose.upper_bound + 1e-12
    assert tight.upper_bound >= tight.objective
    # A level still running at the limit is stopped; the NLP from the bound's path (at most
    # one per schedule) is the only part that may run past it.
    assert record["time_s"] <= 4 + 3.0


@pytest.mark.parametrize(("limit", "workers"), [(0.05, 1), (0.4, 1), (1.0, 1), (0.05, 2),
                                               (0.4, 2), (1.0, 2)])
def test_lattice_time_limit_is_firm_and_the_bound_stays_rigorous(limit, workers):
    """With no prediction to go by (the first level) or a wrong one, the limit still holds.

    With two threads the backward pass runs beside the forward one; a level cut by the
    clock stops both (the forward value counts if that pass had ended).
    """
    import time

    sc = default_scenario()
    answer = solve(sc, "nlp")
    started = time.perf_counter()
    bound = relaxed_lattice_bound(sc, threshold=answer.objective, max_levels=14,
                                  time_limit=limit, workers=workers)
    elapsed = time.perf_counter() - started
    # A level stops in its passes or between the chunks of its preparation.
    assert elapsed <= limit + 0.5
    assert bound.value >= answer.objective
    unlimited = relaxed_lattice_bound(sc, threshold=answer.objective,
                                      max_levels=len(bound.levels))
    # The same levels without a limit give the same bound: a level cut short in its
    # backward pass keeps its exact DP value, one cut in its forward pass is dropped.
    assert bound.value == pytest.approx(unlimited.value, rel=1e-12)


@pytest.mark.parametrize("workers", [1, 2])
def test_the_time_limit_holds_in_a_levels_preparation(workers):
    """With many users the first level's cell bounds and lens caps take seconds.

    They stop at the limit too (between chunks of cells and boxes, and between the lens
    caps' rounds): before, a 0.3 s limit ended 0.8-1.7 s late here, with no level, now
    within 0.01 s of C-bar's own time.
    """
    import time

    from uavap.analysis.bounds import max_over_ellipse

    rng = np.random.default_rng(3)
    sc = make_scenario(rng.uniform(0, 10, (400, 2)), start=(0, 0), end=(10, 10),
                       horizon=30.0)
    # C-bar, before any level, is not cut (~0.2 s here): the limit holds after it.
    started = time.perf_counter()
    max_over_ellipse(sc, rtol=1e-6)
    cap_time = time.perf_counter() - started
    started = time.perf_counter()
    bound = relaxed_lattice_bound(sc, max_levels=6, time_limit=0.3, workers=workers)
    assert time.perf_counter() - started <= 0.3 + cap_time + 0.3
    assert not bound.levels and bound.value == math.inf  # no level ended: no bound


def test_certify_arguments_are_checked():
    sc = default_scenario()
    for bad in (-0.1, 0.0, math.inf, "1%", True):
        with pytest.raises(ValidationError, match="certify"):
            solve(sc, "straight", certify=bad)
    with pytest.raises(ValidationError, match="time_limit"):
        solve(sc, "straight", time_limit=3)
    with pytest.raises(ValidationError, match="time_limit"):
        solve(sc, "straight", certify=0.01, time_limit=-1)


def test_certify_other_objectives_keep_their_bound():
    sc = default_scenario().with_horizon(16.0).with_objective("max_min")
    plain = solve(sc, "nlp")
    result = solve(sc, "nlp", certify=0.5, time_limit=5)
    assert result.upper_bound == pytest.approx(plain.upper_bound)
    assert result.stats["certify"]["met"] == (result.gap <= 0.5)


def test_default_auto_bound_includes_the_lattice():
    """auto's bound: the smaller of the lens bound and the budgeted lattice (tighter here)."""
    from uavap.solvers.base import scenario_upper_bound

    sc = default_scenario().with_horizon(16.0)
    result = solve(sc)
    lens = scenario_upper_bound(sc)
    record = result.stats["bound"]
    assert record["lens"] == lens
    assert result.objective <= result.upper_bound <= lens
    assert result.upper_bound == min(lens, record["lattice"])
    assert record["method"] == ("relaxed lattice" if record["lattice"] < lens else "lens")
    assert sum(record["lattice_resolution"]["nodes"]) <= 600_000


def test_cli_certify_line_and_json(tmp_path, capsys):
    import json
    from pathlib import Path

    from uavap.cli import main

    default = str(Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "default.toml")
    out = tmp_path / "r.json"
    code = main(["solve", default, "--horizon", "16", "--certify",
                 "0.5", "--time-limit", "30", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "certify     gap" in text and ": met (" in text
    data = json.loads(out.read_text())
    assert data["stats"]["certify"]["met"] is True
    assert data["stats"]["certify"]["tol"] == 0.5
    assert main(["solve", default, "--time-limit", "3"]) == 2


def test_level_time_prediction_fits_steps_and_nodes():
    """Two levels of a cost a n + b nodes predict the next one (with the 15 % margin)."""
    def level(n_steps, nodes):
        return LatticeLevel(0.1, n_steps, 1.0, 1.0, nodes, 0, 1.3e-3 * n_steps + 2.2e-7 * nodes)

    levels = [level(192, 228_000), level(384, 1_140_000)]
    want = 1.3e-3 * 768 + 2.2e-7 * 6_470_000
    assert _predicted_time(levels, 768, 6_470_000) == pytest.approx(1.15 * want, rel=1e-9)
    # One level: time per node.
    assert _predicted_time(levels[-1:], 768, 2_280_000) == pytest.approx(
        1.15 * levels[-1].time_s * 2, rel=1e-9)
    # A level that timed its lens caps: they follow the steps, the rest the nodes (the fit
    # through two such levels would have b < 0 here and fall back to time per node).
    timed = [LatticeLevel(0.1, 256, 1.0, 1.0, 250_000, 0, 0.32, 0.255),
             LatticeLevel(0.1, 512, 1.0, 1.0, 1_340_000, 0, 0.77, 0.552)]
    want = 0.552 * 2 + (0.77 - 0.552) * 8_380_000 / 1_340_000
    assert _predicted_time(timed, 1024, 8_380_000) == pytest.approx(1.15 * want, rel=1e-9)


def test_two_threads_give_the_same_lattice_bit_for_bit():
    """The backward pass beside the forward one, the cell bounds in chunks on threads."""
    sc = dataclasses.replace(default_scenario(), horizon=30.0)
    options = {"threshold": 36.0, "max_levels": 4, "refine_time_every": 2}
    one = relaxed_lattice_bound(sc, workers=1, **options)
    two = relaxed_lattice_bound(sc, workers=2, **options)
    assert len(one.levels) == len(two.levels) == 4
    assert one.value == two.value
    for a, b in zip(one.levels, two.levels, strict=True):
        assert (a.dp_value, a.nodes, a.kept) == (b.dp_value, b.nodes, b.kept)
    np.testing.assert_array_equal(one.path, two.path)


@pytest.mark.skipif(not cellkernel.available(), reason="numba is not installed")
@pytest.mark.parametrize("ratio", [0.5, 1.5, 2.0, 4.3, 16.0])
def test_compiled_transfer_is_the_numpy_transfer(ratio):
    """The kernel's max over the stencil, between windows of other sizes and offsets."""
    rng = np.random.default_rng(int(ratio * 10))
    rows = _stencil_widths(ratio)
    pad = max(w for _, w in rows) + 2
    widths = cellkernel.column_widths(rows)
    for _ in range(20):
        shape = tuple(int(n) for n in rng.integers(1, 25, size=2))
        values = rng.normal(size=shape)
        values[rng.uniform(size=shape) < 0.3] = -np.inf
        src = _Window(int(rng.integers(-5, 5)), int(rng.integers(-5, 5)),
                      np.ones(shape, dtype=bool))
        dst_shape = tuple(int(n) for n in rng.integers(1, 30, size=2))
        dst = _Window(src.i0 + int(rng.integers(-8, 8)), src.k0 + int(rng.integers(-8, 8)),
                      np.ones(dst_shape, dtype=bool))
        want = _transfer(values, src, dst, rows, pad)
        got = cellkernel.transfer(values, src.i0, src.k0, dst.i0, dst.k0, dst.shape, widths)
        np.testing.assert_array_equal(got, want)


@pytest.mark.skipif(not cellkernel.available(), reason="numba is not installed")
def test_compiled_lattice_is_the_numpy_lattice():
    """The same levels and nodes; the values up to the curvature sums' last bits."""
    sc = dataclasses.replace(default_scenario(), horizon=30.0)
    options = {"threshold": 36.0, "max_levels": 4, "refine_time_every": 2}
    plain = relaxed_lattice_bound(sc, compiled=False, **options)
    fast = relaxed_lattice_bound(sc, compiled=True, workers=2, **options)
    assert fast.value == pytest.approx(plain.value, rel=1e-13)
    assert [(a.nodes, a.kept) for a in plain.levels] == [(b.nodes, b.kept) for b in fast.levels]
    for a, b in zip(plain.levels, fast.levels, strict=True):
        assert b.dp_value == pytest.approx(a.dp_value, rel=1e-13)
    np.testing.assert_array_equal(plain.path, fast.path)


@pytest.mark.skipif(not cellkernel.available(), reason="numba is not installed")
@pytest.mark.parametrize("alpha", [2.0, 2.7, 4.0, 5.5])
def test_compiled_curvature_sums_are_numpy_s(alpha):
    """Polynomial powers (2 <= alpha <= 4) and the powers themselves (alpha > 4) alike."""
    from uavap.analysis.taylor import curvature_sum

    rng = np.random.default_rng(int(10 * alpha))
    sc = _scenario(rng.uniform(0, 6, (7, 2)), [0, 0], [6, 6], 20.0, alpha=alpha,
                   gamma=float(rng.uniform(0.5, 20)), weights=list(rng.uniform(0, 1, 7)))
    centres = rng.uniform(-1, 7, (300, 2))
    diff = centres[:, None, :] - sc.user_positions[None]
    to_centre = np.hypot(diff[..., 0], diff[..., 1])
    z = sc.uav.altitude**2 + to_centre**2
    zb = z ** (alpha / 2.0)
    rhos = np.array([1e-3, 0.05, 0.4, 3.0])
    got = cellkernel.curvature_sums(sc, to_centre, z, zb, rhos)
    want = np.column_stack([curvature_sum(sc, to_centre, z, zb, r) for r in rhos])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14 * np.abs(want).max())


@pytest.mark.parametrize("scale", [1e-20, 1.0, 1e18])
def test_cell_bounds_hold_at_any_scale_check_scale_allows(scale):
    """Positions and altitude times L, gains times L^alpha: C is the same, and so are the
    bounds, compiled or not (the kernel's one fraction had overflowed at L = 1e17)."""
    alpha, gain = 4.0, scale**4
    power = min(gain, 1e100)
    sc = Scenario(tuple(User((x * scale, 0.0), 1.0, power) for x in (0.0, 2.0)),
                  Channel(power / gain, alpha),
                  Uav((0.0, 0.0), (2.0 * scale, 0.0), scale, scale), 3.0)
    centres = np.array([[1.0, 0.0], [1.0, 0.4], [3.0, 0.0], [1.0, 1.5]]) * scale
    half, radii = 0.05 * scale, np.array([0.0, 0.05]) * scale
    plain = _cell_bounds(sc, centres, half, radii)
    unit = dataclasses.replace(sc, users=tuple(User((x, 0.0), 1.0, 1.0) for x in (0.0, 2.0)),
                               channel=Channel(1.0, alpha),
                               uav=Uav((0.0, 0.0), (2.0, 0.0), 1.0, 1.0))
    np.testing.assert_allclose(plain, _cell_bounds(unit, centres / scale, 0.05, radii / scale),
                               rtol=1e-9)
    if cellkernel.available():
        cellkernel.warm_up()
        np.testing.assert_allclose(_cell_bounds(sc, centres, half, radii, compiled=True),
                                   plain, rtol=1e-12)


def test_a_lattice_goes_on_from_where_it_stopped():
    """resume=: the levels of a run stopped by max_levels or by the clock, then the rest."""
    import time

    sc = dataclasses.replace(default_scenario(), horizon=24.0)
    threshold = 31.9
    whole = relaxed_lattice_bound(sc, threshold=threshold, max_levels=4)
    first = relaxed_lattice_bound(sc, threshold=threshold, max_levels=2, keep_state=True)
    rest = relaxed_lattice_bound(sc, threshold=threshold, max_levels=4, resume=first)
    assert [(a.dp_value, a.nodes, a.kept) for a in rest.levels] == [
        (b.dp_value, b.nodes, b.kept) for b in whole.levels]
    assert rest.value == whole.value
    np.testing.assert_array_equal(rest.path, whole.path)

    def slow_threshold():  # called after the first level's passes: the clock then runs out
        time.sleep(1.0)
        return threshold

    cut = relaxed_lattice_bound(sc, threshold=slow_threshold, max_levels=4, time_limit=0.8,
                                keep_state=True)
    assert len(cut.levels) == 1 and cut.state is not None and cut.state.pending is not None
    again = relaxed_lattice_bound(sc, threshold=threshold, max_levels=4, resume=cut)
    assert [a.dp_value for a in again.levels] == [b.dp_value for b in whole.levels]
    assert again.value == whole.value
    # A result without its state starts over; other options are refused.
    over = relaxed_lattice_bound(sc, threshold=threshold, max_levels=1, resume=whole)
    assert (over.levels[0].dp_value, over.levels[0].nodes) == (
        whole.levels[0].dp_value, whole.levels[0].nodes)
    with pytest.raises(ValueError, match="resume"):
        relaxed_lattice_bound(sc, threshold=threshold, max_levels=3, ratio=1.5, resume=first)


def test_a_refinement_whose_level_would_not_fit_is_left_to_a_later_call(monkeypatch):
    """No next level is built that is predicted not to fit: a resumed call builds it."""
    import uavap.analysis.cellbound as cellbound

    sc = dataclasses.replace(default_scenario(), horizon=24.0)
    whole = relaxed_lattice_bound(sc, threshold=31.9, max_levels=4)
    built = []
    real_next = cellbound._next_state

    def counted(*args, **kwargs):
        built.append(1)
        return real_next(*args, **kwargs)

    monkeypatch.setattr(cellbound, "_next_state", counted)
    monkeypatch.setattr(cellbound, "_what_fits", lambda levels, *args, **kwargs: (
        "level" if len(levels) < 2 else None))
    cut = relaxed_lattice_bound(sc, threshold=31.9, max_levels=4, time_limit=1e6,
                                keep_state=True)
    assert len(cut.levels) == 2 and len(built) == 1  # the third level was never built
    assert cut.state is not None and cut.state.pending is not None
    # A resumed call where it still would not fit builds nothing either.
    still = relaxed_lattice_bound(sc, threshold=31.9, max_levels=4, time_limit=1e6,
                                  keep_state=True, resume=cut)
    assert len(still.levels) == 2 and len(built) == 1 and still.state.pending is not None
    monkeypatch.undo()
    rest = relaxed_lattice_bound(sc, threshold=31.9, max_levels=4, resume=still)
    assert [a.dp_value for a in rest.levels] == [b.dp_value for b in whole.levels]
    assert rest.value == whole.value


def test_a_level_run_for_its_forward_pass_alone_gives_its_dp_value(monkeypatch):
    """Where only a level's forward pass fits, its DP value is the bound, and it is last."""
    import uavap.analysis.cellbound as cellbound

    sc = dataclasses.replace(default_scenario(), horizon=24.0)
    whole = relaxed_lattice_bound(sc, threshold=31.9, max_levels=4)
    monkeypatch.setattr(cellbound, "_what_fits", lambda levels, *args, **kwargs: (
        "level" if len(levels) < 3 else "forward"))
    cut = relaxed_lattice_bound(sc, threshold=31.9, max_levels=6, time_limit=1e6)
    assert len(cut.levels) == 4 and cut.levels[-1].kept == 0
    assert cut.levels[-1].dp_value == pytest.approx(whole.levels[3].dp_value, rel=1e-8)
    assert cut.value == pytest.approx(whole.value, rel=1e-8) and cut.value >= whole.value


def test_what_fits_a_level_its_forward_pass_or_nothing():
    from uavap.analysis.cellbound import _what_fits

    last = LatticeLevel(0.1, 96, 10.0, 10.0, 1000, 500, time_s=1.0, lens_time_s=0.0,
                        forward_share=0.8, prep_share=0.4)
    # Time per node: the next level of 4,000 nodes is predicted at 1.15 * 4 = 4.6 s.
    assert _what_fits([last], 192, 4000, left=5.0, split=False) == "level"
    assert _what_fits([last], 192, 4000, left=4.0, split=False) == "forward"  # 0.8 * 4.6
    assert _what_fits([last], 192, 4000, left=3.0, split=False) is None
    assert _what_fits([last], 192, 4000, left=3.0, split=True) == "forward"  # 0.6 * 4.6


def test_threshold_given_later_gives_the_same_bound():
    """auto starts the lattice before it knows its threshold: asked once, the same bound."""
    sc = default_scenario()
    answer = solve(sc, "nlp")
    calls = []

    def later():
        calls.append(1)
        return answer.objective

    lazy = relaxed_lattice_bound(sc, threshold=later, max_levels=3)
    eager = relaxed_lattice_bound(sc, threshold=answer.objective, max_levels=3)
    assert calls == [1]
    assert lazy.value == eager.value and lazy.threshold == eager.threshold
    assert [level.nodes for level in lazy.levels] == [level.nodes for level in eager.levels]


def test_a_reseed_replaces_the_answer_only_beyond_round_off():
    """The NLP from a relaxed path near the answer returns the same optimum up to 1e-15."""
    from uavap.solvers.certify import _improves

    best = solve(default_scenario().with_horizon(16.0), "nlp")
    same = dataclasses.replace(best, objective=best.objective * (1 + 1e-14))
    better = dataclasses.replace(best, objective=best.objective * (1 + 1e-6))
    failed = dataclasses.replace(better, status="max_iter")
    assert not _improves(same, best)
    assert _improves(better, best)
    assert not _improves(failed, best)
    assert not _improves(best, better)
    assert _improves(best, dataclasses.replace(better, status="max_iter"))  # beats a failure


@pytest.mark.parametrize("max_levels", [3, 6])
def test_certify_restarts_the_nlp_within_the_time_limit_and_only_from_new_paths(
        monkeypatch, max_levels):
    """Each re-start gets IPOPT's max_wall_time of the time left; a final that added no
    level to its probe (the probe's coarse path) starts none, every other final one."""
    import uavap.solvers.certify as certify_module
    from uavap.solvers.base import get_method
    from uavap.solvers.certify import certify

    nlp = get_method("nlp")
    started_with: list[float] = []

    class Recording:
        def accepts(self, scenario):
            return nlp.accepts(scenario)

        def parse_options(self, options):
            started_with.append(options["ipopt_options"]["max_wall_time"])
            return nlp.parse_options(options)

        def solve(self, scenario, options):
            return nlp.solve(scenario, options)

    monkeypatch.setattr(certify_module, "get_method", lambda name: Recording())
    # Two schedules of short levels, at most max_levels of them (the finals end with time
    # left); every final's relaxed path counts as leaving the plan.
    monkeypatch.setattr(certify_module, "SCHEDULES", certify_module.SCHEDULES[1:])
    lattice = certify_module.objective_lattice_bound
    monkeypatch.setattr(certify_module, "objective_lattice_bound", lambda *args, **kwargs: (
        lattice(*args, **{**kwargs, "max_levels": max_levels})))
    monkeypatch.setattr(certify_module, "_seed_from",
                        lambda result, lattice: result.trajectory)
    sc = default_scenario().with_horizon(16.0)
    limit = 4.0
    record = certify(solve(sc), 1e-9, limit).stats["certify"]
    assert record["time_s"] <= limit + 0.5
    assert all(0 < left <= limit for left in started_with)
    probe_levels, new_paths = {}, 0
    for run in record["schedules"]:
        key = run.get("refine_time_every")
        if run["stage"] == "probe":
            probe_levels[key] = run["levels"]
        elif run["levels"] > probe_levels.get(key, 0):
            new_paths += 1
    assert len(record["reseeds"]) == len(started_with) == new_paths
    if max_levels == 6:  # a probe (a tenth of the time) ends before its sixth level
        assert new_paths >= 1


def test_default_lattice_pruned_low_is_run_again_with_the_answer():
    """auto's lattice is pruned with a coarse plan's value; a clearly better answer re-prunes."""
    from uavap.solvers.base import with_upper_bound
    from uavap.solvers.lattice import DEFAULT_OPTIONS, budget_nodes, with_lattice_bound

    sc = default_scenario().with_horizon(16.0)
    answer = with_upper_bound(solve(sc, "nlp"))
    options = {"total_nodes": budget_nodes(sc), **DEFAULT_OPTIONS}
    low = objective_lattice_bound(sc, 0.9 * answer.objective, **options)
    result = with_lattice_bound(answer, lattice=low)
    record = result.stats["bound"]["repruned"]
    again = objective_lattice_bound(sc, answer.objective, **options)
    assert record["first_value"] == low.value and record["value"] == again.value
    assert record["used"]
    assert answer.objective <= result.upper_bound == min(answer.upper_bound, again.value)
    assert again.value < low.value
    # Pruned with a value within 1e-3 of the answer's: nothing is run again.
    near = objective_lattice_bound(sc, answer.objective * (1 - 1e-4), **options)
    assert "repruned" not in with_lattice_bound(answer, lattice=near).stats["bound"]
    assert "repruned" not in solve(sc).stats["bound"]


def test_adaptive_refinement_halves_only_the_cells_where_the_relaxed_speed_decides():
    """Near T_min, far from every user (C smooth and small: quality.py's case 8 in small),
    the relaxed path's excess is its speed: the adaptive levels keep the time step and halve
    the cells, up to ``max_ratio``, and end tighter than halving both at the same levels."""
    sc = _scenario([[-6.0, 5.0], [12.0, -4.0]], [0, 0], [6, 0], 6.6)
    best = solve(sc, "nlp", {"n_intervals": 100}).throughput
    both = relaxed_lattice_bound(sc, threshold=best, max_levels=5)
    adaptive = relaxed_lattice_bound(sc, threshold=best, max_levels=5, refine_time_every=0,
                                     max_ratio=8.0)
    steps = [level.n_steps for level in adaptive.levels]
    ratios = [sc.uav.max_speed * sc.horizon / level.n_steps / level.grid_step
              for level in adaptive.levels]
    assert steps[1] == steps[0]  # the cells alone were halved
    assert max(ratios) <= 8.0 * (1 + 1e-9)
    assert best <= adaptive.value < both.value
    # From V delta / g = 1.5 the cells alone give 3, 6, 12: never past the cap (24).
    odd = relaxed_lattice_bound(sc, threshold=best, max_levels=5, refine_time_every=0,
                                ratio=1.5, max_ratio=16.0)
    odd_ratios = [sc.uav.max_speed * sc.horizon / level.n_steps / level.grid_step
                  for level in odd.levels]
    assert max(odd_ratios) <= 16.0 and max(odd_ratios) > 8.0


def test_a_wide_default_gap_runs_the_adaptive_lattice_too(monkeypatch):
    """Where the default lattice leaves a gap above ADAPTIVE_GAP, the adaptive one runs with
    the answer as threshold and the smaller bound is kept; the default scenario (0.45 %) does
    not pay for it. (Without the default solve's potential, which this thin lens would get.)"""
    from uavap.solvers import lattice as default_bounds
    from uavap.solvers.lattice import ADAPTIVE_GAP, ADAPTIVE_OPTIONS, budget_nodes

    monkeypatch.setattr(default_bounds, "DEFAULT_POTENTIAL_STRETCH", 0.0)

    sc = _scenario([[-6.0, 5.0], [12.0, -4.0]], [0, 0], [6, 0], 6.6)
    result = solve(sc)
    record = result.stats["bound"]["adaptive"]
    assert record["used"] and record["value"] < record["plain_value"]
    assert (record["plain_value"] - result.objective) / record["plain_value"] > ADAPTIVE_GAP
    again = objective_lattice_bound(sc, result.objective, total_nodes=budget_nodes(sc),
                                    **ADAPTIVE_OPTIONS)
    assert result.upper_bound == again.value == record["value"]
    assert "potential" not in result.stats["bound"]
    assert result.objective <= result.upper_bound < record["plain_value"]
    assert "adaptive" not in solve(default_scenario()).stats["bound"]


def test_second_order_caps_and_finer_time_pieces_tighten_the_lattice():
    # Default scenario, T = 24, certify's first schedule at level 3 (threshold auto's answer
    # 32.0095): 32.1453 with first-order lens caps and 4 sub-steps per half step, 32.1269
    # with second-order caps, 32.1088 with 6 sub-steps as well (certify's first schedule;
    # 32.1287 and 32.1103 before the cells' and boxes' linear terms used their squares).
    sc = default_scenario()
    values = {}
    for substeps, second_order in ((4, False), (4, True), (6, True)):
        values[substeps, second_order] = relaxed_lattice_bound(
            sc, threshold=32.00946, ratio=1.5, lens_boxes=(20_000, 32), max_levels=3,
            substeps=substeps, lens_second_order=second_order).value
    assert values[4, False] == pytest.approx(32.1453, abs=2e-4)
    assert values[4, True] == pytest.approx(32.1269, abs=2e-4)
    assert values[6, True] == pytest.approx(32.1088, abs=2e-4)
