"""The static optimum over the free space and the best reachable free point.

With no-fly zones or an area the best place to hover is ``argmax C`` over the free space
(outside every zone, inside the area). It is a free local maximum of C, or it lies on the
border of a zone or of the area: the candidates are the free local maxima of C over the
plane and, on every border (a circle by its angle, a polygon edge by its parameter), the
peaks of C sampled densely and refined by a bounded scalar search, kept if free.

The best *reachable* free point maximises C over the free points ``p`` with
``g(s, p) + g(p, e) <= V T``, ``g`` the length of the shortest admissible path
(:mod:`uavap.model.geodesic`): the candidates above, a grid over the Euclidean ellipse (a
necessary condition) and the points of the shortest route are tested best first, and the
best reachable one is refined by a pattern search.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from uavap.model.airspace import Circle, area_of, points_free, zones_of
from uavap.model.channel import sum_rate
from uavap.model.geodesic import exact_airspace

_CIRCLE_SAMPLES = 1440
_EDGE_SAMPLES = 256
_PEAKS_PER_BORDER = 4


def _peaks(values: np.ndarray, cyclic: bool) -> np.ndarray:
    """Indices of the local maxima of sampled values (best first)."""
    if cyclic:
        left, right = np.roll(values, 1), np.roll(values, -1)
    else:
        left = np.concatenate([[-np.inf], values[:-1]])
        right = np.concatenate([values[1:], [-np.inf]])
    idx = np.flatnonzero((values >= left) & (values >= right))
    return idx[np.argsort(-values[idx], kind="stable")][:_PEAKS_PER_BORDER]


def _refine(scenario: Any, curve: Any, lo: float, hi: float, guess: float) -> float:
    from scipy.optimize import minimize_scalar  # heavy: loaded when used

    found = minimize_scalar(lambda u: -float(sum_rate(scenario, curve(u))),
                            bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
    return float(found.x) if -found.fun >= float(sum_rate(scenario, curve(guess))) else guess


def _border_candidates(scenario: Any) -> list[np.ndarray]:
    """Peaks of C on every zone border and on the area's border."""
    out: list[np.ndarray] = []
    shapes: list[Any] = [zone.shape for zone in zones_of(scenario)]
    area = area_of(scenario)
    if area is not None:
        shapes.append(area.shape)
    for shape in shapes:
        if isinstance(shape, Circle):
            c, r = np.asarray(shape.center), shape.radius

            def curve(u: Any, c: np.ndarray = c, r: float = r) -> np.ndarray:
                u = np.asarray(u, dtype=float)[..., None]
                return c + r * np.concatenate([np.cos(u), np.sin(u)], axis=-1)

            theta = np.linspace(0.0, 2 * math.pi, _CIRCLE_SAMPLES, endpoint=False)
            values = sum_rate(scenario, curve(theta))
            width = theta[1] - theta[0]
            for k in _peaks(values, cyclic=True):
                u = _refine(scenario, curve, theta[k] - width, theta[k] + width, theta[k])
                out.append(curve(u))
            continue
        vertices = shape.array
        for i in range(vertices.shape[0]):
            a, b = vertices[i], vertices[(i + 1) % vertices.shape[0]]

            def edge(u: Any, a: np.ndarray = a, b: np.ndarray = b) -> np.ndarray:
                u = np.asarray(u, dtype=float)[..., None]
                return a + u * (b - a)

            grid = np.linspace(0.0, 1.0, _EDGE_SAMPLES)
            values = sum_rate(scenario, edge(grid))
            width = grid[1] - grid[0]
            for k in _peaks(values, cyclic=False):
                lo, hi = max(0.0, grid[k] - width), min(1.0, grid[k] + width)
                out.append(edge(_refine(scenario, edge, lo, hi, grid[k])))
    return out


def _local_max_in_free_space(scenario: Any, point: np.ndarray) -> bool:
    """No free point on a small ring around ``point`` has a larger C (to rounding)."""
    radius = 1e-5 * scenario.uav.altitude
    theta = np.linspace(0.0, 2 * math.pi, 48, endpoint=False)
    ring = point + radius * np.column_stack([np.cos(theta), np.sin(theta)])
    ring = ring[points_free(scenario, ring)]
    if not ring.size:
        return True
    here = float(sum_rate(scenario, point))
    return bool(sum_rate(scenario, ring).max() <= here * (1 + 1e-12))


def free_maxima(scenario: Any, maxima: list[Any]) -> list[tuple[np.ndarray, float]]:
    """Free candidates for argmax C: free local maxima and border peaks, best first."""
    points = [np.asarray(m.point, dtype=float) for m in maxima]
    border = [p for p in _border_candidates(scenario) if _local_max_in_free_space(scenario, p)]
    points += border
    if not points:
        return []
    array = np.array(points)
    free = points_free(scenario, array)
    array = array[free]
    values = sum_rate(scenario, array) if array.size else np.empty(0)
    order = np.argsort(-values, kind="stable")
    return [(array[i], float(values[i])) for i in order]


def geodesic_detour(scenario: Any, point: np.ndarray) -> float:
    """``g(start, p) + g(p, end)`` (``inf`` when ``p`` cannot be reached)."""
    space = exact_airspace(scenario)
    point = np.asarray(point, dtype=float)
    first = space.shortest_length(scenario.start, point)
    if not math.isfinite(first):
        return math.inf
    return first + space.shortest_length(point, scenario.end)


def reachable(scenario: Any, point: np.ndarray, slack: float = 0.0) -> bool:
    """Free, and the detour through it fits into ``V T`` (less ``slack``, a length)."""
    point = np.asarray(point, dtype=float)
    if not points_free(scenario, point)[0]:
        return False
    reach = scenario.uav.max_speed * scenario.horizon - slack
    euclid = np.linalg.norm(point - scenario.start) + np.linalg.norm(scenario.end - point)
    if euclid > reach:
        return False
    return geodesic_detour(scenario, point) <= reach


def best_reachable_free_point(scenario: Any, candidates: list[tuple[np.ndarray, float]],
                              slack: float = 0.0) -> tuple[np.ndarray, float]:
    """The best free point the UAV can visit in time (see the module docstring)."""
    start, end = scenario.start, scenario.end
    reach = scenario.uav.max_speed * scenario.horizon - slack
    pool = [p for p, _ in candidates]
    centre = (start + end) / 2.0
    half = reach / 2.0
    lo, hi = centre - half, centre + half
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 25), np.linspace(lo[1], hi[1], 25))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    euclid = np.linalg.norm(grid - start, axis=1) + np.linalg.norm(end - grid, axis=1)
    pool += list(grid[euclid <= reach])
    route = exact_airspace(scenario).shortest_route(start, end)
    if route is not None:
        pool += list(route.polyline())
    array = np.array(pool)
    array = array[points_free(scenario, array)]
    values = sum_rate(scenario, array)
    best: tuple[np.ndarray, float] | None = None
    tested = 0
    for i in np.argsort(-values, kind="stable"):
        tested += 1
        if reachable(scenario, array[i], slack):
            best = (array[i].copy(), float(values[i]))
            break
        if tested > 400:
            break
    if best is None:
        return start.copy(), float(sum_rate(scenario, start))
    # Pattern search from the best reachable candidate.
    point, value = best
    step = scenario.uav.altitude / 2.0
    directions = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1],
                           [-1, -1]], dtype=float)
    directions[4:] /= math.sqrt(2.0)
    for _ in range(60):
        trials = point + step * directions
        trial_values = sum_rate(scenario, trials)
        improved = False
        for k in np.argsort(-trial_values, kind="stable"):
            if trial_values[k] <= value:
                break
            if reachable(scenario, trials[k], slack):
                point, value = trials[k].copy(), float(trial_values[k])
                improved = True
                break
        if not improved:
            step /= 2.0
            if step < 1e-6 * scenario.uav.altitude:
                break
    return point, value


__all__ = ["best_reachable_free_point", "free_maxima", "geodesic_detour", "reachable"]
