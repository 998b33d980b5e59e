"""Does a plan look optimal? The paper's Props. 1-3 and Pontryagin's conditions, checked.

Problem: maximise ``J = int_0^T C(s(t)) dt`` with ``|s'| <= V``, ``s(0) = start``,
``s(T) = end``. Section IV of the paper gives properties of the optimum:

* **Prop. 1** (T -> infinity): the optimal trajectory passes through x* = argmax C.
  Checked by the exact distance from the piecewise-linear path to x* (point-to-segment) and
  reported with the time spent within ``distance_tol`` of x*.
* **Prop. 2**: except at x*, the UAV flies at the maximum speed V. Checked by the time flown
  at an intermediate speed (neither hovering nor at V).
* **Prop. 3**: the time spent away from x* stays bounded as T grows. For one plan this is
  checked through its loss ``C* T - J``: an optimal plan does at least as well as the
  fly-hover-fly plan, whose loss is a constant once T exceeds the travel time, so the loss
  (and every time spent away from x* at a rate below C*) is bounded.
  :func:`time_away_vs_horizon` solves for a growing list of horizons and checks that the
  time away does not grow.
* **Pontryagin** (Sec. IV-B): with ``H = C(s) + lambda . u`` maximised over ``|u| <= V``,
  the costate obeys ``lambda' = -grad C``, the heading is ``lambda / |lambda|``, the speed
  is V wherever ``lambda != 0``, a hover arc needs ``lambda = 0`` (so it sits at a critical
  point of C), and ``H = C(s) + V |lambda|`` is constant along the plan (autonomous problem).

Costates
--------
*Integrated* (any plan): ``lambda(t) = lambda_T + int_t^T grad C(s(tau)) dtau``. On each
segment the **time average** of lambda is used. A plan on a uniform grid (more than 3
segments) is taken as it is; any other plan (an exact construction with long segments) is
first split, without changing it, into pieces no longer in time than ``altitude / (4 V)``
(C's length scale, the evaluator's quadrature piece). For a plan on a grid this is exactly the
discrete costate of the grid problem with the exact integral as objective (the KKT
conditions of ``max J(p_1..p_{N-1})`` give ``lambda_i - lambda_{i-1} = -dJ/dp_i`` with
``dJ/dp_i = int grad C phi_i dt``, ``phi_i`` the hat function, and the sums of hat
functions are the ramps of the piece averages), so a converged NLP solution satisfies the
alignment condition up to the difference between its quadrature and the exact integral.
``lambda_T`` is
anchored by ``lambda = 0`` on the hover pieces (their mean) when the plan hovers, else fitted
by linear least squares so that lambda is parallel to the heading on the moving pieces
(``cross(lambda_T + G_i, e_i) = 0`` is linear in ``lambda_T``, weighted by duration; if all
headings are parallel the free component along them is set so that the smallest
``lambda . e`` equals the largest ``|G_i|``).

*Multipliers* (NLP results, ``stats["speed_multipliers"]``): ``uavap.solvers.nlp`` stores
``mu_i >= 0`` of ``|p_{i+1} - p_i|^2 <= (V delta)^2`` already unscaled for maximising J
itself (``grad J = sum_i mu_i grad |p_{i+1} - p_i|^2``; its objective
``-J / (delta C_ref)`` is undone there). Then ``lambda_i = 2 mu_i (p_{i+1} - p_i)`` and
``lambda_i - lambda_{i-1} = -dJ_S/dp_i`` with the Simpson objective of nlp.py,
``dJ_S/dp_i = delta / 3 (grad C(p_i) + grad C(m_{i-1}) + grad C(m_i))``, ``m_i`` the segment
midpoints. The residual of that relation is reported (``kkt_costate``).

Tolerances (module constants, all overridable in :func:`check_result`)
------------------------------------------------------------------------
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

Pontryagin thresholds: costates with ``|lambda| < COSTATE_FLOOR * lambda_ref`` (``lambda_ref``
the RMS of ``|lambda|`` over the moving pieces) count as zero and their direction as
undefined; ``MAX_ANGLE_DEG = 5`` and ``RMS_ANGLE_DEG = 1`` for the heading alignment,
``HOVER_COSTATE_RTOL = 0.02`` for ``max |lambda| / lambda_ref`` on hover arcs and
``HAMILTONIAN_RTOL = 0.02`` for the spread of H relative to the range of C along the plan.
A converged NLP solution at the default step (``V delta = h / 10``) is orders of magnitude
inside them (coarse grids, ``V delta >~ h / 2``, start to fail them: discretisation error);
the fly-hover-fly plan of a multi-user scenario (straight legs, not an extremal) is not.
At the shortest horizon ``T = |end - start| / V`` the straight line is the only feasible
plan and Pontryagin's conditions hold only in abnormal form: those checks are "n/a".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavap.analysis.static import StaticOptimum, static_optimum
from uavap.model.channel import sum_rate, sum_rate_gradient
from uavap.model.evaluation import throughput
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result

DISTANCE_TOL_PER_ALTITUDE = 1.0 / 20.0
SPEED_TOL = 1e-3
LOSS_RTOL = 1e-6
COSTATE_FLOOR = 0.05
MAX_ANGLE_DEG = 5.0
RMS_ANGLE_DEG = 1.0
HOVER_COSTATE_RTOL = 0.02
HAMILTONIAN_RTOL = 0.02
KKT_RTOL = 1e-5
PIECES_PER_ALTITUDE = 4
#: Prop. 3 verdict: the time away may grow by ``BOUNDED_RTOL`` of its value over the last
#: doubling of T, plus twice the largest :func:`grid_step` of the plans.
BOUNDED_RTOL = 0.1

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(10)


# --------------------------------------------------------------------------- report types


@dataclass(frozen=True)
class Check:
    """One pass/fail condition.

    Attributes
    ----------
    name : str
        Short identifier, e.g. ``"prop1_distance"``.
    description : str
        What is compared, in words.
    value : float or None
        The measured number (None when not applicable).
    threshold : float or None
        The limit it is compared with.
    comparison : str
        ``"<="`` or ``">="``: ``value comparison threshold`` must hold.
    applicable : bool
        False when the condition does not apply to this plan (it then counts as passed).
    passed : bool
        The verdict.
    detail : str
        Extra context (why not applicable, units, ...).
    """

    name: str
    description: str
    value: float | None
    threshold: float | None
    comparison: str
    applicable: bool
    passed: bool
    detail: str = ""

    @property
    def verdict(self) -> str:
        """``"PASS"``, ``"FAIL"`` or ``"n/a"``."""
        if not self.applicable:
            return "n/a"
        return "PASS" if self.passed else "FAIL"


def _check(
    name: str, description: str, value: float | None, threshold: float, comparison: str,
    *, applicable: bool = True, detail: str = "",
) -> Check:
    if not applicable or value is None or not math.isfinite(value):
        ok = not applicable
        return Check(name, description, value, threshold, comparison, applicable, ok, detail)
    ok = value <= threshold if comparison == "<=" else value >= threshold
    return Check(name, description, float(value), float(threshold), comparison, True, bool(ok),
                 detail)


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


@dataclass(frozen=True, eq=False)
class CostateReport:
    """Pontryagin's conditions along the plan for one costate source.

    Attributes
    ----------
    source : str
        ``"integrated"`` (backward integration along the plan) or ``"multipliers"`` (NLP).
    anchor : str
        How the free end value was fixed: ``"hover"``, ``"least_squares"``,
        ``"least_squares_parallel"`` or ``"multipliers"``.
    times : ndarray, shape (M, 2)
        Start and end time of each piece the costate is given on.
    costates : ndarray, shape (M, 2)
        The piece-averaged costate.
    lambda_ref : float
        RMS of ``|lambda|`` over the moving pieces (the "typical" size).
    max_angle_deg, rms_angle_deg : float
        Angle between lambda and the heading on moving pieces with
        ``|lambda| >= floor * lambda_ref`` (RMS weighted by duration); NaN if there is none.
    max_speed_deficit : float
        Max of ``1 - speed / V`` over the pieces with ``|lambda| >= floor * lambda_ref``.
    hover_costate_ratio : float
        ``max |lambda| / lambda_ref`` over the hover pieces (NaN if the plan never hovers).
    hamiltonian_spread : float
        ``(max H - min H) / max(range of C along the plan, tiny)``, H per piece from the
        piece means of C and ``V |lambda|``.
    hamiltonian_mean : float
        Mean of H, weighted by duration.
    kkt_residual : float or None
        Multipliers only: ``max |lambda_i - lambda_{i-1} + dJ_S/dp_i| / max |lambda|``.
    """

    source: str
    anchor: str
    times: np.ndarray = field(repr=False)
    costates: np.ndarray = field(repr=False)
    lambda_ref: float
    max_angle_deg: float
    rms_angle_deg: float
    max_speed_deficit: float
    hover_costate_ratio: float
    hamiltonian_spread: float
    hamiltonian_mean: float
    kkt_residual: float | None = None


@dataclass(frozen=True, eq=False)
class OptimalityReport:
    """Everything :func:`check_result` found.

    Attributes
    ----------
    method, status : str
        Of the checked result.
    horizon : float
    n_segments : int
    static_point : tuple of float
        x*.
    static_value : float
        C*.
    asymptotic : bool
        True when Props. 1-3 apply: x* is unique and reachable within T.
    prop1, prop2, prop3 : Prop1Report, Prop2Report, Prop3Report
    costate : CostateReport
        From backward integration along the plan.
    multipliers : CostateReport or None
        From the NLP multipliers, when the result carries them.
    checks : tuple of Check
    passed : bool
        All applicable checks passed.
    """

    method: str
    status: str
    horizon: float
    n_segments: int
    static_point: tuple[float, float]
    static_value: float
    asymptotic: bool
    prop1: Prop1Report
    prop2: Prop2Report
    prop3: Prop3Report
    costate: CostateReport
    multipliers: CostateReport | None
    checks: tuple[Check, ...]
    passed: bool

    @property
    def failed(self) -> tuple[Check, ...]:
        """The applicable checks that failed."""
        return tuple(c for c in self.checks if c.applicable and not c.passed)

    def to_dict(self, *, include_costates: bool = False) -> dict[str, Any]:
        """JSON-serialisable form (NaN becomes None); costate arrays only on request."""
        from uavap.util import jsonable

        def costate(rep: CostateReport | None) -> dict[str, Any] | None:
            if rep is None:
                return None
            out = {f.name: getattr(rep, f.name) for f in dataclasses.fields(rep)}
            if not include_costates:
                del out["times"], out["costates"]
            return out

        data: dict[str, Any] = {
            "method": self.method,
            "status": self.status,
            "horizon": self.horizon,
            "n_segments": self.n_segments,
            "static_point": list(self.static_point),
            "static_value": self.static_value,
            "asymptotic": self.asymptotic,
            "passed": self.passed,
            "prop1": dataclasses.asdict(self.prop1),
            "prop2": dataclasses.asdict(self.prop2),
            "prop3": dataclasses.asdict(self.prop3),
            "costate": costate(self.costate),
            "multipliers": costate(self.multipliers),
            "checks": [{**dataclasses.asdict(c), "verdict": c.verdict} for c in self.checks],
        }
        return jsonable(data)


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


def _is_uniform(trajectory: Trajectory) -> bool:
    dt = trajectory.durations
    return bool(np.allclose(dt, dt.mean(), rtol=1e-9, atol=0.0))


def grid_step(trajectory: Trajectory) -> float:
    """The time step of a plan on a uniform grid of more than 3 segments, else 0.

    Such a plan cannot switch speed exactly where the continuous optimum does (arrival at
    and departure from x*), so the checks allow it one partial step there; a plan with
    few or non-uniform segments (an exact construction) gets no such allowance.
    """
    if trajectory.n_segments > 3 and _is_uniform(trajectory):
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


def _travel_time(scenario: Scenario, x: np.ndarray) -> float:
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
                       _travel_time(scenario, x))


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
    from uavap.solvers.baselines import flyhover_trajectory

    if reference is None:
        grid = trajectory.n_segments if grid_step(trajectory) > 0 else None
        reference = flyhover_trajectory(scenario, grid, optimum=optimum)
    j = throughput(scenario, trajectory)
    j_ref = throughput(scenario, reference)
    full = optimum.value * scenario.horizon
    return Prop3Report(j, j_ref, full - j, full - j_ref, j_ref - j, reference.n_segments)


# --------------------------------------------------------------------------- costates


def _refine(trajectory: Trajectory, piece_time: float) -> Trajectory:
    """The same plan with every segment split into pieces of duration <= ``piece_time``."""
    pieces = np.maximum(1, np.ceil(trajectory.durations / piece_time - 1e-9)).astype(int)
    if np.all(pieces == 1):
        return trajectory
    times, points = [trajectory.times[:1]], [trajectory.waypoints[:1]]
    for i, n in enumerate(pieces):
        frac = np.arange(1, n + 1) / n
        times.append(trajectory.times[i] + frac * trajectory.durations[i])
        points.append(trajectory.waypoints[i] + frac[:, None] * trajectory.steps[i])
    t = np.concatenate(times)
    p = np.vstack(points)
    t[-1] = trajectory.horizon
    return Trajectory(t, p)


def _piece_integrals(
    scenario: Scenario, trajectory: Trajectory
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment: ``int g dt``, ``int g (t - t_i) / dt_i dt`` and the mean of C.

    ``g = grad C`` along the segment; 10-point Gauss-Legendre on each segment (segments are
    at most a quarter altitude long after :func:`_refine`).
    """
    frac = (_GAUSS_NODES + 1.0) / 2.0  # (G,)
    a = trajectory.waypoints[:-1]
    d = trajectory.steps
    pts = a[:, None, :] + frac[None, :, None] * d[:, None, :]  # (n, G, 2)
    grad = sum_rate_gradient(scenario, pts)  # (n, G, 2)
    values = sum_rate(scenario, pts)  # (n, G)
    w = _GAUSS_WEIGHTS / 2.0
    dt = trajectory.durations
    full = dt[:, None] * np.einsum("g,ngj->nj", w, grad)
    ramp = dt[:, None] * np.einsum("g,ngj->nj", w * frac, grad)
    mean_c = values @ w
    return full, ramp, mean_c


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _conditions(
    scenario: Scenario, trajectory: Trajectory, lam: np.ndarray, mean_c: np.ndarray,
    *, source: str, anchor: str, speed_tol: float, floor: float,
    kkt_residual: float | None = None,
) -> CostateReport:
    """Residuals of Pontryagin's conditions for piece costates ``lam`` on ``trajectory``."""
    speed = scenario.uav.max_speed
    dt = trajectory.durations
    hover, _ = speed_classes(scenario, trajectory, speed_tol)
    moving = ~hover
    norm = np.linalg.norm(lam, axis=1)
    lam_ref = float(np.sqrt(np.average(norm[moving] ** 2, weights=dt[moving]))) if np.any(
        moving) else 0.0
    significant = moving & (norm >= floor * lam_ref) & (norm > 0)
    if np.any(significant):
        e = trajectory.steps[significant]
        e = e / np.linalg.norm(e, axis=1)[:, None]
        lam_s = lam[significant]
        cos = np.einsum("ij,ij->i", lam_s, e) / norm[significant]
        sin = _cross(e, lam_s) / norm[significant]
        angle = np.degrees(np.abs(np.arctan2(sin, cos)))
        max_angle = float(angle.max())
        rms_angle = float(np.sqrt(np.average(angle**2, weights=dt[significant])))
    else:
        max_angle = rms_angle = math.nan
    strong = (norm >= floor * lam_ref) & (norm > 0)
    if np.any(strong):
        deficit = float(np.max(1.0 - trajectory.speeds[strong] / speed))
    else:
        deficit = math.nan
    if np.any(hover):
        hover_ratio = float(norm[hover].max() / lam_ref) if lam_ref > 0 else (
            0.0 if norm[hover].max() == 0 else math.inf)
    else:
        hover_ratio = math.nan
    ham = mean_c + speed * norm
    c_range = float(mean_c.max() - mean_c.min())
    scale = max(c_range, 1e-12 * max(abs(float(ham.mean())), 1e-300))
    spread = float((ham.max() - ham.min()) / scale)
    times = np.column_stack([trajectory.times[:-1], trajectory.times[1:]])
    return CostateReport(
        source=source, anchor=anchor, times=times, costates=lam, lambda_ref=lam_ref,
        max_angle_deg=max_angle, rms_angle_deg=rms_angle, max_speed_deficit=deficit,
        hover_costate_ratio=hover_ratio, hamiltonian_spread=spread,
        hamiltonian_mean=float(np.average(ham, weights=dt)), kkt_residual=kkt_residual,
    )


def integrated_costate(
    scenario: Scenario, trajectory: Trajectory, *, speed_tol: float = SPEED_TOL,
    floor: float = COSTATE_FLOOR,
) -> CostateReport:
    """Costate from ``lambda' = -grad C`` integrated backward along the plan.

    See the module docstring ("Costates") for the piece averages and the choice of
    ``lambda_T``.

    Parameters
    ----------
    scenario : Scenario
    trajectory : Trajectory
    speed_tol : float
        Hover/max-speed tolerance (relative to V).
    floor : float
        Costates below ``floor * lambda_ref`` count as zero.

    Returns
    -------
    CostateReport
        On the refined pieces of the plan.
    """
    piece_time = scenario.uav.altitude / (PIECES_PER_ALTITUDE * scenario.uav.max_speed)
    plan = trajectory if grid_step(trajectory) > 0 else _refine(trajectory, piece_time)
    full, ramp, mean_c = _piece_integrals(scenario, plan)
    # Piece average of int_t^T g: int over the piece of g * (s - t_i)/dt_i, plus all later.
    later = np.cumsum(full[::-1], axis=0)[::-1]
    later = np.vstack([later[1:], np.zeros((1, 2))])
    g = ramp + later
    hover, _ = speed_classes(scenario, plan, speed_tol)
    moving = ~hover
    if np.any(hover):
        lam_t = -g[hover].mean(axis=0)
        anchor = "hover"
    elif np.any(moving):
        e = plan.steps[moving]
        e = e / np.linalg.norm(e, axis=1)[:, None]
        sw = np.sqrt(plan.durations[moving])
        # cross(lam_T + G, e) = lam_x e_y - lam_y e_x + cross(G, e) = 0
        a = np.column_stack([e[:, 1], -e[:, 0]]) * sw[:, None]
        b = -_cross(g[moving], e) * sw
        lam_t, _, rank, _ = np.linalg.lstsq(a, b, rcond=1e-10)
        anchor = "least_squares"
        if rank < 2:
            # All headings parallel: the component along them is free; make it positive.
            axis = e[0]
            along = (g[moving] + lam_t) @ axis
            size = float(np.linalg.norm(g, axis=1).max()) or 1.0
            lam_t = lam_t + (size - along.min()) * axis
            anchor = "least_squares_parallel"
    else:
        lam_t = np.zeros(2)
        anchor = "hover"
    lam = g + lam_t
    return _conditions(scenario, plan, lam, mean_c, source="integrated", anchor=anchor,
                       speed_tol=speed_tol, floor=floor)


def multiplier_costate(
    result: Result, *, speed_tol: float = SPEED_TOL, floor: float = COSTATE_FLOOR
) -> CostateReport | None:
    """Costate ``lambda_i = 2 mu_i (p_{i+1} - p_i)`` from the NLP multipliers, if present.

    Returns None when ``result.multipliers`` is None or their number is not
    the number of segments of a uniform plan. ``kkt_residual`` is the relative residual of
    the discrete costate equation with nlp.py's Simpson weights (see module docstring).
    """
    raw = None if result.multipliers is None else result.multipliers.speed
    plan = result.trajectory
    if raw is None:
        return None
    mu = np.asarray(raw, dtype=float).reshape(-1)
    n = plan.n_segments
    if mu.size != n or n < 2 or not np.all(np.isfinite(mu)):
        return None
    if not _is_uniform(plan):
        return None
    scenario = result.scenario
    steps = plan.steps
    lam = 2.0 * mu[:, None] * steps
    delta = plan.horizon / n
    p = plan.waypoints
    grad_nodes = sum_rate_gradient(scenario, p[1:-1])
    grad_mids = sum_rate_gradient(scenario, (p[1:] + p[:-1]) / 2.0)
    d_j = delta / 3.0 * (grad_nodes + grad_mids[:-1] + grad_mids[1:])
    resid = lam[1:] - lam[:-1] + d_j
    size = float(np.linalg.norm(lam, axis=1).max())
    kkt = float(np.linalg.norm(resid, axis=1).max() / size) if size > 0 else math.nan
    _, _, mean_c = _piece_integrals(scenario, plan)
    return _conditions(scenario, plan, lam, mean_c, source="multipliers", anchor="multipliers",
                       speed_tol=speed_tol, floor=floor, kkt_residual=kkt)


def _costate_checks(
    rep: CostateReport, prefix: str, thresholds: Mapping[str, float], *, abnormal: bool = False
) -> list[Check]:
    moving = not math.isnan(rep.max_angle_deg)
    hovering = not math.isnan(rep.hover_costate_ratio)
    speed_known = not math.isnan(rep.max_speed_deficit)
    why = "T is the shortest horizon: only the straight line is feasible (abnormal case)"

    def detail(ok: bool, text: str) -> str:
        return why if abnormal else ("" if ok else text)

    out = [
        _check(f"{prefix}_max_angle", "max angle(lambda, heading) on moving pieces [deg]",
               rep.max_angle_deg, thresholds["max_angle_deg"], "<=",
               applicable=moving and not abnormal,
               detail=detail(moving, "no moving piece with |lambda| > 0")),
        _check(f"{prefix}_rms_angle", "RMS angle(lambda, heading) on moving pieces [deg]",
               rep.rms_angle_deg, thresholds["rms_angle_deg"], "<=",
               applicable=moving and not abnormal,
               detail=detail(moving, "no moving piece with |lambda| > 0")),
        _check(f"{prefix}_speed", "max 1 - speed/V where |lambda| > 0",
               rep.max_speed_deficit, thresholds["speed_tol"], "<=",
               applicable=speed_known and not abnormal,
               detail=detail(speed_known, "no piece with |lambda| > 0")),
        _check(f"{prefix}_hover_costate", "max |lambda| / lambda_ref on hover arcs",
               rep.hover_costate_ratio, thresholds["hover_costate_rtol"], "<=",
               applicable=hovering and not abnormal,
               detail=detail(hovering, "the plan never hovers")),
        _check(f"{prefix}_hamiltonian", "spread of H = C + V|lambda| / range of C",
               rep.hamiltonian_spread, thresholds["hamiltonian_rtol"], "<=",
               applicable=not abnormal, detail=detail(True, "")),
    ]
    if rep.kkt_residual is not None:
        out.append(_check(f"{prefix}_kkt_costate",
                          "max |lam_i - lam_{i-1} + dJ_S/dp_i| / max |lam|",
                          rep.kkt_residual, thresholds["kkt_rtol"], "<="))
    return out


# --------------------------------------------------------------------------- top level


def check_result(
    result: Result,
    *,
    optimum: StaticOptimum | None = None,
    distance_tol: float | None = None,
    speed_tol: float = SPEED_TOL,
    loss_rtol: float = LOSS_RTOL,
    costate_floor: float = COSTATE_FLOOR,
    max_angle_deg: float = MAX_ANGLE_DEG,
    rms_angle_deg: float = RMS_ANGLE_DEG,
    hover_costate_rtol: float = HOVER_COSTATE_RTOL,
    hamiltonian_rtol: float = HAMILTONIAN_RTOL,
    kkt_rtol: float = KKT_RTOL,
) -> OptimalityReport:
    """Check a result against Props. 1-3 and Pontryagin's necessary conditions.

    Parameters
    ----------
    result : Result
        Any plan (constructed, NLP, DP, loaded from JSON).
    optimum : StaticOptimum, optional
        Precomputed ``static_optimum(result.scenario)``.
    distance_tol : float, optional
        Radius of "at x*"; default ``altitude * DISTANCE_TOL_PER_ALTITUDE``.
    speed_tol, loss_rtol, costate_floor, max_angle_deg, rms_angle_deg, hover_costate_rtol,
    hamiltonian_rtol, kkt_rtol : float
        Thresholds, see the module docstring.

    Returns
    -------
    OptimalityReport
        Props. 1-3 are "n/a" unless x* is unique and reachable within the horizon
        (they are statements about large T). An infeasible plan fails the ``feasible``
        check.
    """
    scenario = result.scenario
    plan = result.trajectory
    optimum = static_optimum(scenario) if optimum is None else optimum
    x = optimum.array
    travel = _travel_time(scenario, x)
    reachable = travel <= scenario.horizon * (1 + 1e-12)
    asymptotic = reachable and not optimum.tie
    abnormal = scenario.uav.max_speed * scenario.horizon <= scenario.uav.travel_distance * (
        1.0 + 1e-9)
    why = "" if asymptotic else (
        "x* is not unique (tie)" if optimum.tie else
        f"x* is out of reach (needs T >= {travel:.4g})")
    p1 = prop1_report(scenario, plan, x, distance_tol)
    p2 = prop2_report(scenario, plan, x, speed_tol, distance_tol)
    p3 = prop3_report(scenario, plan, optimum)
    thresholds = {
        "max_angle_deg": max_angle_deg, "rms_angle_deg": rms_angle_deg, "speed_tol": speed_tol,
        "hover_costate_rtol": hover_costate_rtol, "hamiltonian_rtol": hamiltonian_rtol,
        "kkt_rtol": kkt_rtol,
    }
    costate = integrated_costate(scenario, plan, speed_tol=speed_tol, floor=costate_floor)
    mult = multiplier_costate(result, speed_tol=speed_tol, floor=costate_floor)
    feasible = result.feasibility.feasible if result.feasibility is not None else True
    checks = [
        Check("feasible", "plan meets endpoints, horizon and speed limit",
              None, None, "", True, feasible,
              "" if result.feasibility is None else result.feasibility.summary()),
        _check("prop1_distance", "min distance of the path to x*", p1.distance, p1.tolerance,
               "<=", applicable=asymptotic, detail=why),
        _check("prop2_slow_time", "time at intermediate speed away from x*",
               p2.slow_time_away, p2.allowance, "<=", applicable=asymptotic, detail=why or (
                   f"{100 * p2.fraction_at_max_speed:.3f} % of non-hover time at V")),
        _check("prop3_loss", "J_flyhover - J (loss beyond the bounded fly-hover loss)",
               p3.deficit, loss_rtol * optimum.value * scenario.horizon, "<=",
               applicable=asymptotic, detail=why),
        *_costate_checks(costate, "pontryagin", thresholds, abnormal=abnormal),
    ]
    if mult is not None:
        checks.extend(_costate_checks(mult, "multipliers", thresholds, abnormal=abnormal))
    passed = all(c.passed for c in checks)
    return OptimalityReport(
        method=result.method, status=result.status, horizon=scenario.horizon,
        n_segments=plan.n_segments, static_point=optimum.point, static_value=optimum.value,
        asymptotic=asymptotic, prop1=p1, prop2=p2, prop3=p3, costate=costate,
        multipliers=mult, checks=tuple(checks), passed=passed,
    )


def _fmt(value: float | None) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return f"{value:.4g}"


def format_report(report: OptimalityReport) -> str:
    """A human-readable table of the report."""
    p1, p2, p3 = report.prop1, report.prop2, report.prop3
    head = [
        f"method {report.method} ({report.status}), T = {report.horizon:g}, "
        f"{report.n_segments} segments",
        f"x* = ({report.static_point[0]:.6f}, {report.static_point[1]:.6f}), "
        f"C* = {report.static_value:.6f}",
        f"Prop. 1: distance to x* {p1.distance:.3g}; {p1.time_within:.4g} s within "
        f"{p1.tolerance:.3g} of x*, {p1.time_away:.4g} s away (travel time {p1.travel_time:.4g})",
        f"Prop. 2: {100 * p2.fraction_at_max_speed:.3f} % of non-hover time at V; hover "
        f"{p2.hover_time:.4g} s in {p2.n_hover_arcs} arc(s), intermediate speed "
        f"{p2.slow_time:.4g} s ({p2.slow_time_away:.4g} s of it away from x*)",
        f"Prop. 3: J = {p3.throughput:.6f}, fly-hover {p3.reference_throughput:.6f}, "
        f"loss C*T - J = {p3.loss:.6f} (fly-hover {p3.reference_loss:.6f})",
    ]
    for rep in (report.costate, report.multipliers):
        if rep is None:
            continue
        head.append(
            f"costate ({rep.source}, anchor {rep.anchor}): lambda_ref {rep.lambda_ref:.4g}, "
            f"H mean {rep.hamiltonian_mean:.6f}"
        )
    rows = [("check", "verdict", "value", "threshold", "description")]
    for c in report.checks:
        limit = f"{c.comparison} {_fmt(c.threshold)}" if c.threshold is not None else ""
        desc = c.description + (f" ({c.detail})" if c.detail else "")
        rows.append((c.name, c.verdict, _fmt(c.value), limit, desc))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [
        "  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4] for r in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths) + "  " + "-" * 11)
    verdict = "PASS" if report.passed else (
        f"FAIL ({', '.join(c.name for c in report.failed)})")
    return "\n".join([*head, "", *lines, "", f"overall: {verdict}"])


# --------------------------------------------------------------------------- Prop. 3 sweep


@dataclass(frozen=True)
class HorizonPoint:
    """One horizon of :func:`time_away_vs_horizon`.

    Attributes
    ----------
    horizon : float
    time_away : float
        ``T`` minus the time spent within the distance tolerance of x*.
    throughput : float
        J of the solver's plan.
    loss : float
        ``C* T - J``.
    status : str
        The solver's status word.
    grid_step : float
        :func:`grid_step` of the plan (0 for an exact construction).
    """

    horizon: float
    time_away: float
    throughput: float
    loss: float
    status: str
    grid_step: float


@dataclass(frozen=True)
class BoundedVerdict:
    """Whether the time away stays bounded (Prop. 3).

    Attributes
    ----------
    reference_horizon, last_horizon : float
        The largest horizon <= half the last one (or the first, if the list spans less
        than a doubling) and the last horizon.
    increase : float
        Time away at the last horizon minus at the reference one.
    tolerance : float
        ``rel_tol * time_away(reference) + abs_tol``.
    spans_doubling : bool
        Whether the horizons span at least a doubling.
    bounded : bool
        ``increase <= tolerance``.
    """

    reference_horizon: float
    last_horizon: float
    increase: float
    tolerance: float
    spans_doubling: bool
    bounded: bool


@dataclass(frozen=True)
class HorizonSweep:
    """Result of :func:`time_away_vs_horizon`."""

    method: str
    points: tuple[HorizonPoint, ...]
    verdict: BoundedVerdict

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        from uavap.util import jsonable

        return jsonable(dataclasses.asdict(self))


def bounded_verdict(
    horizons: Sequence[float], time_away: Sequence[float], *, rel_tol: float = BOUNDED_RTOL,
    abs_tol: float = 0.0,
) -> BoundedVerdict:
    """Verdict on a sequence of times away: whether it stops growing over the last doubling.

    Parameters
    ----------
    horizons : sequence of float
        Increasing horizons (at least two).
    time_away : sequence of float
        Time away from x* at each horizon.
    rel_tol, abs_tol : float
        Allowed increase ``rel_tol * time_away(T_ref) + abs_tol``.

    Notes
    -----
    A finite sequence cannot prove boundedness; this flags growth that is visible over the
    last doubling (linear or square-root growth is; logarithmic growth may not be).
    """
    t = np.asarray(horizons, dtype=float)
    a = np.asarray(time_away, dtype=float)
    if t.size < 2 or t.shape != a.shape:
        raise ValueError("need at least two horizons with one time away each")
    order = np.argsort(t)
    t, a = t[order], a[order]
    half = t[-1] / 2.0
    candidates = np.flatnonzero(t <= half * (1 + 1e-12))
    spans = candidates.size > 0
    ref = int(candidates[-1]) if spans else 0
    increase = float(a[-1] - a[ref])
    tol = rel_tol * abs(float(a[ref])) + abs_tol
    return BoundedVerdict(float(t[ref]), float(t[-1]), increase, tol, spans, increase <= tol)


def _default_method() -> str:
    from uavap.solvers import methods

    return "auto" if "auto" in methods() else "nlp"


def time_away_vs_horizon(
    scenario: Scenario,
    horizons: Sequence[float],
    method: str | None = None,
    options: Mapping[str, Any] | None = None,
    *,
    distance_tol: float | None = None,
    rel_tol: float = BOUNDED_RTOL,
) -> HorizonSweep:
    """Solve for growing horizons and check that the time away from x* stays bounded.

    Parameters
    ----------
    scenario : Scenario
        Its horizon is replaced by each of ``horizons``.
    horizons : sequence of float
        At least two; ideally spanning a doubling (e.g. ``[16, 24, 40, 80]``).
    method : str, optional
        Solver method; default ``"auto"`` if registered, else ``"nlp"``.
    options : mapping, optional
        Method options, passed unchanged to every solve.
    distance_tol : float, optional
        Radius of "at x*" (default ``altitude * DISTANCE_TOL_PER_ALTITUDE``).
    rel_tol : float
        Relative allowance of :func:`bounded_verdict`; the absolute one is twice the largest
        :func:`grid_step` of the plans (a grid step at each end of the hover arc).

    Returns
    -------
    HorizonSweep
    """
    from uavap.solvers import solve

    method = _default_method() if method is None else method
    optimum = static_optimum(scenario)
    x = optimum.array
    points = []
    for horizon in horizons:
        sc = scenario.with_horizon(float(horizon))
        res = solve(sc, method, options)
        p1 = prop1_report(sc, res.trajectory, x, distance_tol)
        points.append(HorizonPoint(float(horizon), p1.time_away, res.throughput,
                                   optimum.value * sc.horizon - res.throughput, res.status,
                                   grid_step(res.trajectory)))
    abs_tol = 2.0 * max(p.grid_step for p in points)
    verdict = bounded_verdict([p.horizon for p in points], [p.time_away for p in points],
                              rel_tol=rel_tol, abs_tol=abs_tol)
    return HorizonSweep(method, tuple(points), verdict)


__all__ = [
    "BoundedVerdict",
    "Check",
    "CostateReport",
    "HorizonPoint",
    "HorizonSweep",
    "OptimalityReport",
    "Prop1Report",
    "Prop2Report",
    "Prop3Report",
    "bounded_verdict",
    "check_result",
    "distance_to_point",
    "format_report",
    "integrated_costate",
    "multiplier_costate",
    "prop1_report",
    "prop2_report",
    "prop3_report",
    "time_away_vs_horizon",
    "time_within",
]
