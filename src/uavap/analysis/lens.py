"""The lens bound: where a feasible UAV can be at each time, and how much C it can see there.

At time t a feasible UAV is inside the lens

    L(t) = D(start, V t)  intersected with  D(end, V (T - t)),

so the throughput of any plan is at most UB = integral_0^T max{C(s) : s in L(t)} dt.

Rigorous evaluation: split [0, T] into intervals [t_a, t_b]. For t in the interval,
L(t) is contained in U = D(start, V t_b) ∩ D(end, V (T - t_a)). C is a sum of
functions f_k(|s - u_k|) that decrease with distance, so

    max_U C <= sum_k w_k f_k(dist(u_k, U))   and also   max_U C <= C*.

The distances to the lens U are computed exactly (closest point of an intersection of two
disks), shrunk by a relative 1e-12 against rounding, and the sum is multiplied by
(1 + 1e-12): the returned value is >= the exact integral. Intervals are denser near
t = 0 and t = T, where the lens grows fastest.

:func:`upper_bound` integrates this over 1000 intervals; :func:`lens_interval_bounds` gives
the per-interval values for any intervals (the relaxed lattice caps its nodes with them,
passing its refined boxes from level to level, :func:`lens_interval_bounds_from`, with each
box also bounded to second order: :mod:`uavap.analysis.taylor`). The boxes are refined
where they set an interval's bound; those that can no longer set any (below, for every
interval they fit, C at some tiling box's centre within that interval's reachable set,
which its bound never falls below) wait aside, which changes no bound and saves most of
the rounds' work.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from uavap.analysis.static import StaticOptimum, static_optimum
from uavap.analysis.taylor import taylor_box_bounds
from uavap.analysis.zonecells import boxes_blocked
from uavap.model.channel import (
    _CHUNK_ENTRIES,
    sum_rate,
    user_rate_profile,
)
from uavap.model.limits import check_memory
from uavap.model.scenario import Scenario
from uavap.util import progress_bar

DEFAULT_INTERVALS = 1000
DEFAULT_BOXES = 20_000
DEFAULT_REFINE_ROUNDS = 8
_SAFETY = 1e-12


@dataclass(frozen=True)
class UpperBound:
    """Upper bounds on the optimal throughput of a scenario.

    Attributes
    ----------
    value : float
        The rigorous lens bound (never above ``trivial``).
    trivial : float
        T * C*.
    n_intervals : int
        Time intervals used for the lens bound.
    """

    value: float
    trivial: float
    n_intervals: int


def _distance_to_lens(
    points: np.ndarray, centre_a: np.ndarray, radius_a: np.ndarray,
    centre_b: np.ndarray, radius_b: np.ndarray,
) -> np.ndarray:
    """Distance from ``points`` (K, 2) to D(a, r_a) ∩ D(b, r_b) for M lenses: (M, K).

    The lens is assumed non-empty (|a - b| <= r_a + r_b).
    """
    p = points[None, :, :]
    ra, rb = radius_a[:, None], radius_b[:, None]
    da = np.linalg.norm(p - centre_a, axis=-1)
    db = np.linalg.norm(p - centre_b, axis=-1)
    inside = (da <= ra) & (db <= rb)

    def project(centre: np.ndarray, dist: np.ndarray, radius: np.ndarray) -> np.ndarray:
        # Closest point of the disk to p (p itself when inside).
        scale = np.where(dist > radius, radius / np.maximum(dist, 1e-300), 1.0)
        return centre + (p - centre) * scale[..., None]

    best = np.full(da.shape, np.inf)
    for centre, dist, radius, other, other_radius in (
        (centre_a, da, ra, centre_b, rb), (centre_b, db, rb, centre_a, ra)
    ):
        q = project(centre, dist, radius)
        ok = np.linalg.norm(q - other, axis=-1) <= other_radius * (1 + 1e-12) + 1e-15
        cand = np.linalg.norm(q - p, axis=-1)
        best = np.where(ok, np.minimum(best, cand), best)
    # Corners: intersections of the two circles.
    axis = centre_b - centre_a  # shape (2,)
    gap = float(np.linalg.norm(axis))
    if gap > 0:
        unit = axis / gap
        normal = np.array([-unit[1], unit[0]])
        along = (radius_a**2 - radius_b**2 + gap**2) / (2 * gap)
        half = np.sqrt(np.maximum(radius_a**2 - along**2, 0.0))
        # Corners exist only when the circles cross; otherwise one disk holds the other
        # and the projection onto the smaller disk is the answer.
        crossing = ((np.abs(radius_a - radius_b) <= gap) & (gap <= radius_a + radius_b))[:, None]
        for sign in (1.0, -1.0):
            corner = centre_a + along[:, None] * unit + sign * half[:, None] * normal
            cand = np.linalg.norm(p - corner[:, None, :], axis=-1)
            best = np.where(crossing, np.minimum(best, cand), best)
    return np.where(inside, 0.0, best)


@dataclass(frozen=True)
class LensBoxes:
    """Boxes tiling the reachable ellipse with their bounds of C (:func:`_box_bound`).

    Any such tiling bounds any intervals; one refined for some intervals is a good start
    for finer ones (the relaxed lattice's levels pass it on).
    """

    centres: np.ndarray
    sides: np.ndarray
    values: np.ndarray
    to_start: np.ndarray
    to_end: np.ndarray


def _stable_order_after_split(order: np.ndarray, rest: np.ndarray, key: np.ndarray,
                              child_key: np.ndarray) -> np.ndarray:
    """``argsort(concatenate([key[rest], child_key]), kind="stable")`` from ``order``.

    ``order`` is the stable argsort of ``key``. The survivors keep their relative order
    (their new indices are increasing in the old ones), the children come after all of them
    in index, so a merge gives the same order as a fresh sort, in linear time instead of
    n log n (the refine rounds re-sorted 20,000-40,000 boxes three times a round).
    """
    new_index = np.cumsum(rest) - 1
    kept = order[rest[order]]
    child_order = np.argsort(child_key, kind="stable")
    at = np.searchsorted(key[kept], child_key[child_order], side="right")
    return np.insert(new_index[kept], at, child_order + kept.size)


def _first_fits(order: np.ndarray, to_start: np.ndarray, to_end: np.ndarray,
                limit_start: np.ndarray, limit_end: np.ndarray,
                by_start: np.ndarray | None = None,
                by_end: np.ndarray | None = None) -> np.ndarray:
    """Per row i, the first box of ``order`` within both limits of row i (-1: none).

    The best-ranked box within row i's start limit (a running minimum of the ranks over
    the boxes sorted by distance to the start, then one binary search per row) is the
    answer when it is also within the end limit; the same with the roles swapped. Only
    the rows that neither settles (rare: both limits bind) are scanned box by box, in
    value order. The answer is the plain first fit, only cheaper. ``by_start``, ``by_end``:
    the stable argsorts of ``to_start`` and ``to_end`` when known.
    """
    chosen = np.full(limit_start.size, -1)
    if order.size == 0 or limit_start.size == 0:
        return chosen
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)
    open_rows = np.ones(limit_start.size, dtype=bool)
    for near, far, near_limit, far_limit, by_near in (
            (to_start, to_end, limit_start, limit_end, by_start),
            (to_end, to_start, limit_end, limit_start, by_end)):
        if by_near is None:
            by_near = np.argsort(near, kind="stable")
        best_rank = np.minimum.accumulate(rank[by_near])
        count = np.searchsorted(near[by_near], near_limit, side="right")
        none = count == 0  # no box within this limit: no box fits the row at all
        candidate = order[best_rank[np.maximum(count - 1, 0)]]
        settled = open_rows & ~none & (far[candidate] <= far_limit)
        chosen[settled] = candidate[settled]
        open_rows &= ~settled & ~none
    rows = np.flatnonzero(open_rows)
    lo, chunk = 0, 256
    while lo < order.size and rows.size:
        idx = order[lo : lo + chunk]
        lo, chunk = lo + idx.size, min(2 * chunk, 4096)
        fits = (to_start[None, idx] <= limit_start[rows, None]) & (
            to_end[None, idx] <= limit_end[rows, None])
        found = fits.any(axis=1)
        chosen[rows[found]] = idx[np.argmax(fits, axis=1)[found]]
        rows = rows[~found]
    return chosen


def _range_max_scatter(size: int, lo: np.ndarray, hi: np.ndarray,
                       values: np.ndarray) -> np.ndarray:
    """``out[i]``: the largest ``values[j]`` with ``lo[j] <= i <= hi[j]`` (-inf: none).

    Each range is covered by two of length ``2^l`` (a sparse table filled in reverse),
    then pushed down to single indices: O((size + ranges) log size).
    """
    ok = hi >= lo
    lo, hi, values = lo[ok], hi[ok], values[ok]
    levels = max(1, int(size).bit_length())
    table = [np.full(size, -np.inf) for _ in range(levels)]
    level = np.frexp((hi - lo + 1).astype(float))[1] - 1  # floor(log2(length)), exact
    for l_value in np.unique(level):
        sel = level == l_value
        np.maximum.at(table[l_value], lo[sel], values[sel])
        np.maximum.at(table[l_value], hi[sel] - (1 << int(l_value)) + 1, values[sel])
    for l_value in range(levels - 1, 0, -1):
        half = 1 << (l_value - 1)
        np.maximum(table[l_value - 1], table[l_value], out=table[l_value - 1])
        np.maximum(table[l_value - 1][half:], table[l_value][: size - half],
                   out=table[l_value - 1][half:])
    return table[0]


def _range_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``min(values[lo[j] : hi[j] + 1])`` per j (+inf for an empty range): a sparse table."""
    out = np.full(lo.size, np.inf)
    ok = hi >= lo
    if not ok.any():
        return out
    table = [values]
    while (1 << len(table)) <= values.size:  # row l: minima over runs of length 2^l
        width = 1 << (len(table) - 1)
        table.append(np.minimum(table[-1][:-width], table[-1][width:]))
    lo, hi = lo[ok], hi[ok]
    level = np.frexp((hi - lo + 1).astype(float))[1] - 1
    part = np.empty(lo.size)
    for l_value in np.unique(level):
        sel = level == l_value
        row = table[int(l_value)]
        part[sel] = np.minimum(row[lo[sel]], row[hi[sel] - (1 << int(l_value)) + 1])
    out[ok] = part
    return out


def _fit_need(lower_bound: np.ndarray, to_start: np.ndarray, to_end: np.ndarray,
              limit_start: np.ndarray, limit_end: np.ndarray) -> np.ndarray:
    """Per box, the smallest lower bound over the (contiguous) intervals it fits."""
    return _range_min(lower_bound, np.searchsorted(limit_start, to_start, side="left"),
                      np.searchsorted(-limit_end, -to_end, side="right") - 1)


def _live_boxes(scenario: Scenario, centres: np.ndarray, values: np.ndarray,
                to_start: np.ndarray, to_end: np.ndarray, limit_start: np.ndarray,
                limit_end: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The boxes that can still set some interval's bound, and the intervals' lower bounds.

    None: the intervals are not in time order.

    An interval's bound is always at least C at the centre of any box of the tiling that
    lies in the interval's reachable set: some box holding that point fits the interval in
    every round (splitting keeps the point in a child, which is never dropped unless the
    point itself is blocked). So a box whose value is below that lower bound for every
    interval it fits is never the first fit, and leaving it out changes neither the
    bounds nor the splits; it stays in the tiling passed on (finer intervals may need it;
    appended after the others, so a later tie between equal values may split another box).
    For intervals in time order each box fits, and each centre lies in the sets of, a
    contiguous run of them.
    """
    if np.any(np.diff(limit_start) < 0) or np.any(np.diff(limit_end) > 0):
        return None
    size = limit_start.size
    witness = ~boxes_blocked(scenario, centres, centres)
    points = centres[witness]
    lower = sum_rate(scenario, points) * (1 - 1e-9)
    # Outward, also in absolute terms: near the start a box's distance is ~0 and a relative
    # margin alone would not cover its rounding.
    slack = 1e-12 * (scenario.uav.max_speed * scenario.horizon + float(np.abs(centres).max(
        initial=0.0)) + scenario.uav.altitude)
    d_start = np.linalg.norm(points - scenario.start, axis=1) * (1 + 1e-12) + slack
    d_end = np.linalg.norm(points - scenario.end, axis=1) * (1 + 1e-12) + slack
    lower_bound = _range_max_scatter(
        size, np.searchsorted(limit_start, d_start, side="left"),
        np.searchsorted(-limit_end, -d_end, side="right") - 1, lower)
    need = _fit_need(lower_bound, to_start, to_end, limit_start, limit_end)
    return values >= need, lower_bound


def _box_bound(
    scenario: Scenario, t_a: np.ndarray, t_b: np.ndarray, target_boxes: int, rounds: int,
    boxes: LensBoxes | None = None, second_order: bool = False, deadline: float = math.inf,
) -> tuple[np.ndarray, LensBoxes]:
    """Per-interval bound from boxes tiling the reachable ellipse, refined where it matters.

    A box can hold the UAV during [t_a, t_b] only if it comes within V t_b of the start and
    within V (T - t_a) of the end; over a box, C <= sum_k w_k f_k(dist(u_k, box)). An
    interval's bound is the largest bound among the boxes that pass. Each round splits the
    boxes that set some interval's bound into four, which tightens exactly where the bound
    is decided. Boxes entirely inside a no-fly zone or outside the area hold no admissible
    plan and are dropped (:mod:`uavap.analysis.zonecells`). ``boxes``: start from this
    tiling (of the same scenario) instead of a uniform one; the refined tiling is returned
    with the bounds. ``second_order``: a box's bound is also at most the Taylor bound over
    it (:func:`~uavap.analysis.taylor.taylor_box_bounds`: the curvature over its
    circumscribed disk, the linear term over the box), the smaller of the two.
    ``deadline`` (``time.perf_counter()``): no round, and no chunk of boxes, starts after it
    (fewer rounds give looser bounds; boxes not bounded in time count as +inf: never wrong).
    """
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    reach = speed * horizon
    centre = (scenario.start + scenario.end) / 2.0
    half_width = reach / 2.0
    budget = max(1_000, min(target_boxes, int(2e7 // max(scenario.n_users, 1))))
    side0 = 2.0 * half_width / np.sqrt(budget)
    n_side = int(np.ceil(2.0 * half_width / side0)) + 1
    axis = centre[None, :] - half_width + side0 * (np.arange(n_side)[:, None] + 0.5)
    cx, cy = np.meshgrid(axis[:, 0], axis[:, 1], indexing="ij")
    users = scenario.user_positions

    def describe(centres: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, ...]:
        def box_distance(point: np.ndarray) -> np.ndarray:
            gap = np.maximum(np.abs(centres - point) - side[:, None] / 2.0, 0.0)
            return np.hypot(gap[:, 0], gap[:, 1])

        values = np.empty(centres.shape[0])
        step = max(1, _CHUNK_ENTRIES // scenario.n_users)
        for lo in range(0, centres.shape[0], step):
            if time.perf_counter() > deadline:  # out of time: the trivial bound, still valid
                values[lo:] = np.inf
                break
            half = side[lo : lo + step, None, None] / 2.0
            gap = np.maximum(np.abs(centres[lo : lo + step, None, :] - users[None]) - half, 0.0)
            dist = np.maximum(np.hypot(gap[..., 0], gap[..., 1]) * (1 - _SAFETY), 0.0)
            values[lo : lo + step] = user_rate_profile(scenario, dist) @ scenario.weights
        if second_order:
            # Tight to second order near a maximum (the separable bound is first order):
            # the lens caps converge in fewer rounds where the plan hovers or turns.
            step = max(1, step // 4)
            for lo in range(0, centres.shape[0], step):
                if time.perf_counter() > deadline:
                    break
                sl = slice(lo, lo + step)
                values[sl] = np.minimum(values[sl], taylor_box_bounds(
                    scenario, centres[sl], side[sl] / 2.0))
        return values, box_distance(scenario.start), box_distance(scenario.end)

    def free(centres: np.ndarray, side: np.ndarray) -> np.ndarray:
        """Not entirely inside a no-fly zone or outside the area (the UAV may be there)."""
        half = side[:, None] / 2.0
        return ~boxes_blocked(scenario, centres - half, centres + half)

    if boxes is None:
        centres = np.column_stack([cx.ravel(), cy.ravel()])
        sides = np.full(centres.shape[0], side0)
        values, to_start, to_end = describe(centres, sides)
        keep = (to_start + to_end <= reach * (1 + 1e-12)) & free(centres, sides)
        centres, sides, values = centres[keep], sides[keep], values[keep]
        to_start, to_end = to_start[keep], to_end[keep]
    else:
        centres, sides, values = boxes.centres, boxes.sides, boxes.values
        to_start, to_end = boxes.to_start, boxes.to_end
    limit_start = speed * t_b * (1 + 1e-12)
    limit_end = speed * (horizon - t_a) * (1 + 1e-12)
    # Boxes that can no longer set any interval's bound wait aside (the tiling keeps them).
    pruning = None if time.perf_counter() > deadline else _live_boxes(
        scenario, centres, values, to_start, to_end, limit_start, limit_end)
    parked: list[tuple[np.ndarray, ...]] = []
    lower_bound = None
    if pruning is not None:
        live, lower_bound = pruning
        parked.append((centres[~live], sides[~live], values[~live], to_start[~live],
                       to_end[~live]))
        centres, sides, values = centres[live], sides[live], values[live]
        to_start, to_end = to_start[live], to_end[live]
    offsets = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], dtype=float) / 4.0

    # Scan boxes best first; an interval takes the first box that may hold the UAV then.
    order = np.argsort(-values, kind="stable")
    by_start = np.argsort(to_start, kind="stable")
    by_end = np.argsort(to_end, kind="stable")
    for round_index in range(rounds + 1):
        chosen = _first_fits(order, to_start, to_end, limit_start, limit_end, by_start, by_end)
        if round_index == rounds or time.perf_counter() > deadline:
            break
        # The distinct chosen boxes, sorted (a mark array: np.unique sorts, and imports numpy.ma).
        marked = np.zeros(values.size, dtype=bool)
        marked[chosen[chosen >= 0]] = True
        split = np.flatnonzero(marked)
        if split.size == 0:
            break
        child_sides = np.repeat(sides[split] / 2.0, 4)
        child_centres = (
            centres[split][:, None, :] + offsets[None] * sides[split][:, None, None]
        ).reshape(-1, 2)
        usable = free(child_centres, child_sides)
        child_centres, child_sides = child_centres[usable], child_sides[usable]
        child_values, child_start, child_end = describe(child_centres, child_sides)
        # A child lies in its parent: never above the parent's bound (second-order bounds
        # of a child can be, by up to 0.1 %), so the caps only tighten round after round.
        parent_values = np.repeat(values[split], offsets.shape[0])[usable]
        child_values = np.minimum(child_values, parent_values)
        if lower_bound is not None:
            live = child_values >= _fit_need(lower_bound, child_start, child_end,
                                             limit_start, limit_end)
            parked.append((child_centres[~live], child_sides[~live], child_values[~live],
                           child_start[~live], child_end[~live]))
            child_centres, child_sides, child_values = (
                child_centres[live], child_sides[live], child_values[live])
            child_start, child_end = child_start[live], child_end[live]
        rest = np.ones(values.size, dtype=bool)
        rest[split] = False
        order = _stable_order_after_split(order, rest, -values, -child_values)
        by_start = _stable_order_after_split(by_start, rest, to_start, child_start)
        by_end = _stable_order_after_split(by_end, rest, to_end, child_end)
        centres = np.vstack([centres[rest], child_centres])
        sides = np.concatenate([sides[rest], child_sides])
        values = np.concatenate([values[rest], child_values])
        to_start = np.concatenate([to_start[rest], child_start])
        to_end = np.concatenate([to_end[rest], child_end])
    result = np.where(chosen >= 0, values[np.maximum(chosen, 0)], np.inf)
    if parked:
        centres, sides, values, to_start, to_end = (
            np.concatenate([a, *b]) for a, *b in zip(
                (centres, sides, values, to_start, to_end), *parked, strict=True))
    return result * (1 + _SAFETY), LensBoxes(centres, sides, values, to_start, to_end)


def _time_grid(horizon: float, n_intervals: int) -> np.ndarray:
    # Cosine spacing: finer near both ends where the lens changes fastest.
    u = np.linspace(0.0, np.pi, n_intervals + 1)
    grid = horizon * (1.0 - np.cos(u)) / 2.0
    grid[0], grid[-1] = 0.0, horizon
    return grid


def upper_bound(
    scenario: Scenario,
    *,
    n_intervals: int = DEFAULT_INTERVALS,
    target_boxes: int = DEFAULT_BOXES,
    refine_rounds: int = DEFAULT_REFINE_ROUNDS,
    optimum: StaticOptimum | None = None,
) -> UpperBound:
    """The rigorous lens upper bound and the trivial bound T*C* (see module docstring).

    Parameters
    ----------
    scenario : Scenario
    n_intervals : int
        Time intervals; more gives a tighter bound.
    target_boxes : int
        About how many boxes tile the reachable ellipse for the box bound; more gives a
        tighter bound (capped for large K to bound memory and time).
    refine_rounds : int
        Rounds of splitting the boxes that decide some interval's bound.
    optimum : StaticOptimum, optional
        A precomputed static optimum (C* caps the bound on every interval).

    Returns
    -------
    UpperBound
    """
    # Refuse sizes memory cannot hold before allocating (the box scan keeps an
    # intervals x 2048 mask; every refine round may add 3 boxes per interval).
    boxes = min(target_boxes, 2e7 / max(scenario.n_users, 1)) + 3.0 * n_intervals * refine_rounds
    check_memory(n_intervals * (2048 + 96) + boxes * 80 + scenario.n_users * 64, "n_intervals",
                 n_intervals, f"the upper bound ({n_intervals:,} intervals, ~{boxes:,.0f} "
                 "boxes)", "use fewer intervals, boxes or refine rounds")
    optimum = static_optimum(scenario) if optimum is None else optimum
    c_star = optimum.value * (1 + _SAFETY)
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    grid = _time_grid(horizon, n_intervals)
    t_a, t_b = grid[:-1], grid[1:]
    radius_start = speed * t_b
    radius_end = speed * (horizon - t_a)
    users = scenario.user_positions
    per_interval = np.empty(n_intervals)
    step = max(1, _CHUNK_ENTRIES // (4 * scenario.n_users))
    # Many users take long (~1.5 us per interval and user): a bar on a terminal after 2 s.
    with progress_bar(2 * n_intervals, "upper bound", unit="interval") as bar:
        for lo in range(0, n_intervals, step):
            hi = min(lo + step, n_intervals)
            dist = _distance_to_lens(
                users, scenario.start, radius_start[lo:hi], scenario.end, radius_end[lo:hi]
            )
            dist = np.maximum(dist * (1 - _SAFETY) - _SAFETY * scenario.uav.altitude, 0.0)
            bound = (user_rate_profile(scenario, dist) @ scenario.weights) * (1 + _SAFETY)
            per_interval[lo:hi] = np.minimum(bound, c_star)
            bar.update(hi - lo)
        box, _ = _box_bound(scenario, t_a, t_b, target_boxes, refine_rounds)
        bar.update(n_intervals)
    per_interval = np.minimum(per_interval, box)
    value = float(np.sum((t_b - t_a) * per_interval)) * (1 + _SAFETY)
    trivial = horizon * c_star
    return UpperBound(value=min(value, trivial), trivial=trivial, n_intervals=n_intervals)


def lens_interval_bounds(
    scenario: Scenario, t_a: np.ndarray, t_b: np.ndarray, *,
    target_boxes: int = DEFAULT_BOXES, refine_rounds: int = DEFAULT_REFINE_ROUNDS,
) -> np.ndarray:
    """Rigorous bounds of max C over the UAV's possible positions during each [t_a, t_b].

    The per-interval values of :func:`upper_bound` (the lens distances and the refined box
    bound, without the C* cap) for any intervals; the relaxed lattice caps its nodes with
    them (:mod:`uavap.analysis.cellbound`).
    """
    return lens_interval_bounds_from(scenario, t_a, t_b, target_boxes=target_boxes,
                                     refine_rounds=refine_rounds)[0]


def lens_interval_bounds_from(
    scenario: Scenario, t_a: np.ndarray, t_b: np.ndarray, *,
    target_boxes: int = DEFAULT_BOXES, refine_rounds: int = DEFAULT_REFINE_ROUNDS,
    boxes: LensBoxes | None = None, second_order: bool = False, deadline: float = math.inf,
) -> tuple[np.ndarray, LensBoxes]:
    """:func:`lens_interval_bounds` from the tiling ``boxes`` (None: a uniform one).

    Also returns the tiling refined for these intervals: passed to the next, finer call
    it saves the uniform start and keeps the refinement (the bound can only tighten).
    ``second_order``, ``deadline``: see :func:`_box_bound`.
    """
    t_a, t_b = np.asarray(t_a, dtype=float), np.asarray(t_b, dtype=float)
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    out = np.empty(t_a.size)
    step = max(1, _CHUNK_ENTRIES // (4 * scenario.n_users))
    for lo in range(0, t_a.size, step):
        hi = min(lo + step, t_a.size)
        dist = _distance_to_lens(scenario.user_positions, scenario.start, speed * t_b[lo:hi],
                                 scenario.end, speed * (horizon - t_a[lo:hi]))
        dist = np.maximum(dist * (1 - _SAFETY) - _SAFETY * scenario.uav.altitude, 0.0)
        out[lo:hi] = (user_rate_profile(scenario, dist) @ scenario.weights) * (1 + _SAFETY)
    box, refined = _box_bound(scenario, t_a, t_b, target_boxes, refine_rounds, boxes,
                              second_order, deadline)
    return np.minimum(out, box), refined
