"""The best static position x* = argmax C (paper eqs. 3a/3b) and every local maximum of C.

Method: a batch of starts (every user, the weighted centroid and a coarse grid over the
users' bounding box) climbs C together by safeguarded Newton steps (gradient steps where
the Hessian is not negative definite), each step accepted only if C does not decrease
(or, for a Newton step whose gain is below rounding, if the gradient shrinks). Value,
gradient and Hessian come from one fused, cache-blocked pass per trial point; climbs that
meet (closer than ``merge_tol``) continue as one. End points are merged when closer than
``merge_tol`` and kept if they are local maxima (gradient ~ 0, Hessian negative
semidefinite). All work is vectorised over the starts: K = 1000 users takes ~0.2 s
(``benchmarks/static_scaling.py``).

Only the model is imported: solvers use this module for the fly-hover-fly plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavap.analysis.airspace import best_reachable_free_point, free_maxima
from uavap.model.airspace import has_airspace
from uavap.model.channel import sum_rate
from uavap.model.scenario import Scenario

MAX_STARTS = 2000
_LN2 = math.log(2.0)
_BLOCK_ENTRIES = 1 << 16  # points x users per block of the fused kernel (cache-sized)
_MAX_HALVINGS = 40
_ROUNDING = 1e-14  # relative noise of C in the acceptance test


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
    starts = np.vstack([users, centroid[None, :], np.column_stack([gx.ravel(), gy.ravel()])])
    # Co-located users (and a grid node on a user) would climb the same path twice.
    # (A dict of exact rows: np.unique(axis=0) sorts and imports numpy.ma, ~30 ms.)
    first: dict[tuple[float, ...], int] = {}
    for index, row in enumerate(map(tuple, starts.tolist())):
        first.setdefault(row, index)
    return starts[sorted(first.values())]


def _value_grad_hess(
    scenario: Scenario, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C, its gradient and its Hessian at ``points`` (M, 2) in one fused pass.

    The same formulas as :mod:`uavap.model.channel`, written for speed: the x and y
    offsets are kept as separate (M, K) arrays, the derivatives are expressed through
    q = SNR (``phi' = -(b/ln2) q / (z (1 + q))``, ``phi'' = -phi' ((b + 1) + q) / (z (1 + q))``),
    alpha = 2 avoids ``pow``, and the work is split in cache-sized blocks.

    Returns
    -------
    value : ndarray, shape (M,)
    gradient : ndarray, shape (M, 2)
    hessian : ndarray, shape (M, 2, 2)
    """
    users = scenario.user_positions
    ux, uy = users[:, 0], users[:, 1]
    gamma, w = scenario.snr_gains, scenario.weights
    h2 = scenario.uav.altitude**2
    half = scenario.channel.path_loss_exponent / 2.0
    m = points.shape[0]
    value = np.empty(m)
    grad = np.empty((m, 2))
    hess = np.empty((m, 2, 2))
    step = max(1, _BLOCK_ENTRIES // users.shape[0])
    for lo in range(0, m, step):
        hi = min(lo + step, m)
        dx = points[lo:hi, 0, None] - ux
        dy = points[lo:hi, 1, None] - uy
        z = dx * dx
        z += dy * dy
        z += h2
        q = gamma / z if half == 1.0 else gamma * z**-half
        value[lo:hi] = np.log1p(q) @ w / _LN2
        zq = q + 1.0
        zq *= z  # z (1 + q)
        first = (w * q) / zq
        first *= -half / _LN2  # w_k phi'(z_k)
        second = q + (half + 1.0)
        second /= zq
        second *= first
        second = -second  # w_k phi''(z_k)
        grad[lo:hi, 0] = 2.0 * np.einsum("mk,mk->m", first, dx)
        grad[lo:hi, 1] = 2.0 * np.einsum("mk,mk->m", first, dy)
        diag = 2.0 * first.sum(axis=1)
        sdx = second * dx
        hxy = 4.0 * np.einsum("mk,mk->m", sdx, dy)
        hess[lo:hi, 0, 0] = 4.0 * np.einsum("mk,mk->m", sdx, dx) + diag
        hess[lo:hi, 1, 1] = 4.0 * np.einsum("mk,mk->m", second * dy, dy) + diag
        hess[lo:hi, 0, 1] = hxy
        hess[lo:hi, 1, 0] = hxy
    return value, grad, hess


def _climb(
    scenario: Scenario,
    points: np.ndarray,
    max_iter: int = 200,
    grad_tol: float = 1e-10,
    merge_tol: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batch ascent of C from ``points`` (M, 2).

    Each active point takes a safeguarded Newton step (a gradient step of one altitude
    where -H is not positive definite; every step capped at three altitudes), halved until
    C does not decrease. A point stops when its gradient is ~0, when no halving helps, or
    when it comes within ``merge_tol`` of a point that climbs on (same basin: the pair
    would finish at the same maximum).

    Returns
    -------
    ends : ndarray, shape (M', 2)
        End points of the climbs that were not merged into another.
    values : ndarray, shape (M',)
        C at those points.
    hessians : ndarray, shape (M', 2, 2)
        The Hessian of C there.
    """
    scale = scenario.uav.altitude
    merge_tol = 1e-4 * scale if merge_tol is None else merge_tol
    x = np.array(points, dtype=float)
    value, grad, hess = _value_grad_hess(scenario, x)
    keep = np.ones(x.shape[0], dtype=bool)  # False: merged into another climb
    active = np.ones(x.shape[0], dtype=bool)
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        # Relative to C / h (C scales with the weights, its gradient as C / h).
        tol = grad_tol * max(float(np.max(np.abs(value[idx]))), 1e-300) / scale
        gnorm = np.linalg.norm(grad[idx], axis=1)
        done = gnorm <= tol
        active[idx[done]] = False
        idx = idx[~done]
        if idx.size == 0:
            break
        g, h, gn = grad[idx], hess[idx], gnorm[~done]
        # Newton where -H is positive definite, else a gradient step of length ~ altitude.
        det = h[:, 0, 0] * h[:, 1, 1] - h[:, 0, 1] ** 2
        concave = (h[:, 0, 0] < 0) & (det > 0)
        safe_det = np.where(concave, det, 1.0)
        newton_x = h[:, 1, 1] * g[:, 0] - h[:, 0, 1] * g[:, 1]
        newton_y = h[:, 0, 0] * g[:, 1] - h[:, 0, 1] * g[:, 0]
        newton = np.column_stack([newton_x, newton_y]) / -safe_det[:, None]  # -H^-1 g
        step = np.where(concave[:, None], newton, g * (scale / np.maximum(gn, 1e-300))[:, None])
        # Cap steps at a few altitudes: C's features live on that scale.
        length = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, 3.0 * scale / np.maximum(length, 1e-300))[:, None]
        pending = np.arange(idx.size)
        for _ in range(_MAX_HALVINGS):
            trial = x[idx[pending]] + step[pending]
            t_value, t_grad, t_hess = _value_grad_hess(scenario, trial)
            old = value[idx[pending]]
            # Ascent, or (a Newton step whose gain is below rounding) a smaller gradient.
            ok = (t_value >= old) | (
                concave[pending]
                & (t_value >= old - _ROUNDING * np.abs(old))
                & (np.linalg.norm(t_grad, axis=1) < 0.5 * gn[pending])
            )
            good = idx[pending[ok]]
            x[good], value[good] = trial[ok], t_value[ok]
            grad[good], hess[good] = t_grad[ok], t_hess[ok]
            pending = pending[~ok]
            if pending.size == 0:
                break
            step[pending] *= 0.5
        # No halving raised C: the point sits at a maximum to rounding.
        active[idx[pending]] = False
        # Climbs that meet share a basin from here on: keep the higher one only.
        idx = np.flatnonzero(active)
        if idx.size > 1:
            pairs = _close_pairs(x[idx], merge_tol)
            if pairs.size:
                a, b = idx[pairs[:, 0]], idx[pairs[:, 1]]
                lower = np.where(value[a] >= value[b], b, a)
                keep[lower] = False
                active[lower] = False
    return x[keep], value[keep], hess[keep]


#: Up to this many points, close pairs are found by all pairwise distances (numpy); above,
#: by a k-d tree (scipy.spatial, whose import alone costs ~0.2 s of a 1 s command).
_PAIRWISE_MAX = 1500


def _close_pairs(points: np.ndarray, tol: float) -> np.ndarray:
    """Index pairs ``(i, j)``, ``i < j``, of points at most ``tol`` apart, shape (P, 2)."""
    if points.shape[0] <= _PAIRWISE_MAX:
        gap = points[:, None, :] - points[None, :, :]
        close = np.einsum("ijk,ijk->ij", gap, gap) <= tol * tol
        return np.argwhere(np.triu(close, 1))
    from scipy.spatial import cKDTree  # heavy: loaded only for many points

    return cKDTree(points).query_pairs(tol, output_type="ndarray")


def _is_local_max(hess: np.ndarray) -> np.ndarray:
    """Largest Hessian eigenvalue <= 0 up to a relative 1e-7 (negative semidefinite)."""
    eig = np.linalg.eigvalsh(hess)
    return eig[:, -1] <= 1e-7 * (np.abs(eig).max(axis=1) + 1e-300)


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
    ends, climb_values, hess = _climb(scenario, _starts(scenario, grid), merge_tol=merge_tol)
    order = np.argsort(-climb_values, kind="stable")
    # Greedy merge, best first, of the end points that are local maxima (saddles dropped).
    is_max = _is_local_max(hess)
    distinct: list[int] = []
    for i in order[is_max[order]]:
        if distinct and np.min(np.linalg.norm(ends[distinct] - ends[i], axis=1)) <= merge_tol:
            continue
        distinct.append(int(i))
    values = sum_rate(scenario, ends[distinct]) if distinct else np.empty(0)
    kept = [
        LocalMaximum((float(ends[i, 0]), float(ends[i, 1])), float(v))
        for i, v in zip(distinct, values, strict=True)
    ]
    kept.sort(key=lambda m: -m.value)
    if not kept:  # degenerate flat case: take the best end point anyway
        i = int(order[0])
        value = float(sum_rate(scenario, ends[i]))
        kept.append(LocalMaximum((float(ends[i, 0]), float(ends[i, 1])), value))
    if has_airspace(scenario):
        # Over the free space: the free local maxima and the peaks of C on the borders
        # (uavap.analysis.airspace); x* may lie on a zone's border.
        free = free_maxima(scenario, kept)
        if free:
            kept = [LocalMaximum((float(p[0]), float(p[1])), v) for p, v in free]
    tie = len(kept) > 1 and (kept[0].value - kept[1].value) <= tie_tol * abs(kept[0].value)
    return StaticOptimum(kept[0].point, kept[0].value, tuple(kept), tie)


def reachable_optimum(scenario: Scenario, optimum: StaticOptimum | None = None) -> LocalMaximum:
    """Best point of C the UAV can visit and still make it to the end in time.

    That is max C over the ellipse ``{p : |p - start| + |p - end| <= max_speed * horizon}``.

    Candidates are the local maxima of C inside the ellipse and the best point of its
    boundary (dense sampling in the eccentric angle, refined by a bounded scalar search).
    """
    optimum = static_optimum(scenario) if optimum is None else optimum
    if has_airspace(scenario):  # over the free points within geodesic reach
        point, value = best_reachable_free_point(
            scenario, [(np.asarray(m.point), m.value) for m in optimum.local_maxima])
        return LocalMaximum((float(point[0]), float(point[1])), value)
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
    from scipy.optimize import minimize_scalar  # heavy: loaded when used

    refined = minimize_scalar(
        lambda th: -float(sum_rate(scenario, boundary(th))),
        bounds=(thetas[k] - width, thetas[k] + width),
        method="bounded",
        options={"xatol": 1e-12},
    )
    theta = refined.x if -refined.fun >= values[k] else thetas[k]
    point = boundary(theta)
    # On a (near-)degenerate ellipse, T ~ |end - start| / V, the best boundary point can sit
    # a rounding-sized distance from a focus; it is then the endpoint itself (always
    # reachable), which keeps the flight legs through it free of rounding-sized slivers.
    for focus in (start, end):
        if np.linalg.norm(point - focus) <= 1e-9 * max(reach, scenario.uav.altitude):
            point = focus.copy()
    candidate = LocalMaximum((float(point[0]), float(point[1])), float(sum_rate(scenario, point)))
    if best is None or candidate.value > best.value:
        best = candidate
    return best
