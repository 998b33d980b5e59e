"""Tests of method="dp": exactness against brute force, geometry, feasibility, options."""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from catalogue import BEST_KNOWN_T24, case, solve_case
from uavap.errors import ValidationError
from uavap.model import (
    Channel,
    Scenario,
    Trajectory,
    Uav,
    User,
    check_feasibility,
    sum_rate,
    sum_rate_hessian,
    throughput,
)
from uavap.solvers import solve
from uavap.solvers.dp import (
    DpOptions,
    build_problem,
    decomposed_max,
    path_value,
    shifted_max,
    solve_lattice,
    stencil_moves,
)
from uavap.solvers.dp import compiled as compiled_kernel
from uavap.solvers.dp.stencil import _Stencil

DEFAULT_TOML = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "default.toml"


def default_scenario(horizon: float | None = None) -> Scenario:
    with DEFAULT_TOML.open("rb") as f:
        scenario = Scenario.from_dict(tomllib.load(f))
    return scenario if horizon is None else scenario.with_horizon(horizon)


def make(users, start, end, horizon, altitude=1.0, speed=1.0) -> Scenario:
    return Scenario(
        users=tuple(User(p, weight=w, power=pw) for p, w, pw in users),
        channel=Channel(1.0, 2.0),
        uav=Uav(start, end, altitude=altitude, max_speed=speed),
        horizon=horizon,
    )


# ----------------------------------------------------------------------------- stencils


def test_stencil_moves_paper_and_disk():
    paper = stencil_moves("paper")
    assert paper.shape == (9, 2) and paper.dtype == np.int64
    assert tuple(paper[0]) == (0, 0)
    assert {tuple(m) for m in paper} == set(itertools.product((-1, 0, 1), repeat=2))
    assert len(stencil_moves("disk:1")) == 5
    disk3 = stencil_moves(("disk", 3))
    assert len(disk3) == 29 and np.array_equal(disk3, stencil_moves("disk:3"))
    assert np.all((disk3**2).sum(axis=1) <= 9)
    assert len(stencil_moves("disk:10")) == 317
    lengths = np.hypot(*disk3.T)
    assert np.all(np.diff(lengths) >= 0)  # hover first, then by length


@pytest.mark.parametrize("stencil", ["paper", "disk:1", "disk:2.5", "disk:3", "disk:10"])
def test_decomposed_kernel_equals_plain_numpy(stencil):
    st = _Stencil.build(stencil)
    rng = np.random.default_rng(7)
    for h, w in ((1, 1), (5, 17), (23, 9)):
        src = rng.normal(size=(h + 2 * st.reach_y, w + 2 * st.reach_x))
        src[rng.random(src.shape) < 0.3] = -np.inf
        best_a, arg_a = shifted_max(src, st.moves, st.reach_x, st.reach_y)
        best_b, arg_b = decomposed_max(src, st)
        assert np.array_equal(best_a, best_b)
        finite = np.isfinite(best_a)
        assert np.array_equal(arg_a[finite], arg_b[finite])
        assert arg_a.dtype == arg_b.dtype == (np.uint8 if st.n_moves <= 256 else np.uint16)


def test_kernels_give_the_same_dp_value():
    scenario = default_scenario(16.0)
    options = DpOptions(grid_step=0.25, stencil="disk:3", progress=False)
    a = solve_lattice(scenario, options, kernel="generic")
    b = solve_lattice(scenario, options, kernel="decomposed")
    assert a.value == pytest.approx(b.value, rel=1e-13)
    assert path_value(a.problem, a.nodes) == pytest.approx(a.value, rel=1e-12)
    assert path_value(b.problem, b.nodes) == pytest.approx(b.value, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    users=hs.lists(hs.tuples(hs.floats(-2, 4), hs.floats(-2, 4), hs.floats(0.1, 3)),
                   min_size=1, max_size=4),
    end=hs.tuples(hs.floats(-1, 3), hs.floats(-1, 3)),
    slack=hs.floats(1.05, 3.0),
    grid_step=hs.sampled_from([0.2, 0.3, 0.45]),
    stencil=hs.sampled_from(["paper", "disk:1", "disk:2", "disk:3", "disk:9.5"]),
    quadrature=hs.sampled_from(["trapezoid", "left"]),
)
def test_compiled_kernel_agrees_exactly_with_numpy(users, end, slack, grid_step, stencil,
                                                   quadrature):
    start = (0.3, -0.2)
    shortest = max(math.dist(start, end), 0.5)
    scenario = make([((x, y), w, 1.0) for x, y, w in users], start, end, shortest * slack,
                    altitude=0.7)
    options = DpOptions(grid_step=grid_step, stencil=stencil, quadrature=quadrature,
                        progress=False)
    compiled = solve_lattice(scenario, options, kernel="compiled")
    plain = solve_lattice(scenario, options, kernel="generic")
    assert compiled.stats["kernel"] == "compiled" and plain.stats["kernel"] == "generic"
    # Same max, same single addition per state, same tie rule: bit-for-bit equal.
    assert compiled.value == plain.value
    assert np.array_equal(compiled.nodes, plain.nodes)
    assert compiled.hover_at_end == plain.hover_at_end
    # The compiled kernel visits the bands themselves, the numpy ones rectangles around them.
    assert compiled.stats["n_cells_processed"] <= plain.stats["n_cells_processed"]


def test_compiled_kernel_in_chunks_and_without_numba(monkeypatch):
    scenario = default_scenario(12.0)
    options = DpOptions(grid_step=0.2, stencil="disk:2", progress=False)
    whole = solve_lattice(scenario, options, kernel="compiled")
    # A large cost estimate makes the progress bar split the pass into one-step chunks.
    monkeypatch.setattr(compiled_kernel, "NS_PER_STATE_MOVE", 1.0)
    chunked = solve_lattice(scenario, DpOptions(grid_step=0.2, stencil="disk:2",
                                                progress=True), kernel="compiled")
    assert chunked.value == whole.value and np.array_equal(chunked.nodes, whole.nodes)
    monkeypatch.setattr(compiled_kernel, "AVAILABLE", False)
    fallback = solve_lattice(scenario, options)
    assert fallback.stats["kernel"] in ("generic", "decomposed")
    assert fallback.value == pytest.approx(whole.value, rel=1e-13)
    with pytest.raises(ValueError, match="numba"):
        solve_lattice(scenario, options, kernel="compiled")


# ----------------------------------------------------------------------------- brute force


def brute_force(scenario: Scenario, grid_step: float, moves: list, quadrature: str) -> float:
    """Best value over all move sequences, written from the problem statement only."""
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    start, end = scenario.start, scenario.end
    delta = grid_step * max(math.hypot(*m) for m in moves) / speed
    moves_arr = np.array(moves, dtype=float)
    c_end = float(sum_rate(scenario, end))
    for n in range(math.floor(horizon / delta + 1e-9), -1, -1):
        tau = horizon - n * delta
        if n:
            seqs = np.array(list(itertools.product(range(len(moves)), repeat=n)))
            offsets = np.cumsum(moves_arr[seqs], axis=1) * grid_step
            paths = np.concatenate([np.zeros((len(seqs), 1, 2)), offsets], axis=1) + start
        else:
            paths = start[None, None, :]
        last = paths[:, -1, :]
        dist = np.hypot(*(last - end).T)
        ok = dist <= speed * tau * (1 + 1e-12) + 1e-12
        if not ok.any():
            continue
        paths, last, dist = paths[ok], last[ok], dist[ok]
        c = sum_rate(scenario, paths)
        if n == 0:
            value = np.zeros(len(paths))
        elif quadrature == "trapezoid":
            value = delta * (c[:, 1:-1].sum(axis=1) + 0.5 * c[:, 0] + 0.5 * c[:, -1])
        else:
            value = delta * c[:, :-1].sum(axis=1)
        legs = []
        for q, d, cq in zip(last, dist, c[:, -1], strict=True):
            fly = d / speed
            leg = (tau - fly) * max(cq, c_end)
            if d > 0:
                leg += throughput(scenario, Trajectory(np.array([0.0, fly]), np.stack([q, end])))
            legs.append(leg)
        return float(np.max(value + np.array(legs)))
    raise AssertionError("no feasible sequence")  # pragma: no cover


PAPER_MOVES = list(itertools.product((-1, 0, 1), repeat=2))
DISK2_MOVES = [(x, y) for x in range(-2, 3) for y in range(-2, 3) if x * x + y * y <= 4]

TINY = [
    # users, start, end, horizon, grid_step, stencil, moves
    ([((0.3, 0.6), 1.0, 1.0), ((0.9, -0.2), 2.0, 0.5)], (0, 0), (0.7, 0.3), 1.9, 0.25,
     "paper", PAPER_MOVES),
    ([((-0.4, 0.2), 1.0, 3.0)], (0.1, -0.2), (0.33, 0.41), 1.6, 0.3, "paper", PAPER_MOVES),
    ([((0.5, 0.5), 1.0, 1.0), ((-0.5, 0.3), 0.5, 2.0)], (0, 0), (0.45, -0.1), 1.45, 0.2,
     "disk:2", DISK2_MOVES),
    ([((0.2, 0.9), 1.0, 1.0)], (0, 0), (1.1, 0.0), 1.15, 0.25, "paper", PAPER_MOVES),  # tight
    ([((1.0, 0.0), 1.0, 1.0)], (0, 0), (1.0, 0.0), 2.0, 0.5, "disk:1", [(0, 0), (1, 0), (-1, 0),
                                                                        (0, 1), (0, -1)]),
]


@pytest.mark.parametrize("quadrature", ["trapezoid", "left"])
@pytest.mark.parametrize("case", range(len(TINY)))
def test_dp_equals_brute_force(case, quadrature):
    users, start, end, horizon, g, stencil, moves = TINY[case]
    scenario = make(users, start, end, horizon, altitude=0.5)
    options = DpOptions(grid_step=g, stencil=stencil, quadrature=quadrature, progress=False)
    solution = solve_lattice(scenario, options)
    assert solution.problem.n_steps <= 6
    expected = brute_force(scenario, g, moves, quadrature)
    assert solution.value == pytest.approx(expected, rel=1e-10, abs=1e-12)
    assert path_value(solution.problem, solution.nodes) == pytest.approx(expected, rel=1e-10)
    result = solve(scenario, "dp", options={"grid_step": g, "stencil": stencil,
                                             "quadrature": quadrature})
    assert result.success and result.feasibility.feasible
    assert result.stats["lattice_value"] == pytest.approx(expected, rel=1e-10)


# ----------------------------------------------------------------------------- geometry


def test_one_user_long_horizon_hovers_above_the_user():
    scenario = make([((2.0, 1.0), 1.0, 1.0)], (0, 0), (4.0, 0.0), 20.0)
    result = solve(scenario, "dp", {"stencil": "paper"})
    traj = result.trajectory
    longest = int(np.argmax(traj.durations))
    assert np.array_equal(traj.waypoints[longest], traj.waypoints[longest + 1])  # a hover
    assert traj.waypoints[longest] == pytest.approx([2.0, 1.0], abs=1e-9)
    assert traj.durations[longest] > 0.5 * scenario.horizon
    assert result.feasibility.feasible


@pytest.mark.parametrize("stencil", ["paper", "disk:3"])
def test_mirror_symmetric_scenarios_have_equal_values(stencil):
    users = [((1.0, 1.5), 1.0, 1.0), ((3.0, -0.5), 2.0, 1.5)]
    mirrored = [((x, -y), w, p) for (x, y), w, p in users]
    options = {"grid_step": 0.2, "stencil": stencil}
    a = solve(make(users, (0, 0), (4.0, 0.0), 9.0), "dp", options)
    b = solve(make(mirrored, (0, 0), (4.0, 0.0), 9.0), "dp", options)
    assert a.stats["lattice_value"] == pytest.approx(b.stats["lattice_value"], rel=1e-12)
    assert a.throughput == pytest.approx(b.throughput, rel=1e-9)
    # The default scenario mirrored across the start-end diagonal (swap x and y).
    base = default_scenario(14.0)
    swapped = Scenario(
        users=tuple(User(u.position[::-1], u.weight, u.power) for u in base.users),
        channel=base.channel, uav=base.uav, horizon=base.horizon,
    )
    c = solve(base, "dp", options)
    d = solve(swapped, "dp", options)
    assert c.stats["lattice_value"] == pytest.approx(d.stats["lattice_value"], rel=1e-12)


def hessian_bound(scenario: Scenario, points: np.ndarray) -> float:
    """max ||Hess C|| over sample points plus the users' positions (where it peaks)."""
    pts = np.vstack([points.reshape(-1, 2), scenario.user_positions])
    return float(np.abs(np.linalg.eigvalsh(sum_rate_hessian(scenario, pts))).max())


@pytest.mark.parametrize(
    ("horizon", "stencil", "grid_step", "end"),
    [(24.0, "paper", 0.2, None), (20.0, "disk:3", 0.1, None), (16.0, "disk:1", 0.2, None),
     (13.0, "disk:10", 0.1, (7.37, 8.21)), (12.0, "paper", 0.15, (7.9, 8.05))],
)
def test_plans_are_feasible_and_match_the_lattice_value(horizon, stencil, grid_step, end):
    scenario = default_scenario(horizon)
    if end is not None:
        scenario = Scenario(scenario.users, scenario.channel,
                            Uav((0.0, 0.0), end), horizon)
    result = solve(scenario, "dp", {"grid_step": grid_step, "stencil": stencil})
    report = check_feasibility(scenario, result.trajectory)
    assert report.feasible, report.summary()
    assert result.status == "optimal" and result.method == "dp"
    assert result.throughput == pytest.approx(throughput(scenario, result.trajectory), rel=1e-12)
    # Trapezoid rule on each straight move: |error| <= T (V delta)^2 / 12 * max ||Hess C||.
    delta = result.stats["step_duration"]
    xs = np.linspace(-2, 10, 121)
    grid = np.stack(np.meshgrid(xs, xs), axis=-1)
    tol = horizon * (scenario.uav.max_speed * delta) ** 2 / 12 * hessian_bound(scenario, grid)
    assert abs(result.throughput - result.stats["lattice_value"]) <= tol
    json.dumps(result.stats)


def test_left_rule_error_is_first_order():
    scenario = default_scenario(20.0)
    result = solve(scenario, "dp", {"grid_step": 0.2, "quadrature": "left"})
    assert result.feasibility.feasible
    # |int C - delta C(n_i)| <= delta^2 V max|grad C| / 2 per step; max|grad C| <= 1 / ln 2
    # per unit of total weight at altitude 1 (for alpha = 2, P = sigma^2 = 1).
    delta = result.stats["step_duration"]
    bound = scenario.horizon * delta * scenario.weights.sum() / math.log(2) / 2
    assert abs(result.throughput - result.stats["lattice_value"]) <= bound


def test_edge_cases_tight_horizon_and_lattice_end():
    # Tight horizon in a direction the paper stencil is slow in: falls back to N = 0.
    tight = make([((1.0, 2.0), 1.0, 1.0)], (0, 0), (3.0, 4.0), 5.0)
    r = solve(tight, "dp", {"stencil": "paper", "grid_step": 0.1})
    assert r.feasibility.feasible
    assert r.throughput == pytest.approx(solve(tight, "straight").throughput, rel=1e-9)
    # End on the lattice, T a multiple of delta: no final leg.
    exact = make([((1.0, 0.5), 1.0, 1.0)], (0, 0), (1.0, 0.0), 2.0)
    r = solve(exact, "dp", {"stencil": "disk:1", "grid_step": 0.5})
    assert r.feasibility.feasible and r.stats["leg_duration"] == 0.0
    assert r.stats["n_steps"] == 4
    # Start == end.
    loop = make([((0.5, 0.5), 1.0, 1.0)], (0.05, 0.0), (0.05, 0.0), 3.0)
    r = solve(loop, "dp", {"grid_step": 0.1})
    assert r.feasibility.feasible and r.throughput > 0


# ----------------------------------------------------------------------------- options, memory


@pytest.mark.parametrize(
    ("field", "value"),
    [("grid_step", 0.0), ("grid_step", -0.1), ("grid_step", float("nan")),
     ("grid_step", float("inf")), ("grid_step", "0.1"), ("grid_step", True),
     ("stencil", "disk:0"), ("stencil", "hex"), ("stencil", ("disk", 0.5)),
     ("stencil", "disk:abc"), ("stencil", ("disk", float("nan"))), ("stencil", 3),
     ("memory_limit_bytes", 0), ("memory_limit_bytes", 1.5), ("progress", "yes"),
     ("quadrature", "simpson")],
)
def test_bad_options_name_the_field(field, value):
    with pytest.raises(ValidationError) as err:
        DpOptions(**{field: value})
    assert err.value.field == field
    assert field in str(err.value)


def test_options_normalise_and_unknown_key():
    assert DpOptions(stencil="disk:3").stencil == ("disk", 3.0)
    assert DpOptions(stencil=["disk", 2]).stencil == ("disk", 2.0)
    assert DpOptions(stencil="PAPER").stencil == "paper"
    with pytest.raises(ValidationError, match="grid_step"):
        solve(default_scenario(), "dp", {"grid_stepp": 0.1})


def test_memory_refusal_is_clear():
    with pytest.raises(ValidationError) as err:
        solve(default_scenario(), "dp", {"memory_limit_bytes": 1000})
    assert err.value.field == "memory_limit_bytes"
    text = str(err.value)
    assert "estimated peak memory" in text and "grid_step" in text and "MiB" in text


def test_memory_estimate_is_an_upper_bound_on_back_pointers():
    result = solve(default_scenario(20.0), "dp", {"stencil": "disk:3"})
    stats = result.stats
    assert stats["backpointer_bytes"] == stats["n_cells_processed"]  # one uint8 per cell
    if stats["kernel"] == "compiled":  # the bands of steps 0 .. N-1 exactly
        assert stats["n_cells_processed"] < stats["n_active_state_steps"]
    else:  # rectangles around them
        assert stats["n_cells_processed"] >= stats["n_active_state_steps"]
    assert stats["peak_memory_estimate_bytes"] > stats["backpointer_bytes"]
    big = solve(default_scenario(14.0), "dp", {"stencil": "disk:10"}).stats
    assert big["backpointer_bytes"] == 2 * big["n_cells_processed"]  # uint16 beyond 256 moves


@pytest.mark.parametrize("kernel", ["compiled", "generic", "decomposed"])
@pytest.mark.parametrize("case", ["wide", "thin"])
def test_memory_estimate_bounds_the_measured_peak(kernel, case):
    import tracemalloc

    if case == "wide":  # back-pointers dominate
        scenario, grid_step = default_scenario(24.0), 0.05
    else:  # a thin band over 4000 steps: the planning's own temporaries dominate
        scenario, grid_step = make([((1.0, 20.0), 1.0, 1.0)], (0, 0), (0, 40), 40.02), 0.01
    options = DpOptions(grid_step=grid_step, stencil="disk:1", progress=False)
    solve_lattice(default_scenario(12.0), DpOptions(grid_step=0.5), kernel=kernel)  # warm-up
    tracemalloc.start()
    try:
        solution = solve_lattice(scenario, options, kernel=kernel)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    estimate = solution.stats["peak_memory_estimate_bytes"]
    assert peak <= estimate, (peak, estimate)
    if case == "wide":
        assert solution.stats["backpointer_bytes"] > 4 * 2**20


def test_progress_bar_and_stats(capsys):
    result = solve(default_scenario(12.0), "dp", {"grid_step": 0.2, "progress": True})
    assert "dp paper" in capsys.readouterr().err
    stats = json.loads(json.dumps(result.stats))
    for key in ("lattice_value", "dp_time_s", "n_steps", "step_duration", "n_states",
                "grid_step", "stencil", "peak_memory_estimate_bytes", "wall_time_s"):
        assert key in stats
    assert stats["stencil"] == "paper" and stats["grid_step"] == 0.2


def test_band_is_the_reachable_region():
    scenario = default_scenario(12.0)
    problem = build_problem(scenario, DpOptions(grid_step=0.2, stencil="disk:3"))
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    for i in (0, problem.n_steps // 3, problem.n_steps):
        rows = np.arange(-80, 120)
        lo, hi = problem.row_spans(i, rows)
        for r, a, b in zip(rows, lo, hi, strict=True):
            for c in range(a, b + 1):
                p = problem.points(np.array([c, r]))
                # Every band node is inside the reachable ellipse at its time.
                t = i * problem.step_duration
                assert np.linalg.norm(p - scenario.start) <= speed * t + 1e-9
                assert np.linalg.norm(p - scenario.end) <= speed * (horizon - t) + 1e-9


# ----------------------------------------------------------------------------- default scenario


def test_default_scenario_t24():
    # solve(default_scenario(24.0), "dp", {"grid_step": 0.1, "stencil": ...}), shared with
    # tests/test_catalogue.py; the catalogue pins both to their exact lattice optima.
    scenario = default_scenario(24.0)
    paper_case, disk_case = case("default-T24-dp-paper-0.1"), case("default-T24-dp-disk10-0.1")
    assert paper_case.scenario() == scenario == disk_case.scenario()
    best = case(BEST_KNOWN_T24).value  # the continuous optimum to ~1e-6
    paper = solve_case(paper_case.name)
    assert paper.feasibility.feasible and paper.status == "optimal"
    # The paper stencil flies axis moves at V / sqrt(2) (every step lasts the diagonal's
    # time), so it loses hover time on the way to x*: about 11.5 % below the continuous
    # optimum.
    assert paper.throughput == paper_case.approx()
    assert paper.stats["lattice_value"] == pytest.approx(paper_case.stats["lattice_value"],
                                                         rel=paper_case.rel_tol)
    assert 0.88 * best < paper.throughput < 0.89 * best
    # A rounder stencil gets within a few % of it.
    disk = solve_case(disk_case.name)
    assert disk.feasibility.feasible
    assert disk.throughput == disk_case.approx()
    assert 0.97 * best < disk.throughput < best
