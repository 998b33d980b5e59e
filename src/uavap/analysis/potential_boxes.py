"""Bounds of the potential bound's residual over boxes (:mod:`uavap.analysis.potential`).

A round of :func:`~uavap.analysis.potential.potential_bound` bounds
``r = C + phi_t + V |grad phi|`` over every (box, sub-interval) pair of its live boxes and
evaluates r at witness points; :func:`evaluate_boxes` does this for any subset of the
boxes (each box's numbers depend on that box alone), so a round runs on one chunk of its
boxes per core. The helpers: when a box can hold the plan, the exact corner maximum of
``|grad phi|``, the bound of ``phi_t``'s quadratic, and r's second-order Taylor bound (with
the lens's multipliers near its edge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from uavap.analysis.cellvalues import _cell_bounds
from uavap.analysis.taylor import centre_terms, curvature_terms
from uavap.analysis.zonecells import boxes_blocked
from uavap.model.channel import sum_rate
from uavap.model.scenario import Scenario

if TYPE_CHECKING:
    from uavap.analysis.potential import QuadraticPotential

N_BASIS = 5  # u, v, u^2, u v, v^2 of the scaled coordinates
_ROUND = 1e-10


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


@dataclass(frozen=True)
class BoxRound:
    """What every chunk of a round shares: the potential and the time grid.

    ``t_a``, ``t_b``: the sub-intervals (a box is bounded once per sub-interval); ``piece``:
    each one's coefficient interval; ``s_a``, ``s_b``: the time slots, ``slots`` per
    sub-interval; ``rate``: phi_t's coefficients per coefficient interval.
    """

    scenario: Scenario
    potential: QuadraticPotential
    rate: np.ndarray
    piece: np.ndarray
    t_a: np.ndarray
    t_b: np.ndarray
    s_a: np.ndarray
    s_b: np.ndarray
    slots: int


@dataclass(frozen=True)
class BoxPairs:
    """A chunk's (box, sub-interval) pairs and witnesses (box indices local to the chunk).

    ``lo_slot``, ``hi_slot``: the slots a pair's bound counts in; ``witness_box``,
    ``witness_first``, ``witness_last``, ``witness_value``: box centres with a value of r
    that a feasible plan attains somewhere in those slots.
    """

    box: np.ndarray
    k: np.ndarray
    lo_slot: np.ndarray
    hi_slot: np.ndarray
    bound: np.ndarray
    witness_box: np.ndarray
    witness_first: np.ndarray
    witness_last: np.ndarray
    witness_value: np.ndarray


def concatenate_pairs(chunks: list[BoxPairs], sizes: list[int]) -> BoxPairs:
    """The chunks (of ``sizes`` boxes each, in order) as one, with global box indices."""
    offsets = np.r_[0, np.cumsum(sizes)[:-1]].astype(int)
    fields = {name: np.concatenate([getattr(c, name) for c in chunks])
              for name in BoxPairs.__dataclass_fields__}
    fields["box"] = np.concatenate([c.box + o for c, o in zip(chunks, offsets, strict=True)])
    fields["witness_box"] = np.concatenate([c.witness_box + o
                                            for c, o in zip(chunks, offsets, strict=True)])
    return BoxPairs(**fields)


def evaluate_boxes(setting: BoxRound, centres: np.ndarray, half: np.ndarray) -> BoxPairs:
    """Bounds of r for every (box, sub-interval) pair of these boxes, and their witnesses."""
    scenario, potential, rate, piece = (setting.scenario, setting.potential, setting.rate,
                                        setting.piece)
    t_a, t_b, s_a, s_b, slots = setting.t_a, setting.t_b, setting.s_a, setting.s_b, setting.slots
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    start, end = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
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
    usable = (w_lo <= w_hi) & ~boxes_blocked(scenario, centres, centres)[box]
    if not usable.any():
        empty = np.zeros(0, dtype=int)
        return BoxPairs(box, k, lo_slot, hi_slot, pair_bound, empty, empty, empty,
                        np.zeros(0))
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
    return BoxPairs(box, k, lo_slot, hi_slot, pair_bound, wb, w_first, w_last, r)
