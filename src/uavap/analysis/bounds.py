"""Upper bounds on the optimal objective: no feasible plan can beat them.

The lens bound of the weighted sum (:mod:`uavap.analysis.lens`, re-exported here) and the
bounds of the other objectives built on it: every user's bits
(:func:`per_user_bits_bound`), the objective's own bound (:func:`objective_upper_bound`),
energy objectives, max-min fairness (time sharing over cells, a relaxed dual) and a
certified lower bound on the minimum mission time.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

from uavap.analysis.lens import (
    _SAFETY,
    DEFAULT_INTERVALS,
    UpperBound,
    _distance_to_lens,
    _time_grid,
    upper_bound,
)
from uavap.analysis.taylor import hessian_bounds
from uavap.analysis.timesharing import (
    TimeSharing,
    candidate_points,
    max_min_lp,
    shares_of,
    time_sharing,
)
from uavap.model.channel import (
    _CHUNK_ENTRIES,
    rates,
    sum_rate,
    sum_rate_gradient,
    user_rate_profile,
)
from uavap.model.energy_problems import scenario_cheapest_flight
from uavap.model.limits import check_memory
from uavap.model.objective import MaxMin, WeightedSumRate
from uavap.model.scenario import Scenario


def per_user_bits_bound(scenario: Scenario, *, n_intervals: int = DEFAULT_INTERVALS) -> np.ndarray:
    """Rigorous upper bounds of every user's bits ``b_k`` over any feasible plan, shape (K,).

    The same lens relaxation as :func:`upper_bound`, user by user: on each time interval
    user k's rate is at most its rate at the closest point of the enclosing lens.
    """
    check_memory(n_intervals * 96.0 + scenario.n_users * 64.0, "n_intervals", n_intervals,
                 f"the per-user bounds ({n_intervals:,} intervals)", "use fewer intervals")
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    grid = _time_grid(horizon, n_intervals)
    t_a, t_b = grid[:-1], grid[1:]
    users = scenario.user_positions
    out = np.zeros(scenario.n_users)
    step = max(1, _CHUNK_ENTRIES // (4 * scenario.n_users))
    for lo in range(0, n_intervals, step):
        hi = min(lo + step, n_intervals)
        dist = _distance_to_lens(
            users, scenario.start, speed * t_b[lo:hi], scenario.end, speed * (horizon - t_a[lo:hi])
        )
        dist = np.maximum(dist * (1 - _SAFETY) - _SAFETY * scenario.uav.altitude, 0.0)
        out += (t_b[lo:hi] - t_a[lo:hi]) @ user_rate_profile(scenario, dist)
    return out * (1 + _SAFETY) ** 2


def objective_upper_bound(scenario: Scenario) -> float | None:
    """A rigorous upper bound of the scenario's objective over every feasible plan, or None.

    An additive objective ``sum_k c_k b_k`` with ``c >= 0`` gets the lens bound of
    :func:`upper_bound` with weights ``c``; max-min fairness gets
    :func:`max_min_upper_bound`; any other objective that is non-decreasing in every
    user's bits gets its value at :func:`per_user_bits_bound`; otherwise None.
    """
    objective = scenario.objective
    if isinstance(objective, MaxMin):
        return max_min_upper_bound(scenario).value
    if objective.uses_energy:
        return energy_objective_bound(scenario)
    weights = objective.rate_weights(scenario) if objective.additive else None
    if weights is not None and (weights >= 0).all():
        if weights is not scenario.weights and not np.array_equal(weights, scenario.weights):
            scenario = scenario.with_weights(weights)
        return upper_bound(scenario).value
    if not objective.monotone:
        return None
    value = objective.bound(scenario, per_user_bits_bound(scenario))
    return None if value is None else float(value)


def energy_objective_bound(scenario: Scenario) -> float | None:
    """The bound of an energy objective (``energy_efficiency``, ``min_energy``).

    ``energy_efficiency``: the lens bound of the weighted sum over the least energy of any
    admissible plan (:func:`uavap.model.energy.cheapest_flight`, rigorous), a bound of
    bits per joule; ``min_energy``: that least energy, a lower bound (its demands are not
    used, so the bound is loose when they force a detour). Another energy objective: its
    own :meth:`Objective.bound` of the per-user bits bounds.
    """
    objective = scenario.objective
    if objective.kind == "energy_efficiency":
        least = scenario_cheapest_flight(scenario).lower_bound
        if not least > 0:
            return None
        plain = replace(scenario, objective=WeightedSumRate())
        return upper_bound(plain).value / least
    value = objective.bound(scenario, per_user_bits_bound(scenario))
    return None if value is None else float(value)


# ---------------------------------------------------------------- max-min fairness
#
# For every feasible plan and every lambda >= 0 over the served users,
#
#     min_k b_k / s_k  <=  sum_k lambda_k b_k / s_k / sum_k lambda_k,
#
# and the right-hand side is a weighted sum of the bits: any bound of the throughput with
# weights lambda_k / s_k bounds the max-min value (weak duality). Linear programs only
# choose lambda, so their tolerances cannot break rigour (docs/theory.md, "Max-min fairness
# at large T").

DEFAULT_RELAXED_INTERVALS = 200
DEFAULT_RELAXED_ROUNDS = 60


@dataclass(frozen=True)
class MaxMinBound:
    """Rigorous upper bounds of ``min_k b_k / s_k`` over every feasible plan.

    Attributes
    ----------
    value : float
        The smallest of ``per_user``, ``cells`` and ``lens``.
    per_user : float
        ``min_k UB_k / s_k`` with every user's own lens bound (:func:`per_user_bits_bound`).
    cells : float
        ``T max_E C_lambda`` over the reachable ellipse E with the time-sharing dual weights
        ``lambda_k / s_k`` (branch and bound on cells, :func:`max_over_ellipse`): the
        large-T bound; the path's time-average position distribution is a probability on
        E, so ``(1/T) min_k b_k / s_k`` is at most the time-sharing value over E, which is
        at most ``max_E C_lambda`` for every lambda in the simplex.
    lens : float
        The weighted-sum lens bound (:func:`upper_bound`) with weights ``lambda_k / s_k``,
        over ``sum lambda``, for the better of the time-resolved relaxation's dual and the
        time-sharing dual: the tightest at moderate T.
    dual : ndarray (K,)
        The lambda of ``lens`` (0 for users not served), summing to 1.
    time_sharing : float
        ``T`` times the time-sharing value over E (travel for free): not a bound, the value
        ``cells`` converges to.
    relaxation : float
        The value of the time-resolved relaxation on its candidate points (each time
        interval at any point of its lens, no path between): not rigorous, the estimate
        that chose ``dual``.
    """

    value: float
    per_user: float
    cells: float
    lens: float
    dual: np.ndarray
    time_sharing: float
    relaxation: float


def _cell_distance(centres: np.ndarray, sides: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Distance from ``point`` to each axis-aligned cell, shrunk for rounding (outward)."""
    gap = np.maximum(np.abs(centres - point) - sides[:, None] / 2.0, 0.0)
    return np.maximum(np.hypot(gap[:, 0], gap[:, 1]) * (1 - _SAFETY), 0.0)


def _cell_value_bounds(scenario: Scenario, centres: np.ndarray, sides: np.ndarray) -> np.ndarray:
    """Upper bounds of C (the scenario's weights) over square cells, second order.

    Over a cell of centre c and half-side a, Taylor's theorem gives
    ``C(p) <= C(c) + |grad C(c)| a sqrt(2) + M+ a^2`` with M an upper bound of the largest
    eigenvalue of the Hessian over the cell (:func:`uavap.analysis.taylor.hessian_bounds`,
    with the distances to the cell itself). Near a maximum the gradient vanishes and the bound
    is off by O(a^2), where the first-order bound ``sum_k w_k f_k(dist(u_k, cell))`` is off
    by O(a); the smaller of the two is returned, rounded outward.
    """
    users = scenario.user_positions
    weights = scenario.weights
    half = sides / 2.0
    values = np.asarray(sum_rate(scenario, centres), dtype=float)
    gradient = np.linalg.norm(sum_rate_gradient(scenario, centres), axis=-1)
    first = np.empty(centres.shape[0])
    curvature = np.empty(centres.shape[0])
    step = max(1, _CHUNK_ENTRIES // scenario.n_users)
    for lo in range(0, centres.shape[0], step):
        offset = np.abs(centres[lo : lo + step, None, :] - users[None])
        a = half[lo : lo + step, None, None]
        gap = np.maximum(offset - a, 0.0)
        r_min = np.maximum(np.hypot(gap[..., 0], gap[..., 1]) * (1 - _SAFETY)
                           - _SAFETY * scenario.uav.altitude, 0.0)
        far = offset + a
        r_max = np.hypot(far[..., 0], far[..., 1]) * (1 + _SAFETY)
        first[lo : lo + step] = user_rate_profile(scenario, r_min) @ weights
        curvature[lo : lo + step] = hessian_bounds(scenario, r_min, r_max) @ weights
    margin = 1 + 1e-10
    taylor = (values * margin + gradient * margin * half * np.sqrt(2.0) * margin
              + np.maximum(curvature * margin, 0.0) * half**2 * margin)
    return np.minimum(first * (1 + 4 * _SAFETY), taylor * margin)


def max_over_ellipse(
    scenario: Scenario, weights: np.ndarray | None = None, *, rtol: float = 1e-7,
    max_rounds: int = 60,
) -> float:
    """A rigorous upper bound of ``max C_w(p)`` over ``|p - start| + |p - end| <= V T``.

    Branch and bound on square cells covering the ellipse (cells farther than V T from
    start plus end are dropped: they hold no point of it) with the second-order bounds of
    :func:`_cell_value_bounds`; each round splits the cells whose bound is above the
    middle of the gap between the best bound and the best value at a cell centre inside
    the ellipse, until the gap is within ``rtol`` (relative) or ``max_rounds`` pass.

    Parameters
    ----------
    scenario : Scenario
    weights : ndarray (K,), optional
        Non-negative weights of C_w (default the scenario's).
    rtol : float
        Target relative gap between the bound and the best value found.
    max_rounds : int
        At most this many rounds of splitting.
    """
    if weights is not None:
        scenario = scenario.with_objective(WeightedSumRate()).with_weights(
            [float(w) for w in weights])
    reach = scenario.uav.max_speed * scenario.horizon
    centre = (scenario.start + scenario.end) / 2.0
    # The ellipse lies in the disk of radius V T / 2 around the midpoint of start and end.
    half = reach / 2.0 * (1 + 1e-9) + _SAFETY * scenario.uav.altitude
    n_side = 32
    side = 2.0 * half / n_side
    axis = -half + side * (np.arange(n_side) + 0.5)
    gx, gy = np.meshgrid(centre[0] + axis, centre[1] + axis, indexing="ij")
    offsets = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], dtype=float) / 4.0

    def bounded(centres: np.ndarray, sides: np.ndarray) -> tuple[np.ndarray, ...]:
        keep = (_cell_distance(centres, sides, scenario.start)
                + _cell_distance(centres, sides, scenario.end)) <= reach * (1 + 1e-12)
        centres, sides = centres[keep], sides[keep]
        inside = (np.linalg.norm(centres - scenario.start, axis=1)
                  + np.linalg.norm(centres - scenario.end, axis=1)) <= reach
        best = float(np.max(sum_rate(scenario, centres[inside]))) if inside.any() else -np.inf
        return centres, sides, _cell_value_bounds(scenario, centres, sides), best

    centres = np.column_stack([gx.ravel(), gy.ravel()])
    centres, sides, bounds, low = bounded(centres, np.full(centres.shape[0], side * (1 + 1e-9)))
    for end_point in (scenario.start, scenario.end):  # always in the ellipse
        low = max(low, float(sum_rate(scenario, end_point)))
    for _ in range(max_rounds):
        top = float(bounds.max())
        if top <= low * (1 + rtol):
            break
        parents = np.flatnonzero(bounds > (low + top) / 2.0)
        parents = parents[np.argsort(-bounds[parents], kind="stable")[:4096]]
        split = np.zeros(bounds.size, dtype=bool)
        split[parents] = True
        children = (centres[split][:, None, :]
                    + offsets[None] * sides[split][:, None, None]).reshape(-1, 2)
        child_sides = np.repeat(sides[split] / 2.0 * (1 + 1e-9), 4)
        children, child_sides, child_bounds, best = bounded(children, child_sides)
        low = max(low, best)
        centres = np.vstack([centres[~split], children])
        sides = np.concatenate([sides[~split], child_sides])
        bounds = np.concatenate([bounds[~split], child_bounds])
    return float(bounds.max())


def _lens_bound(scenario: Scenario, served: np.ndarray, inverse: np.ndarray,
                weights: np.ndarray) -> float:
    """``UB(lambda / s) / sum(lambda)``: the lens bound of the weighted bits, rigorous."""
    weights = np.maximum(np.asarray(weights, dtype=float), 0.0)
    full = np.zeros(scenario.n_users)
    full[served] = weights * inverse
    weighted = scenario.with_objective(WeightedSumRate()).with_weights(full.tolist())
    return upper_bound(weighted).value / float(weights.sum()) * (1 + 4 * _SAFETY)


def _relaxed_dual(
    scenario: Scenario, served: np.ndarray, inverse: np.ndarray, sharing: TimeSharing,
    n_intervals: int, rounds: int,
) -> tuple[float, np.ndarray]:
    """The value and dual weights of the time-resolved relaxation, on candidate points.

    A relaxed plan sits, on each time interval, at any point of the interval's lens
    (``|p - start| <= V t``, ``|p - end| <= V (T - t)`` at its middle time), with no path
    between; the best mix of relaxed plans for max-min is a column generation (the
    best relaxed plan for the master's dual weights joins the columns until none beats
    the master). Points: the time-sharing candidates (grid around the users, the local
    maxima), the straight line and the boundaries of the lenses. Not rigorous (the points
    are a sample): it only chooses the weights of the rigorous lens bound.
    """
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    grid = _time_grid(horizon, n_intervals)
    middle, durations = (grid[:-1] + grid[1:]) / 2.0, np.diff(grid)
    start, end = scenario.start, scenario.end
    angles = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
    circle = np.column_stack([np.cos(angles), np.sin(angles)])
    parts = [candidate_points(scenario, served), *sharing.points[None]]
    for t in middle[:: max(1, n_intervals // 50)]:
        parts += [start + speed * t * circle, end + speed * (horizon - t) * circle]
    points = np.vstack(parts)
    to_start = np.linalg.norm(points - start, axis=1)
    to_end = np.linalg.norm(points - end, axis=1)
    usable = ((to_start[None, :] <= speed * middle[:, None])
              & (to_end[None, :] <= speed * (horizon - middle[:, None])))
    # The straight line at constant speed gives every interval a usable point.
    points = np.vstack([points, start + (middle / horizon)[:, None] * (end - start)])
    usable = np.hstack([usable, np.eye(n_intervals, dtype=bool)])
    values = (rates(scenario, points)[:, served] * inverse).T  # (K_s, P)

    def plan(weights: np.ndarray) -> np.ndarray:
        score = np.where(usable, (weights @ values)[None, :], -np.inf)
        return values[:, np.argmax(score, axis=1)] @ durations

    columns = [plan(w) for w in (sharing.dual[served], *np.eye(served.size))]
    master = max_min_lp(np.column_stack(columns))
    for _ in range(rounds):
        column = plan(master.dual)
        if master.dual @ column <= master.value * (1 + 1e-7):
            break
        columns.append(column)
        master = max_min_lp(np.column_stack(columns))
    return master.value, master.dual


@functools.lru_cache(maxsize=32)  # scenarios are immutable; auto's bound asks again for the dual
def max_min_upper_bound(
    scenario: Scenario,
    *,
    shares: str | None = None,
    n_intervals: int = DEFAULT_RELAXED_INTERVALS,
    rounds: int = DEFAULT_RELAXED_ROUNDS,
    lens: bool = True,
) -> MaxMinBound:
    """Rigorous upper bound of the max-min value ``min_k b_k / s_k`` of every feasible plan.

    The smallest of three bounds (see :class:`MaxMinBound`): every user's own lens bound
    over its share; ``T`` times the maximum over the reachable ellipse of the weighted
    sum-rate with the time-sharing dual weights (tight for large T); and the weighted-sum
    lens bound with the weights of the time-resolved relaxation (tight for moderate T).
    Every number is a bound whatever the weights (weak duality), so the LPs and the
    sampled relaxation only choose weights (docs/theory.md).

    Parameters
    ----------
    scenario : Scenario
    shares : {"weight", "demand"}, optional
        What divides the bits; default from the scenario's objective (the demands for
        ``min_time``).
    n_intervals : int
        Time intervals of the relaxation that chooses the weights.
    rounds : int
        At most this many rounds of its column generation.
    lens : bool
        Evaluate the lens bound (the tightest at moderate T; two calls of
        :func:`upper_bound`, about 0.1-0.3 s each on the default scenario).

    Returns
    -------
    MaxMinBound
    """
    share = shares_of(scenario, shares)
    served = np.flatnonzero(~np.isnan(share))
    inverse = 1.0 / share[served]
    horizon = scenario.horizon
    per_user = float(np.min(per_user_bits_bound(scenario)[served] * inverse)) * (1 + _SAFETY)

    sharing = time_sharing(scenario, shares=shares, reachable=True)
    hint = sharing.dual[served]
    weights = np.zeros(scenario.n_users)
    weights[served] = hint * inverse
    cells = horizon * max_over_ellipse(scenario, weights) * (1 + 4 * _SAFETY)

    relaxation, relaxed = _relaxed_dual(scenario, served, inverse, sharing, n_intervals, rounds)
    lens_bound, best = np.inf, relaxed
    if lens:
        for candidate in (relaxed, hint):
            bound = _lens_bound(scenario, served, inverse, candidate)
            if bound < lens_bound:
                lens_bound, best = bound, candidate
    dual = np.zeros(scenario.n_users)
    dual[served] = np.maximum(best, 0.0) / float(np.maximum(best, 0.0).sum())
    dual.flags.writeable = False  # the bound is cached and shared
    return MaxMinBound(value=min(per_user, cells, lens_bound), per_user=per_user, cells=cells,
                       lens=lens_bound, dual=dual, time_sharing=horizon * sharing.value,
                       relaxation=relaxation)


def min_time_lower_bound(scenario: Scenario, *, rtol: float = 1e-3) -> float:
    """A certified lower bound of the shortest horizon that meets every served demand.

    If no plan of horizon T reaches ``min_k b_k / D_k >= 1`` then no shorter horizon does
    either (a plan that meets the demands sooner waits at the end), so every T whose
    max-min upper bound with the demands as shares (:func:`max_min_upper_bound`) is below
    1 is a lower bound of the minimum mission time. Starting from the trivial bounds
    ``|end - start| / V`` and ``max_k D_k / R_k(0)`` (no user ever gets more than its rate
    from straight above), a safeguarded false-position search (Illinois) on T narrows the
    bracket [certified lower bound, horizon whose bound reaches 1] to ``rtol`` (relative)
    and returns its lower end. Each step costs one bound (0.1-0.4 s on the default
    scenario).

    Parameters
    ----------
    scenario : Scenario
        Every user with ``w_k > 0`` needs a demand; the horizon, objective and constraints
        are not used.
    rtol : float
        Relative width of the final bracket.

    Returns
    -------
    float
        A horizon below which no plan meets every demand.

    Raises
    ------
    ValidationError
        If a served user has no demand.
    """
    problem = scenario.with_objective(MaxMin(shares="demand"))  # validates the demands
    if problem.constraints:  # not used by the bound; some (energy budgets) tie to the horizon
        problem = replace(problem, constraints=())
    served = np.flatnonzero(problem.weights > 0)
    peak = user_rate_profile(problem, np.zeros(problem.n_users))[served]
    low = max(problem.min_horizon, float(np.max(problem.demands[served] / peak)))
    low *= 1 - 1e-12

    def excess(horizon: float) -> float:
        trial = problem.with_horizon(horizon)
        return max_min_upper_bound(trial, shares="demand").value - 1.0

    f_low = excess(max(low, problem.min_horizon))
    if f_low >= 0:
        return low
    high = max(2.0 * low, problem.horizon)
    f_high = excess(high)
    while f_high < 0:  # the bound grows at least like T times the time-sharing value
        low, f_low = high, f_high
        high *= 2.0
        f_high = excess(high)
    side = 0
    while high - low > rtol * high:
        guess = high - f_high * (high - low) / (f_high - f_low)
        width = high - low
        guess = min(max(guess, low + 0.02 * width), high - 0.02 * width)
        value = excess(guess)
        if value < 0:
            low, f_low = guess, value
            if side == -1:
                f_high /= 2.0
            side = -1
        else:
            high, f_high = guess, value
            if side == 1:
                f_low /= 2.0
            side = 1
    return low


__all__ = [
    "MaxMinBound",
    "UpperBound",
    "energy_objective_bound",
    "max_min_upper_bound",
    "max_over_ellipse",
    "min_time_lower_bound",
    "objective_upper_bound",
    "per_user_bits_bound",
    "upper_bound",
]
