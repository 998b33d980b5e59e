"""The potential bound: the lens bound after subtracting a function of place and time.

For any function phi(x, t), Lipschitz in x and piecewise smooth in t, and any feasible plan
s (speed <= V), ``d/dt phi(s(t), t) = phi_t + grad phi . s' <= phi_t + V |grad phi|``; so

    int_0^T C(s) dt = phi(start, 0) - phi(end, T) + int_0^T (C(s) + d/dt phi(s, t)) dt
                   <= phi(start, 0) - phi(end, T) + int_0^T max_{x in L(t)} r(x, t) dt,

    r = C + phi_t + V |grad_x phi|,

with L(t) the lens of positions a feasible plan can hold at time t. phi = 0 gives the lens
bound; the value function of the problem (the best throughput from (x, t) to the end) gives
the optimum itself (the Hamilton-Jacobi-Bellman residual r is then <= 0 and 0 along the
optimal plan). In between, any phi gives a rigorous bound, and a phi that prices the
distance still to fly couples the instants that the lens bound treats apart.

uavap takes phi quadratic in x, with coefficients piecewise linear in t
(:class:`QuadraticPotential`); :mod:`uavap.analysis.potential_fit` chooses them by linear
programming over sampled points, and :func:`potential_bound` evaluates the bound for any
such phi rigorously: time is cut into sub-intervals (each inside one coefficient interval),
boxes tile the reachable ellipse, and a box's bound on sub-interval [t_a, t_b] is

    bound(C over the box) + max over the box of phi_t + V max |grad phi|,

where phi_t is a quadratic in x (bounded by its centre value, gradient and Hessian) and
grad phi is affine in x and in t, so its norm, convex in each, is largest at a corner of the
box at t_a or t_b: exact. A box counts for a sub-interval when it meets the disks
D(start, V t_b) and D(end, V (T - t_a)), which hold L(t) for every t in it. Boxes that set a
sub-interval's value are split (branch and bound); boxes below, for all their sub-intervals,
the residual at a feasible witness point are dropped. Everything is rounded outward.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from uavap.analysis.lens import _range_max_scatter, _range_min
from uavap.analysis.potential_boxes import (
    _CORNERS,
    _ROUND,
    N_BASIS,
    BoxPairs,
    BoxRound,
    _reach_windows,
    _time_ranges,
    concatenate_pairs,
    evaluate_boxes,
    residual,
)
from uavap.analysis.zonecells import boxes_blocked
from uavap.model.scenario import Scenario
from uavap.util import Stop, default_threads

SPLIT_SHARE = 0.5
MAX_ACROSS = 1000
#: A round's boxes are evaluated in contiguous chunks of about this many (box, sub-interval)
#: pairs (a pair's temporaries take about 740 bytes), as many chunks at a time as there are
#: threads: numpy releases the GIL inside its loops, so threads run side by side (two
#: concurrent bounds took as long as one). The chunks depend on the boxes alone, not on the
#: threads: BLAS may round a row of a matrix product differently in batches of other sizes.
CHUNK_PAIRS = 100_000
#: ... and of at most about this many (box, user) terms (the rewards' temporaries, about 200
#: bytes each: with hundreds of users a thin lens's boxes weigh more than their pairs).
CHUNK_USER_TERMS = 400_000
#: No refine round is started that is predicted to hold more pairs than this (its results
#: take about 80 bytes a pair).
MAX_PAIRS = 10_000_000


@dataclass(frozen=True)
class QuadraticPotential:
    """A potential quadratic in place, piecewise linear in time.

    ``phi(x, t) = sum_j a_j(t) f_j(u)``, ``u = (x - centre) / scale``, ``f = (u0, u1, u0^2,
    u0 u1, u1^2)``, each ``a_j`` linear between consecutive ``nodes``.

    Attributes
    ----------
    nodes : ndarray
        Increasing times from 0 to T, shape (M + 1,).
    coefficients : ndarray
        ``a_j`` at the nodes, shape (M + 1, 5).
    centre : ndarray
        Shape (2,).
    scale : float
    """

    nodes: np.ndarray
    coefficients: np.ndarray
    centre: np.ndarray
    scale: float

    def __post_init__(self) -> None:
        nodes = np.asarray(self.nodes, dtype=float)
        coefficients = np.asarray(self.coefficients, dtype=float)
        if nodes.ndim != 1 or nodes.size < 2 or np.any(np.diff(nodes) <= 0):
            raise ValueError("nodes must be at least two increasing times")
        if coefficients.shape != (nodes.size, N_BASIS):
            raise ValueError(f"coefficients must have shape ({nodes.size}, {N_BASIS}), "
                             f"got {coefficients.shape}")
        if not np.all(np.isfinite(coefficients)):
            raise ValueError("coefficients must be finite")
        if not (self.scale > 0 and math.isfinite(self.scale)):
            raise ValueError(f"scale must be positive and finite, got {self.scale}")
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "coefficients", coefficients)
        object.__setattr__(self, "centre", np.asarray(self.centre, dtype=float).reshape(2))

    @classmethod
    def zero(cls, scenario: Scenario, n_intervals: int = 1) -> QuadraticPotential:
        """The zero potential (its bound is a lens bound)."""
        centre, scale = frame(scenario)
        nodes = np.linspace(0.0, scenario.horizon, n_intervals + 1)
        return cls(nodes, np.zeros((n_intervals + 1, N_BASIS)), centre, scale)

    def basis(self, points: np.ndarray) -> np.ndarray:
        """``f_j`` at ``points`` (P, 2): (P, 5)."""
        u = (np.asarray(points, dtype=float) - self.centre) / self.scale
        return np.stack([u[:, 0], u[:, 1], u[:, 0] ** 2, u[:, 0] * u[:, 1], u[:, 1] ** 2], 1)

    def basis_gradient(self, points: np.ndarray) -> np.ndarray:
        """``grad_x f_j`` at ``points`` (P, 2): (P, 5, 2)."""
        u = (np.asarray(points, dtype=float) - self.centre) / self.scale
        out = np.zeros((u.shape[0], N_BASIS, 2))
        out[:, 0, 0] = 1.0
        out[:, 1, 1] = 1.0
        out[:, 2, 0] = 2.0 * u[:, 0]
        out[:, 3, 0] = u[:, 1]
        out[:, 3, 1] = u[:, 0]
        out[:, 4, 1] = 2.0 * u[:, 1]
        return out / self.scale

    def at(self, t: float) -> np.ndarray:
        """The coefficients at time t: (5,)."""
        return np.array([np.interp(t, self.nodes, self.coefficients[:, j])
                         for j in range(N_BASIS)])

    def value(self, points: np.ndarray, t: float) -> np.ndarray:
        """The potential at ``points`` (P, 2) and time t: (P,)."""
        return self.basis(np.asarray(points, dtype=float).reshape(-1, 2)) @ self.at(t)

    def boundary_term(self, scenario: Scenario) -> float:
        """``phi(start, 0) - phi(end, T)``, rounded up."""
        first = self.basis(np.asarray(scenario.start, dtype=float)[None])[0] * \
            self.coefficients[0]
        last = self.basis(np.asarray(scenario.end, dtype=float)[None])[0] * \
            self.coefficients[-1]
        terms = np.concatenate([first, -last])
        return float(terms.sum() + 4 * _ROUND * np.abs(terms).sum())


def frame(scenario: Scenario) -> tuple[np.ndarray, float]:
    """The centre and scale of the potential's coordinates.

    The ellipse's centre and its semi-major axis ``V T / 2`` (u is of order 1 where a plan
    can be).
    """
    centre = (np.asarray(scenario.start, float) + np.asarray(scenario.end, float)) / 2.0
    scale = max(scenario.uav.max_speed * scenario.horizon / 2.0, 1e-9)
    return centre, scale


def sub_intervals(nodes: np.ndarray, per_interval: int) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """Each coefficient interval cut into ``per_interval`` equal parts.

    Returns the parts' starts and ends, and the coefficient interval each lies in.
    """
    m = nodes.size - 1
    frac = np.arange(per_interval + 1) / per_interval
    edges = nodes[:-1, None] + (nodes[1:] - nodes[:-1])[:, None] * frac[None]
    t_a, t_b = edges[:, :-1].ravel(), edges[:, 1:].ravel()
    t_b = np.concatenate([t_a[1:], nodes[-1:]])  # shared edges, exactly
    return t_a, t_b, np.repeat(np.arange(m), per_interval)


@dataclass(frozen=True)
class PotentialBound:
    """A rigorous bound from :func:`potential_bound`.

    Attributes
    ----------
    value : float
        The bound.
    lower : float
        The same integral with every sub-interval's value replaced by the residual at a
        feasible witness point: what refining the boxes forever could at best reach.
    boundary : float
        ``phi(start, 0) - phi(end, T)``.
    per_interval : ndarray
        Each sub-interval's bound of ``max r``.
    t_a, t_b : ndarray
        The sub-intervals.
    rounds : int
        Refine rounds done.
    boxes : int
        Boxes at the end (the last round's, dropped ones included).
    witness : ndarray
        Per sub-interval, a feasible point with the largest residual found, (n, 2).
    setters : ndarray
        Per sub-interval, the centre of the box that sets its value, (n, 2) (NaN where a
        witness or a dropped box does).
    time_s : float
    """

    value: float
    lower: float
    boundary: float
    per_interval: np.ndarray
    t_a: np.ndarray
    t_b: np.ndarray
    rounds: int
    boxes: int
    witness: np.ndarray
    setters: np.ndarray
    time_s: float


def lens_boundary_points(scenario: Scenario, radius_start: np.ndarray,
                         radius_end: np.ndarray, per_arc: int) -> tuple[np.ndarray, np.ndarray]:
    """Points on the boundary of each ``D(start, radius_start) ∩ D(end, radius_end)``.

    ``per_arc`` (at most) on each of the two arcs, evenly, just inside both disks; returns
    the points and the index of the lens each lies on.
    """
    start, end = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
    angles = np.linspace(0.0, 2.0 * math.pi, 8 * per_arc, endpoint=False)
    unit = np.stack([np.cos(angles), np.sin(angles)], 1)
    points, owner = [], []
    for i, (ra, rb) in enumerate(zip(radius_start, radius_end, strict=True)):
        for centre, radius, other, other_radius in ((start, ra, end, rb), (end, rb, start, ra)):
            q = centre + radius * (1 - 1e-9) * unit
            q = q[np.linalg.norm(q - other, axis=1) <= other_radius * (1 - 1e-9)]
            if q.shape[0] > per_arc:
                q = q[np.linspace(0, q.shape[0] - 1, per_arc).astype(int)]
            points.append(q)
            owner.append(np.full(q.shape[0], i))
    return np.concatenate(points), np.concatenate(owner)


def _initial_boxes(scenario: Scenario, target_boxes: int) -> tuple[np.ndarray, float]:
    """Square boxes tiling the reachable ellipse (those of its bounding box that meet it)."""
    start, end = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
    reach = scenario.uav.max_speed * scenario.horizon
    centre = (start + end) / 2.0
    semi = reach / 2.0
    area = math.pi * semi * math.sqrt(max(semi**2 - (np.linalg.norm(end - start) / 2) ** 2,
                                          1e-12))
    # At most MAX_ACROSS boxes across the bounding square: a thin ellipse (T near T_min)
    # would otherwise ask for boxes of its width across its whole length.
    side = max(math.sqrt(area / max(target_boxes, 1)), 2 * semi / MAX_ACROSS, 1e-9)
    n = math.ceil(2 * semi / side) + 1
    offs = (np.arange(n) - (n - 1) / 2.0) * side
    xs, ys = np.meshgrid(centre[0] + offs, centre[1] + offs, indexing="ij")
    centres = np.stack([xs.ravel(), ys.ravel()], 1)
    half = side / 2.0
    gap_s = np.maximum(np.abs(centres - start) - half, 0.0)
    gap_e = np.maximum(np.abs(centres - end) - half, 0.0)
    keep = (np.hypot(gap_s[:, 0], gap_s[:, 1]) + np.hypot(gap_e[:, 0], gap_e[:, 1])
            ) * (1 - 1e-12) <= reach
    return centres[keep], half


def potential_bound(scenario: Scenario, potential: QuadraticPotential, *,
                    per_interval: int = 4, slots: int = 8, target_boxes: int = 4000,
                    refine_rounds: int = 12, max_boxes: int = 400_000,
                    max_pairs: int = MAX_PAIRS,
                    deadline: float | None = None, rtol: float = 1e-5,
                    workers: int | None = None, stop: Stop | None = None,
                    enough: Callable[[float], bool] | None = None) -> PotentialBound:
    """The rigorous bound of the module docstring for ``potential``.

    Parameters
    ----------
    scenario : Scenario
        Its user weights are the rate weights (additive objectives: pass the scenario with
        the objective's weights).
    potential : QuadraticPotential
    per_interval : int
        Sub-intervals per coefficient interval: a box is bounded once per sub-interval.
    slots : int
        Time slots per sub-interval: a box's bound counts only in the slots during which
        the box can hold the plan (its distances to the start and the end say when), and
        the integral takes each slot's largest.
    target_boxes : int
        About how many boxes tile the reachable ellipse at first.
    refine_rounds : int
        At most this many rounds of splitting the boxes that set a slot's value.
    max_boxes : int
        No round is started that could bring the live boxes above this.
    max_pairs : int
        Nor one predicted (from this round's growth) to hold more (box, sub-interval) pairs.
    deadline : float, optional
        ``time.perf_counter()`` after which no round is started; nor one predicted to end
        after it (this round's time, scaled by the growth of the boxes).
    rtol : float
        Stop refining once ``(value - lower) / |value|`` is below this.
    workers : int, optional
        Threads a round's chunks of boxes are bounded on (default
        :func:`uavap.util.default_threads`). The value does not depend on it.
    stop : threading.Event, optional
        Once set, no further round is started.
    enough : callable, optional
        ``enough(value)`` true: the bound is good enough (say, it meets a tolerance), no
        further round is started.

    Returns
    -------
    PotentialBound
        Its ``per_interval``, ``t_a``, ``t_b``, ``witness`` and ``setters`` are per slot.
    """
    started = time.perf_counter()
    nodes = potential.nodes
    if nodes[0] != 0.0 or not math.isclose(nodes[-1], scenario.horizon, rel_tol=1e-12):
        raise ValueError(f"potential nodes must run from 0 to the horizon {scenario.horizon}, "
                         f"got {nodes[0]} .. {nodes[-1]}")
    s_a, s_b, slot_piece = sub_intervals(potential.nodes, per_interval * slots)
    n_slots = s_a.size
    t_a, t_b = s_a[::slots], s_b[slots - 1 :: slots]
    piece = slot_piece[::slots]
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    start, end = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
    boundary = potential.boundary_term(scenario)
    centres, side_half = _initial_boxes(scenario, target_boxes)
    half = np.full(centres.shape[0], side_half)
    blocked = boxes_blocked(scenario, centres - half[:, None], centres + half[:, None])
    centres, half = centres[~blocked], half[~blocked]
    coef = potential.coefficients
    rate = (coef[1:] - coef[:-1]) / np.diff(potential.nodes)[:, None]  # (M, 5)
    lower = np.full(n_slots, -np.inf)
    witness = np.full((n_slots, 2), np.nan)
    dead_max = np.full(n_slots, -np.inf)
    # The start and the end are witnesses while they are reachable.
    mid = (s_a + s_b) / 2.0
    for point, ok in ((start, np.linalg.norm(end - start) <= speed * (horizon - mid)),
                      (end, np.linalg.norm(end - start) <= speed * mid)):
        r = residual(scenario, potential, np.tile(point, (n_slots, 1)), mid, slot_piece)
        better = ok & (r > lower)
        lower[better], witness[better] = r[better], point
    # And points on the boundary of L(t) at each slot's middle, where r often peaks.
    arc, arc_slot = lens_boundary_points(scenario, speed * mid, speed * (horizon - mid), 24)
    if arc.size:
        r = residual(scenario, potential, arc, mid[arc_slot], slot_piece[arc_slot])
        blocked_arc = boxes_blocked(scenario, arc, arc)
        r = np.where(blocked_arc, -np.inf, r)
        best = np.full(n_slots, -np.inf)
        np.maximum.at(best, arc_slot, r)
        better = best > lower
        order = np.lexsort((r, arc_slot))
        tops = np.searchsorted(arc_slot[order], np.arange(n_slots), side="right") - 1
        sel = better & (tops >= 0)
        witness[sel] = arc[order[tops[sel]]]
        lower = np.maximum(lower, best)
    setting = BoxRound(scenario, potential, rate, piece, t_a, t_b, s_a, s_b, slots)
    workers = default_threads() if workers is None else max(int(workers), 1)
    rounds = 0
    round_started = time.perf_counter()
    while True:
        chunks = _evaluate_chunks(setting, centres, half, workers)
        box, lo_slot, hi_slot, pair_bound = chunks.box, chunks.lo_slot, chunks.hi_slot, chunks.bound
        if chunks.witness_box.size:
            wb, w_first, w_last, r = (chunks.witness_box, chunks.witness_first,
                                      chunks.witness_last, chunks.witness_value)
            best = _range_max_scatter(n_slots, w_first, w_last, r)
            better = best > lower
            if better.any():
                attains = np.nonzero(r >= _range_min(best, w_first, w_last))[0]
                attains = attains[np.argsort(r[attains])]
                for a in attains:  # the last written (the largest) wins
                    span = slice(w_first[a], w_last[a] + 1)
                    witness[span] = np.where(better[span, None], centres[wb[a]],
                                             witness[span])
                lower = np.maximum(lower, best)
        box_max = _range_max_scatter(n_slots, lo_slot, hi_slot, pair_bound)
        upper = np.maximum(np.maximum(box_max, dead_max), lower)
        value_now = _integral(boundary, s_a, s_b, upper)
        lower_now = _integral(boundary, s_a, s_b, lower)
        live_pair = pair_bound > _range_min(lower, lo_slot, hi_slot)
        live_box = np.zeros(centres.shape[0], dtype=bool)
        live_box[box[live_pair]] = True
        dead_pairs = ~live_box[box]
        if dead_pairs.any():  # never above the witnesses' values; kept to be safe
            dead_max = np.maximum(dead_max, _range_max_scatter(
                n_slots, lo_slot[dead_pairs], hi_slot[dead_pairs], pair_bound[dead_pairs]))
        gap = value_now - lower_now
        if (rounds >= refine_rounds or gap <= rtol * max(abs(value_now), 1e-300)
                or 4 * int(live_box.sum()) > max_boxes
                or (enough is not None and math.isfinite(value_now) and enough(value_now))):
            break
        # Split the live boxes that come within half the gap of some slot's value.
        target = np.where(np.isfinite(lower), upper - SPLIT_SHARE * (upper - lower), upper)
        decides = live_pair & (pair_bound >= _range_min(target, lo_slot, hi_slot))
        split = np.zeros(centres.shape[0], dtype=bool)
        split[box[decides]] = True
        keep = live_box & ~split
        # The next round's work grows with its boxes: predicted from this round's.
        growth = (int(keep.sum()) + 4 * int(split.sum())) / max(centres.shape[0], 1)
        now = time.perf_counter()
        if deadline is not None and now + (now - round_started) * growth > deadline:
            break
        if box.size * growth > max_pairs or (stop is not None and stop.is_set()):
            break
        child_c = (centres[split, None, :] + (half[split, None, None] / 2.0) * _CORNERS
                   ).reshape(-1, 2)
        child_h = np.repeat(half[split] / 2.0, 4)
        ok = ~boxes_blocked(scenario, child_c - child_h[:, None], child_c + child_h[:, None])
        centres = np.concatenate([centres[keep], child_c[ok]])
        half = np.concatenate([half[keep], child_h[ok]])
        rounds += 1
        round_started = time.perf_counter()
    setters = np.full((n_slots, 2), np.nan)
    # The box of each slot's largest bound: among the pairs that reach the smallest slot
    # maximum of their range, the last written (in increasing order) wins.
    cand = np.nonzero(pair_bound >= _range_min(box_max, lo_slot, hi_slot))[0]
    cand = cand[np.argsort(pair_bound[cand])]
    hit = np.full(n_slots, -1)
    for lo_s, hi_s, b in zip(lo_slot[cand], hi_slot[cand], box[cand], strict=True):
        if hi_s >= lo_s:
            hit[lo_s : hi_s + 1] = b
    setters[hit >= 0] = centres[hit[hit >= 0]]
    if not np.all(np.isfinite(upper)):  # a slot no box counts for: claim nothing
        value_now = math.inf
    return PotentialBound(
        value=value_now, lower=lower_now, boundary=boundary, per_interval=upper, t_a=s_a,
        t_b=s_b, rounds=rounds, boxes=int(centres.shape[0]), witness=witness,
        setters=setters, time_s=time.perf_counter() - started)


def _evaluate_chunks(setting: BoxRound, centres: np.ndarray, half: np.ndarray,
                     workers: int) -> BoxPairs:
    """:func:`evaluate_boxes` on contiguous chunks (CHUNK_PAIRS, CHUNK_USER_TERMS)."""
    t_in, t_out = _reach_windows(setting.scenario, centres, half)
    first, last = _time_ranges(t_in, t_out, setting.t_a, setting.t_b)
    # A box's weight in pair units: its pairs, and its users' terms.
    weight = (np.maximum(last - first + 1, 0)
              + setting.scenario.n_users * CHUNK_PAIRS / CHUNK_USER_TERMS)
    pairs = np.cumsum(weight)
    total = float(pairs[-1]) if pairs.size else 0.0
    n_chunks = max(1, math.ceil(total / CHUNK_PAIRS))
    cuts = np.unique(np.r_[0, np.searchsorted(pairs, np.arange(1, n_chunks) * total / n_chunks),
                           centres.shape[0]])
    parts = [(centres[a:b], half[a:b]) for a, b in itertools.pairwise(cuts)]
    if not parts:  # no boxes
        return evaluate_boxes(setting, centres, half)
    if len(parts) == 1 or workers == 1:
        chunks = [evaluate_boxes(setting, *part) for part in parts]
    else:
        with ThreadPoolExecutor(min(workers, len(parts)),
                                thread_name_prefix="uavap-potential") as pool:
            chunks = list(pool.map(lambda part: evaluate_boxes(setting, *part), parts))
    return concatenate_pairs(chunks, [c.shape[0] for c, _ in parts])


def _integral(boundary: float, t_a: np.ndarray, t_b: np.ndarray, values: np.ndarray) -> float:
    """``boundary + sum (t_b - t_a) values``, rounded up (infinite where a value is)."""
    terms = (t_b - t_a) * values
    total = boundary + float(terms.sum())
    if not math.isfinite(total):  # a slot with no witness: the lower sum is -inf, not nan
        return total
    return total + 4 * _ROUND * (abs(boundary) + float(np.abs(terms).sum()))


__all__ = [
    "PotentialBound",
    "QuadraticPotential",
    "frame",
    "lens_boundary_points",
    "potential_bound",
    "residual",
    "sub_intervals",
]
