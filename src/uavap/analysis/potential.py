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

import math
import time
from dataclasses import dataclass

import numpy as np

from uavap.analysis.cellbound import _cell_bounds
from uavap.analysis.lens import _range_max_scatter, _range_min
from uavap.analysis.taylor import centre_terms, curvature_terms
from uavap.analysis.zonecells import boxes_blocked
from uavap.model.channel import sum_rate
from uavap.model.scenario import Scenario

N_BASIS = 5  # u, v, u^2, u v, v^2 of the scaled coordinates
_ROUND = 1e-10
SPLIT_SHARE = 0.5
MAX_ACROSS = 1000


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


def _reach_windows(scenario: Scenario, centres: np.ndarray, half: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """When each box can hold the plan: ``[d(box, start) / V, T - d(box, end) / V]``.

    Widened against rounding, so a box is never left out of a time it can be reached at.
    """
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    d_s, d_e = (np.hypot(*np.maximum(np.abs(centres - np.asarray(p, float))
                                     - half[:, None], 0.0).T)
                for p in (scenario.start, scenario.end))
    return (d_s * (1 - 1e-12) / speed - 1e-12,
            horizon - d_e * (1 - 1e-12) / speed + 1e-12)


def _time_ranges(t_in: np.ndarray, t_out: np.ndarray, t_a: np.ndarray, t_b: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """First and last sub-interval [t_a, t_b] meeting each window (first > last: none)."""
    first = np.searchsorted(t_b, t_in, side="left")
    last = np.searchsorted(t_a, t_out, side="right") - 1
    return first, last


def _pairs(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All (box, sub-interval) pairs with ``first[box] <= k <= last[box]``."""
    count = np.maximum(last - first + 1, 0)
    box = np.repeat(np.arange(first.size), count)
    start = np.repeat(first - np.cumsum(count) + count, count)
    k = np.arange(box.size) + start
    return box, k


def _gradient(potential: QuadraticPotential, points: np.ndarray, coef: np.ndarray
              ) -> np.ndarray:
    """``grad_x (coef . f)`` at ``points`` (n, ..., 2), coefficients ``coef`` (n, 5)."""
    u = (points - potential.centre) / potential.scale
    c = coef.reshape(coef.shape[:1] + (1,) * (u.ndim - 2) + (N_BASIS,))
    gx = c[..., 0] + 2.0 * c[..., 2] * u[..., 0] + c[..., 3] * u[..., 1]
    gy = c[..., 1] + c[..., 3] * u[..., 0] + 2.0 * c[..., 4] * u[..., 1]
    return np.stack([gx, gy], -1) / potential.scale


def _hessian(potential: QuadraticPotential, coef: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (constant) Hessian of ``coef . f`` per row of ``coef``: (H11, H12, H22)."""
    s2 = potential.scale**2
    return 2.0 * coef[:, 2] / s2, coef[:, 3] / s2, 2.0 * coef[:, 4] / s2


def _gradient_norm_max(potential: QuadraticPotential, corners: np.ndarray,
                       coef: np.ndarray) -> np.ndarray:
    """The largest ``|grad phi|`` over corners (n, 4, 2), coefficients ``coef`` (n, 5)."""
    grad = _gradient(potential, corners, coef)
    return np.hypot(grad[..., 0], grad[..., 1]).max(axis=1)


def _gradient_norm_rate(potential: QuadraticPotential, points: np.ndarray,
                        piece: np.ndarray, t: np.ndarray) -> np.ndarray:
    """How fast ``|grad phi|`` changes in time, at ``points`` and times ``t``.

    ``|n . d/dt grad phi|`` with n the unit gradient (``|d/dt grad phi|`` where the gradient
    vanishes); ``t`` lies in the coefficient intervals ``piece``.
    """
    nodes, coef = potential.nodes, potential.coefficients
    rate = (coef[piece + 1] - coef[piece]) / (nodes[piece + 1] - nodes[piece])[:, None]
    basis = potential.basis_gradient(points)
    grad = np.einsum("nj,nji->ni", _coef_at(potential, piece, t), basis)
    grad_rate = np.einsum("nj,nji->ni", rate, basis)
    norm = np.hypot(grad[:, 0], grad[:, 1])
    along = np.abs(np.einsum("ni,ni->n", grad, grad_rate)) / np.maximum(norm, 1e-300)
    return np.where(norm > 0, along, np.hypot(grad_rate[:, 0], grad_rate[:, 1]))


def _quadratic_max(potential: QuadraticPotential, centres: np.ndarray, half: np.ndarray,
                   rate: np.ndarray) -> np.ndarray:
    """Upper bounds of ``rate . f(x)`` over the boxes (``rate`` (n, 5) per box).

    Centre value + half (|q_x| + |q_y|) + half^2 (max(H11, 0) + 2 |H12| + max(H22, 0)) / 2:
    the quadratic's exact expansion with each term bounded over the box.
    """
    value = np.einsum("nj,nj->n", rate, potential.basis(centres))
    qx, qy = _gradient(potential, centres, rate).T
    h11, h12, h22 = _hessian(potential, rate)
    curv = np.maximum(h11, 0.0) + 2.0 * np.abs(h12) + np.maximum(h22, 0.0)
    out = value + half * (np.abs(qx) + np.abs(qy)) + half**2 * curv / 2.0
    scale = np.abs(value) + half * (np.abs(qx) + np.abs(qy)) + half**2 * curv
    return out + _ROUND * scale


def residual(scenario: Scenario, potential: QuadraticPotential, points: np.ndarray,
             times: np.ndarray, interval: np.ndarray, c_values: np.ndarray | None = None
             ) -> np.ndarray:
    """The residual ``C + phi_t + V |grad phi|``.

    At ``points`` (n, 2) and ``times`` (n,) in coefficient intervals ``interval`` (n,)
    (``phi_t`` is the slope on that interval).
    """
    nodes, coef = potential.nodes, potential.coefficients
    width = nodes[interval + 1] - nodes[interval]
    rate = (coef[interval + 1] - coef[interval]) / width[:, None]
    lam = ((times - nodes[interval]) / width)[:, None]
    at = (1.0 - lam) * coef[interval] + lam * coef[interval + 1]
    f = potential.basis(points)
    grad = np.einsum("nj,nji->ni", at, potential.basis_gradient(points))
    c = sum_rate(scenario, points) if c_values is None else c_values
    return c + np.einsum("nj,nj->n", rate, f) + scenario.uav.max_speed * np.hypot(
        grad[:, 0], grad[:, 1])


def _taylor_pair_bound(scenario: Scenario, potential: QuadraticPotential,
                       centres: np.ndarray, half: np.ndarray, rate: np.ndarray,
                       coef: np.ndarray, value_c: np.ndarray, grad_c: np.ndarray,
                       curv_c: np.ndarray,
                       lens_terms: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         np.ndarray] | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Second-order bound of r over each box at one time (coefficients ``coef`` (n, 5)).

    Over the disk of radius rho around the centre: ``r(c) + |grad r(c)| rho + max(M, 0)
    rho^2 / 2`` with M = (bound of C's largest Hessian eigenvalue) + (phi_t's) + V
    ``sigma(A)^2 / min |grad phi|``, A the (constant) Hessian of phi: the Hessian of
    ``|g0 + A d|`` is ``A (I - n n^T) A / |g|``. Infinite where grad phi may vanish.
    ``value_c``, ``grad_c``, ``curv_c``: C, grad C and the curvature bound at the centres.

    ``lens_terms`` ``(mu, nu, slack_start, slack_end, direction)``: the bound of
    ``r + mu (V t - |x - start|) + nu (V (T - t) - |x - end|)`` instead, with mu, nu >= 0,
    the slacks ``V t - |c - start|`` and ``V (T - t) - |c - end|`` at this time, and the
    gradient of ``mu |x - start| + nu |x - end|`` at c: >= r wherever x is in L(t), and
    flatter where r rises out of the lens (the terms are concave: no curvature added).
    Returns the bound and grad r at the centres.
    """
    speed = scenario.uav.max_speed
    rho = half * math.sqrt(2.0) * (1 + 1e-12)
    q_val = np.einsum("nj,nj->n", rate, potential.basis(centres))
    q_grad = _gradient(potential, centres, rate)
    g = _gradient(potential, centres, coef)
    a11, a12, a22 = _hessian(potential, coef)
    sigma = np.abs((a11 + a22) / 2.0) + np.hypot((a11 - a22) / 2.0, a12)
    h11, h12, h22 = _hessian(potential, rate)
    lam_q = (h11 + h22) / 2.0 + np.hypot((h11 - h22) / 2.0, h12)
    g_norm = np.hypot(g[:, 0], g[:, 1])
    g_min = g_norm - sigma * rho
    unit = g / np.maximum(g_norm, 1e-300)[:, None]
    a_unit = np.stack([a11 * unit[:, 0] + a12 * unit[:, 1], a12 * unit[:, 0] + a22 * unit[:, 1]],
                      1)
    grad_r = grad_c + q_grad + speed * a_unit
    value = value_c + q_val + speed * g_norm
    grad_plain = grad_r
    extra = 0.0
    if lens_terms is not None:
        mu, nu, slack_start, slack_end, direction = lens_terms
        value = value + mu * slack_start + nu * slack_end
        grad_r = grad_r - direction
        extra = mu * np.abs(slack_start) + nu * np.abs(slack_end)
    with np.errstate(divide="ignore", invalid="ignore"):
        norm_curv = np.where(g_min > 0, speed * sigma**2 / g_min, np.inf)
    curvature = np.maximum(curv_c + lam_q + norm_curv, 0.0)
    bound = value + np.hypot(grad_r[:, 0], grad_r[:, 1]) * rho + curvature * rho**2 / 2.0
    scale = (np.abs(value_c) + np.abs(q_val) + speed * g_norm + extra
             + np.hypot(grad_r[:, 0], grad_r[:, 1]) * rho + curvature * rho**2)
    return np.where(g_min > 0, bound + 1e-9 * scale, np.inf), grad_plain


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


def _c_bounds(scenario: Scenario, centres: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Upper bounds of C over the boxes, grouped by half-side."""
    out = np.empty(centres.shape[0])
    for h in np.unique(half):
        sel = half == h
        out[sel] = _cell_bounds(scenario, centres[sel], float(h), np.array([0.0]))[:, 0]
    return out


def _coef_at(potential: QuadraticPotential, piece: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Coefficients at times ``t`` inside coefficient intervals ``piece``: (n, 5)."""
    nodes, coef = potential.nodes, potential.coefficients
    lam = ((t - nodes[piece]) / (nodes[piece + 1] - nodes[piece]))[:, None]
    return (1 - lam) * coef[piece] + lam * coef[piece + 1]


_CORNERS = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])


def potential_bound(scenario: Scenario, potential: QuadraticPotential, *,
                    per_interval: int = 4, slots: int = 8, target_boxes: int = 4000,
                    refine_rounds: int = 12, max_boxes: int = 400_000,
                    deadline: float | None = None, rtol: float = 1e-5) -> PotentialBound:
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
    deadline : float, optional
        ``time.perf_counter()`` after which no round is started; nor one predicted to end
        after it (this round's time, scaled by the growth of the boxes).
    rtol : float
        Stop refining once ``(value - lower) / |value|`` is below this.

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
    rounds = 0
    round_started = time.perf_counter()
    while True:
        t_in, t_out = _reach_windows(scenario, centres, half)
        box, k = _pairs(*_time_ranges(t_in, t_out, t_a, t_b))
        lo_t = np.maximum(t_a[k], t_in[box])
        hi_t = np.minimum(t_b[k], t_out[box])
        lo_slot = np.maximum(np.searchsorted(s_b, lo_t, side="left"), k * slots)
        hi_slot = np.minimum(np.searchsorted(s_a, hi_t, side="right") - 1, k * slots + slots - 1)
        c_bound = _c_bounds(scenario, centres, half)
        q_bound = _quadratic_max(potential, centres[box], half[box], rate[piece[k]])
        corners = centres[box, None, :] + half[box, None, None] * _CORNERS
        lo_c = np.clip(lo_t, t_a[k], t_b[k])
        hi_c = np.clip(hi_t, t_a[k], t_b[k])
        g_bound = np.maximum(
            _gradient_norm_max(potential, corners, _coef_at(potential, piece[k], lo_c)),
            _gradient_norm_max(potential, corners, _coef_at(potential, piece[k], hi_c)))
        g_bound = speed * g_bound * (1 + _ROUND)
        pair_bound = c_bound[box] + q_bound + g_bound
        pair_bound += _ROUND * (np.abs(c_bound[box]) + np.abs(q_bound) + g_bound)
        # Second order: r's own Taylor bound at each end of the window (r is convex in t
        # for fixed x: the window's largest is at an end).
        diff = centres[:, None, :] - scenario.user_positions[None]
        to_c, value_k, grad_k = centre_terms(scenario, diff)
        rho_box = half * math.sqrt(2.0) * (1 + 1e-12)
        curv_box = curvature_terms(scenario, to_c, rho_box[:, None]).sum(axis=1)
        v_c, g_c = value_k.sum(axis=1), grad_k.sum(axis=1)
        args = (scenario, potential, centres[box], half[box], rate[piece[k]])
        ends = [_taylor_pair_bound(*args, _coef_at(potential, piece[k], t_end), v_c[box],
                                   g_c[box], curv_box[box]) for t_end in (lo_c, hi_c)]
        pair_bound = np.minimum(pair_bound, np.maximum(ends[0][0], ends[1][0]))
        # Where a box crosses the lens's edge and r rises out of it, multipliers of the two
        # disk constraints (from r's slope at the centre) flatten r along the edge: the
        # Taylor bound then converges at second order there too.
        to_s, to_e = centres[box] - start, centres[box] - end
        c_to_s, c_to_e = np.hypot(to_s[:, 0], to_s[:, 1]), np.hypot(to_e[:, 0], to_e[:, 1])
        n_s = to_s / np.maximum(c_to_s, 1e-300)[:, None] * (c_to_s > 0)[:, None]
        n_e = to_e / np.maximum(c_to_e, 1e-300)[:, None] * (c_to_e > 0)[:, None]
        rho_pair = rho_box[box]
        edge = (c_to_s + rho_pair > speed * lo_c) | (c_to_e + rho_pair > speed * (horizon - hi_c))
        if edge.any():
            grad_lo = ends[0][1][edge]
            mu = np.maximum(np.einsum("ni,ni->n", grad_lo, n_s[edge]), 0.0)
            nu = np.maximum(np.einsum("ni,ni->n", grad_lo, n_e[edge]), 0.0)
            direction = mu[:, None] * n_s[edge] + nu[:, None] * n_e[edge]
            sub = (scenario, potential, centres[box][edge], half[box][edge],
                   rate[piece[k]][edge])
            with_lens = [
                _taylor_pair_bound(
                    *sub, _coef_at(potential, piece[k][edge], t_end[edge]), v_c[box][edge],
                    g_c[box][edge], curv_box[box][edge],
                    (mu, nu, speed * t_end[edge] - c_to_s[edge],
                     speed * (horizon - t_end[edge]) - c_to_e[edge], direction))[0]
                for t_end in (lo_c, hi_c)]
            pair_bound[edge] = np.minimum(pair_bound[edge], np.maximum(*with_lens))
        # Witnesses: a box centre c during the window it is itself reachable in. r(c, t) is
        # convex in t, so above its tangent at the window's middle t_m: every slot the
        # window meets holds a feasible (c, t) with r >= r(c, t_m) - |r_t(c, t_m)| w / 2.
        c_in = np.linalg.norm(centres - start, axis=1) / speed
        c_out = horizon - np.linalg.norm(centres - end, axis=1) / speed
        w_lo = np.maximum(t_a[k], c_in[box])
        w_hi = np.minimum(t_b[k], c_out[box])
        usable = (w_lo <= w_hi) & ~boxes_blocked(scenario, centres[box], centres[box])
        if usable.any():
            c_centre = sum_rate(scenario, centres)
            wb, wk = box[usable], k[usable]
            t_m = (w_lo[usable] + w_hi[usable]) / 2.0
            r = residual(scenario, potential, centres[wb], t_m, piece[wk], c_centre[wb])
            r -= speed * _gradient_norm_rate(potential, centres[wb], piece[wk], t_m) * (
                w_hi[usable] - w_lo[usable]) / 2.0
            w_first = np.clip(np.searchsorted(s_b, w_lo[usable], side="left"), wk * slots,
                              wk * slots + slots - 1)
            w_last = np.clip(np.searchsorted(s_a, w_hi[usable], side="right") - 1,
                             wk * slots, wk * slots + slots - 1)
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
                or 4 * int(live_box.sum()) > max_boxes):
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


def _integral(boundary: float, t_a: np.ndarray, t_b: np.ndarray, values: np.ndarray) -> float:
    """``boundary + sum (t_b - t_a) values``, rounded up."""
    terms = (t_b - t_a) * values
    total = boundary + float(terms.sum())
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
