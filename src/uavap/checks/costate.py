"""Pontryagin's necessary conditions (Sec. IV-B of the paper) along a plan.

With ``H = C(s) + lambda . u`` maximised over ``|u| <= V``, the costate obeys
``lambda' = -grad C``, the heading is ``lambda / |lambda|``, the speed is V wherever
``lambda != 0``, a hover arc needs ``lambda = 0`` (so it sits at a critical point of C), and
``H = C(s) + V |lambda|`` is constant along the plan (autonomous problem). A costate is
obtained in one of two ways (:func:`integrated_costate`, :func:`multiplier_costate`) and
:func:`_conditions` measures how far the plan is from each condition (:class:`CostateReport`).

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

*Multipliers* (NLP results, ``Result.multipliers.speed``): ``uavap.solvers.nlp`` stores
``mu_i >= 0`` of ``|p_{i+1} - p_i|^2 <= (V delta)^2`` already unscaled for maximising J
itself (``grad J = sum_i mu_i grad |p_{i+1} - p_i|^2``; its objective
``-J / (delta C_ref)`` is undone there). Then ``lambda_i = 2 mu_i (p_{i+1} - p_i)`` and
``lambda_i - lambda_{i-1} = -dJ_S/dp_i`` with the Simpson objective of the NLP (uavap.solvers.nlp),
``dJ_S/dp_i = delta / 3 (grad C(p_i) + grad C(m_{i-1}) + grad C(m_i))``, ``m_i`` the segment
midpoints. The residual of that relation is reported (``kkt_costate``).

Thresholds (module constants, all overridable in :func:`uavap.checks.check_result`)
---------------------------------------------------------------------------------
Costates with ``|lambda| < COSTATE_FLOOR * lambda_ref`` (``lambda_ref``
the RMS of ``|lambda|`` over the moving pieces) count as zero and their direction as
undefined; ``MAX_ANGLE_DEG = 5`` and ``RMS_ANGLE_DEG = 1`` for the heading alignment,
``HOVER_COSTATE_RTOL = 0.02`` for ``max |lambda| / lambda_ref`` on hover arcs and
``HAMILTONIAN_RTOL = 0.02`` for the spread of H relative to the range of C along the plan;
``KKT_RTOL = 1e-5`` for the residual of the multipliers' costate equation.
A converged NLP solution at the default step (``V delta = h / 10``) is orders of magnitude
inside them (coarse grids, ``V delta >~ h / 2``, start to fail them: discretisation error);
the fly-hover-fly plan of a multi-user scenario (straight legs, not an extremal) is not.
At the shortest horizon ``T = |end - start| / V`` the straight line is the only feasible
plan and Pontryagin's conditions hold only in abnormal form: those checks are "n/a".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uavap.checks.props import SPEED_TOL, grid_step, is_uniform_grid, speed_classes
from uavap.model.channel import sum_rate, sum_rate_gradient
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result
from uavap.util import gauss_legendre

COSTATE_FLOOR = 0.05
MAX_ANGLE_DEG = 5.0
RMS_ANGLE_DEG = 1.0
HOVER_COSTATE_RTOL = 0.02
HAMILTONIAN_RTOL = 0.02
KKT_RTOL = 1e-5
PIECES_PER_ALTITUDE = 4

_GAUSS_NODES, _GAUSS_WEIGHTS = gauss_legendre(10)


# --------------------------------------------------------------------------- report type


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
    energy_price : float or None
        With the energy in the Hamiltonian (:mod:`uavap.checks.energy_costate`): nu, and
        then ``max_speed_deficit`` is ``max |v - v*(|lambda|)| / V``, the hover arcs are the
        loiter arcs (speed <= v_mp) and H is ``C + max_v (|lambda| v - nu P(v))``.
    price_source : str or None
        Where nu came from: ``"multiplier"``, ``"dinkelbach"`` or ``"fit"``.
    fitted_weights : tuple of float or None
        ``min_energy`` without multipliers: the fitted demand multipliers mu_k.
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
    energy_price: float | None = None
    price_source: str | None = None
    fitted_weights: tuple[float, ...] | None = None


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



def discrete_costate_residual(scenario: Scenario, plan: Trajectory, lam: np.ndarray) -> float:
    """Relative residual of the discrete costate equation with the NLP's Simpson weights.

    ``lam`` (N, 2): the costate of every step; the residual of ``lam_i - lam_{i-1} =
    -dJ_S/dp_i`` at the interior waypoints, over the largest ``|lam|`` (nan when all zero).
    """
    n = plan.n_segments
    delta = plan.horizon / n
    p = plan.waypoints
    grad_nodes = sum_rate_gradient(scenario, p[1:-1])
    grad_mids = sum_rate_gradient(scenario, (p[1:] + p[:-1]) / 2.0)
    d_j = delta / 3.0 * (grad_nodes + grad_mids[:-1] + grad_mids[1:])
    resid = lam[1:] - lam[:-1] + d_j
    size = float(np.linalg.norm(lam, axis=1).max())
    return float(np.linalg.norm(resid, axis=1).max() / size) if size > 0 else math.nan


def multiplier_costate(
    result: Result, *, speed_tol: float = SPEED_TOL, floor: float = COSTATE_FLOOR
) -> CostateReport | None:
    """Costate ``lambda_i = 2 mu_i (p_{i+1} - p_i)`` from the NLP multipliers, if present.

    Returns None when ``result.multipliers`` is None or their number is not
    the number of segments of a uniform plan. ``kkt_residual`` is the relative residual of
    the discrete costate equation with the NLP's Simpson weights (see module docstring).
    """
    raw = None if result.multipliers is None else result.multipliers.speed
    plan = result.trajectory
    if raw is None:
        return None
    mu = np.asarray(raw, dtype=float).reshape(-1)
    n = plan.n_segments
    if mu.size != n or n < 2 or not np.all(np.isfinite(mu)):
        return None
    if not is_uniform_grid(plan):
        return None
    scenario = result.scenario
    steps = plan.steps
    lam = 2.0 * mu[:, None] * steps
    kkt = discrete_costate_residual(scenario, plan, lam)
    _, _, mean_c = _piece_integrals(scenario, plan)
    return _conditions(scenario, plan, lam, mean_c, source="multipliers", anchor="multipliers",
                       speed_tol=speed_tol, floor=floor, kkt_residual=kkt)


__all__ = [
    "COSTATE_FLOOR",
    "HAMILTONIAN_RTOL",
    "HOVER_COSTATE_RTOL",
    "KKT_RTOL",
    "MAX_ANGLE_DEG",
    "PIECES_PER_ALTITUDE",
    "RMS_ANGLE_DEG",
    "CostateReport",
    "integrated_costate",
    "multiplier_costate",
]
