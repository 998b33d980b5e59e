"""Every method with no-fly zones: admissible answers, refusals, invariance, DP exactness."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from uavap import solve
from uavap.analysis.static import static_optimum
from uavap.model.airspace import airspace_margins, plan_admissible
from uavap.model.channel import sum_rate
from uavap.model.scenario import Scenario
from uavap.solvers.dp import DpOptions, build_problem, path_value, solve_lattice
from uavap.solvers.dp.zones import solve_zone_lattice

USERS = ((1.5, 6.5), (2.0, 5.0), (3.0, 7.0), (6.5, 2.0), (5.0, 3.5))


def _scenario(constraints: list[dict], horizon: float = 16.0, users=USERS,
              start=(0.0, 0.0), end=(8.0, 8.0)) -> Scenario:
    return Scenario.from_dict({
        "horizon": horizon,
        "uav": {"start": list(start), "end": list(end)},
        "users": [{"position": list(u)} for u in users],
        "constraints": constraints,
    })


FAR = [{"kind": "no_fly_zone", "circle": {"center": [14.0, -3.0], "radius": 0.5}},
       {"kind": "no_fly_zone", "polygon": [[-6, 10], [-5, 10], [-5.5, 11]]},
       {"kind": "area", "box": [[-9, -9], [18, 18]]}]

FAST = {
    "sca": {"n_intervals": 48},
    "straight": {},
    "flyhover": {},
    "nlp": {"n_intervals": 48},
    "dp": {"grid_step": 0.25},
    "auto": {"n_intervals": 48, "max_tour_stops": 2, "max_hover_seeds": 3, "dp_cells": 40},
}


@pytest.mark.parametrize("method", sorted(FAST))
def test_a_zone_away_from_the_answer_changes_nothing(method: str) -> None:
    free = solve(_scenario([]), method, FAST[method])
    zoned = solve(_scenario(FAR), method, FAST[method])
    assert zoned.feasibility.feasible
    assert zoned.objective == pytest.approx(free.objective, rel=1e-9)
    assert np.allclose(zoned.trajectory.waypoints, free.trajectory.waypoints, rtol=0,
                       atol=1e-9)


def _covering_scenario(horizon: float = 30.0, radius: float = 0.6) -> tuple[Scenario, float]:
    x_star = np.asarray(static_optimum(_scenario([], horizon)).point)
    zone = {"kind": "no_fly_zone", "circle": {"center": x_star.tolist(), "radius": radius}}
    return _scenario([zone], horizon), radius


def test_a_zone_over_x_star_makes_flyhover_hover_at_the_best_border_point() -> None:
    sc, radius = _covering_scenario()
    centre = np.asarray(sc.constraints[0].shape.center)
    result = solve(sc, "flyhover")
    assert result.feasibility.feasible and result.success
    hover = np.asarray(result.stats["hover_point"])
    assert np.linalg.norm(hover - centre) == pytest.approx(radius, rel=1e-9)
    theta = np.linspace(0.0, 2 * np.pi, 200001)
    ring = centre + radius * np.column_stack([np.cos(theta), np.sin(theta)])
    best = float(sum_rate(sc, ring).max())
    assert float(sum_rate(sc, hover)) == pytest.approx(best, rel=1e-9)
    assert result.stats["hover_time"] > 0.5 * sc.horizon


def test_a_zone_over_x_star_makes_nlp_hover_on_the_border() -> None:
    sc, radius = _covering_scenario()
    centre = np.asarray(sc.constraints[0].shape.center)
    hover = np.asarray(solve(sc, "flyhover").stats["hover_point"])
    result = solve(sc, "nlp", {"n_intervals": 90})
    assert result.feasibility.feasible and result.success
    assert result.stats["airspace_active"]
    # Most of the time is spent (nearly) at the best border point, just outside the zone.
    points = result.trajectory.waypoints
    near = np.linalg.norm(points - hover, axis=1) < 2e-3
    assert near.mean() > 0.4
    assert np.linalg.norm(points[near] - centre, axis=1).min() >= radius
    flyhover = solve(sc, "flyhover", {"n_intervals": 90})
    assert result.objective >= flyhover.objective * (1 - 1e-6)


POLYGONS = [
    {"kind": "no_fly_zone", "circle": {"center": [4.0, 4.0], "radius": 1.0}},
    {"kind": "no_fly_zone", "polygon": [[1, 5], [2.5, 5.5], [2.2, 7.0], [1.9, 6.0],
                                        [1.2, 7.2]]},  # non-convex
    {"kind": "area", "polygon": [[-1, -1], [9, -1], [9, 9], [4.5, 9], [4.5, 6.5],
                                 [3.5, 6.5], [3.5, 9], [-1, 9]]},  # non-convex
]


@pytest.mark.parametrize("method", ["straight", "flyhover", "nlp", "dp", "sca"])
def test_every_method_is_admissible_with_polygons(method: str) -> None:
    sc = _scenario(POLYGONS, horizon=20.0)
    result = solve(sc, method, FAST[method])
    assert result.success, result.message
    assert result.feasibility.feasible
    assert plan_admissible(sc, result.trajectory.waypoints)


def test_auto_is_admissible_and_at_least_the_others() -> None:
    sc = _scenario(POLYGONS, horizon=20.0)
    auto = solve(sc, "auto", FAST["auto"])
    assert auto.feasibility.feasible and auto.success
    for method in ("straight", "flyhover", "nlp"):
        other = solve(sc, method, FAST[method])
        assert auto.objective >= other.objective * (1 - 1e-9), method


ONE_USER = ((2.0, 6.0),)
BLOCK = [{"kind": "no_fly_zone", "circle": {"center": [1.0, 3.0], "radius": 0.8}}]


@pytest.mark.parametrize("zones", [[], FAR, BLOCK], ids=["none", "far", "in-the-way"])
def test_auto_is_never_below_the_exact_flyhover_plan(zones: list[dict]) -> None:
    # One peaked user, 20 intervals: the NLP's uniform grid misses the exact arrival at the
    # hover point (0.25 % below flyhover's exact plan). Cases 20 and 27 of quality.py
    # --zones were the same with an inactive zone: the relaxed answer returned before the
    # exact plans were compared.
    sc = _scenario(zones, horizon=20.0, users=ONE_USER)
    options = {"n_intervals": 20, "max_tour_stops": 0, "max_hover_seeds": 1, "dp": False}
    auto = solve(sc, "auto", options)
    flyhover = solve(sc, "flyhover")
    nlp = next(c for c in auto.stats["candidates"] if c["seed"] == "nlp")
    assert nlp["final_objective"] < flyhover.objective * (1 - 1e-3)  # the grid's loss
    assert auto.success and auto.feasibility.feasible
    assert auto.objective >= flyhover.objective * (1 - 1e-12)
    assert auto.upper_bound is not None and auto.upper_bound >= auto.objective
    if zones is FAR:
        free = solve(_scenario([], horizon=20.0, users=ONE_USER), "auto", options)
        assert auto.objective == pytest.approx(free.objective, rel=1e-12)


def test_sca_keeps_every_iterate_admissible() -> None:
    sc = _scenario(POLYGONS, horizon=20.0)
    result = solve(sc, "sca", {"n_intervals": 48})
    assert result.success and result.feasibility.feasible
    assert result.stats["airspace_active"]
    history = result.stats["objective_history"]
    assert all(b >= a for a, b in itertools.pairwise(history))
    nlp = solve(sc, "nlp", {"n_intervals": 48})
    assert result.objective >= nlp.objective * (1 - 0.02)


# ------------------------------------------------------------------ the DP against brute force


def _admissible_path(sc: Scenario, problem, nodes: np.ndarray) -> bool:
    pts = problem.points(nodes)
    if not (airspace_margins(sc, pts, pts) >= -1e-9).all():
        return False
    return bool((airspace_margins(sc, pts[:-1], pts[1:]) >= -1e-9).all())


TINY = [
    [{"kind": "no_fly_zone", "circle": {"center": [0.5, 0.0], "radius": 0.3}}],
    [{"kind": "no_fly_zone", "polygon": [[0.3, -0.4], [0.7, -0.4], [0.7, 0.6], [0.3, 0.6]]}],
    [{"kind": "no_fly_zone", "circle": {"center": [0.5, 0.1], "radius": 0.25}},
     {"kind": "area", "box": [[-0.6, -1.1], [1.6, 0.6]]}],
]


@pytest.mark.parametrize("constraints", TINY)
@pytest.mark.parametrize("stencil", ["paper", "disk:1.5"])
def test_masked_dp_equals_brute_force(constraints: list[dict], stencil: str) -> None:
    sc = _scenario(constraints, horizon=3.0, users=((0.5, 1.0), (1.2, -0.8)),
                   start=(0.0, 0.0), end=(1.0, 0.0))
    options = DpOptions(grid_step=0.5, stencil=stencil)
    problem, nodes, value, _ = solve_zone_lattice(build_problem(sc, options))
    assert 1 <= problem.n_steps <= 4
    moves = problem.stencil.moves
    terminal = {tuple(t) for t in problem.terminal_nodes}
    best = -np.inf
    for sequence in itertools.product(range(len(moves)), repeat=problem.n_steps):
        path = np.vstack([[0, 0], np.cumsum(moves[list(sequence)], axis=0)])
        if tuple(path[-1]) not in terminal or not _admissible_path(sc, problem, path):
            continue
        best = max(best, path_value(problem, path))
    assert value == pytest.approx(best, rel=1e-12)
    assert path_value(problem, nodes) == pytest.approx(value, rel=1e-12)
    assert _admissible_path(sc, problem, nodes)


def test_masked_dp_equals_the_plain_dp_when_no_zone_is_in_the_way() -> None:
    sc = _scenario(FAR, horizon=12.0)
    options = DpOptions(grid_step=0.25)
    plain = solve_lattice(_scenario([], horizon=12.0), options)
    problem, _, value, _ = solve_zone_lattice(build_problem(sc, options))
    assert problem.n_steps == plain.problem.n_steps
    assert value == pytest.approx(plain.value, rel=1e-12)


# ------------------------------------------------------------------ the NLP rows are exact


def test_circle_rows_keep_the_whole_chord_outside() -> None:
    from uavap.model.airspace import Circle, zone_margins

    rng = np.random.default_rng(3)
    circle = Circle((0.0, 0.0), 1.0)
    p, q = rng.uniform(-3, 3, (20000, 2)), rng.uniform(-3, 3, (20000, 2))
    quarter = np.sum((q - p) ** 2, axis=1) / 4
    rows_ok = (np.sum(p**2, axis=1) - quarter >= 1.0) & (np.sum(q**2, axis=1) - quarter >= 1.0)
    assert rows_ok.sum() > 1000
    assert (zone_margins(circle, p[rows_ok], q[rows_ok]) >= -1e-12).all()


def test_separating_multipliers_keep_the_segment_outside_the_polygon() -> None:
    from uavap.model.airspace import parse_polygon, zone_margins

    poly = parse_polygon([[0, 0], [2, 0], [2.5, 1.5], [1, 2.5], [-0.5, 1]], "p")
    a, b = poly.half_planes
    rng = np.random.default_rng(4)
    eps, found = 1e-3, 0
    for _ in range(3000):
        p, q = rng.uniform(-3, 5, 2), rng.uniform(-3, 5, 2)
        lam = rng.exponential(1.0, a.shape[0]) * (rng.uniform(size=a.shape[0]) < 0.4)
        norm = np.linalg.norm(a.T @ lam)
        if norm == 0:
            continue
        lam /= max(norm, 1.0)
        if lam @ (a @ p - b) >= eps and lam @ (a @ q - b) >= eps:
            found += 1
            assert zone_margins(poly, p[None], q[None])[0] >= eps - 1e-12
    assert found > 50


def test_figures_draw_the_zones_and_the_area() -> None:
    from uavap import plotting

    sc = _scenario(POLYGONS, horizon=20.0)
    handles = plotting.plot_trajectory(solve(sc, "flyhover"))
    assert len(handles.airspace) == 3
    plotting.close(handles.ax.figure)
