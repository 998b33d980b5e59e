"""Shortest admissible paths through an airspace: the visibility graph of the zones.

The free space is the plane (or the area) minus the no-fly zones. A shortest path between
two free points is a chain of straight segments and circle arcs (Lozano-Perez & Wesley's
visibility graph, with Chew's tangent-and-arc extension for discs): it bends only at
polygon vertices (zones' convex vertices, the area's reflex ones) and runs along a circle
between two tangent points. The graph here holds

* the vertices of the zone polygons and of the area,
* on every circle, the tangent points from every vertex and from the query points, and the
  points of the bitangents of every pair of circles,

joined by every straight segment that is admissible (checked exactly, as the evaluator
does, with :func:`uavap.model.airspace.zone_margins`) and, on each circle, by the arcs
between consecutive graph points (an arc is checked at 16 points against the other
obstacles). Dijkstra gives the shortest path; :class:`Route` holds it.

:class:`Airspace` can also be built **inflated** for plans flown on a time grid with steps
of length ``<= step``: circles grow to ``sqrt(r^2 + step^2 / 4)`` (a chord of length
``step`` between points outside that circle stays outside the real one) and polygons by
``0.6 step`` (every point of such a chord is within ``step / 2`` of an end point), the area
shrinks by ``0.6 step``. Walking a route of the inflated airspace with steps ``<= step``
(:meth:`Route.walk`) then gives a plan admissible in the real one; it is checked exactly
anyway.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavap.model.airspace import (
    AIRSPACE_TOLERANCE,
    Circle,
    Polygon,
    area_margins,
    area_of,
    zone_free,
    zone_margins,
    zones_of,
)

#: Largest angle (radians) of one piece of an arc when a route is drawn as a polyline.
ARC_PIECE = math.pi / 90.0
_ARC_SAMPLES = 16


@dataclass(frozen=True)
class Arc:
    """An arc of the circle ``center``, ``radius`` from angle ``start`` over ``sweep``."""

    center: tuple[float, float]
    radius: float
    start: float
    sweep: float

    @property
    def length(self) -> float:
        """``radius * |sweep|``."""
        return self.radius * abs(self.sweep)

    def point(self, angle: float) -> np.ndarray:
        """The point of the circle at ``angle``."""
        return np.asarray(self.center) + self.radius * np.array([math.cos(angle),
                                                                 math.sin(angle)])

    def polyline(self, max_angle: float = ARC_PIECE) -> np.ndarray:
        """Vertices of a polyline from the arc's start to its end, outside the circle.

        The circumscribed polygon: ``m`` pieces of angle ``phi = sweep / m``, the vertices
        at radius ``r / cos(phi / 2)``; every edge touches the circle, none enters it.
        Excludes the start point, includes the end point.
        """
        m = max(1, math.ceil(abs(self.sweep) / max_angle))
        phi = self.sweep / m
        outer = self.radius / math.cos(phi / 2.0)
        angles = self.start + (np.arange(m) + 0.5) * phi
        c = np.asarray(self.center)
        vertices = c + outer * np.column_stack([np.cos(angles), np.sin(angles)])
        return np.vstack([vertices, self.point(self.start + self.sweep)])


@dataclass
class Route:
    """A shortest admissible path: its points and the arcs between some of them.

    ``points[0]`` is the start, ``points[-1]`` the end; ``arcs[i]`` is the arc from
    ``points[i]`` to ``points[i + 1]`` (None: a straight segment).
    """

    points: list[np.ndarray]
    arcs: list[Arc | None] = field(default_factory=list)

    @property
    def length(self) -> float:
        """Exact length (arcs as arcs)."""
        total = 0.0
        for i, arc in enumerate(self.arcs):
            total += arc.length if arc is not None else float(
                np.linalg.norm(self.points[i + 1] - self.points[i]))
        return total

    def polyline(self, max_angle: float = ARC_PIECE) -> np.ndarray:
        """The route as vertices (arcs by their circumscribed polygons), shape (M, 2)."""
        out = [np.asarray(self.points[0], dtype=float)[None, :]]
        for i, arc in enumerate(self.arcs):
            if arc is None:
                out.append(np.asarray(self.points[i + 1], dtype=float)[None, :])
            else:
                out.append(arc.polyline(max_angle))
        vertices = np.vstack(out)
        keep = np.ones(vertices.shape[0], dtype=bool)
        keep[1:] = np.any(np.diff(vertices, axis=0) != 0, axis=1)
        return vertices[keep]

    def reversed(self) -> Route:
        """The same path backwards."""
        arcs = [None if a is None else Arc(a.center, a.radius, a.start + a.sweep, -a.sweep)
                for a in reversed(self.arcs)]
        return Route(list(reversed(self.points)), arcs)


def polyline_length(vertices: np.ndarray) -> float:
    """Length of a polyline."""
    return float(np.linalg.norm(np.diff(vertices, axis=0), axis=1).sum())


def walk(vertices: np.ndarray, n_steps: int) -> np.ndarray:
    """``n_steps + 1`` points along the polyline, equally spaced in arc length."""
    lengths = np.linalg.norm(np.diff(vertices, axis=0), axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    total = cumulative[-1]
    if total <= 0 or n_steps < 1:
        return np.repeat(vertices[:1], n_steps + 1, axis=0)
    s = np.linspace(0.0, total, n_steps + 1)
    x = np.interp(s, cumulative, vertices[:, 0])
    y = np.interp(s, cumulative, vertices[:, 1])
    out = np.column_stack([x, y])
    out[0], out[-1] = vertices[0], vertices[-1]
    return out


class Airspace:
    """The obstacles of a scenario (optionally inflated) and their visibility graph.

    Parameters
    ----------
    scenario : Scenario
        Its ``no_fly_zone`` and ``area`` constraints.
    step : float
        Inflate for plans with steps of at most this length (0: the exact airspace).
    """

    def __init__(self, scenario: Any, step: float = 0.0) -> None:
        self.step = float(step)
        self.circles: list[Circle] = []
        polygons: list[Any] = []
        grow = 0.6 * self.step
        for zone in zones_of(scenario):
            shape = zone.shape
            if isinstance(shape, Circle):
                radius = math.sqrt(shape.radius**2 + self.step**2 / 4.0) * (
                    1.0 + (1e-9 if step > 0 else 0.0))
                self.circles.append(Circle(shape.center, radius))
            else:
                polygons.append(shape.shape.buffer(grow, join_style="mitre") if grow > 0
                                else shape.shape)
        self.polygons: list[Polygon] = []
        if polygons:
            import shapely

            merged = shapely.union_all(polygons) if grow > 0 else None
            parts = (list(getattr(merged, "geoms", [merged])) if merged is not None
                     else polygons)
            for part in parts:
                coords = np.asarray(shapely.orient_polygons(part).exterior.coords)[:-1]
                self.polygons.append(Polygon(tuple((float(x), float(y)) for x, y in coords)))
        area = area_of(scenario)
        self.area: Polygon | None = None
        if area is not None:
            shape = area.shape
            if grow > 0:
                import shapely

                shrunk = shape.shape.buffer(-grow, join_style="mitre")
                if not shrunk.is_empty:
                    if shrunk.geom_type != "Polygon":
                        shrunk = max(shrunk.geoms, key=lambda g: g.area)
                    coords = np.asarray(shapely.orient_polygons(shrunk).exterior.coords)[:-1]
                    self.area = Polygon(tuple((float(x), float(y)) for x, y in coords))
                else:
                    self.area = shape
            else:
                self.area = shape
        everything = [*(c.scale for c in self.circles), *(p.scale for p in self.polygons),
                      self.area.scale if self.area is not None else 1.0]
        self.scale = max(everything)
        self.tol = AIRSPACE_TOLERANCE * self.scale
        self._graph: tuple[list[np.ndarray], dict[int, list[tuple[int, float, Any]]],
                           list[list[tuple[int, float]]]] | None = None

    @property
    def empty(self) -> bool:
        """No obstacle at all."""
        return not self.circles and not self.polygons and self.area is None

    # ------------------------------------------------------------------ checks

    def segment_margins(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Smallest margin (length units) of the segments ``a[i] -> b[i]``."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        out = np.full(a.shape[0], np.inf)
        for shape in (*self.circles, *self.polygons):
            out = np.minimum(out, zone_margins(shape, a, b))
        if self.area is not None:
            out = np.minimum(out, area_margins(self.area, a, b))
        return out

    def segments_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """True where the segment is admissible."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        free = np.ones(a.shape[0], dtype=bool)
        for shape in (*self.circles, *self.polygons):
            rest = np.flatnonzero(free)
            if rest.size == 0:
                break
            free[rest] = zone_free(shape, a[rest], b[rest], self.tol)
        if self.area is not None:
            rest = np.flatnonzero(free)
            free[rest] = area_margins(self.area, a[rest], b[rest]) >= -self.tol
        return free

    def points_free(self, points: np.ndarray) -> np.ndarray:
        """True where the point is admissible."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        return self.segments_free(points, points)

    # ------------------------------------------------------------------ graph

    def _tangents(self, p: np.ndarray, j: int) -> list[float]:
        """Angles on circle ``j`` of the tangent points from ``p`` (its own angle if on it)."""
        c = self.circles[j]
        d = math.dist(p, c.center)
        base = math.atan2(p[1] - c.center[1], p[0] - c.center[0])
        if d <= c.radius * (1.0 + 1e-12):
            return [base] if d >= c.radius * (1.0 - 1e-9) else []
        half = math.acos(c.radius / d)
        return [base + half, base - half]

    def _static(self) -> tuple[list[np.ndarray], dict[int, list[tuple[int, float, Any]]],
                               list[list[tuple[int, float]]]]:
        """Vertex nodes, circle nodes (bitangents, tangents from vertices) and their edges."""
        if self._graph is not None:
            return self._graph
        nodes: list[np.ndarray] = []
        on_circle: list[list[tuple[int, float]]] = [[] for _ in self.circles]
        for poly in self.polygons:
            nodes.extend(poly.array.copy())
        if self.area is not None:
            nodes.extend(self.area.array.copy())
        n_vertices = len(nodes)
        pairs: list[tuple[int, int]] = [(i, j) for i in range(n_vertices)
                                        for j in range(i + 1, n_vertices)]

        def add_circle_node(j: int, angle: float) -> int:
            c = self.circles[j]
            nodes.append(np.asarray(c.center) + c.radius * np.array([math.cos(angle),
                                                                     math.sin(angle)]))
            on_circle[j].append((len(nodes) - 1, angle))
            return len(nodes) - 1

        for v in range(n_vertices):
            for j in range(len(self.circles)):
                for angle in self._tangents(nodes[v], j):
                    pairs.append((v, add_circle_node(j, angle)))
        for i in range(len(self.circles)):
            for j in range(i + 1, len(self.circles)):
                ci, cj = self.circles[i], self.circles[j]
                d = math.dist(ci.center, cj.center)
                phi = math.atan2(cj.center[1] - ci.center[1], cj.center[0] - ci.center[0])
                if d > abs(ci.radius - cj.radius):
                    alpha = math.acos((ci.radius - cj.radius) / d)
                    for sign in (1.0, -1.0):
                        angle = phi + sign * alpha
                        pairs.append((add_circle_node(i, angle), add_circle_node(j, angle)))
                if d > ci.radius + cj.radius:
                    alpha = math.acos((ci.radius + cj.radius) / d)
                    for sign in (1.0, -1.0):
                        angle = phi + sign * alpha
                        pairs.append((add_circle_node(i, angle),
                                      add_circle_node(j, angle + math.pi)))
        adjacency: dict[int, list[tuple[int, float, Any]]] = {}
        self._add_lines(nodes, pairs, adjacency)
        self._graph = (nodes, adjacency, on_circle)
        self._n_vertices = n_vertices
        return self._graph

    def _add_lines(self, nodes: list[np.ndarray], pairs: list[tuple[int, int]],
                   adjacency: dict[int, list[tuple[int, float, Any]]]) -> None:
        if not pairs:
            return
        index = np.array(pairs)
        a = np.array([nodes[i] for i in index[:, 0]])
        b = np.array([nodes[j] for j in index[:, 1]])
        ok = self.segments_free(a, b)
        lengths = np.linalg.norm(b - a, axis=1)
        for (i, j), good, length in zip(pairs, ok, lengths, strict=True):
            if good:
                adjacency.setdefault(i, []).append((j, float(length), None))
                adjacency.setdefault(j, []).append((i, float(length), None))

    def _add_arcs(self, nodes: list[np.ndarray], on_circle: list[list[tuple[int, float]]],
                  adjacency: dict[int, list[tuple[int, float, Any]]]) -> None:
        # Every candidate arc first, then one vectorised check of all their sample points
        # (a call per arc made 25 circles take 3 s).
        candidates: list[tuple[int, int, int, float, float]] = []
        samples: list[np.ndarray] = []
        for j, members in enumerate(on_circle):
            if len(members) < 2:
                continue
            c = self.circles[j]
            ordered = sorted(((node, angle % (2 * math.pi)) for node, angle in members),
                             key=lambda item: item[1])
            for k, (node, angle) in enumerate(ordered):
                nxt, nxt_angle = ordered[(k + 1) % len(ordered)]
                sweep = (nxt_angle - angle) % (2 * math.pi)
                if nxt == node or sweep <= 0:
                    continue
                where = angle + sweep * (np.arange(1, _ARC_SAMPLES + 1) / (_ARC_SAMPLES + 1))
                samples.append(np.asarray(c.center) + c.radius * np.column_stack(
                    [np.cos(where), np.sin(where)]))
                candidates.append((j, node, nxt, angle, sweep))
        if not candidates:
            return
        free = self.points_free(np.vstack(samples)).reshape(len(candidates), -1).all(axis=1)
        for (j, node, nxt, angle, sweep), ok in zip(candidates, free, strict=True):
            if not ok:
                continue
            c = self.circles[j]
            arc = Arc(c.center, c.radius, angle, sweep)
            back = Arc(c.center, c.radius, angle + sweep, -sweep)
            adjacency.setdefault(node, []).append((nxt, arc.length, arc))
            adjacency.setdefault(nxt, []).append((node, arc.length, back))

    def shortest_route(self, a: np.ndarray, b: np.ndarray) -> Route | None:
        """The shortest admissible path from ``a`` to ``b`` (None when there is none)."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if self.segments_free(a[None, :], b[None, :])[0]:
            return Route([a, b], [None])
        static_nodes, static_adj, static_circle = self._static()
        nodes = list(static_nodes)
        adjacency = {k: list(v) for k, v in static_adj.items()}
        on_circle = [list(m) for m in static_circle]
        first = len(nodes)
        nodes.extend([a, b])
        source, target = first, first + 1
        pairs: list[tuple[int, int]] = [(source, target)]
        for q in (source, target):
            pairs.extend((q, v) for v in range(self._n_vertices))
            for j in range(len(self.circles)):
                for angle in self._tangents(nodes[q], j):
                    if math.dist(nodes[q], self.circles[j].center) <= \
                            self.circles[j].radius * (1.0 + 1e-12):
                        on_circle[j].append((q, angle))  # the point itself is on the circle
                        continue
                    c = self.circles[j]
                    nodes.append(np.asarray(c.center) + c.radius * np.array(
                        [math.cos(angle), math.sin(angle)]))
                    on_circle[j].append((len(nodes) - 1, angle))
                    pairs.append((q, len(nodes) - 1))
        # Tangents from the query points also reach the static circle nodes of other circles
        # only through those circles; vertex-circle and circle-circle edges are static.
        self._add_lines(nodes, pairs, adjacency)
        self._add_arcs(nodes, on_circle, adjacency)
        # Static arcs were not added in _static (the query nodes split them): all arcs now.
        distance = {source: 0.0}
        previous: dict[int, tuple[int, Any]] = {}
        heap = [(0.0, source)]
        done: set[int] = set()
        while heap:
            dist, node = heapq.heappop(heap)
            if node in done:
                continue
            done.add(node)
            if node == target:
                break
            for other, length, arc in adjacency.get(node, []):
                candidate = dist + length
                if candidate < distance.get(other, math.inf):
                    distance[other] = candidate
                    previous[other] = (node, arc)
                    heapq.heappush(heap, (candidate, other))
        if target not in done:
            return None
        chain = [target]
        arcs: list[Arc | None] = []
        while chain[-1] != source:
            node, arc = previous[chain[-1]]
            chain.append(node)
            arcs.append(arc)
        chain.reverse()
        arcs.reverse()
        return Route([np.asarray(nodes[i], dtype=float) for i in chain], arcs)

    def shortest_length(self, a: np.ndarray, b: np.ndarray) -> float:
        """Length of the shortest admissible path (``inf`` when there is none)."""
        route = self.shortest_route(a, b)
        return math.inf if route is None else route.length


def exact_airspace(scenario: Any) -> Airspace:
    """The scenario's exact (uninflated) airspace, cached on the scenario."""
    cache = scenario.__dict__.setdefault("_airspace_cache", {})
    if 0.0 not in cache:
        cache[0.0] = Airspace(scenario)
    return cache[0.0]


def inflated_airspace(scenario: Any, step: float) -> Airspace:
    """The airspace inflated for steps of at most ``step`` (cached on the scenario)."""
    cache = scenario.__dict__.setdefault("_airspace_cache", {})
    key = float(step)
    if key not in cache:
        if len(cache) > 16:
            cache.clear()
        cache[key] = Airspace(scenario, key)
    return cache[key]


def shortest_admissible_length(scenario: Any) -> float:
    """Length of the shortest admissible path from the scenario's start to its end."""
    return exact_airspace(scenario).shortest_length(scenario.start, scenario.end)


__all__ = [
    "ARC_PIECE",
    "Airspace",
    "Arc",
    "Route",
    "exact_airspace",
    "inflated_airspace",
    "polyline_length",
    "shortest_admissible_length",
    "walk",
]
