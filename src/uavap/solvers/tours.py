"""Fly-hover tours through several hover points: the large-T plans of max-min fairness.

The time-sharing optimum (:mod:`uavap.analysis.timesharing`) says where to hover and for
what share of the time; a plan of horizon T flies at V through those points and hovers at
each. :func:`plan_time_sharing_tour` chooses

* the **visit order**: the shortest path start -> points -> end, exact (all permutations)
  for up to :data:`EXACT_STOPS` points, else nearest neighbour improved by 2-opt;
* the **hover times**: a small LP given the bits collected in flight,
  ``max min_k (B_k + sum_j tau_j R_k(p_j)) / s_k`` over ``tau >= 0`` summing to the spare
  time ``T - travel``, with hovering at the start or the end as two more options; at large T
  it tends to ``tau_j = mu_j (T - travel)``;
* the **stops**: every subset of the hover points whose tour fits in T (all of them for up
  to :data:`EXACT_STOPS` points; otherwise the points with the smallest fractions are
  dropped until the tour fits), and, when some point of the time sharing is out of reach,
  the subsets of the time sharing restricted to the reachable ellipse; the best predicted
  value wins. The empty set (the straight line) is always a candidate, so a plan exists for
  every horizon.

The prediction is exact (the evaluator's bits of the legs plus hover time times the rates),
so the choice is the evaluator's. Only the model and the analysis layer are used; the
trajectory is built by :func:`uavap.solvers.baselines.tour_trajectory`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from uavap.analysis.timesharing import (
    TimeSharing,
    in_ellipse,
    max_min_lp,
    shares_of,
    time_sharing,
)
from uavap.model.channel import rates
from uavap.model.evaluation import per_user_bits
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory

#: Up to this many hover points the visit order is exact and every subset is tried.
EXACT_STOPS = 7


def path_length(start: np.ndarray, points: np.ndarray, end: np.ndarray) -> float:
    """Length of the polyline start -> points (in order) -> end."""
    nodes = np.vstack([start[None], np.asarray(points, dtype=float).reshape(-1, 2), end[None]])
    return float(np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum())


def shortest_path_order(
    start: np.ndarray, points: np.ndarray, end: np.ndarray
) -> tuple[tuple[int, ...], float]:
    """The order of ``points`` that makes start -> points -> end shortest, and its length.

    Exact (every permutation, vectorised) for up to :data:`EXACT_STOPS` points; beyond,
    nearest neighbour from the start improved by 2-opt (a local optimum).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    nodes = np.vstack([points, start[None], end[None]])
    return order_by_gaps(np.linalg.norm(nodes[:, None] - nodes[None], axis=-1))


def order_by_gaps(gaps: np.ndarray) -> tuple[tuple[int, ...], float]:
    """:func:`shortest_path_order` on a matrix of leg lengths (any metric).

    ``gaps`` is (n + 2, n + 2): rows and columns ``0..n-1`` the points, ``n`` the start,
    ``n + 1`` the end (with zones: the shortest admissible lengths).
    """
    n = gaps.shape[0] - 2
    if n == 0:
        return (), float(gaps[0, 1])
    if n <= EXACT_STOPS:
        perms = np.array(list(itertools.permutations(range(n))))
        length = gaps[n, perms[:, 0]] + gaps[perms[:, -1], n + 1]
        for i in range(n - 1):
            length = length + gaps[perms[:, i], perms[:, i + 1]]
        best = int(np.argmin(length))
        return tuple(int(i) for i in perms[best]), float(length[best])
    left = list(range(n))
    order: list[int] = []
    here = n
    while left:
        nearest = min(left, key=lambda j: float(gaps[here, j]))
        order.append(nearest)
        left.remove(nearest)
        here = nearest
    order = _two_opt(gaps, order)
    chain = [n, *order, n + 1]
    return tuple(order), float(sum(gaps[a, b] for a, b in itertools.pairwise(chain)))


def _two_opt(gaps: np.ndarray, order: list[int]) -> list[int]:
    """Reverse sub-paths while that shortens start -> points -> end (symmetric gaps)."""
    n = gaps.shape[0] - 2
    improved = True
    while improved:
        improved = False
        chain = [n, *order, n + 1]
        for i in range(1, len(chain) - 2):
            for j in range(i + 1, len(chain) - 1):
                before = gaps[chain[i - 1], chain[i]] + gaps[chain[j], chain[j + 1]]
                after = gaps[chain[i - 1], chain[j]] + gaps[chain[i], chain[j + 1]]
                if after < before * (1 - 1e-12):
                    order[i - 1 : j] = order[i - 1 : j][::-1]
                    chain = [n, *order, n + 1]
                    improved = True
    return order


@dataclass(frozen=True)
class TourPlan:
    """A fly-hover tour: where to hover, in which order, and for how long.

    Attributes
    ----------
    stops : ndarray (J, 2)
        Hover points in visiting order (may be empty: the straight line).
    hover_times : ndarray (J,)
        Hover duration at each stop.
    travel_time : float
        Flight time of the tour at V.
    value : float
        The predicted max-min value ``min_k b_k / s_k`` (the evaluator's bits of the legs
        plus the hover bits).
    source : str
        ``"time sharing"`` (the large-T support), ``"reachable time sharing"`` (restricted
        to the ellipse of the horizon) or ``"straight"``.
    dropped : int
        Points of that support not visited (out of time).
    sharing : TimeSharing
        The time sharing the stops come from.
    """

    stops: np.ndarray
    hover_times: np.ndarray
    travel_time: float
    value: float
    source: str
    dropped: int
    sharing: TimeSharing


def _legs_bits(scenario: Scenario, nodes: np.ndarray) -> np.ndarray:
    """The evaluator's bits along start -> stops -> end at V (no hovering)."""
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    moving = lengths > 0
    if not moving.any():
        return np.zeros(scenario.n_users)
    kept = np.vstack([nodes[:1], nodes[1:][moving]])
    times = np.concatenate([[0.0], np.cumsum(lengths[moving] / scenario.uav.max_speed)])
    return per_user_bits(scenario, Trajectory(times, kept))


def hover_allocation(
    scenario: Scenario, stops: np.ndarray, shares: np.ndarray
) -> tuple[np.ndarray, float, float, float] | None:
    """Best hover times at ``stops`` (visited in this order) for max-min, or None.

    Returns ``(hover_times, wait_start, wait_end, value)``: the hover time at each stop,
    the waits at the start and at the end, and the max-min value; None when the tour does
    not fit in the horizon.
    """
    stops = np.asarray(stops, dtype=float).reshape(-1, 2)
    nodes = np.vstack([scenario.start[None], stops, scenario.end[None]])
    travel = path_length(scenario.start, stops, scenario.end) / scenario.uav.max_speed
    return allocate_hovers(scenario, stops, _legs_bits(scenario, nodes), travel, shares)


def allocate_hovers(
    scenario: Scenario, stops: np.ndarray, legs_bits: np.ndarray, travel: float,
    shares: np.ndarray,
) -> tuple[np.ndarray, float, float, float] | None:
    """:func:`hover_allocation` given the bits of the flight (``legs_bits``) and its time.

    The LP of the module docstring over the spare time ``T - travel``; the flight may
    follow any route (with zones: the shortest admissible ones).
    """
    horizon = scenario.horizon
    spare = horizon - travel
    if spare < -1e-9 * max(1.0, horizon):
        return None
    spare = max(spare, 0.0)
    served = np.flatnonzero(~np.isnan(shares))
    inverse = 1.0 / shares[served]
    legs = legs_bits[served] * inverse
    if spare <= 0.0:
        return np.zeros(stops.shape[0]), 0.0, 0.0, float(np.min(legs))
    places = np.vstack([stops, scenario.start[None], scenario.end[None]])
    columns = (rates(scenario, places)[:, served] * inverse).T * spare + legs[:, None]
    solution = max_min_lp(columns)
    times = solution.mu * spare
    value = float(np.min(legs + (rates(scenario, places)[:, served] * inverse).T @ times))
    return times[:-2], float(times[-2]), float(times[-1]), value


def better_tour(
    scenario: Scenario, best: TourPlan | None, stops: np.ndarray, legs_bits: np.ndarray,
    travel: float, shares: np.ndarray, source: str, dropped: int, sharing: TimeSharing,
) -> TourPlan | None:
    """The tour through ``stops`` with its best hover times, if it beats ``best``; else ``best``.

    Waiting at the start or the end is a stop there (the trajectory drops the zero-length
    legs); stops with no hover time are kept (the tour goes through them).
    """
    found = allocate_hovers(scenario, stops, legs_bits, travel, shares)
    if found is None:
        return best
    times, wait_start, wait_end, value = found
    if best is not None and value <= best.value:
        return best
    full_stops = [scenario.start[None]] if wait_start > 0 else []
    full_times = [wait_start] if wait_start > 0 else []
    full_stops.append(stops)
    full_times.extend(times.tolist())
    if wait_end > 0:
        full_stops.append(scenario.end[None])
        full_times.append(wait_end)
    return TourPlan(np.vstack(full_stops), np.asarray(full_times, dtype=float), travel,
                    value, source, dropped, sharing)


def stop_subsets(points: np.ndarray, fractions: np.ndarray) -> list[tuple[int, ...]]:
    """Index sets of the points to try: all non-empty subsets, or a greedy chain."""
    n = points.shape[0]
    if n <= EXACT_STOPS:
        return [s for size in range(n, 0, -1) for s in itertools.combinations(range(n), size)]
    order = np.argsort(fractions, kind="stable")  # smallest fraction first
    return [tuple(sorted(int(i) for i in order[drop:])) for drop in range(n)]


def plan_time_sharing_tour(
    scenario: Scenario, sharing: TimeSharing | None = None, *, shares: str | None = None
) -> TourPlan:
    """The best fly-hover tour through (a subset of) the time-sharing hover points.

    Parameters
    ----------
    scenario : Scenario
    sharing : TimeSharing, optional
        A precomputed :func:`uavap.analysis.timesharing.time_sharing` of the scenario.
    shares : {"weight", "demand"}, optional
        Default from the scenario's objective.

    Returns
    -------
    TourPlan
        The best predicted plan over the candidates of the module docstring.
    """
    share = shares_of(scenario, shares)
    sharing = time_sharing(scenario, shares=shares) if sharing is None else sharing
    reach = scenario.uav.max_speed * scenario.horizon
    sources = [("time sharing", sharing)]
    if not in_ellipse(scenario, sharing.points).all():
        sources.append(("reachable time sharing",
                        time_sharing(scenario, shares=shares, reachable=True)))
    best: TourPlan | None = None

    def consider(stops: np.ndarray, source: str, dropped: int, ts: TimeSharing) -> None:
        nonlocal best
        travel = path_length(scenario.start, stops, scenario.end) / scenario.uav.max_speed
        nodes = np.vstack([scenario.start[None], stops, scenario.end[None]])
        best = better_tour(scenario, best, stops, _legs_bits(scenario, nodes), travel, share,
                           source, dropped, ts)

    for source, ts in sources:
        points, fractions = ts.points, ts.fractions
        for subset in stop_subsets(points, fractions):
            chosen = points[list(subset)]
            order, length = shortest_path_order(scenario.start, chosen, scenario.end)
            if length > reach * (1 + 1e-12):
                continue
            consider(chosen[list(order)], source, points.shape[0] - len(subset), ts)
    consider(np.empty((0, 2)), "straight", sharing.points.shape[0], sharing)
    assert best is not None  # the straight line always fits
    return best


__all__ = [
    "EXACT_STOPS",
    "TourPlan",
    "allocate_hovers",
    "better_tour",
    "hover_allocation",
    "order_by_gaps",
    "path_length",
    "plan_time_sharing_tour",
    "shortest_path_order",
    "stop_subsets",
]
