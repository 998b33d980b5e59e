"""Props. 1-3 of the paper for one plan: through x*, at max speed away from it, bounded loss.

* **Prop. 1** (T -> infinity): the optimal trajectory passes through x* = argmax C.
  :func:`prop1_report` measures the exact distance from the piecewise-linear path to x*
  (point-to-segment, :func:`distance_to_point`) and the time spent within ``distance_tol``
  of x* (:func:`time_within`).
* **Prop. 2**: except at x*, the UAV flies at the maximum speed V. :func:`prop2_report`
  measures the time flown at an intermediate speed (neither hovering nor at V,
  :func:`speed_classes`).
* **Prop. 3**: the time spent away from x* stays bounded as T grows. For one plan
  :func:`prop3_report` compares its loss ``C* T - J`` with that of the fly-hover-fly plan
  (see :mod:`uavap.checks`; the study over growing T is :mod:`uavap.checks.horizon`).

Tolerances (module constants, all overridable in :func:`uavap.checks.check_result`)
---------------------------------------------------------------------------------
``DISTANCE_TOL_PER_ALTITUDE = 1/20``: "at x*" means within ``altitude / 20``. C varies on
the length scale of the altitude; at h/20 it is within ~0.1 % of C* in the default
scenario, and a uniformly sampled plan with the default step (``h / 10``) keeps hover
waypoints exactly at x*.

``SPEED_TOL = 1e-3``: a segment hovers when ``speed <= SPEED_TOL V`` and flies at max speed
when ``speed >= (1 - SPEED_TOL) V``; far above the solvers' feasibility noise (~1e-8) and
below any slowdown that matters. A plan on a time grid cannot arrive at x* exactly on a
grid time, so each hover arc may have one partial-speed segment on each side: Prop. 2
allows an intermediate-speed time of ``2 max(1, n_hover_arcs) * delta`` for a plan on a
uniform grid of step ``delta`` (:func:`grid_step`), none for an exact construction. Time at
an intermediate speed within the distance tolerance of x* does not count (it is "at x*";
the discrete optimum slows down geometrically over its last few steps to x*).

``LOSS_RTOL = 1e-6``: Prop. 3's loss check passes when ``J >= J_flyhover - LOSS_RTOL C* T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavap.analysis.static import StaticOptimum
from uavap.model.evaluation import throughput
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.solvers.baselines import flyhover_trajectory

DISTANCE_TOL_PER_ALTITUDE = 1.0 / 20.0
SPEED_TOL = 1e-3
LOSS_RTOL = 1e-6


# --------------------------------------------------------------------------- report types


@dataclass(frozen=True)
class Prop1Report:
    """Prop. 1: whether the plan passes through x*.

    Attributes
    ----------
    distance : float
        Minimum over the path of the distance to x* (exact for the linear segments).
    closest_time : float
        A time at which that minimum is attained.
    tolerance : float
        Radius of "at x*" (``altitude * DISTANCE_TOL_PER_ALTITUDE`` by default).
    time_within : float
        Time spent within ``tolerance`` of x* (exact for the linear segments).
    time_away : float
        ``horizon - time_within``.
    travel_time : float
        ``(|x* - start| + |end - x*|) / V``, the least time away of a plan through x*.
    """

    distance: float
    closest_time: float
    tolerance: float
    time_within: float
    time_away: float
    travel_time: float


@dataclass(frozen=True)
class Prop2Report:
    """Prop. 2: away from x*, fly at max speed.

    Attributes
    ----------
    hover_time : float
        Time on segments with ``speed <= speed_tol V``.
    max_speed_time : float
        Time on segments with ``speed >= (1 - speed_tol) V``.
    slow_time : float
        The rest: time at an intermediate speed.
    slow_time_away : float
        The part of ``slow_time`` spent farther than the distance tolerance from x*.
    fraction_at_max_speed : float
        ``max_speed_time / (horizon - hover_time)`` (1 when the plan only hovers).
    allowance : float
        Intermediate-speed time allowed for the grid (see module docstring).
    n_hover_arcs : int
        Maximal runs of hover segments.
    speed_tol : float
        The relative speed tolerance used.
    """

    hover_time: float
    max_speed_time: float
    slow_time: float
    slow_time_away: float
    fraction_at_max_speed: float
    allowance: float
    n_hover_arcs: int
    speed_tol: float


@dataclass(frozen=True)
class Prop3Report:
    """Prop. 3 for one plan: its loss ``C* T - J`` against the fly-hover-fly reference.

    Attributes
    ----------
    throughput : float
        J of the plan (the evaluator's).
    reference_throughput : float
        J of the exact fly-hover-fly plan through x*.
    loss : float
        ``C* T - J``.
    reference_loss : float
        ``C* T - J_flyhover``: constant in T once x* is reachable.
    deficit : float
        ``J_flyhover - J`` (<= 0 for a plan at least as good as fly-hover).
    reference_segments : int
        Segments of the reference plan (3 for the exact plan, else the plan's grid).
    """

    throughput: float
    reference_throughput: float
    loss: float
    reference_loss: float
    deficit: float
    reference_segments: int


# --------------------------------------------------------------------------- geometry


def distance_to_point(trajectory: Trajectory, point: np.ndarray) -> tuple[float, float]:
    """Minimum distance from the piecewise-linear path to ``point``, and a time attaining it.

    Parameters
    ----------
    trajectory : Trajectory
    point : array_like, shape (2,)

    Returns
    -------
    distance : float
    time : float
    """
    x = np.asarray(point, dtype=float)
    a = trajectory.waypoints[:-1]
    d = trajectory.steps
    dd = np.einsum("ij,ij->i", d, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(dd > 0, np.einsum("ij,ij->i", x - a, d) / dd, 0.0)
    tau = np.clip(tau, 0.0, 1.0)
    dist = np.linalg.norm(a + tau[:, None] * d - x, axis=1)
    i = int(np.argmin(dist))
    return float(dist[i]), float(trajectory.times[i] + tau[i] * trajectory.durations[i])


def _shares_within(trajectory: Trajectory, point: np.ndarray, radius: float) -> np.ndarray:
    """Fraction of each segment's duration spent within ``radius`` of ``point``, shape (n,)."""
    x = np.asarray(point, dtype=float)
    a = trajectory.waypoints[:-1] - x
    d = trajectory.steps
    qa = np.einsum("ij,ij->i", d, d)
    qb = 2.0 * np.einsum("ij,ij->i", a, d)
    qc = np.einsum("ij,ij->i", a, a) - radius**2
    share = np.zeros(qa.size)
    moving = qa > 0
    share[~moving] = (qc[~moving] <= 0).astype(float)
    disc = qb[moving] ** 2 - 4.0 * qa[moving] * qc[moving]
    root = np.sqrt(np.maximum(disc, 0.0))
    lo = np.clip((-qb[moving] - root) / (2.0 * qa[moving]), 0.0, 1.0)
    hi = np.clip((-qb[moving] + root) / (2.0 * qa[moving]), 0.0, 1.0)
    share[moving] = np.where(disc > 0, hi - lo, 0.0)
    return share


def time_within(trajectory: Trajectory, point: np.ndarray, radius: float) -> float:
    """Time spent within ``radius`` of ``point`` (exact for linear segments).

    On a segment ``a + tau d`` (tau in [0, 1]) the condition ``|a + tau d - x|^2 <= r^2`` is
    a quadratic inequality in tau, whose solution interval is clipped to [0, 1].
    """
    return float(_shares_within(trajectory, point, radius) @ trajectory.durations)


def is_uniform_grid(trajectory: Trajectory) -> bool:
    dt = trajectory.durations
    return bool(np.allclose(dt, dt.mean(), rtol=1e-9, atol=0.0))


def grid_step(trajectory: Trajectory) -> float:
    """The time step of a plan on a uniform grid of more than 3 segments, else 0.

    Such a plan cannot switch speed exactly where the continuous optimum does (arrival at
    and departure from x*), so the checks allow it one partial step there; a plan with
    few or non-uniform segments (an exact construction) gets no such allowance.
    """
    if trajectory.n_segments > 3 and is_uniform_grid(trajectory):
        return float(trajectory.horizon / trajectory.n_segments)
    return 0.0


def _runs(mask: np.ndarray) -> int:
    """Number of maximal runs of True in a boolean array."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return 0
    return int(m[0]) + int(np.count_nonzero(m[1:] & ~m[:-1]))


def speed_classes(
    scenario: Scenario, trajectory: Trajectory, speed_tol: float = SPEED_TOL
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (hover, at max speed) over the segments of ``trajectory``."""
    v = trajectory.speeds / scenario.uav.max_speed
    return v <= speed_tol, v >= 1.0 - speed_tol


# --------------------------------------------------------------------------- Props. 1-3


def travel_time(scenario: Scenario, x: np.ndarray) -> float:
    return float(
        (np.linalg.norm(x - scenario.start) + np.linalg.norm(scenario.end - x))
        / scenario.uav.max_speed
    )


def prop1_report(
    scenario: Scenario, trajectory: Trajectory, point: np.ndarray, tolerance: float | None = None
) -> Prop1Report:
    """Distance of the plan to x* and time spent near it (Prop. 1).

    Parameters
    ----------
    scenario : Scenario
    trajectory : Trajectory
    point : array_like, shape (2,)
        x*.
    tolerance : float, optional
        Radius of "at x*"; default ``altitude * DISTANCE_TOL_PER_ALTITUDE``.
    """
    x = np.asarray(point, dtype=float)
    tol = scenario.uav.altitude * DISTANCE_TOL_PER_ALTITUDE if tolerance is None else tolerance
    dist, when = distance_to_point(trajectory, x)
    inside = time_within(trajectory, x, tol)
    return Prop1Report(dist, when, float(tol), inside, trajectory.horizon - inside,
                       travel_time(scenario, x))


def prop2_report(
    scenario: Scenario, trajectory: Trajectory, point: np.ndarray,
    speed_tol: float = SPEED_TOL, distance_tol: float | None = None,
) -> Prop2Report:
    """Time at max speed, hovering and in between, away from x* (Prop. 2).

    Parameters
    ----------
    scenario : Scenario
    trajectory : Trajectory
    point : array_like, shape (2,)
        x*.
    speed_tol : float
        Hover: ``speed <= speed_tol V``; max speed: ``speed >= (1 - speed_tol) V``.
    distance_tol : float, optional
        Radius of "at x*" (default ``altitude * DISTANCE_TOL_PER_ALTITUDE``): time at an
        intermediate speed inside it is not a violation (a discrete optimum slows down
        geometrically in the last few steps to x*).
    """
    tol = scenario.uav.altitude * DISTANCE_TOL_PER_ALTITUDE if distance_tol is None else (
        distance_tol)
    hover, fast = speed_classes(scenario, trajectory, speed_tol)
    dt = trajectory.durations
    hover_time = float(dt[hover].sum())
    fast_time = float(dt[fast].sum())
    moving_time = trajectory.horizon - hover_time
    fraction = fast_time / moving_time if moving_time > 0 else 1.0
    slow = ~hover & ~fast
    outside = 1.0 - _shares_within(trajectory, point, tol)
    slow_away = float((dt * outside)[slow].sum())
    arcs = _runs(hover)
    allowance = 2.0 * max(1, arcs) * grid_step(trajectory) * (1.0 + 1e-9)
    return Prop2Report(hover_time, fast_time, float(dt[slow].sum()), slow_away,
                       min(1.0, fraction), allowance, arcs, speed_tol)


def prop3_report(
    scenario: Scenario, trajectory: Trajectory, optimum: StaticOptimum,
    reference: Trajectory | None = None,
) -> Prop3Report:
    """Loss ``C* T - J`` of the plan and of the fly-hover-fly plan (Prop. 3 for one T).

    The default reference is the exact fly-hover-fly plan, sampled on the plan's own grid
    when the plan has more than 3 uniform segments (the feasible competitor within the same
    discretisation; an optimum of the grid problem cannot do worse).
    """
    if reference is None:
        grid = trajectory.n_segments if grid_step(trajectory) > 0 else None
        reference = flyhover_trajectory(scenario, grid, optimum=optimum)
    j = throughput(scenario, trajectory)
    j_ref = throughput(scenario, reference)
    full = optimum.value * scenario.horizon
    return Prop3Report(j, j_ref, full - j, full - j_ref, j_ref - j, reference.n_segments)


__all__ = [
    "DISTANCE_TOL_PER_ALTITUDE",
    "LOSS_RTOL",
    "SPEED_TOL",
    "Prop1Report",
    "Prop2Report",
    "Prop3Report",
    "distance_to_point",
    "grid_step",
    "prop1_report",
    "prop2_report",
    "prop3_report",
    "speed_classes",
    "time_within",
]
