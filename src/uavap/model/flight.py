"""A plan as flight software sees it: headings, cumulative data, and fewer waypoints.

- :func:`compass_headings`: the heading of each segment in degrees clockwise from north
  (x is east, y is north), None on hover segments;
- :func:`cumulative_bits`: every user's bits (bit/Hz) from t = 0 to each waypoint, with the
  evaluator's own quadrature (so the last row is ``per_user_bits``);
- :func:`simplify` and :func:`simplify_for_loss`: Douglas-Peucker in space-time. A waypoint
  is dropped when the simplified plan, flown at constant speed between the kept waypoints
  at their original times, is within a distance of the original at every time (the
  synchronised Euclidean distance: a turn and a change of speed both count). A simplified
  leg is a chord of the original path flown in the same time, so it never breaks the speed
  limit, and the end points and the horizon are kept. :func:`simplify_for_loss` picks the
  largest tolerance whose evaluated throughput is within a stated fraction of the
  original's and reports the loss.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from uavap.model.channel import rates
from uavap.model.evaluation import (
    GAUSS_ORDER,
    PIECES_PER_ALTITUDE,
    quadrature_nodes,
    throughput,
)
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory

#: Segments shorter than this fraction of the altitude have no heading.
HOVER_FRACTION = 1e-9
#: Segments no longer than this fraction of the altitude are hovering (a loiter in a plan):
#: an NLP's hover arc moves by ~1e-13 altitudes per segment, its speed ramps by far more.
STILL_FRACTION = 1e-6


def compass_headings(scenario: Scenario, trajectory: Trajectory) -> list[float | None]:
    """Heading of each segment in degrees in [0, 360), clockwise from north (+y); None hovering."""
    steps = trajectory.steps
    lengths = trajectory.step_lengths
    still = lengths <= HOVER_FRACTION * scenario.uav.altitude
    degrees = np.degrees(np.arctan2(steps[:, 0], steps[:, 1])) % 360.0
    return [None if s else float(d) for s, d in zip(still, degrees, strict=True)]


def cumulative_bits(scenario: Scenario, trajectory: Trajectory) -> np.ndarray:
    """Every user's bits (bit/Hz) from t = 0 to each waypoint time, shape (n+1, K).

    The same quadrature as :func:`uavap.model.per_user_bits`, summed per segment, so the last
    row equals it to rounding.
    """
    points, weights = quadrature_nodes(scenario, trajectory)
    piece = scenario.uav.altitude / PIECES_PER_ALTITUDE
    pieces = np.maximum(1, np.ceil(trajectory.step_lengths / piece)).astype(np.int64)
    per_node = weights[:, None] * rates(scenario, points)
    starts = np.concatenate([[0], np.cumsum(pieces * GAUSS_ORDER)[:-1]])
    per_segment = np.add.reduceat(per_node, starts, axis=0)
    return np.vstack([np.zeros(scenario.n_users), np.cumsum(per_segment, axis=0)])


def _deviation(times: np.ndarray, points: np.ndarray, lo: int, hi: int) -> tuple[float, int]:
    """Largest distance of waypoints lo < i < hi from the chord lo -> hi flown in time."""
    if hi - lo < 2:
        return 0.0, lo
    frac = (times[lo + 1:hi] - times[lo]) / (times[hi] - times[lo])
    chord = points[lo] + frac[:, None] * (points[hi] - points[lo])
    dist = np.hypot(*(points[lo + 1:hi] - chord).T)
    k = int(np.argmax(dist))
    return float(dist[k]), lo + 1 + k


def still_segments(scenario: Scenario, trajectory: Trajectory) -> np.ndarray:
    """Which segments hover (no longer than ``STILL_FRACTION`` altitudes), shape (n,)."""
    return trajectory.step_lengths <= STILL_FRACTION * scenario.uav.altitude


def hover_anchors(still: np.ndarray) -> np.ndarray:
    """Waypoint indices where a run of hovering segments starts or ends."""
    edges = np.diff(np.concatenate([[False], still, [False]]).astype(np.int8))
    return np.flatnonzero(edges != 0)


def simplify_indices(trajectory: Trajectory, tolerance: float,
                     keep: np.ndarray | tuple[int, ...] = ()) -> np.ndarray:
    """The indices of the waypoints :func:`simplify` keeps (sorted; ``keep`` always kept)."""
    times, points = trajectory.times, trajectory.waypoints
    kept = np.zeros(times.size, dtype=bool)
    kept[[0, -1]] = True
    kept[np.asarray(keep, dtype=np.int64)] = True
    anchors = np.flatnonzero(kept)
    stack = list(itertools.pairwise(anchors.tolist()))
    while stack:
        lo, hi = stack.pop()
        dist, k = _deviation(times, points, lo, hi)
        if dist > tolerance:
            kept[k] = True
            stack.extend([(lo, k), (k, hi)])
    return np.flatnonzero(kept)


def simplify(trajectory: Trajectory, tolerance: float,
             keep: np.ndarray | tuple[int, ...] = ()) -> Trajectory:
    """Keep the waypoints needed to stay within ``tolerance`` of the plan at every time.

    Douglas-Peucker on the synchronised Euclidean distance: between two kept waypoints the
    simplified plan flies straight at constant speed, and every dropped waypoint is within
    ``tolerance`` of where the simplified plan is at its time. Both plans are linear in time
    between the original waypoints, so that bound holds at every time. The first and last
    waypoints, and those listed in ``keep``, are always kept.
    """
    index = simplify_indices(trajectory, tolerance, keep)
    return Trajectory(trajectory.times[index], trajectory.waypoints[index])


@dataclass(frozen=True)
class Simplification:
    """A simplified plan and what it cost.

    Attributes
    ----------
    trajectory : Trajectory
        The simplified plan (a subset of the waypoints at their original times).
    tolerance : float
        The largest distance from the original plan at any time (scenario length units).
    n_before, n_after : int
        Waypoints before and after.
    throughput_before, throughput_after : float
        The evaluator's throughput (bit/Hz) of both plans.
    loss : float
        ``(throughput_before - throughput_after) / throughput_before`` (negative: a gain).
    max_loss : float
        The loss it was allowed.
    hovers : tuple of bool
        Per segment of ``trajectory``: True where the original plan hovers all along it.
    """

    trajectory: Trajectory
    tolerance: float
    n_before: int
    n_after: int
    throughput_before: float
    throughput_after: float
    loss: float
    max_loss: float
    hovers: tuple[bool, ...] = ()

    def summary(self) -> str:
        """One line for humans."""
        return (f"{self.n_before} -> {self.n_after} waypoints (tolerance {self.tolerance:.3g}), "
                f"throughput loss {100 * self.loss:.4f} % (allowed {100 * self.max_loss:g} %)")


def simplify_for_loss(scenario: Scenario, trajectory: Trajectory, max_loss: float = 1e-3,
                      *, iterations: int = 40) -> Simplification:
    """The coarsest :func:`simplify` whose throughput loss is at most ``max_loss``.

    Bisection (on a log scale, from ``1e-9`` altitudes to the size of the flight) for the
    largest tolerance whose simplified plan, scored by the evaluator on ``scenario``, loses
    at most the fraction ``max_loss`` of the plan's throughput. The ends of every hover arc
    are kept (so a hover stays a hover at its point, a loiter in a flight plan). Only
    candidates that meet the bound are returned, so the reported loss is within it.
    """
    if not (math.isfinite(max_loss) and 0 <= max_loss < 1):
        raise ValueError(f"max_loss must be in [0, 1), got {max_loss!r}")
    before = throughput(scenario, trajectory)

    def loss_of(plan: Trajectory) -> tuple[float, float]:
        after = throughput(scenario, plan)
        return after, (before - after) / abs(before) if before else 0.0

    h = scenario.uav.altitude
    still = still_segments(scenario, trajectory)
    anchors = hover_anchors(still)

    def candidate(tolerance: float) -> tuple[np.ndarray, Trajectory]:
        index = simplify_indices(trajectory, tolerance, anchors)
        return index, Trajectory(trajectory.times[index], trajectory.waypoints[index])

    lo = HOVER_FRACTION * h
    best_index, best = candidate(lo)
    best_after, best_loss = loss_of(best)
    best_tol = lo
    if best_loss > max_loss:  # only exactly redundant points dropped and still too lossy
        best_index, best, best_tol = np.arange(trajectory.times.size), trajectory, 0.0
        best_after, best_loss = before, 0.0
    extent = float(np.ptp(trajectory.waypoints, axis=0).max()) + h
    hi = max(extent, lo)
    a, b = math.log(lo), math.log(hi)
    for _ in range(iterations):
        mid = 0.5 * (a + b)
        index, plan = candidate(math.exp(mid))
        after, loss = loss_of(plan)
        if loss <= max_loss:
            a = mid
            if plan.n_segments <= best.n_segments:
                best_index, best, best_tol = index, plan, math.exp(mid)
                best_after, best_loss = after, loss
        else:
            b = mid
        if b - a < 1e-3:
            break
    hovers = tuple(bool(still[i:j].all()) for i, j in itertools.pairwise(best_index))
    return Simplification(best, best_tol, trajectory.times.size, best.times.size, before,
                          best_after, best_loss, max_loss, hovers)


__all__ = [
    "HOVER_FRACTION",
    "STILL_FRACTION",
    "Simplification",
    "compass_headings",
    "cumulative_bits",
    "hover_anchors",
    "simplify",
    "simplify_for_loss",
    "simplify_indices",
    "still_segments",
]
