"""The convex restriction of the airspace for SCA: one separating half-plane per zone and step.

At the current (admissible) iterate, every step ``p_i -> p_{i+1}`` and every obstacle get a
half-plane ``nu . x >= beta`` that contains the current step and none of the obstacle:

* circle ``(c, r)``: ``x*`` the point of the current step closest to c,
  ``nu = (x* - c) / |x* - c|``, ``beta = nu . c + r`` (the tangent half-plane there: the
  whole step satisfies ``nu . x >= nu . x* >= beta``, the linearised outside-of-circle
  constraint);
* convex part P of a polygon (:func:`uavap.model.airspace.convex_obstacles`): the line
  through the closest points of the step and P (``nu`` from P to the step), or, where the
  step touches P, the edge line of P that separates best.

The sub-problem then requires both new end points of every step in its half-planes (so the
new steps are admissible, a half-plane being convex) and every free waypoint inside a
convex area (linear rows). The current iterate (zero displacement) meets every row, so the
restriction is always feasible.

The conic solver meets the rows only to its tolerance (~1e-8): a waypoint on a zone's
border (where the optimum of a fair objective hovers) comes back that far inside the zone,
and no blend with the current iterate (on the border too) repairs it, so SCA stopped after
one sub-problem ("no improvement"). :meth:`ZoneRestriction.repair` therefore pushes every
waypoint back into its half-planes (a move of the solver's noise), then blends towards the
current iterate just enough for the speed limit: both plans meet the half-planes, which are
convex, so the blend does too. The candidate is still checked exactly before it is
accepted.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sparse

from uavap.model.airspace import Circle, Polygon, convex_obstacles
from uavap.model.scenario import Scenario


def _selections(n: int, count: int) -> tuple[Any, Any]:
    """Sparse maps from the (N-1, 2) displacement to the a / b end of each step, ``count`` x."""
    rows_a = np.arange(1, n)
    sel_a = sparse.csr_matrix((np.ones(n - 1), (rows_a, rows_a - 1)), shape=(n, n - 1))
    rows_b = np.arange(0, n - 1)
    sel_b = sparse.csr_matrix((np.ones(n - 1), (rows_b, rows_b)), shape=(n, n - 1))
    stack_a = sparse.vstack([sel_a] * count).tocsr()
    stack_b = sparse.vstack([sel_b] * count).tocsr()
    return stack_a, stack_b


def _circle_planes(circle: Circle, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    c = np.asarray(circle.center)
    d = b - a
    sq = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", c - a, d) / np.where(sq > 0, sq, 1.0), 0.0, 1.0)
    closest = a + t[:, None] * d
    offset = closest - c
    length = np.hypot(offset[:, 0], offset[:, 1])
    nu = offset / np.where(length > 0, length, 1.0)[:, None]
    beta = nu @ c + circle.radius
    return nu, beta


def _polygon_planes(part: Polygon, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    import shapely  # heavy: loaded when a polygon is used

    normals, offsets = part.half_planes
    vertices = np.asarray(part.shape.exterior.coords)[:-1]
    nu = np.empty_like(a)
    beta = np.empty(a.shape[0])
    # The best separating edge line: max over edges of the smaller end-point margin.
    margin = np.minimum(a @ normals.T - offsets, b @ normals.T - offsets)  # (n, m)
    best = np.argmax(margin, axis=1)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    distance = shapely.distance(lines, part.shape)
    # Rounding: a step that starts on a vertex, or passes one, is 1e-16 - 1e-12 from the
    # zone, and its shortest line may be a single point (no direction).
    size = max(1.0, float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0)),
               float(np.abs(vertices).max(initial=0.0)))
    scale = 1e-12 * size
    for i in range(a.shape[0]):
        edge = best[i]
        if margin[i, edge] >= -scale:
            nu[i], beta[i] = normals[edge], offsets[edge]
            continue
        if distance[i] > scale:
            near_step, near_part = shapely.shortest_line(lines[i], part.shape).coords
            direction = np.asarray(near_step) - np.asarray(near_part)
            length = float(np.linalg.norm(direction))
            if length > scale:
                nu[i] = direction / length
                beta[i] = float(nu[i] @ np.asarray(near_part))
                continue
        nu[i], beta[i] = _touching_plane(a[i], b[i], normals, vertices)
    return nu, beta


def _touching_plane(a: np.ndarray, b: np.ndarray, normals: np.ndarray,
                    vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """A line with the convex zone on one side and the step ``a b``, touching it, on the other.

    The step meets the zone at most on its boundary (to rounding), so a separating line is
    among the edge normals and the step's own normals (a step through a vertex). Each
    candidate's offset is the zone's support value; the one with the largest smaller
    end-point margin is kept.
    """
    step = b - a
    length = float(np.hypot(step[0], step[1]))
    candidates = [normals]
    if length > 0:
        perp = np.array([-step[1], step[0]]) / length
        candidates.append(np.stack([perp, -perp]))
    cand = np.vstack(candidates)
    support = np.max(vertices @ cand.T, axis=0)
    ends = np.minimum(cand @ a, cand @ b) - support
    k = int(np.argmax(ends))
    return cand[k], float(support[k])


class ZoneRestriction:
    """The zone constraints of one SCA sub-problem (built once, updated per expansion)."""

    def __init__(self, scenario: Scenario, n_intervals: int, displacement: Any) -> None:
        import cvxpy as cp  # heavy: loaded only when sca is used

        self.n = int(n_intervals)
        self.circles, self.parts, self.hull = convex_obstacles(scenario)
        self.count = len(self.circles) + len(self.parts)
        self.constraints: list[Any] = []
        # The rows at the current expansion, per interior waypoint: nu . x >= beta.
        self._rows: tuple[np.ndarray, np.ndarray] | None = None
        n = self.n
        if self.count:
            sel_a, sel_b = _selections(n, self.count)
            ends_a = sel_a @ displacement
            ends_b = sel_b @ displacement
            size = n * self.count
            self.nx = cp.Parameter(size, name="zone_nx")
            self.ny = cp.Parameter(size, name="zone_ny")
            self.rhs_a = cp.Parameter(size, name="zone_ra")
            self.rhs_b = cp.Parameter(size, name="zone_rb")
            self.constraints += [
                cp.multiply(self.nx, ends_a[:, 0]) + cp.multiply(self.ny, ends_a[:, 1])
                >= self.rhs_a,
                cp.multiply(self.nx, ends_b[:, 0]) + cp.multiply(self.ny, ends_b[:, 1])
                >= self.rhs_b,
            ]
        if self.hull is not None and n > 1:
            normals, _ = self.hull.half_planes
            self.area_rhs = cp.Parameter((n - 1, normals.shape[0]), name="area_rhs")
            self.constraints.append(displacement @ normals.T <= self.area_rhs)

    def set_expansion(self, waypoints: np.ndarray) -> None:
        """The half-planes at the current (admissible) waypoints (N+1, 2)."""
        p = np.asarray(waypoints, dtype=float)
        a, b = p[:-1], p[1:]
        if self.count:
            planes = [_circle_planes(c, a, b) for c in self.circles]
            planes += [_polygon_planes(part, a, b) for part in self.parts]
            nu = np.vstack([plane[0] for plane in planes])
            beta = np.concatenate([plane[1] for plane in planes])
            ends_a = np.tile(a, (self.count, 1))
            ends_b = np.tile(b, (self.count, 1))
            rhs_a = beta - np.einsum("ij,ij->i", nu, ends_a)
            rhs_b = beta - np.einsum("ij,ij->i", nu, ends_b)
            # Fixed end points (the start, the end) do not move: their rows read 0 >= rhs,
            # true at an admissible iterate; clip the rounding.
            fixed_a = np.tile(np.arange(self.n) == 0, self.count)
            fixed_b = np.tile(np.arange(self.n) == self.n - 1, self.count)
            rhs_a[fixed_a] = np.minimum(rhs_a[fixed_a], 0.0)
            rhs_b[fixed_b] = np.minimum(rhs_b[fixed_b], 0.0)
            self.nx.value, self.ny.value = nu[:, 0], nu[:, 1]
            self.rhs_a.value, self.rhs_b.value = rhs_a, rhs_b
        n = self.n
        row_nu: list[np.ndarray] = []
        row_beta: list[np.ndarray] = []
        if self.count:
            nu_s = nu.reshape(self.count, n, 2)
            beta_s = beta.reshape(self.count, n)
            # Waypoint i (1..N-1) is the a end of step i and the b end of step i-1.
            row_nu += [nu_s[:, 1:], nu_s[:, :-1]]
            row_beta += [beta_s[:, 1:], beta_s[:, :-1]]
        if self.hull is not None and n > 1:
            normals, offsets = self.hull.half_planes
            self.area_rhs.value = offsets[None, :] - p[1:-1] @ normals.T
            row_nu.append(np.repeat(-normals[:, None, :], n - 1, axis=1))
            row_beta.append(np.repeat(-offsets[:, None], n - 1, axis=1))
        self._rows = ((np.concatenate(row_nu), np.concatenate(row_beta)) if row_nu and n > 1
                      else None)

    def repair(self, raw: np.ndarray, current: np.ndarray,
               limit: float) -> tuple[np.ndarray, float]:
        """``raw`` moved into the half-planes of :meth:`set_expansion` and the speed limit.

        Alternating projections (both sets are convex and hold ``current``): every interior
        waypoint onto its most violated row, then every step longer than ``limit`` shortened
        about its middle (even steps, then odd ones: each pass an exact projection), until
        both hold; the moves are of the solver's noise. Should that not settle, the plan is
        blended towards ``current`` (:func:`blend_within_speed`). Returns the plan (end
        points pinned to ``current``'s) and the blend ``lam``.
        """
        p = np.array(raw, dtype=float, copy=True)
        p[0], p[-1] = current[0], current[-1]
        if p.shape[0] <= 2:
            return p, 0.0
        pad = 1e-12 * max(1.0, float(np.abs(p).max()))
        target = limit * (1.0 - 1e-10)
        for _ in range(_REPAIR_ROUNDS):
            inside = self._push(p[1:-1], pad)
            short = _shorten(p, limit, target, 0) & _shorten(p, limit, target, 1)
            if inside and short:
                break
        else:
            # Where the plan flies at full speed along a zone's border the two projections
            # may fight over 1e-10 for ever, and a blend towards an iterate whose steps
            # are at the limit too cannot shorten a step: end on the speed alone. The
            # half-planes are then off by the noise at most, which the admissibility check
            # after the repair settles (blend_to_admissible).
            for _ in range(_REPAIR_ROUNDS):
                if _shorten(p, limit, target, 0) & _shorten(p, limit, target, 1):
                    break
        return blend_within_speed(p, np.asarray(current, dtype=float), limit)

    def _push(self, x: np.ndarray, pad: float) -> bool:
        """Move each waypoint of ``x`` (in place) onto its most violated row; True if none was."""
        if self._rows is None:
            return True
        nu, beta = self._rows  # (R, N-1, 2), (R, N-1)
        clean = True
        for _ in range(_REPAIR_ROUNDS):
            short = beta - np.einsum("rij,ij->ri", nu, x)
            worst = np.argmax(short, axis=0)
            need = short[worst, np.arange(x.shape[0])]
            idx = np.flatnonzero(need > 0)
            if not idx.size:
                break
            clean = False
            x[idx] += nu[worst[idx], idx] * (need[idx] + pad)[:, None]
        return clean


#: Rounds of the alternating projections of :meth:`ZoneRestriction.repair`.
_REPAIR_ROUNDS = 50


def _shorten(p: np.ndarray, limit: float, target: float, parity: int) -> bool:
    """Shorten the steps ``parity, parity + 2, ...`` longer than ``limit`` to ``target``.

    In place; the end points of the plan stay. True if none was longer.
    """
    n = p.shape[0] - 1
    idx = np.arange(parity, n, 2)
    d = p[idx + 1] - p[idx]
    length = np.hypot(d[:, 0], d[:, 1])
    over = length > limit
    if not over.any():
        return True
    idx, d, length = idx[over], d[over], length[over]
    cut = (d / length[:, None]) * (length - target)[:, None]
    # Split the cut between the two ends; a fixed end point leaves it all to the other.
    first, last = idx == 0, idx + 1 == n
    share_a = np.where(first, 0.0, np.where(last, 1.0, 0.5))
    both = first & last
    share_a[both] = 0.0  # a single step start -> end: nothing can move
    p[idx] += cut * share_a[:, None]
    share_b = np.where(both, 0.0, 1.0 - share_a)
    p[idx + 1] -= cut * share_b[:, None]
    return False


def blend_within_speed(points: np.ndarray, target: np.ndarray,
                       limit: float) -> tuple[np.ndarray, float]:
    """``(1 - lam) points + lam target`` with the smallest ``lam`` that keeps steps <= ``limit``.

    ``target``'s steps must be within ``limit``; the bound on ``lam`` is exact per step
    (the root of ``|c + mu (d - c)| = limit`` in ``mu = 1 - lam``), less a hair.
    """
    d = np.diff(points, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    over = lengths > limit
    if not over.any():
        return points, 0.0
    c = np.diff(target, axis=0)[over]
    e = d[over] - c
    a = np.einsum("ij,ij->i", e, e)
    b = 2.0 * np.einsum("ij,ij->i", c, e)
    c0 = np.minimum(np.einsum("ij,ij->i", c, c) - limit * limit, 0.0)
    root = np.sqrt(np.maximum(b * b - 4.0 * a * c0, 0.0))
    mu = np.where(a > 0, (-b + root) / np.where(a > 0, 2.0 * a, 1.0), 1.0)
    scale = float(np.clip(mu.min(), 0.0, 1.0)) * (1.0 - 1e-9)
    lam = 1.0 - scale
    out = target + scale * (points - target)
    out[0], out[-1] = target[0], target[-1]
    return out, lam


__all__ = ["ZoneRestriction", "blend_within_speed"]
