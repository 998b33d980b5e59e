"""Large-T theory of max-min fairness: time sharing between hover points.

For a long horizon the travel between hover points costs a bounded time, so the best
average rates ``b_k / T`` approach those of a *probability distribution* ``mu`` of the
UAV's position: the time-sharing problem

    z* = max over probabilities mu on the plane of  min_k E_mu[R_k] / s_k,

with ``s_k`` the shares (the weights, or the demands) of the served users (w_k > 0). It is
the analogue for max-min of Props. 1-3: there the best average is C* = max C, here the
best mix of hover points. Over a finite set of candidate points it is a linear program

    max z   s.t.   sum_j mu_j R_k(p_j) / s_k >= z  (served k),  sum_j mu_j = 1,  mu >= 0,

whose dual is  min over lambda in the simplex of  max_j sum_k lambda_k R_k(p_j) / s_k:
at the optimum every hover point maximises the weighted sum-rate with weights
``lambda_k / s_k`` and the value is that maximum (strong duality). A basic optimal solution
has at most as many non-zero ``mu_j`` as served users (Caratheodory: K + 1 rows, and z is
basic), which the dual simplex method returns.

Candidates and refinement (column generation): a grid over the served users' bounding box
enlarged by three altitudes, the users' positions and every local maximum of C; then, with
the LP's dual weights, every local maximum of ``C_lambda = sum_k lambda_k R_k / s_k`` joins
the candidates (found by :func:`uavap.analysis.static.static_optimum` on those weights)
until no point beats the LP's value by more than ``tol`` (relative). The points of the
support are then exact local maxima of C_lambda, not grid points.

With no-fly zones or an area every candidate is a free point (the grid is filtered; the
local maxima of C and of C_lambda are those over the free space, borders included, see
:mod:`uavap.analysis.airspace`): the time sharing over the free space, the large-T limit
of max-min with zones.

With ``reachable=True`` the points are restricted to the reachable ellipse
``|p - start| + |p - end| <= V T`` (candidates inside, its boundary, and the best point of
C_lambda on the ellipse by :func:`uavap.analysis.static.reachable_optimum`): the best time
sharing a plan of horizon T could use if travel were free.

:func:`max_min_lp` is the LP on any matrix of columns (the rigorous bounds of
:mod:`uavap.analysis.bounds` use it with cells and relaxed plans as columns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavap.analysis.static import reachable_optimum, static_optimum
from uavap.model.airspace import has_airspace, points_free
from uavap.model.channel import rates
from uavap.model.objective import MaxMin, WeightedSumRate
from uavap.model.scenario import Scenario

#: Candidate grid: points per altitude along each side, and a cap on the grid's size.
GRID_PER_ALTITUDE = 4
MAX_GRID_POINTS = 2500
#: Margin around the served users' bounding box, in altitudes.
GRID_MARGIN = 3.0
#: Fractions below this (relative to the largest) are dropped from the support.
SUPPORT_TOL = 1e-10


@dataclass(frozen=True)
class LpSolution:
    """The max-min LP over columns: ``max_mu min_k (A mu)_k`` over the simplex.

    Attributes
    ----------
    value : float
        The LP's optimal value (as HiGHS reports it; not a rigorous number).
    mu : ndarray (M,)
        An optimal basic distribution over the columns (at most K non-zeros).
    dual : ndarray (K,)
        Optimal dual weights ``lambda >= 0`` summing to 1: every column with ``mu > 0``
        maximises ``lambda . A[:, j]``, and the maximum is ``value``.
    """

    value: float
    mu: np.ndarray
    dual: np.ndarray


def max_min_lp(
    matrix: np.ndarray, *, dual_hint: np.ndarray | None = None, tol: float = 1e-9
) -> LpSolution:
    """Solve ``max over the simplex of min_k (matrix @ mu)_k`` (matrix: K rows, M columns).

    Dual simplex (HiGHS) on the matrix scaled to a largest entry of 1, so the solution is a
    vertex: at most K columns carry mass. Wide matrices are solved by a restricted master:
    an LP over a few hundred columns (each row's best, the best for ``dual_hint`` or equal
    weights), then the columns whose score ``lambda . A[:, j]`` beats the master's value
    by more than ``tol`` (relative) join it, until none does.
    """
    a = np.asarray(matrix, dtype=float)
    k, m = a.shape
    if m <= _DIRECT_COLUMNS:
        return _solve_lp(a)
    per_row = min(m, 8)
    best = np.argpartition(-a, per_row - 1, axis=1)[:, :per_row].ravel()
    hint = np.full(k, 1.0 / k) if dual_hint is None else np.asarray(dual_hint, dtype=float)
    top = np.argsort(-(hint @ a), kind="stable")[:_MASTER_KEEP]
    active = np.unique(np.concatenate([best, top]))
    for _ in range(200):
        part = _solve_lp(a[:, active])
        scores = part.dual @ a
        violators = np.setdiff1d(np.flatnonzero(scores > part.value * (1.0 + tol)), active)
        if violators.size == 0:
            break
        add = violators[np.argsort(-scores[violators], kind="stable")[:_BATCH]]
        in_use = active[part.mu > 0]
        keep = active[np.argsort(-scores[active], kind="stable")[:_MASTER_KEEP]]
        active = np.unique(np.concatenate([in_use, keep, add]))
    mu = np.zeros(m)
    mu[active] = part.mu
    return LpSolution(part.value, mu, part.dual)


#: Matrices with at most this many columns are solved in one LP.
_DIRECT_COLUMNS = 600
#: Restricted master: columns added per round, and columns kept from the last master.
_BATCH = 200
_MASTER_KEEP = 300


def _solve_lp(a: np.ndarray) -> LpSolution:
    """One LP solve of :func:`max_min_lp`."""
    from scipy.optimize import linprog  # heavy: loaded when used

    k_all, m = a.shape
    # z* <= min_k max_j a_kj =: upper. A row whose every entry is >= upper holds for every
    # mu (it never binds) and leaves the LP; the others are scaled by upper and capped at
    # _CAP (a column that gives a user more than _CAP * upper is worth that much to it
    # already), so users whose shares differ by hundreds of orders of magnitude stay
    # within the solver's precision.
    upper = float(np.min(np.max(a, axis=1)))
    if not upper > 0:  # some user gets nothing anywhere: every mu is optimal
        return LpSolution(0.0, np.eye(1, m).ravel(), np.eye(1, k_all, int(np.argmin(
            np.max(a, axis=1)))).ravel())
    rows = np.flatnonzero(np.min(a, axis=1) < upper)
    if rows.size == 0:
        rows = np.array([int(np.argmin(np.max(a, axis=1)))])
    scale = upper
    a = np.minimum(a[rows] / scale, _CAP)
    k = rows.size
    # Variables (mu_1..mu_M, z): minimise -z subject to z - (A mu)_k <= 0, sum mu = 1.
    cost = np.zeros(m + 1)
    cost[-1] = -1.0
    a_ub = np.hstack([-a, np.ones((k, 1))])
    a_eq = np.zeros((1, m + 1))
    a_eq[0, :m] = 1.0
    bounds = [(0.0, None)] * m + [(None, None)]
    res = linprog(cost, A_ub=a_ub, b_ub=np.zeros(k), A_eq=a_eq, b_eq=[1.0], bounds=bounds,
                  method="highs-ds")
    if res.status != 0:  # pragma: no cover - the LP is always feasible and bounded
        raise RuntimeError(f"time-sharing LP failed: {res.message}")
    mu = np.maximum(res.x[:m], 0.0)
    mu /= mu.sum()
    dual = np.zeros(k_all)
    dual[rows] = np.maximum(-np.asarray(res.ineqlin.marginals, dtype=float), 0.0)
    total = dual.sum()
    if total > 0:
        dual /= total
    else:
        dual[rows] = 1.0 / k
    return LpSolution(float(res.x[-1]) * scale, mu, dual)


#: Entries of the scaled LP are capped here (see :func:`_solve_lp`).
_CAP = 1e9


@dataclass(frozen=True)
class TimeSharing:
    """The time-sharing optimum of max-min fairness (see the module docstring).

    Attributes
    ----------
    points : ndarray (J, 2)
        Hover points, largest time fraction first (J <= number of served users).
    fractions : ndarray (J,)
        Time fractions mu_j > 0 summing to 1.
    value : float
        ``min_k E_mu[R_k] / s_k`` of this distribution, computed from the rates: the average
        rate per unit share (bit/s/Hz per share); a plan of horizon T tends to ``T * value``.
    rates : ndarray (K,)
        ``E_mu[R_k]`` for every user (served or not).
    shares : ndarray (K,)
        ``s_k`` of the served users, NaN for the others.
    share_kind : str
        ``"weight"`` or ``"demand"``: what the shares are.
    dual : ndarray (K,)
        The LP's dual weights lambda (0 for users not served), summing to 1: the hover points
        maximise ``C_lambda(p) = sum_k lambda_k R_k(p) / s_k``, whose maximum is the value.
    dual_value : float
        The largest C_lambda found (over the candidates and the local maxima of C_lambda):
        by weak duality an upper bound of the time-sharing value over the whole plane (or
        the ellipse) when the search for maxima is exhaustive; ``dual_value / value - 1`` is
        the remaining gap of the column generation.
    reachable : bool
        Points restricted to the reachable ellipse of the scenario's horizon.
    n_candidates : int
        Columns of the final LP.
    rounds : int
        LP solves (column generation rounds).
    """

    points: np.ndarray
    fractions: np.ndarray
    value: float
    rates: np.ndarray
    shares: np.ndarray
    share_kind: str
    dual: np.ndarray
    dual_value: float
    reachable: bool
    n_candidates: int
    rounds: int

    @property
    def gap(self) -> float:
        """Relative gap of the column generation, ``dual_value / value - 1``."""
        return self.dual_value / self.value - 1.0 if self.value > 0 else math.inf

    @property
    def dual_weights(self) -> np.ndarray:
        """``lambda_k / s_k`` (0 for users not served): the weights of C_lambda."""
        out = np.zeros(self.dual.size)
        served = ~np.isnan(self.shares)
        out[served] = self.dual[served] / self.shares[served]
        return out

    def to_dict(self) -> dict:
        """Plain data (for JSON)."""
        return {
            "points": self.points.tolist(), "fractions": self.fractions.tolist(),
            "value": self.value, "rates": self.rates.tolist(),
            "shares": [None if math.isnan(s) else float(s) for s in self.shares],
            "share_kind": self.share_kind,
            "dual": self.dual.tolist(), "dual_value": self.dual_value, "gap": self.gap,
            "reachable": self.reachable, "n_candidates": self.n_candidates,
            "rounds": self.rounds,
        }


def share_kind(scenario: Scenario, shares: str | None = None) -> str:
    """``shares`` itself, or by default the scenario's: ``"weight"`` or ``"demand"``.

    The default comes from the scenario's objective (its surrogate for ``min_time``: the
    demands) when it is max-min, else the weights.
    """
    if shares is None:
        objective = scenario.objective.surrogate(scenario)
        shares = objective.shares if isinstance(objective, MaxMin) else "weight"
    return shares


def shares_of(scenario: Scenario, shares: str | None = None) -> np.ndarray:
    """The max-min shares ``s_k`` (NaN for users with w_k = 0); see :func:`share_kind`."""
    return MaxMin(shares=share_kind(scenario, shares)).share_vector(scenario)


def in_ellipse(scenario: Scenario, points: np.ndarray, slack: float = 0.0) -> np.ndarray:
    """Which points satisfy ``|p - start| + |p - end| <= V T (1 - slack)``."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    detour = np.linalg.norm(p - scenario.start, axis=1) + np.linalg.norm(p - scenario.end, axis=1)
    return detour <= scenario.uav.max_speed * scenario.horizon * (1.0 - slack)


def _ellipse_boundary(scenario: Scenario, n: int, shrink: float = 1e-9) -> np.ndarray:
    start, end = scenario.start, scenario.end
    a = scenario.uav.max_speed * scenario.horizon / 2.0 * (1.0 - shrink)
    c = float(np.linalg.norm(end - start)) / 2.0
    b = math.sqrt(max(a * a - c * c, 0.0))
    axis = (end - start) / (2.0 * c) if c > 0 else np.array([1.0, 0.0])
    normal = np.array([-axis[1], axis[0]])
    theta = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)[:, None]
    return (start + end) / 2.0 + a * np.cos(theta) * axis + b * np.sin(theta) * normal


def _weighted(scenario: Scenario, weights: np.ndarray) -> Scenario:
    """The scenario with the paper's objective and the given (non-negative) weights."""
    return scenario.with_objective(WeightedSumRate()).with_weights([float(w) for w in weights])


def candidate_points(
    scenario: Scenario, served: np.ndarray | None = None, reachable: bool = False
) -> np.ndarray:
    """The initial candidates: a grid around the served users, the users, the maxima of C.

    The grid covers the served users' bounding box enlarged by ``GRID_MARGIN`` altitudes
    (``GRID_PER_ALTITUDE`` points per altitude, at most ``MAX_GRID_POINTS``). With
    ``reachable`` only the points of the reachable ellipse are kept, and its boundary, the
    start, the end and the segment between them join.
    """
    if served is None:
        served = np.flatnonzero(scenario.weights > 0)
    users = scenario.user_positions[served]
    h = scenario.uav.altitude
    lo = users.min(axis=0) - GRID_MARGIN * h
    hi = users.max(axis=0) + GRID_MARGIN * h
    if reachable:  # the ellipse's bounding box limits the grid too
        reach = scenario.uav.max_speed * scenario.horizon / 2.0
        centre = (scenario.start + scenario.end) / 2.0
        lo, hi = np.maximum(lo, centre - reach), np.minimum(hi, centre + reach)
        hi = np.maximum(hi, lo)
    span = hi - lo
    n = np.maximum(2, np.ceil(span * GRID_PER_ALTITUDE / h).astype(int) + 1)
    while n[0] * n[1] > MAX_GRID_POINTS:
        n = np.maximum(2, (n * 0.8).astype(int))
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n[0]), np.linspace(lo[1], hi[1], n[1]))
    maxima = [m.point for m in static_optimum(_weighted(scenario, scenario.weights)).local_maxima]
    parts = [np.column_stack([gx.ravel(), gy.ravel()]), users, np.asarray(maxima, dtype=float)]
    if reachable:
        parts += [_ellipse_boundary(scenario, 256),
                  scenario.start + np.linspace(0, 1, 17)[:, None] * (scenario.end - scenario.start)]
    points = np.vstack(parts)
    if reachable:  # the start and the end are reachable whatever the rounding
        points = np.vstack([points[in_ellipse(scenario, points)], scenario.start[None],
                            scenario.end[None]])
    if has_airspace(scenario):  # only free points (the start and the end are)
        points = points[points_free(scenario, points)]
    return points


def _ratios(values: np.ndarray, inverse: np.ndarray) -> np.ndarray:
    """``values * inverse`` (rates over shares), finite: shares may span 600 decades."""
    with np.errstate(over="ignore"):
        return np.minimum(values * inverse, _HUGE)


#: Rates over shares are clipped here (a user that far from binding never binds).
_HUGE = 1e300


def _pricing(scenario: Scenario, weights: np.ndarray, reachable: bool) -> np.ndarray:
    """Local maxima of the weighted sum-rate with ``weights`` (in the ellipse if reachable)."""
    # The maxima do not change with the scale of the weights; keep them near 1.
    weighted = _weighted(scenario, weights / np.max(weights))
    optimum = static_optimum(weighted)
    points = np.asarray([m.point for m in optimum.local_maxima], dtype=float).reshape(-1, 2)
    if reachable:
        points = points[in_ellipse(scenario, points)]
        best = reachable_optimum(weighted, optimum)
        points = np.vstack([points, np.asarray(best.point)[None]])
        points = points[in_ellipse(scenario, points)]
    return points


def time_sharing(
    scenario: Scenario,
    *,
    shares: str | None = None,
    reachable: bool = False,
    tol: float = 1e-7,
    max_rounds: int = 60,
) -> TimeSharing:
    """The best time sharing between hover points for max-min fairness (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The users, channel and altitude (and, with ``reachable``, start, end, V and T).
    shares : {"weight", "demand"}, optional
        What divides each user's average rate; default from the scenario's objective
        (:func:`shares_of`).
    reachable : bool
        Restrict the hover points to the reachable ellipse ``|p - start| + |p - end| <= V T``.
    tol : float
        Stop the column generation when no candidate and no local maximum of C_lambda
        exceeds the LP's value by more than this (relative).
    max_rounds : int
        At most this many LP solves.

    Returns
    -------
    TimeSharing
    """
    share = shares_of(scenario, shares)
    served = np.flatnonzero(~np.isnan(share))
    inverse = 1.0 / share[served]
    pool = candidate_points(scenario, served, reachable)
    columns = _ratios(rates(scenario, pool)[:, served], inverse).T  # (K_s, M)
    merge = 1e-7 * scenario.uav.altitude
    rounds = 0
    hint = None
    while True:
        rounds += 1
        solution = max_min_lp(columns, dual_hint=hint, tol=tol)
        hint = solution.dual
        weights = np.zeros(scenario.n_users)
        weights[served] = _ratios(solution.dual, inverse)
        new = _pricing(scenario, weights, reachable)
        if new.size:
            fresh = np.array([np.min(np.linalg.norm(pool - p, axis=1)) > merge for p in new])
            new = new[fresh]
        dual_value = float(np.max(solution.dual @ columns))
        if new.size:
            new_columns = _ratios(rates(scenario, new)[:, served], inverse).T
            dual_value = max(dual_value, float(np.max(solution.dual @ new_columns)))
            pool = np.vstack([pool, new])
            columns = np.hstack([columns, new_columns])
        if dual_value <= solution.value * (1.0 + tol) or rounds >= max_rounds:
            break
    mu = solution.mu
    support = np.flatnonzero(mu > SUPPORT_TOL * mu.max())
    fractions = mu[support]
    points, fractions = _merge_close(scenario, served, inverse, pool[support], fractions)
    order = np.argsort(-fractions, kind="stable")
    points, fractions = points[order], fractions[order] / fractions.sum()
    average = fractions @ rates(scenario, points)
    value = float(np.min(_ratios(average[served], inverse)))
    dual = np.zeros(scenario.n_users)
    dual[served] = solution.dual
    return TimeSharing(points=points, fractions=fractions, value=value, rates=average,
                       shares=share, share_kind=share_kind(scenario, shares), dual=dual,
                       dual_value=max(dual_value, value),
                       reachable=reachable, n_candidates=int(pool.shape[0]), rounds=rounds)


#: Support points closer than this (in altitudes) are merged into one when that costs
#: nothing (two points straddling a maximum of C_lambda on the ellipse's boundary).
_MERGE_ALTITUDES = 1e-2
#: ... and the relative loss of value accepted for it.
_MERGE_LOSS = 1e-7


def _merge_close(
    scenario: Scenario, served: np.ndarray, inverse: np.ndarray, points: np.ndarray,
    fractions: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Merge support points closer than ``_MERGE_ALTITUDES`` when the value barely drops."""
    limit = _MERGE_ALTITUDES * scenario.uav.altitude

    def value_of(p: np.ndarray, f: np.ndarray) -> float:
        return float(np.min(_ratios((f @ rates(scenario, p))[served], inverse)))

    current = value_of(points, fractions)
    merged = True
    while merged and points.shape[0] > 1:
        merged = False
        gaps = np.linalg.norm(points[:, None] - points[None], axis=-1)
        gaps[np.diag_indices_from(gaps)] = np.inf
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        if gaps[i, j] > limit:
            break
        total = fractions[i] + fractions[j]
        centre = (fractions[i] * points[i] + fractions[j] * points[j]) / total
        rest = [r for r in range(points.shape[0]) if r not in (i, j)]
        if has_airspace(scenario) and not points_free(scenario, centre)[0]:
            break  # two points on a zone's border: their middle may be inside it
        trial_p = np.vstack([points[rest], centre[None]])
        trial_f = np.concatenate([fractions[rest], [total]])
        trial = value_of(trial_p, trial_f)
        if trial >= current * (1.0 - _MERGE_LOSS):
            points, fractions, current, merged = trial_p, trial_f, trial, True
    return points, fractions


__all__ = [
    "LpSolution",
    "TimeSharing",
    "candidate_points",
    "in_ellipse",
    "max_min_lp",
    "share_kind",
    "shares_of",
    "time_sharing",
]
