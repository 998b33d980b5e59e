"""Admissible constructed plans with no-fly zones: routes flown at a speed, with hovers.

Two kinds of plan follow shortest admissible routes (:mod:`uavap.model.geodesic`):

* **exact** plans (``n_intervals=None``): the routes' polylines (arcs by circumscribed
  polygons, which never enter the circle) flown at constant speed, the hovers in between;
  the arc pieces are refined until the plan fits the horizon;
* **grid** plans on ``N`` uniform intervals (the NLP's grid): the routes of the airspace
  inflated for steps of ``V T / N`` (:class:`~uavap.model.geodesic.Airspace`), each leg
  walked in ``ceil(length / (V T / N))`` equal steps, the remaining steps spent hovering.
  Each chord then stays admissible in the real airspace.

Every plan is checked exactly (:func:`uavap.model.airspace.plan_admissible`); a function
here returns None rather than an inadmissible plan.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from uavap.model.airspace import AIRSPACE_KINDS, plan_admissible
from uavap.model.geodesic import (
    ARC_PIECE,
    exact_airspace,
    inflated_airspace,
    polyline_length,
    walk,
)
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result, make_result

_REFINEMENTS = 8


def _legs(scenario: Scenario, nodes: Sequence[np.ndarray], step: float) -> list | None:
    space = exact_airspace(scenario) if step <= 0 else inflated_airspace(scenario, step)
    routes = []
    for a, b in itertools.pairwise(nodes):
        route = space.shortest_route(a, b)
        if route is None:
            return None
        routes.append(route)
    return routes


def exact_tour(scenario: Scenario, stops: Sequence[np.ndarray],
               hover_times: Sequence[float] | None = None, *,
               speed: float | str | None = None) -> Trajectory | None:
    """Fly the shortest admissible routes through ``stops`` at ``speed`` (default V), hovering.

    ``hover_times`` default: the spare time shared equally by the stops (at the end when
    there are none). ``speed="fit"``: the constant speed that takes the whole horizon.
    None when no admissible plan of this kind fits the horizon.
    """
    nodes = [scenario.start, *[np.asarray(p, dtype=float) for p in stops], scenario.end]
    routes = _legs(scenario, nodes, 0.0)
    if routes is None:
        return None
    horizon = scenario.horizon
    top = scenario.uav.max_speed
    angle = ARC_PIECE
    for _ in range(_REFINEMENTS):
        lines = [route.polyline(angle) for route in routes]
        lengths = [polyline_length(line) for line in lines]
        if sum(lengths) <= top * horizon * (1 - 1e-12):
            break
        angle /= 4.0
    else:
        return None
    # ``speed`` "fit": the constant speed that fills the horizon (no hovers).
    speed = top if speed is None else (sum(lengths) / horizon if speed == "fit" else speed)
    flight = sum(lengths) / speed
    slack = horizon - flight
    if hover_times is None:
        hover_times = [slack / len(stops)] * len(stops) if stops else []
    hovers = [float(h) for h in hover_times]
    if sum(hovers) > slack:
        hovers = [h * slack / sum(hovers) for h in hovers]
    times, points = [0.0], [np.asarray(scenario.start, dtype=float)]
    clock = 0.0
    for k, line in enumerate(lines):
        for p, q in itertools.pairwise(line):
            clock += float(np.linalg.norm(q - p)) / speed
            times.append(clock)
            points.append(q)
        if k < len(hovers) and hovers[k] > 0:
            clock += hovers[k]
            times.append(clock)
            points.append(line[-1])
    if horizon - times[-1] > 1e-9 * horizon:
        times.append(horizon)
        points.append(np.asarray(scenario.end, dtype=float))
    times[-1] = horizon
    points[-1] = np.asarray(scenario.end, dtype=float)
    t = np.array(times)
    keep = np.concatenate([[True], np.diff(t) > 0])
    keep[-1] = True
    t, p = t[keep], np.array(points)[keep]
    if np.any(np.diff(t) <= 0):
        return None
    plan = Trajectory(t, p)
    return plan if plan_admissible(scenario, plan.waypoints) else None


def grid_tour(scenario: Scenario, n_intervals: int, stops: Sequence[np.ndarray],
              hover_shares: Sequence[float] | None = None, *,
              constant_speed: bool = False) -> Trajectory | None:
    """An admissible plan on ``n_intervals`` uniform steps through ``stops`` (see module).

    ``constant_speed``: walk the whole route start -> end in ``N`` equal steps (the
    ``straight`` baseline with zones; ``stops`` ignored).
    """
    n = int(n_intervals)
    step = scenario.uav.max_speed * scenario.horizon / n
    nodes = [scenario.start, *([] if constant_speed else
                               [np.asarray(p, dtype=float) for p in stops]), scenario.end]
    routes = _legs(scenario, nodes, step)
    if routes is not None:
        plan = _walk_routes(scenario, n, step, [r.polyline() for r in routes], hover_shares,
                            constant_speed, keep_vertices=False)
        if plan is not None:
            return plan
    # A stop or an end on a zone's border (inside the inflated zone): walk the exact routes,
    # keeping their vertices (every chord is then a piece of an admissible edge).
    routes = _legs(scenario, nodes, 0.0)
    if routes is None:
        return None
    radii = [c.radius for c in exact_airspace(scenario).circles]
    angle = min(math.pi / 8, max(ARC_PIECE, step / max(radii))) if radii else ARC_PIECE
    return _walk_routes(scenario, n, step, [r.polyline(angle) for r in routes], hover_shares,
                        constant_speed, keep_vertices=True)


def _split(line: np.ndarray, count: int | None, step: float) -> np.ndarray:
    """Points along ``line`` (without its first): ``count`` equal steps, or per edge."""
    if count is not None:
        return walk(line, count)[1:]
    out = []
    for p, q in itertools.pairwise(line):
        k = max(1, math.ceil(float(np.linalg.norm(q - p)) / step * (1 - 1e-12)))
        out.append(walk(np.array([p, q]), k)[1:])
    return np.vstack(out) if out else np.empty((0, 2))


def _walk_routes(scenario: Scenario, n: int, step: float, lines: list[np.ndarray],
                 hover_shares: Sequence[float] | None, constant_speed: bool, *,
                 keep_vertices: bool) -> Trajectory | None:
    nodes_count = len(lines) + 1
    lengths = [polyline_length(line) for line in lines]
    if constant_speed and not keep_vertices:
        vertices = np.vstack([lines[0], *[line[1:] for line in lines[1:]]])
        if sum(lengths) > step * n * (1 + 1e-12):
            return None
        points = walk(vertices, n)
    else:
        if keep_vertices:
            split = [_split(line, None, step) for line in lines]
        else:
            split = [_split(line, math.ceil(length / step * (1 - 1e-12)), step)
                     if length > 0 else np.empty((0, 2))
                     for line, length in zip(lines, lengths, strict=True)]
        counts = [piece.shape[0] for piece in split]
        spare = n - sum(counts)
        if spare < 0:
            return None
        n_stops = nodes_count - 2
        shares = (np.full(n_stops, 1.0 / max(n_stops, 1)) if hover_shares is None
                  else np.asarray(hover_shares, dtype=float))
        hovers = np.zeros(max(n_stops, 0), dtype=int)
        if n_stops:
            hovers = np.floor(spare * shares / max(shares.sum(), 1e-300)).astype(int)
            hovers[int(np.argmax(shares))] += spare - int(hovers.sum())
        pieces = [np.asarray(scenario.start, dtype=float)[None, :]]
        for k, (line, piece) in enumerate(zip(lines, split, strict=True)):
            if piece.shape[0]:
                pieces.append(piece)
            if k < n_stops and hovers[k]:
                pieces.append(np.repeat(line[-1][None, :], hovers[k], axis=0))
        points = np.vstack(pieces)
        if n_stops == 0 and spare:  # nothing to hover at: wait at the end
            points = np.vstack([points, np.repeat(points[-1:], spare, axis=0)])
    if points.shape[0] != n + 1:
        return None
    points[0], points[-1] = scenario.start, scenario.end
    plan = Trajectory.uniform(points, scenario.horizon)
    return plan if plan_admissible(scenario, plan.waypoints) else None


def admissible_grid_points(scenario: Scenario, trajectory: Trajectory,
                           n_intervals: int) -> np.ndarray | None:
    """``trajectory`` resampled on the N-grid if that is admissible, else None."""
    points = trajectory.resample(n_intervals).waypoints
    return points if plan_admissible(scenario, points) else None


def blend_to_admissible(scenario: Scenario, points: np.ndarray,
                        seed: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The smallest blend ``(1 - lam) points + lam seed`` found admissible (lam in [0, 1]).

    ``seed`` must be admissible on the same grid; both within the speed limit make the blend
    so too (steps are convex in ``lam``). Tries ``lam = 0, 1e-12, 1e-11, ..., 1``.
    """
    if plan_admissible(scenario, points):
        return points, 0.0
    for lam in [*(10.0 ** -k for k in range(12, 0, -1)), 0.2, 0.5, 1.0]:
        trial = (1.0 - lam) * points + lam * seed
        trial[0], trial[-1] = scenario.start, scenario.end
        if plan_admissible(scenario, trial):
            return trial, lam
    return None


def solve_with_airspace(scenario: Scenario, solve: Callable[[Scenario], Result]) -> Result:
    """Solve without the zones first; if that plan is admissible it is the answer.

    The relaxed problem's optimum, when it meets the zones, is the constrained optimum, and
    a zone that does not touch it changes nothing (the same numbers). Otherwise ``solve``
    runs on the scenario with its zones.
    """
    relaxed = replace(scenario, constraints=tuple(
        c for c in scenario.constraints if c.kind not in AIRSPACE_KINDS))
    free = solve(relaxed)
    if plan_admissible(scenario, free.trajectory.waypoints):
        return make_result(scenario, free.trajectory, method=free.method, status=free.status,
                           message=free.message + "; no zone or area constraint is active",
                           stats={**free.stats, "airspace_active": False},
                           multipliers=free.multipliers)
    result = solve(scenario)
    return replace(result, stats={**result.stats, "airspace_active": True,
                                  "relaxed_objective": free.objective})


__all__ = ["admissible_grid_points", "blend_to_admissible", "exact_tour", "grid_tour",
           "solve_with_airspace"]
