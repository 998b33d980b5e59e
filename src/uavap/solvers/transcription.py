"""The uniform-grid transcription shared by the gradient methods (``nlp``, ``sca``).

``[0, T]`` is split into ``N`` intervals of ``delta = T / N``; the waypoints ``p_0 = start``
.. ``p_N = end`` are flown straight at constant speed; the speed limit is
``|p_{i+1} - p_i| <= V delta``; every user's bits are the **composite Simpson rule along
each segment**, ``b_k = sum_i delta / 6 (R_k(p_i) + 4 R_k(m_i) + R_k(p_{i+1}))`` with the
midpoints ``m_i`` (error O(delta^4) against the evaluator's exact integral), and the
discretised objective is the scenario's objective of those bits.

Also here: the initial guesses (``"straight"``, ``"flyhover"``, a Trajectory or a Result),
the projection that makes any waypoints feasible, the objective scale and the shortcut for
T = |end - start| / V (the straight line is then the only plan).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from uavap.errors import ValidationError
from uavap.model.airspace import plan_admissible
from uavap.model.channel import rates, sum_rate
from uavap.model.energy_problems import objective_value
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result
from uavap.solvers.airspace_plans import grid_tour
from uavap.solvers.baselines import default_hover_point, flyhover_trajectory, straight_trajectory

INIT_NAMES = ("straight", "flyhover")


def check_init(init: Any, name: str = "init") -> None:
    """Validate an initial guess: one of :data:`INIT_NAMES`, a Trajectory or a Result."""
    rule = f"must be one of {INIT_NAMES}, a Trajectory or a Result"
    if isinstance(init, str):
        if init not in INIT_NAMES:
            raise ValidationError(name, rule, init)
    elif not isinstance(init, (Trajectory, Result)):
        raise ValidationError(name, rule, type(init).__name__)


def init_label(init: Any) -> str:
    """A short name of an initial guess for ``stats["init"]``."""
    return init if isinstance(init, str) else type(init).__name__


def is_shortest_horizon(scenario: Scenario) -> bool:
    """True when T = |end - start| / V (to rounding): the straight line is the only plan."""
    return scenario.uav.max_speed * scenario.horizon <= scenario.uav.travel_distance * (
        1.0 + 1e-12
    )


SHORTEST_HORIZON_MESSAGE = (
    "horizon = |end - start| / V: the straight line is the only feasible plan"
)


def initial_waypoints(
    scenario: Scenario, init: str | Trajectory | Result, n_intervals: int,
    hover_cache: dict | None = None,
) -> np.ndarray:
    """The initial guess on the N-grid, before projection, shape (N+1, 2).

    A trajectory (or a Result's) is rescaled in time to the horizon, so a plan for another
    T warm-starts this one. ``hover_cache`` memoises the fly-hover plan per (N, weights,
    horizon, speed) for solvers that are called many times.
    """
    n = int(n_intervals)
    if isinstance(init, Result):
        init = init.trajectory
    if isinstance(init, Trajectory):
        fractions = np.linspace(0.0, 1.0, n + 1)
        return init.sample(fractions * init.horizon)
    if init == "straight":
        return _on_grid(straight_trajectory(scenario, n), n)
    if hover_cache is None:
        return _on_grid(flyhover_trajectory(scenario, n), n)
    key = (n, *scenario.weights.tolist(), scenario.horizon, scenario.uav.max_speed)
    if key not in hover_cache:
        if len(hover_cache) > 32:
            hover_cache.clear()
        hover_cache[key] = _on_grid(flyhover_trajectory(scenario, n), n)
    return hover_cache[key]


def _on_grid(trajectory: Trajectory, n: int) -> np.ndarray:
    """Waypoints on the uniform N-grid (with no-fly zones a plan may come on its own grid)."""
    if trajectory.n_segments == n and np.allclose(
            np.diff(trajectory.times), trajectory.horizon / n, rtol=1e-9, atol=0.0):
        return trajectory.waypoints
    return trajectory.resample(n).waypoints


def project_to_feasible(
    waypoints: np.ndarray, start: np.ndarray, end: np.ndarray, step_limit: float
) -> tuple[np.ndarray, float]:
    """Pin the end points and bring every step within ``step_limit``.

    The plan is blended with the straight line at constant speed,
    ``p(lam) = (1 - lam) p + lam q``, by the smallest ``lam`` in [0, 1] that makes every
    step no longer than ``step_limit`` (steps are convex in ``lam`` and the straight line's
    steps ``|end - start| / N`` are within the limit whenever the scenario is feasible).

    Parameters
    ----------
    waypoints : ndarray, shape (N+1, 2)
    start, end : ndarray, shape (2,)
    step_limit : float
        ``V * delta``.

    Returns
    -------
    waypoints : ndarray, shape (N+1, 2)
        A copy, pinned and projected.
    lam : float
        The blend factor used (0 when nothing had to change but the end points).
    """
    p = np.array(waypoints, dtype=float, copy=True)
    p[0], p[-1] = start, end
    n = p.shape[0] - 1
    line = start + np.linspace(0.0, 1.0, n + 1)[:, None] * (end - start)
    line[-1] = end
    line_step = float(np.linalg.norm(end - start)) / n
    lengths = np.linalg.norm(np.diff(p, axis=0), axis=1)
    over = lengths > step_limit
    if not np.any(over):
        return p, 0.0
    if line_step >= step_limit:
        return line, 1.0
    # |(1 - lam) d + lam s| <= (1 - lam)|d| + lam |s| <= limit  <=  lam >= (|d|-limit)/(|d|-|s|)
    need = (lengths[over] - step_limit) / (lengths[over] - line_step)
    lam = float(min(1.0, need.max() * (1.0 + 1e-6) + 1e-15))
    out = (1.0 - lam) * p + lam * line
    out[0], out[-1] = start, end
    return out, lam


def admissible_seeds(sc: Scenario, init: Any, n: int) -> Iterator[np.ndarray]:
    """Admissible plans on the N-grid, within the speed limit: the guess, then built ones."""
    limit = sc.uav.max_speed * sc.horizon / n
    with contextlib.suppress(ValidationError):
        raw = initial_waypoints(sc, init, n)
        pts, _ = project_to_feasible(raw, sc.start, sc.end, limit)
        if plan_admissible(sc, pts):
            yield pts
    with contextlib.suppress(ValidationError):
        plan = grid_tour(sc, n, [default_hover_point(sc)])
        if plan is not None:
            yield plan.waypoints
    plan = grid_tour(sc, n, [], constant_speed=True)
    if plan is not None:
        yield plan.waypoints


def rate_reference(scenario: Scenario, weights: np.ndarray | None = None) -> float:
    """``C_ref = sum_k w_k log2(1 + g_k h^-alpha)``, an upper bound of C (objective scale)."""
    w = scenario.weights if weights is None else np.asarray(weights, dtype=float)
    h = scenario.uav.altitude
    peak = np.log1p(scenario.snr_gains * h ** (-scenario.channel.path_loss_exponent)) / math.log(2)
    return float(w @ peak)


def objective_scale(scenario: Scenario, waypoints: np.ndarray) -> float:
    """The scale of the weighted-sum objective of one solve.

    ``C_ref`` (the bound ``sum_k w_k log2(1 + g_k h^-alpha)``), unless the rates along the
    initial waypoints are below 1 % of it (wide maps, low SNR): then their mean, floored at
    ``1e-9 C_ref``. With ``C_ref`` there, IPOPT's tolerances were 10^4 times too loose in
    relative terms: it stopped 3e-6 short of the optimum and took twice the iterations.
    (Scaling by the mean everywhere was tried and made IPOPT slower on the default
    scenario, so the switch is one-sided.)
    """
    bound = rate_reference(scenario)
    mean = float(np.mean(sum_rate(scenario, waypoints)))
    return bound if mean >= 0.01 * bound else max(mean, 1e-9 * bound)


def quadrature_points(waypoints: np.ndarray) -> np.ndarray:
    """The points of the Simpson rule that move: interior nodes, then midpoints, (2N-1, 2)."""
    p = np.asarray(waypoints, dtype=float)
    return np.vstack([p[1:-1], (p[1:] + p[:-1]) / 2.0])


def simpson_weights(n_intervals: int) -> np.ndarray:
    """Simpson weights of :func:`quadrature_points` in units of delta: 1/3 and 2/3."""
    return np.concatenate([np.full(n_intervals - 1, 2.0 / 6.0), np.full(n_intervals, 4.0 / 6.0)])


def simpson_bits(scenario: Scenario, waypoints: np.ndarray) -> np.ndarray:
    """Every user's bits by the Simpson rule along the uniform plan ``waypoints``, (K,)."""
    p = np.asarray(waypoints, dtype=float)
    n = p.shape[0] - 1
    delta = scenario.horizon / n
    nodes = rates(scenario, p)
    mids = rates(scenario, (p[1:] + p[:-1]) / 2.0)
    return delta / 6.0 * (nodes[:-1].sum(0) + nodes[1:].sum(0) + 4.0 * mids.sum(0))


def simpson_objective(scenario: Scenario, waypoints: np.ndarray) -> float:
    """The discretised objective of the uniform plan ``waypoints`` (N+1, 2).

    For the paper's weighted sum this is ``J = sum_i delta / 6 (C(p_i) + 4 C(m_i) +
    C(p_{i+1}))`` computed from C directly; any other objective gets its value of
    :func:`simpson_bits`.
    """
    if scenario.objective.uses_energy:
        plan = Trajectory.uniform(waypoints, scenario.horizon)
        return objective_value(scenario, simpson_bits(scenario, waypoints), plan)
    if scenario.objective.kind != "weighted_sum":
        return float(scenario.objective.value(scenario, simpson_bits(scenario, waypoints)))
    p = np.asarray(waypoints, dtype=float)
    n = p.shape[0] - 1
    delta = scenario.horizon / n
    nodes = sum_rate(scenario, p)
    mids = sum_rate(scenario, (p[1:] + p[:-1]) / 2.0)
    return float(delta / 6.0 * (nodes[:-1].sum() + nodes[1:].sum() + 4.0 * mids.sum()))


__all__ = [
    "INIT_NAMES",
    "SHORTEST_HORIZON_MESSAGE",
    "check_init",
    "init_label",
    "initial_waypoints",
    "is_shortest_horizon",
    "objective_scale",
    "project_to_feasible",
    "quadrature_points",
    "rate_reference",
    "simpson_bits",
    "simpson_objective",
    "simpson_weights",
]
