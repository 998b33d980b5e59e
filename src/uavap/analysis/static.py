"""The best static position x* = argmax C (paper eqs. 3a/3b) and every local maximum of C.

Method: a batch of starts (every user, the weighted centroid and a coarse grid over the
users' bounding box) climbs C together by safeguarded Newton steps (gradient steps where
the Hessian is not negative definite), each step accepted only if C does not decrease.
Converged points are merged when closer than ``merge_tol`` and kept if they are local
maxima (gradient ~ 0, Hessian negative semidefinite). All work is vectorised over the
starts, so K = 1000 users takes well under a second.

Only the model is imported: solvers use this module for the fly-hover-fly plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from uavap.model.channel import sum_rate, sum_rate_gradient, sum_rate_hessian
from uavap.model.scenario import Scenario

MAX_STARTS = 2000


@dataclass(frozen=True)
class LocalMaximum:
    """A local maximiser of C and its value."""

    point: tuple[float, float]
    value: float


@dataclass(frozen=True)
class StaticOptimum:
    """Result of :func:`static_optimum`.

    Attributes
    ----------
    point : tuple of float
        The global maximiser x* (best local maximum found).
    value : float
        C* = C(x*).
    local_maxima : tuple of LocalMaximum
        Every distinct local maximum found, best first.
    tie : bool
        True when the best two local maxima are within ``tie_tol`` (relative) in value:
        the maximiser is then not unique in practice and Prop. 1 does not apply as stated.
    """

    point: tuple[float, float]
    value: float
    local_maxima: tuple[LocalMaximum, ...]
    tie: bool

    @property
    def array(self) -> np.ndarray:
        """x* as an array."""
        return np.asarray(self.point, dtype=float)


def _starts(scenario: Scenario, grid: int) -> np.ndarray:
    users = scenario.user_positions
    if users.shape[0] > MAX_STARTS:
        # Deterministic subset: the heaviest users carry the maxima of a weighted sum.
        order = np.argsort(-scenario.weights, kind="stable")[:MAX_STARTS]
        users = users[order]
    centroid = (scenario.weights @ scenario.user_positions) / scenario.weights.sum()
    lo = scenario.user_positions.min(axis=0)
    hi = scenario.user_positions.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid))
    return np.vstack([users, centroid[None, :], np.column_stack([gx.ravel(), gy.ravel()])])


def _climb(
    scenario: Scenario, points: np.ndarray, max_iter: int = 200, grad_tol: float = 1e-10
) -> np.ndarray:
    """Batch ascent of C from ``points`` (M, 2); returns the end points."""
    x = points.copy()
    value = sum_rate(scenario, x)
    active = np.ones(x.shape[0], dtype=bool)
    scale = scenario.uav.altitude
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        xa = x[idx]
        grad = sum_rate_gradient(scenario, xa)
        gnorm = np.linalg.norm(grad, axis=1)
        converged = gnorm <= grad_tol * max(1.0, float(np.max(np.abs(value))))
        hess = sum_rate_hessian(scenario, xa)
        # Newton where -H is positive definite, else a gradient step of length ~ altitude.
        det = hess[:, 0, 0] * hess[:, 1, 1] - hess[:, 0, 1] ** 2
        concave = (hess[:, 0, 0] < 0) & (det > 0)
        step = np.empty_like(xa)
        if np.any(concave):
            step[concave] = -np.linalg.solve(hess[concave], grad[concave][..., None])[..., 0]
        flat = ~concave
        step[flat] = grad[flat] * (scale / np.maximum(gnorm[flat], 1e-300))[:, None]
        # Cap steps at a few altitudes: C's features live on that scale.
        length = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, 3.0 * scale / np.maximum(length, 1e-300))[:, None]
        old = value[idx]
        accepted = np.zeros(idx.size, dtype=bool)
        trial_step = step.copy()
        for _ in range(40):
            pending = ~accepted
            if not np.any(pending):
                break
            trial = xa[pending] + trial_step[pending]
            trial_value = sum_rate(scenario, trial)
            ok = trial_value >= old[pending]
            where = np.flatnonzero(pending)
            good = where[ok]
            xa[good] = trial[ok]
            value[idx[good]] = trial_value[ok]
            accepted[good] = True
            trial_step[pending] *= 0.5
        moved = np.linalg.norm(xa - x[idx], axis=1)
        x[idx] = xa
        active[idx[converged | (moved <= 1e-13 * scale)]] = False
    return x


def static_optimum(
    scenario: Scenario, *, grid: int = 8, merge_tol: float | None = None, tie_tol: float = 1e-6
) -> StaticOptimum:
    """Find x* = argmax C over the plane, C*, and all distinct local maxima.

    Parameters
    ----------
    scenario : Scenario
        Only the users, channel and altitude matter.
    grid : int
        Side of the coarse grid of extra starts over the users' bounding box.
    merge_tol : float, optional
        Points closer than this are one maximum; default ``1e-4 * altitude``.
    tie_tol : float
        Relative value difference under which the best two maxima count as a tie.

    Returns
    -------
    StaticOptimum
    """
    merge_tol = 1e-4 * scenario.uav.altitude if merge_tol is None else merge_tol
    ends = _climb(scenario, _starts(scenario, grid))
    values = sum_rate(scenario, ends)
    hess = sum_rate_hessian(scenario, ends)
    eig_max = np.linalg.eigvalsh(hess)[:, -1]
    curvature_scale = np.abs(np.linalg.eigvalsh(hess)).max(axis=1) + 1e-300
    is_max = eig_max <= 1e-7 * curvature_scale
    order = np.argsort(-values, kind="stable")
    kept: list[LocalMaximum] = []
    kept_points: list[np.ndarray] = []
    for i in order:
        if not is_max[i]:
            continue
        if any(np.linalg.norm(ends[i] - p) <= merge_tol for p in kept_points):
            continue
        kept_points.append(ends[i])
        kept.append(LocalMaximum((float(ends[i, 0]), float(ends[i, 1])), float(values[i])))
    if not kept:  # degenerate flat case: take the best end point anyway
        i = int(order[0])
        kept.append(LocalMaximum((float(ends[i, 0]), float(ends[i, 1])), float(values[i])))
    tie = len(kept) > 1 and (kept[0].value - kept[1].value) <= tie_tol * abs(kept[0].value)
    return StaticOptimum(kept[0].point, kept[0].value, tuple(kept), tie)


def reachable_optimum(scenario: Scenario, optimum: StaticOptimum | None = None) -> LocalMaximum:
    """Best point of C the UAV can visit and still make it: max C over the ellipse
    ``{p : |p - start| + |p - end| <= max_speed * horizon}``.

    Candidates are the local maxima of C inside the ellipse and the best point of its
    boundary (dense sampling in the eccentric angle, refined by a bounded scalar search).
    """
    optimum = static_optimum(scenario) if optimum is None else optimum
    start, end = scenario.start, scenario.end
    reach = scenario.uav.max_speed * scenario.horizon
    best: LocalMaximum | None = None
    for m in optimum.local_maxima:
        p = np.asarray(m.point)
        if np.linalg.norm(p - start) + np.linalg.norm(p - end) <= reach:
            best = m
            break  # sorted best first
    centre = (start + end) / 2.0
    a = reach / 2.0
    c = np.linalg.norm(end - start) / 2.0
    b = math.sqrt(max(a * a - c * c, 0.0))
    axis = (end - start) / (2.0 * c) if c > 0 else np.array([1.0, 0.0])
    normal = np.array([-axis[1], axis[0]])
    # Shrink by a hair so boundary points are strictly reachable despite rounding.
    a_in, b_in = a * (1 - 1e-12), b * (1 - 1e-12)

    def boundary(theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)[..., None]
        return centre + a_in * np.cos(theta) * axis + b_in * np.sin(theta) * normal

    thetas = np.linspace(0.0, 2.0 * math.pi, 4097)
    values = sum_rate(scenario, boundary(thetas))
    k = int(np.argmax(values))
    width = thetas[1] - thetas[0]
    refined = minimize_scalar(
        lambda th: -float(sum_rate(scenario, boundary(th))),
        bounds=(thetas[k] - width, thetas[k] + width),
        method="bounded",
        options={"xatol": 1e-12},
    )
    theta = refined.x if -refined.fun >= values[k] else thetas[k]
    point = boundary(theta)
    candidate = LocalMaximum((float(point[0]), float(point[1])), float(sum_rate(scenario, point)))
    if best is None or candidate.value > best.value:
        best = candidate
    return best
