"""Airspace constraints: no-fly zones (circles, simple polygons) and an operating area.

Scenario files list them as ``[[constraints]]`` tables (``docs/scenario-format.md``)::

    [[constraints]]
    kind = "no_fly_zone"
    circle = { center = [4.0, 4.0], radius = 1.0 }    # or polygon = [[x, y], ...]

    [[constraints]]
    kind = "area"
    box = [[-1.0, -1.0], [9.0, 9.0]]                  # or polygon = [[x, y], ...]

Both are checked **exactly on every straight segment** of a plan (a plan flies straight
between waypoints, so a condition on the waypoints alone would let a chord cut through a
zone). The margin of a segment is, in length units divided by the zone's scale
``max(1, largest |coordinate|)``:

* circle zone: ``dist(centre, segment) - radius`` (closed form, numpy);
* polygon zone: the distance of the segment to the polygon when positive; when the segment
  reaches the polygon, minus the depth it reaches (the sign is decided exactly by shapely:
  a segment that meets the polygon shrunk by the tolerance violates it, one that only
  touches the border does not);
* area: for a convex area (a box, a convex polygon) the smallest signed distance of the two
  end points to the edge lines (exact: a segment is inside a convex set when its ends are);
  for a non-convex area minus how far the segment leaves it (sign by shapely, as above).

A zone's border is allowed (a plan may hover on it): margin 0 is feasible.

The polygon work is done by shapely (imported when a polygon is used).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from uavap.errors import ValidationError
from uavap.model.constraints import Constraint, register_constraint
from uavap.model.fields import Point
from uavap.model.fields import number as _number
from uavap.model.fields import point as _point
from uavap.model.limits import COORDINATE_RANGE, MAGNITUDE_MAX

#: Tolerance of the airspace margins (relative to the zone's scale, see the module docstring).
AIRSPACE_TOLERANCE = 1e-9


def _check_keys(data: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    for key in data:
        if key not in allowed:
            raise ValidationError(f"{where}.{key}", "is not a known field (allowed: "
                                  f"{', '.join(allowed)})", data[key])


# ------------------------------------------------------------------------------ shapes


@dataclass(frozen=True)
class Circle:
    """A disc: ``center`` and ``radius > 0``."""

    center: Point
    radius: float

    @property
    def scale(self) -> float:
        """``max(1, largest |coordinate| of the disc)``: the margins' unit."""
        return max(1.0, abs(self.center[0]) + self.radius, abs(self.center[1]) + self.radius)

    def describe(self) -> str:
        """One line for humans."""
        x, y = self.center
        return f"circle centre ({x:.6g}, {y:.6g}) radius {self.radius:.6g}"

    def to_dict(self) -> dict[str, Any]:
        """The table form."""
        return {"center": list(self.center), "radius": self.radius}


@dataclass(frozen=True)
class Polygon:
    """A simple polygon, vertices counter-clockwise without the closing repeat.

    ``box`` marks an axis-aligned rectangle given as ``[[xmin, ymin], [xmax, ymax]]``.
    """

    vertices: tuple[Point, ...]
    box: bool = False

    @cached_property
    def array(self) -> np.ndarray:
        """Vertices, shape (m, 2)."""
        out = np.array(self.vertices, dtype=float)
        out.flags.writeable = False
        return out

    @property
    def scale(self) -> float:
        """``max(1, largest |coordinate|)``: the margins' unit."""
        return max(1.0, float(np.abs(self.array).max()))

    @cached_property
    def shape(self) -> Any:
        """The shapely polygon."""
        import shapely  # heavy: loaded when a polygon is used

        geometry = shapely.Polygon(self.array)
        shapely.prepare(geometry)
        return geometry

    @cached_property
    def eroded(self) -> Any:
        """The polygon shrunk by the margin tolerance: a segment that meets it is inside."""
        import shapely

        geometry = self.shape.buffer(-AIRSPACE_TOLERANCE * self.scale, join_style="mitre")
        if not geometry.is_empty:
            shapely.prepare(geometry)
        return geometry

    @cached_property
    def convex(self) -> bool:
        """True when every turn is to the left (or straight)."""
        v = self.array
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        return bool(np.all(cross >= -1e-12 * np.abs(v).max() ** 2))

    @cached_property
    def half_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with unit rows: ``A p <= b`` inside (meaningful for convex polygons)."""
        v = self.array
        e = np.roll(v, -1, axis=0) - v
        normals = np.column_stack([e[:, 1], -e[:, 0]])  # outward for counter-clockwise order
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        return normals, np.einsum("ij,ij->i", normals, v)

    @cached_property
    def convex_parts(self) -> tuple[Polygon, ...]:
        """Convex polygons whose union is this one (itself when convex).

        A constrained Delaunay triangulation, then neighbouring pieces merged greedily
        while the union stays convex (Hertel-Mehlhorn style).
        """
        if self.convex:
            return (self,)
        import shapely

        pieces = [np.asarray(t.exterior.coords)[:-1]
                  for t in shapely.constrained_delaunay_triangles(self.shape).geoms]
        polys = [shapely.orient_polygons(shapely.Polygon(p)) for p in pieces]
        merged = True
        while merged:
            merged = False
            for i in range(len(polys)):
                for j in range(i + 1, len(polys)):
                    if polys[i].intersection(polys[j]).length <= 0:
                        continue
                    union = shapely.union(polys[i], polys[j]).normalize()
                    if union.geom_type != "Polygon":
                        continue
                    hull = union.convex_hull
                    if hull.area - union.area <= 1e-12 * max(hull.area, 1e-300):
                        polys[i] = shapely.orient_polygons(shapely.simplify(union, 0.0))
                        del polys[j]
                        merged = True
                        break
                if merged:
                    break
        out = []
        for p in polys:
            coords = np.asarray(shapely.orient_polygons(p).exterior.coords)[:-1]
            out.append(Polygon(tuple((float(x), float(y)) for x, y in coords)))
        return tuple(out)

    def describe(self) -> str:
        """One line for humans."""
        if self.box:
            (x0, y0), (x1, y1) = self.vertices[0], self.vertices[2]
            return f"box [{x0:.6g}, {x1:.6g}] x [{y0:.6g}, {y1:.6g}]"
        return f"polygon of {len(self.vertices)} vertices"

    def to_dict(self) -> Any:
        """The table form (a box as its two corners)."""
        if self.box:
            return [list(self.vertices[0]), list(self.vertices[2])]
        return [list(v) for v in self.vertices]


def parse_circle(data: Any, where: str) -> Circle:
    """A :class:`Circle` from ``{center = [x, y], radius = r}``."""
    if not isinstance(data, Mapping):
        raise ValidationError(where, "must be a table {center = [x, y], radius = r}", data)
    _check_keys(data, ("center", "radius"), where)
    for key in ("center", "radius"):
        if key not in data:
            raise ValidationError(f"{where}.{key}", "is required but missing", None)
    center = _point(data["center"], f"{where}.center")
    radius = _number(data["radius"], f"{where}.radius")
    if radius <= 0:
        raise ValidationError(f"{where}.radius", "must be > 0", radius)
    return Circle(center, radius)


def parse_polygon(data: Any, where: str) -> Polygon:
    """A simple :class:`Polygon` from ``[[x, y], ...]`` (at least 3 vertices, finite)."""
    if isinstance(data, (str, bytes, Mapping)) or not isinstance(data, (Sequence, np.ndarray)):
        raise ValidationError(where, "must be a list of vertices [[x, y], ...]", data)
    if len(data) < 3:
        raise ValidationError(where, "must have at least 3 vertices", len(data))
    points = [_point(v, f"{where}[{i}]") for i, v in enumerate(data)]
    for i, p in enumerate(points):
        if max(abs(p[0]), abs(p[1])) > MAGNITUDE_MAX:
            raise ValidationError(f"{where}[{i}]", f"must be at most {MAGNITUDE_MAX:g} in "
                                  "magnitude", list(p))
    if len(points) > 3 and points[0] == points[-1]:
        points = points[:-1]  # a closing repeat of the first vertex is allowed
    if len(points) > 10_000:
        raise ValidationError(where, "must have at most 10,000 vertices", len(points))
    for i, (p, q) in enumerate(zip(points, points[1:] + points[:1], strict=True)):
        if p == q:
            raise ValidationError(f"{where}[{i}]", "repeats the next vertex (a polygon "
                                  "needs distinct consecutive vertices)", list(p))
    import shapely

    ring = shapely.LinearRing(points)
    if not ring.is_simple:
        raise ValidationError(where, "must be a simple polygon (its edges cross or touch)",
                              [list(p) for p in points])
    array = np.array(points)
    x, y = array[:, 0], array[:, 1]
    signed = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    scale = max(1.0, float(np.abs(array).max()))
    if abs(signed) <= 1e-12 * scale * scale:
        raise ValidationError(where, "must enclose a positive area", [list(p) for p in points])
    if signed < 0:
        points = points[::-1]
    return Polygon(tuple(points))


def parse_box(data: Any, where: str) -> Polygon:
    """A box polygon from ``[[xmin, ymin], [xmax, ymax]]``."""
    if isinstance(data, (str, bytes, Mapping)) or not isinstance(data, (Sequence, np.ndarray)) \
            or len(data) != 2:
        raise ValidationError(where, "must be two corners [[xmin, ymin], [xmax, ymax]]", data)
    (x0, y0), (x1, y1) = _point(data[0], f"{where}[0]"), _point(data[1], f"{where}[1]")
    if not (x0 < x1 and y0 < y1):
        raise ValidationError(where, "must have xmin < xmax and ymin < ymax", data)
    return Polygon(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), box=True)


# ------------------------------------------------------------------------------ margins


def _segment_point_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance of the point ``c`` to the segments ``a[i] -> b[i]``."""
    d = b - a
    sq = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", c - a, d) / np.where(sq > 0, sq, 1.0), 0.0, 1.0)
    closest = a + t[:, None] * d
    return np.hypot(closest[:, 0] - c[0], closest[:, 1] - c[1])


def _lines(a: np.ndarray, b: np.ndarray) -> Any:
    import shapely

    return shapely.linestrings(np.stack([a, b], axis=1))


def _depth(pieces: Any, boundary: Any, count: int = 64) -> float:
    """Largest distance to ``boundary`` over points sampled on the geometry ``pieces``."""
    import shapely

    if pieces.is_empty:
        return 0.0
    step = max(pieces.length / count, 1e-300)
    points = shapely.get_coordinates(shapely.segmentize(pieces, step))
    if points.size == 0:
        return 0.0
    return float(shapely.distance(shapely.points(points), boundary).max())


def zone_margins(shape: Circle | Polygon, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Margins (length units) of the segments ``a[i] -> b[i]`` outside the zone ``shape``."""
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if isinstance(shape, Circle):
        return _segment_point_distance(a, b, np.asarray(shape.center)) - shape.radius
    import shapely

    tol = AIRSPACE_TOLERANCE * shape.scale
    lines = _lines(a, b)
    out = shapely.distance(lines, shape.shape)
    touching = np.flatnonzero(~(out > 0))
    if touching.size:
        eroded = shape.eroded
        inside = (shapely.intersects(lines[touching], eroded) if not eroded.is_empty
                  else np.zeros(touching.size, dtype=bool))
        for index, bad in zip(touching, inside, strict=True):
            if bad:
                piece = shapely.intersection(lines[index], shape.shape)
                out[index] = -max(_depth(piece, shape.shape.exterior), 2.0 * tol)
            else:
                out[index] = 0.0
    return out


#: Most no-fly zones, and most polygon vertices over all zones and the area: the shortest
#: admissible paths (the visibility graph over the vertices and the circles' tangent and
#: bitangent points) cost about the cube of these; at the limits a scenario validated in
#: 8 s (64 circles) and 4 s (496 vertices) on a loaded 2-core machine (100 circles: 24 s).
MAX_ZONES = 64
MAX_AIRSPACE_VERTICES = 500


def _check_airspace_size(scenario: Any) -> None:
    """Refuse airspaces whose shortest paths would take minutes to compute."""
    zones = [c for c in scenario.constraints if isinstance(c, NoFlyZone)]
    if len(zones) > MAX_ZONES:
        raise ValidationError("constraints", f"may hold at most {MAX_ZONES} no-fly zones (the "
                              "shortest admissible paths cost about the cube of their "
                              "number); merge zones into polygons", len(zones))
    vertices = sum(len(c.shape.vertices) for c in scenario.constraints
                   if isinstance(getattr(c, "shape", None), Polygon))
    if vertices > MAX_AIRSPACE_VERTICES:
        raise ValidationError("constraints", f"may have at most {MAX_AIRSPACE_VERTICES:,} "
                              "polygon vertices in all (the shortest admissible paths cost "
                              "about the cube of their number); simplify the polygons",
                              vertices)


def zone_free(shape: Circle | Polygon, a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """``zone_margins(shape, a, b) >= -tol``, without measuring how deep a segment goes.

    The visibility graph asks this of every pair of its nodes; the depth of each segment
    through a polygon (sampled, one shapely call per segment) made 200 vertices take 9 s.
    A polygon's segment is free when it misses the polygon shrunk by its own tolerance
    (``zone_margins`` gives the others at most ``-2`` of that tolerance: the same answer
    unless ``tol`` exceeds it, where this is the stricter one).
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if isinstance(shape, Circle):
        return _segment_point_distance(a, b, np.asarray(shape.center)) - shape.radius >= -tol
    import shapely

    if shape.eroded.is_empty:
        return np.ones(a.shape[0], dtype=bool)
    return ~shapely.intersects(_lines(a, b), shape.eroded)


def area_margins(shape: Polygon, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Margins (length units) of the segments ``a[i] -> b[i]`` inside the area ``shape``."""
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if shape.convex:
        normals, offsets = shape.half_planes
        inner_a = (offsets[None, :] - a @ normals.T).min(axis=1)
        inner_b = (offsets[None, :] - b @ normals.T).min(axis=1)
        return np.minimum(inner_a, inner_b)
    import shapely

    tol = AIRSPACE_TOLERANCE * shape.scale
    lines = _lines(a, b)
    out = np.zeros(a.shape[0])
    covered = shapely.covered_by(lines, shape.shape)
    out[covered] = shapely.distance(lines[covered], shape.shape.exterior)
    loose = shape.shape.buffer(tol, join_style="mitre")
    for index in np.flatnonzero(~covered):
        if shapely.covered_by(lines[index], loose):
            out[index] = 0.0
        else:
            piece = shapely.difference(lines[index], shape.shape)
            out[index] = -max(_depth(piece, shape.shape.exterior), 2.0 * tol)
    return out


def point_inside_zone(shape: Circle | Polygon, points: np.ndarray) -> np.ndarray:
    """True where a point is strictly inside the zone (beyond the tolerance)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return zone_margins(shape, points, points) < -AIRSPACE_TOLERANCE * shape.scale


# ------------------------------------------------------------------------ constraints


def _where(item: Constraint, scenario: Any) -> str:
    """``constraints[i]`` of ``item`` in the scenario."""
    for index, other in enumerate(scenario.constraints):
        if other is item:
            return f"constraints[{index}]"
    return item.kind


def _check_range(shape: Circle | Polygon, name: str, scenario: Any) -> None:
    """Every coordinate within ``COORDINATE_RANGE`` altitudes of the origin (as the points)."""
    limit = COORDINATE_RANGE * scenario.uav.altitude
    if isinstance(shape, Circle):
        far = max(abs(shape.center[0]), abs(shape.center[1])) + shape.radius
        if far > limit:
            raise ValidationError(f"{name}.circle", f"must lie within {COORDINATE_RANGE:g} "
                                  "altitudes of the origin", shape.to_dict())
        if shape.radius < 1e-9 * scenario.uav.altitude:
            raise ValidationError(f"{name}.circle.radius", "must be at least 1e-9 altitudes",
                                  shape.radius)
        return
    if float(np.abs(shape.array).max()) > limit:
        raise ValidationError(f"{name}.polygon", f"must lie within {COORDINATE_RANGE:g} "
                              "altitudes of the origin", shape.to_dict())


def _trajectory_ends(trajectory: Any) -> tuple[np.ndarray, np.ndarray]:
    w = np.asarray(trajectory.waypoints, dtype=float)
    return w[:-1], w[1:]


@register_constraint
@dataclass(frozen=True)
class NoFlyZone(Constraint):
    """The ground track never enters the zone (its border is allowed).

    Margin per segment: ``dist(segment, zone) / scale`` (minus the depth reached inside
    when it enters), see the module docstring.
    """

    kind: ClassVar[str] = "no_fly_zone"
    tolerance: ClassVar[float] = AIRSPACE_TOLERANCE

    shape: Circle | Polygon
    label: str = ""

    @property
    def name(self) -> str:
        """``no_fly_zone <label>`` or ``no_fly_zone (<shape>)``."""
        return f"no_fly_zone {self.label}" if self.label else \
            f"no_fly_zone ({self.shape.describe()})"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str) -> NoFlyZone:
        """Build from a ``[[constraints]]`` table with ``circle`` or ``polygon``."""
        _check_keys(data, ("kind", "circle", "polygon", "name"), where)
        label = data.get("name", "")
        if not isinstance(label, str):
            raise ValidationError(f"{where}.name", "must be a string", label)
        given = [key for key in ("circle", "polygon") if key in data]
        if len(given) != 1:
            raise ValidationError(where, "needs exactly one of 'circle' and 'polygon'", given)
        shape: Circle | Polygon = (parse_circle(data["circle"], f"{where}.circle")
                                   if given[0] == "circle"
                                   else parse_polygon(data["polygon"], f"{where}.polygon"))
        return cls(shape, label)

    def validate(self, scenario: Any) -> None:
        """Start and end must be outside the zone; coordinates within range; sizes limited."""
        _check_range(self.shape, _where(self, scenario), scenario)
        _check_airspace_size(scenario)
        for which in ("start", "end"):
            point = np.asarray(getattr(scenario.uav, which), dtype=float)
            if point_inside_zone(self.shape, point)[0]:
                raise ValidationError(f"uav.{which}", f"must be outside {self.name}",
                                      list(getattr(scenario.uav, which)))

    def margins(self, scenario: Any, trajectory: Any) -> np.ndarray:
        """One margin per segment (see the class docstring)."""
        a, b = _trajectory_ends(trajectory)
        return zone_margins(self.shape, a, b) / self.shape.scale

    def describe(self) -> str:
        """One line for humans."""
        return f"never inside {self.name}"

    def to_dict(self) -> dict[str, Any]:
        """The ``[[constraints]]`` table."""
        key = "circle" if isinstance(self.shape, Circle) else "polygon"
        out: dict[str, Any] = {"kind": self.kind, key: self.shape.to_dict()}
        if self.label:
            out["name"] = self.label
        return out


@register_constraint
@dataclass(frozen=True)
class Area(Constraint):
    """The ground track stays inside the area (a box or a simple polygon; border allowed)."""

    kind: ClassVar[str] = "area"
    tolerance: ClassVar[float] = AIRSPACE_TOLERANCE

    shape: Polygon
    label: str = ""

    @property
    def name(self) -> str:
        """``area <label>`` or ``area (<shape>)``."""
        return f"area {self.label}" if self.label else f"area ({self.shape.describe()})"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str) -> Area:
        """Build from a ``[[constraints]]`` table with ``box`` or ``polygon``."""
        _check_keys(data, ("kind", "box", "polygon", "name"), where)
        label = data.get("name", "")
        if not isinstance(label, str):
            raise ValidationError(f"{where}.name", "must be a string", label)
        given = [key for key in ("box", "polygon") if key in data]
        if len(given) != 1:
            raise ValidationError(where, "needs exactly one of 'box' and 'polygon'", given)
        shape = (parse_box(data["box"], f"{where}.box") if given[0] == "box"
                 else parse_polygon(data["polygon"], f"{where}.polygon"))
        return cls(shape, label)

    def validate(self, scenario: Any) -> None:
        """Start and end must be inside; at most one area per scenario."""
        _check_range(self.shape, _where(self, scenario), scenario)
        _check_airspace_size(scenario)
        areas = [c for c in scenario.constraints if isinstance(c, Area)]
        if len(areas) > 1:
            raise ValidationError("constraints", "may hold at most one 'area'", len(areas))
        for which in ("start", "end"):
            point = np.asarray(getattr(scenario.uav, which), dtype=float)[None, :]
            margin = area_margins(self.shape, point, point)[0] / self.shape.scale
            if margin < -self.tolerance:
                raise ValidationError(f"uav.{which}", f"must be inside {self.name}",
                                      list(getattr(scenario.uav, which)))

    def margins(self, scenario: Any, trajectory: Any) -> np.ndarray:
        """One margin per segment."""
        a, b = _trajectory_ends(trajectory)
        return area_margins(self.shape, a, b) / self.shape.scale

    def describe(self) -> str:
        """One line for humans."""
        return f"always inside {self.name}"

    def to_dict(self) -> dict[str, Any]:
        """The ``[[constraints]]`` table."""
        key = "box" if self.shape.box else "polygon"
        out: dict[str, Any] = {"kind": self.kind, key: self.shape.to_dict()}
        if self.label:
            out["name"] = self.label
        return out


def convex_obstacles(scenario: Any) -> tuple[list[Circle], list[Polygon], Polygon | None]:
    """Circles, convex polygon parts (zones and pockets of the area), the convex area.

    A non-convex area is its convex hull with the pockets ``hull - area`` as zones: what the
    convex transcriptions (the NLP's rows, SCA's half-planes) work with.
    """
    circles: list[Circle] = []
    parts: list[Polygon] = []
    for zone in zones_of(scenario):
        if isinstance(zone.shape, Circle):
            circles.append(zone.shape)
        else:
            parts.extend(zone.shape.convex_parts)
    area = area_of(scenario)
    hull: Polygon | None = None
    if area is not None:
        if area.shape.convex:
            hull = area.shape
        else:
            import shapely  # heavy: loaded when a polygon is used

            shape = shapely.orient_polygons(area.shape.shape.convex_hull)
            coords = np.asarray(shape.exterior.coords)[:-1]
            hull = Polygon(tuple((float(x), float(y)) for x, y in coords))
            pockets = shapely.difference(shape, area.shape.shape)
            for pocket in getattr(pockets, "geoms", [pockets]):
                if pocket.is_empty or pocket.area <= 0:
                    continue
                ring = np.asarray(shapely.orient_polygons(pocket).exterior.coords)[:-1]
                poly = Polygon(tuple((float(x), float(y)) for x, y in ring))
                parts.extend(poly.convex_parts)
    return circles, parts, hull


AIRSPACE_KINDS = frozenset({NoFlyZone.kind, Area.kind})


def has_airspace(scenario: Any) -> bool:
    """True when the scenario lists a no-fly zone or an area."""
    return any(c.kind in AIRSPACE_KINDS for c in scenario.constraints)


def zones_of(scenario: Any) -> list[NoFlyZone]:
    """The scenario's no-fly zones."""
    return [c for c in scenario.constraints if isinstance(c, NoFlyZone)]


def area_of(scenario: Any) -> Area | None:
    """The scenario's area, if any."""
    return next((c for c in scenario.constraints if isinstance(c, Area)), None)


def airspace_margins(scenario: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest scaled margin over all airspace constraints of the segments a -> b."""
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    out = np.full(a.shape[0], np.inf)
    for zone in zones_of(scenario):
        out = np.minimum(out, zone_margins(zone.shape, a, b) / zone.shape.scale)
    area = area_of(scenario)
    if area is not None:
        out = np.minimum(out, area_margins(area.shape, a, b) / area.shape.scale)
    return out


def points_free(scenario: Any, points: np.ndarray) -> np.ndarray:
    """True where a point is admissible (outside every zone, inside the area)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return airspace_margins(scenario, points, points) >= -AIRSPACE_TOLERANCE


def plan_admissible(scenario: Any, waypoints: np.ndarray) -> bool:
    """True when every segment of the polyline ``waypoints`` meets the airspace."""
    w = np.asarray(waypoints, dtype=float)
    if w.shape[0] < 2:
        return bool(points_free(scenario, w).all())
    return bool((airspace_margins(scenario, w[:-1], w[1:]) >= -AIRSPACE_TOLERANCE).all())


__all__ = [
    "AIRSPACE_KINDS",
    "AIRSPACE_TOLERANCE",
    "Area",
    "Circle",
    "NoFlyZone",
    "Polygon",
    "airspace_margins",
    "area_margins",
    "area_of",
    "convex_obstacles",
    "has_airspace",
    "parse_box",
    "parse_circle",
    "parse_polygon",
    "plan_admissible",
    "point_inside_zone",
    "points_free",
    "zone_margins",
    "zones_of",
]
