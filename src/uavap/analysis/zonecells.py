"""Boxes no admissible plan enters: the no-fly zones and the area in the rigorous bounds.

An admissible plan (:func:`uavap.model.airspace.plan_admissible`) keeps every point of its
path outside every no-fly zone and inside the area, up to the margin tolerance
(``AIRSPACE_TOLERANCE`` times the shape's scale). So a square that lies, with a margin
``eps`` of twice that tolerance, entirely inside a zone, or entirely outside the area, never
holds the UAV: the bounds may drop it (:mod:`uavap.analysis.cellbound`'s cells,
:mod:`uavap.analysis.lens`' boxes). Only such squares are dropped; a square that
meets the free space even at one point stays.

Tests, all erring on the side of keeping a square:

* circle ``(c, r)``: the four corners within ``(r - eps) (1 - 1e-12)`` of c (a disc is
  convex, so the square is inside);
* polygon zone: shapely's ``contains_properly`` by the polygon buffered by ``-2 eps`` (the
  chords that approximate the buffer's round joins lose less than 1 % of it);
* area: the square outside the area's bounding box grown by ``eps``; for a polygon area also
  the square not meeting the area buffered by ``+2 eps``.

Polygon tests cost a shapely call per square; above :data:`SHAPELY_BOXES` squares per shape
the lattice inherits the coarser level's answer instead (the children of a dropped cell are
dropped, which stays rigorous).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uavap.model.airspace import AIRSPACE_TOLERANCE, Circle, area_of, has_airspace, zones_of

#: Most squares per polygon tested with shapely in one lattice level.
SHAPELY_BOXES = 250_000
_ROUND = 1e-12


def _eps(shape: Any) -> float:
    return 2.0 * AIRSPACE_TOLERANCE * shape.scale


def boxes_blocked(scenario: Any, low: np.ndarray, high: np.ndarray,
                  polygons: bool = True) -> np.ndarray:
    """Which boxes ``[low, high]`` (rows, shape (P, 2)) no admissible plan enters.

    ``polygons`` False skips the shapely tests (polygon zones, a polygon area).
    """
    low = np.asarray(low, dtype=float).reshape(-1, 2)
    high = np.asarray(high, dtype=float).reshape(-1, 2)
    out = np.zeros(low.shape[0], dtype=bool)
    if not has_airspace(scenario) or not low.size:
        return out
    for zone in zones_of(scenario):
        shape = zone.shape
        eps = _eps(shape)
        if isinstance(shape, Circle):
            c = np.asarray(shape.center)
            far = np.maximum(np.abs(low - c), np.abs(high - c))  # the farthest corner
            reach = (shape.radius - eps) * (1 - _ROUND)
            out |= np.hypot(far[:, 0], far[:, 1]) <= reach
        elif polygons:
            out |= _inside_polygon(shape, low, high, eps, ~out)
    area = area_of(scenario)
    if area is not None:
        shape = area.shape
        eps = _eps(shape)
        lo_a = shape.array.min(axis=0) - eps * (1 + _ROUND)
        hi_a = shape.array.max(axis=0) + eps * (1 + _ROUND)
        out |= np.any((high < lo_a) | (low > hi_a), axis=1)
        if polygons and not shape.box:
            out |= _outside_polygon(shape, low, high, eps, ~out)
    return out


def _boxes(low: np.ndarray, high: np.ndarray) -> Any:
    import shapely  # heavy: loaded when a polygon is used

    return shapely.box(low[:, 0], low[:, 1], high[:, 0], high[:, 1])


def _inside_polygon(shape: Any, low: np.ndarray, high: np.ndarray, eps: float,
                    todo: np.ndarray) -> np.ndarray:
    import shapely

    out = np.zeros(low.shape[0], dtype=bool)
    lo_p, hi_p = shape.array.min(axis=0), shape.array.max(axis=0)
    todo = todo & np.all((low >= lo_p) & (high <= hi_p), axis=1)
    if not todo.any():
        return out
    shrunk = shape.shape.buffer(-2.0 * eps)
    if shrunk.is_empty:
        return out
    shapely.prepare(shrunk)
    idx = np.flatnonzero(todo)
    out[idx] = shapely.contains_properly(shrunk, _boxes(low[idx], high[idx]))
    return out


def _outside_polygon(shape: Any, low: np.ndarray, high: np.ndarray, eps: float,
                     todo: np.ndarray) -> np.ndarray:
    import shapely

    out = np.zeros(low.shape[0], dtype=bool)
    if not todo.any():
        return out
    grown = shape.shape.buffer(2.0 * eps)
    shapely.prepare(grown)
    idx = np.flatnonzero(todo)
    out[idx] = ~shapely.intersects(grown, _boxes(low[idx], high[idx]))
    return out


def _shapely_squares(scenario: Any, low: np.ndarray, high: np.ndarray) -> int:
    """Squares of the level a polygon test would meet (in the polygons' bounding boxes)."""
    count = 0
    shapes = [z.shape for z in zones_of(scenario) if not isinstance(z.shape, Circle)]
    area = area_of(scenario)
    if area is not None and not area.shape.box:
        shapes.append(area.shape)
    for shape in shapes:
        lo_p, hi_p = shape.array.min(axis=0), shape.array.max(axis=0)
        inside = np.all((high >= lo_p) & (low <= hi_p), axis=1)
        count = max(count, int(inside.sum()))
    return count


def blocked_cells(scenario: Any, origin: np.ndarray, side: float, i0: int, k0: int,
                  shape: tuple[int, int]) -> np.ndarray | None:
    """Cells ``(i0 + a, k0 + b)`` of the grid (origin, side) no admissible plan enters.

    None without an airspace. One array per grid over the reachable box, cached on the
    scenario; a finer grid (``side`` halved) starts from the coarser one's answer.
    """
    if not has_airspace(scenario):
        return None
    cache: dict[tuple[float, float, float], tuple[int, int, np.ndarray]] = \
        scenario.__dict__.setdefault("_cell_blocks", {})
    key = (float(origin[0]), float(origin[1]), float(side))
    if key not in cache:
        if len(cache) > 32:
            cache.clear()
        cache[key] = _level(scenario, origin, side, cache)
    b0, c0, blocked = cache[key]
    out = np.zeros(shape, dtype=bool)
    lo_i, lo_k = max(i0, b0), max(k0, c0)
    hi_i = min(i0 + shape[0], b0 + blocked.shape[0])
    hi_k = min(k0 + shape[1], c0 + blocked.shape[1])
    if lo_i < hi_i and lo_k < hi_k:
        out[lo_i - i0 : hi_i - i0, lo_k - k0 : hi_k - k0] = \
            blocked[lo_i - b0 : hi_i - b0, lo_k - c0 : hi_k - c0]
    return out


def _level(scenario: Any, origin: np.ndarray, side: float,
           cache: dict[tuple[float, float, float], tuple[int, int, np.ndarray]],
           ) -> tuple[int, int, np.ndarray]:
    reach = scenario.uav.max_speed * scenario.horizon
    centre = (scenario.start + scenario.end) / 2.0
    lo = np.floor((centre - reach / 2.0 - origin) / side).astype(int) - 2
    hi = np.floor((centre + reach / 2.0 - origin) / side).astype(int) + 2
    ii = np.arange(lo[0], hi[0] + 1)
    kk = np.arange(lo[1], hi[1] + 1)
    gi, gk = np.meshgrid(ii, kk, indexing="ij")
    low = origin + side * np.column_stack([gi.ravel(), gk.ravel()])
    high = low + side
    parent = cache.get((float(origin[0]), float(origin[1]), float(2.0 * side)))
    polygons = _shapely_squares(scenario, low, high) <= SHAPELY_BOXES or parent is None
    blocked = boxes_blocked(scenario, low, high, polygons=polygons).reshape(gi.shape)
    if parent is not None:  # a child of a dropped cell lies in it
        p0, q0, coarse = parent
        pi, pk = gi // 2 - p0, gk // 2 - q0
        inside = (pi >= 0) & (pi < coarse.shape[0]) & (pk >= 0) & (pk < coarse.shape[1])
        blocked[inside] |= coarse[pi[inside], pk[inside]]
    return int(lo[0]), int(lo[1]), blocked


__all__ = ["SHAPELY_BOXES", "blocked_cells", "boxes_blocked"]
