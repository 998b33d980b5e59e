"""Pontryagin's conditions with the propulsion energy in the Hamiltonian.

With an energy price ``nu >= 0`` the running reward is ``C(s) - nu P(|v|)``:

* an ``energy_budget`` ``E <= B`` enters through its multiplier nu (``nu = 0`` when the
  budget is slack: then the plain check of :mod:`uavap.checks.costate` applies);
* ``energy_efficiency`` at its Dinkelbach fixed point ``q* = J / E`` maximises
  ``J - q* E``, so ``nu = q*`` (exact, from the answer);
* ``min_energy`` with demands maximises ``sum_k mu_k b_k - E``: ``C`` weighted by the
  demand multipliers ``mu_k`` and ``nu = 1``.

``H = C(s) - nu P(|v|) + lambda . v``, ``lambda' = -grad C`` (P does not depend on s), and v
maximises ``lambda . v - nu P(|v|)`` over ``|v| <= V``: heading along lambda and speed
``v*(|lambda|) = argmax_{0 <= v <= V} |lambda| v - nu P(v)``. P is not convex below the
speed of minimum power v_mp, but ``|lambda| v - nu P(v) < |lambda| v_mp - nu P(v_mp)`` for
every ``v < v_mp``, so ``v*`` lies in ``[v_mp, V]`` where P is convex: it solves
``nu P'(v) = |lambda|`` (or is V), and the maximised H is the same for P and for its lower
convex envelope P_env (constant P(v_mp) below v_mp, the NLP's energy). They differ only at
``lambda = 0``: there every speed in ``[0, v_mp]`` maximises the envelope's H (a relaxed,
time-shared control; the NLP's slow segments, flown as detours at v_mp), v_mp alone P's.
So a *loiter* arc (speed <= v_mp) needs ``lambda = 0`` like a hover arc, and
``H = C + |lambda| v* - nu P(v*)`` is constant along the plan.

Discretely (a plan on a uniform grid, energy ``sum_i dt P(|d_i| / dt)``) the KKT conditions
give ``lambda_i - lambda_{i-1} = -dJ/dp_i`` for the segment costates
``lambda_i = (2 mu_i |d_i| + nu P'(v_i)) e_i``: the integrated costate of
:func:`uavap.checks.costate.integrated_costate` is the discrete one, with
``|lambda_i| = nu P'(v_i)`` where ``v_i < V`` and ``>=`` where ``v_i = V``.

The price and the free end value
--------------------------------
nu comes from the answer when it can: the NLP's budget multiplier (unscaled,
``stats["energy_budget_prices"]``), ``q* = J / E``, the NLP's demand multipliers
(``Result.multipliers.objective``). Otherwise it is fitted together with ``lambda_T``
(and, for ``min_energy``, the ``mu_k``) by one linear least-squares problem over the
pieces, weighted by duration: ``lambda = 0`` on loiter pieces, ``lambda = nu P'(v) e`` on
pieces at an intermediate speed, ``cross(lambda, e) = 0`` on pieces at V. With a known
nu the same rows fix ``lambda_T``. A fitted price must come out ``>= 0``
(``pontryagin_price``).

Residuals (:class:`~uavap.checks.costate.CostateReport`, the thresholds of
:mod:`uavap.checks.costate`): heading angles on the moving non-loiter pieces; the speed
residual ``max |v - v*(|lambda|)| / V`` where ``|lambda| >= floor lambda_ref`` (for
``nu = 0`` this is ``1 - v / V``, the plain check's); ``max |lambda| / lambda_ref`` on
loiter arcs; the spread of H over the range of C; and for NLP multipliers the residual of
the discrete costate equation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from uavap.checks.costate import (
    COSTATE_FLOOR,
    PIECES_PER_ALTITUDE,
    CostateReport,
    _cross,
    _piece_integrals,
    _refine,
    discrete_costate_residual,
)
from uavap.checks.props import SPEED_TOL, grid_step, is_uniform_grid
from uavap.model.energy import DEFAULT_SMOOTHING
from uavap.model.energy_problems import MinEnergy, energy_budgets, peak_rates
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result

#: A budget counts as binding when the plan spends more than ``1 - BUDGET_SLACK`` of it.
BUDGET_SLACK = 1e-6
#: A fitted price is accepted down to ``-PRICE_RTOL`` times the largest fitted coefficient.
PRICE_RTOL = 0.01


@dataclass(frozen=True)
class EnergyPrice:
    """How the energy enters the Hamiltonian of one answer.

    Attributes
    ----------
    weights : ndarray, shape (K,) or None
        The weights of C in the reward (None: fitted, ``min_energy`` without multipliers).
    price : float or None
        nu, in objective units per joule (None: fitted).
    source : str
        ``"slack"`` (the budget is not binding: nu = 0), ``"multiplier"`` (the NLP's),
        ``"dinkelbach"`` (q* = J / E), ``"fit"`` (least squares).
    """

    weights: np.ndarray | None = field(repr=False)
    price: float | None
    source: str

    @property
    def zero(self) -> bool:
        """True when the energy is not in the Hamiltonian (a slack budget)."""
        return self.price == 0.0 and self.source == "slack"


def energy_price(result: Result, weights: np.ndarray | None) -> EnergyPrice | None:
    """The price of the energy for ``result`` (see the module docstring).

    ``weights`` are the weights of C for an objective of the bits (the scenario's, or the
    equivalent weights of a non-additive one); None for an energy objective. Returns None
    when the objective has no such weights.
    """
    sc = result.scenario
    objective = sc.objective
    if objective.kind == "energy_efficiency":
        energy = float(result.energy_j or 0.0)
        if not energy > 0:
            return None
        q = float(result.per_user_bits @ sc.weights) / energy
        return EnergyPrice(np.asarray(sc.weights, dtype=float), q, "dinkelbach")
    if isinstance(objective, MinEnergy):
        mu = demand_weights(result)
        return EnergyPrice(mu, 1.0, "multiplier" if mu is not None else "fit")
    if weights is None:
        return None
    budget = min(b.joules for b in energy_budgets(sc))
    if float(result.energy_j) < budget * (1.0 - BUDGET_SLACK):
        return EnergyPrice(weights, 0.0, "slack")
    prices = result.stats.get("energy_budget_prices") if result.stats else None
    if prices and result.method == "nlp" and np.all(np.isfinite(prices)):
        return EnergyPrice(weights, max(float(sum(prices)), 0.0), "multiplier")
    return EnergyPrice(weights, None, "fit")


def demand_weights(result: Result) -> np.ndarray | None:
    """``mu_k`` of ``min_energy`` from the NLP's demand-row multipliers, or None.

    The rows are ``(b_k - D_k) P(0) / R_k`` (:meth:`MinEnergy.smooth_form`), so
    ``mu_k = m_k P(0) / R_k`` for the served users.
    """
    sc = result.scenario
    extra = None if result.multipliers is None else result.multipliers.objective
    served = np.flatnonzero(sc.weights > 0)
    if extra is None or extra.size != served.size:
        return None
    out = np.zeros(sc.n_users)
    hover = float(sc.propulsion.power(0.0))
    out[served] = np.maximum(extra, 0.0) * hover / peak_rates(sc)[served]
    return out


# --------------------------------------------------------------------------- optimal speed


def optimal_speeds(scenario: Scenario, norm: np.ndarray, price: float) -> np.ndarray:
    """``v*(|lambda|) = argmax_{0 <= v <= V} |lambda| v - nu P(v)`` per piece.

    V when ``nu = 0`` (and ``|lambda| > 0``); else the root of ``nu P'(v) = |lambda|`` in
    ``[v_mp, V]`` (P' increases there; bisection), v_mp at ``lambda = 0``.
    """
    v_max = scenario.uav.max_speed
    norm = np.asarray(norm, dtype=float)
    if price <= 0:
        return np.full(norm.shape, v_max)
    prop = scenario.propulsion
    lo = np.full(norm.shape, prop.min_power_speed(v_max))
    hi = np.full(norm.shape, v_max)
    top = price * prop.power_slope(v_max) <= norm
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = price * prop.power_slope(mid) < norm
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return np.where(top, v_max, 0.5 * (lo + hi))


def maximised_hamiltonian(scenario: Scenario, mean_c: np.ndarray, norm: np.ndarray,
                          price: float) -> np.ndarray:
    """``C + max_v (|lambda| v - nu P(v))`` per piece (the same for P and P_env)."""
    v = optimal_speeds(scenario, norm, price)
    return mean_c + norm * v - price * np.asarray(scenario.propulsion.power(v), dtype=float)


# --------------------------------------------------------------------------- classes, fit


def piece_classes(scenario: Scenario, trajectory: Trajectory,
                  speed_tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks (loiter: speed <= v_mp + tol V, intermediate, at V) over the segments."""
    v_max = scenario.uav.max_speed
    v_mp = scenario.propulsion.min_power_speed(v_max)
    v = trajectory.speeds
    loiter = v <= v_mp + speed_tol * v_max
    top = (v >= v_max * (1.0 - speed_tol)) & ~loiter
    return loiter, ~loiter & ~top, top


def check_pieces(scenario: Scenario, trajectory: Trajectory, speed_tol: float) -> Trajectory:
    """The pieces the costate is given on: a grid plan as it is, others refined.

    A grid plan whose slow segments were flown as detours at v_mp (the NLP's, see
    :func:`uavap.solvers.energy_plans.energy_plan_choice`) is still a grid plan off its
    loiter arcs: more than 3 other segments of one duration. Taken as it is its costate is
    the grid problem's (refined, half-segment averages differ from it by O(dt)).
    """
    if grid_step(trajectory) > 0:
        return trajectory
    loiter, _, _ = piece_classes(scenario, trajectory, speed_tol)
    dt = trajectory.durations[~loiter]
    if dt.size > 3 and np.allclose(dt, dt.mean(), rtol=1e-9, atol=0.0):
        return trajectory
    piece_time = scenario.uav.altitude / (PIECES_PER_ALTITUDE * scenario.uav.max_speed)
    return _refine(trajectory, piece_time)


def _fit(g0: np.ndarray, columns: np.ndarray, e: np.ndarray, dt: np.ndarray,
         classes: tuple[np.ndarray, np.ndarray, np.ndarray], slope: np.ndarray,
         price: float | None) -> tuple[np.ndarray, int]:
    """Least squares for ``theta = (lambda_T, a, [nu])`` with ``lambda = lambda_T + g0 + G a``.

    ``columns`` (M, A, 2) are the per-piece costate integrals of the unknown weights a
    (A = 0 when C is known); rows as in the module docstring. Returns theta and its rank.
    """
    loiter, middle, top = classes
    n_a = columns.shape[1]
    free_price = price is None
    width = 2 + n_a + int(free_price)
    rows: list[np.ndarray] = []
    rhs: list[np.ndarray] = []
    sw = np.sqrt(dt)
    for mask, target in ((loiter, 0.0), (middle, 1.0)):
        for i in np.flatnonzero(mask):
            block = np.zeros((2, width))
            block[:, :2] = np.eye(2)
            block[:, 2:2 + n_a] = columns[i].T
            b = -g0[i].copy()
            if target:
                if free_price:
                    block[:, -1] = -slope[i] * e[i]
                else:
                    b += price * slope[i] * e[i]
            rows.append(block * sw[i])
            rhs.append(b * sw[i])
    for i in np.flatnonzero(top):
        row = np.zeros((1, width))
        row[0, :2] = [e[i, 1], -e[i, 0]]
        row[0, 2:2 + n_a] = _cross(columns[i], e[i])
        rows.append(row * sw[i])
        rhs.append(np.array([-_cross(g0[i], e[i])]) * sw[i])
    if not rows:
        return np.zeros(width), 0
    a = np.vstack(rows)
    b = np.concatenate(rhs)
    theta, _, rank, _ = np.linalg.lstsq(a, b, rcond=1e-10)
    return theta, int(rank)


def _hamiltonian_price(scenario: Scenario, plan: Trajectory, lam: np.ndarray,
                       mean_c: np.ndarray, dt: np.ndarray) -> float:
    """The price minimising the spread of ``C + |lambda| v - nu P(v)`` at the plan's speeds."""
    a = mean_c + np.linalg.norm(lam, axis=1) * plan.speeds
    p = np.asarray(scenario.propulsion.power(plan.speeds), dtype=float)
    pc = p - np.average(p, weights=dt)
    var = float(np.average(pc * pc, weights=dt))
    return float(np.average((a - np.average(a, weights=dt)) * pc, weights=dt) / var) \
        if var > 0 else 0.0


# --------------------------------------------------------------------------- conditions


def _energy_conditions(
    scenario: Scenario, plan: Trajectory, lam: np.ndarray, mean_c: np.ndarray, price: float,
    *, source: str, anchor: str, speed_tol: float, floor: float, price_source: str,
    kkt_residual: float | None = None,
) -> CostateReport:
    dt = plan.durations
    loiter, _, _ = piece_classes(scenario, plan, speed_tol)
    moving = ~loiter
    norm = np.linalg.norm(lam, axis=1)
    lam_ref = float(np.sqrt(np.average(norm[moving] ** 2, weights=dt[moving]))) if np.any(
        moving) else float(np.sqrt(np.average(norm**2, weights=dt)))
    strong = moving & (norm >= floor * lam_ref) & (norm > 0)
    if np.any(strong):
        e = plan.steps[strong] / np.linalg.norm(plan.steps[strong], axis=1)[:, None]
        lam_s = lam[strong]
        angle = np.degrees(np.abs(np.arctan2(_cross(e, lam_s), np.einsum("ij,ij->i", lam_s, e))))
        max_angle = float(angle.max())
        rms_angle = float(np.sqrt(np.average(angle**2, weights=dt[strong])))
        best = optimal_speeds(scenario, norm[strong], price)
        deficit = float(np.max(np.abs(plan.speeds[strong] - best)) / scenario.uav.max_speed)
    else:
        max_angle = rms_angle = deficit = math.nan
    if np.any(loiter):
        top = float(norm[loiter].max())
        ratio = top / lam_ref if lam_ref > 0 else (0.0 if top == 0 else math.inf)
    else:
        ratio = math.nan
    ham = maximised_hamiltonian(scenario, mean_c, norm, price)
    c_range = float(mean_c.max() - mean_c.min())
    scale = max(c_range, 1e-12 * max(abs(float(ham.mean())), 1e-300))
    return CostateReport(
        source=source, anchor=anchor, times=np.column_stack([plan.times[:-1], plan.times[1:]]),
        costates=lam, lambda_ref=lam_ref, max_angle_deg=max_angle, rms_angle_deg=rms_angle,
        max_speed_deficit=deficit, hover_costate_ratio=ratio,
        hamiltonian_spread=float((ham.max() - ham.min()) / scale),
        hamiltonian_mean=float(np.average(ham, weights=dt)), kkt_residual=kkt_residual,
        energy_price=price, price_source=price_source)


def _user_integrals(scenario: Scenario, plan: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Per user: the piece costate integrals (M, K, 2) and the mean rates (M, K)."""
    full, ramp, means = [], [], []
    for k in range(scenario.n_users):
        unit = np.zeros(scenario.n_users)
        unit[k] = 1.0
        f, r, m = _piece_integrals(scenario.with_weights(unit), plan)
        full.append(f)
        ramp.append(r)
        means.append(m)
    return _backward(np.stack(full, 1), np.stack(ramp, 1)), np.stack(means, 1)


def _backward(full: np.ndarray, ramp: np.ndarray) -> np.ndarray:
    """Piece averages of ``int_t^T grad C`` from the per-piece integrals (axis 0)."""
    later = np.cumsum(full[::-1], axis=0)[::-1]
    later = np.concatenate([later[1:], np.zeros_like(later[:1])])
    return ramp + later


def energy_costate(
    scenario: Scenario, trajectory: Trajectory, price: EnergyPrice, *,
    speed_tol: float = SPEED_TOL, floor: float = COSTATE_FLOOR,
) -> tuple[CostateReport, np.ndarray]:
    """The integrated costate of the energy Hamiltonian and its residuals.

    Returns the report and the weights of C it was checked with (fitted for
    ``min_energy`` without multipliers).
    """
    plan = check_pieces(scenario, trajectory, speed_tol)
    dt = plan.durations
    lengths = np.linalg.norm(plan.steps, axis=1)
    e = plan.steps / np.where(lengths > 0, lengths, 1.0)[:, None]
    classes = piece_classes(scenario, plan, speed_tol)
    slope = scenario.propulsion.power_slope(plan.speeds)
    if price.weights is None:  # min_energy: the demand multipliers are fitted too
        columns, means = _user_integrals(scenario, plan)
        g0 = np.zeros((plan.n_segments, 2))
    else:
        weighted = scenario.with_weights(price.weights)
        full, ramp, mean_c = _piece_integrals(weighted, plan)
        g0 = _backward(full, ramp)
        columns = np.zeros((plan.n_segments, 0, 2))
    theta, rank = _fit(g0, columns, e, dt, classes, slope, price.price)
    n_a = columns.shape[1]
    lam_t, coeffs = theta[:2], theta[2:2 + n_a]
    if price.weights is None:
        weights = np.maximum(coeffs, 0.0)
        lam = lam_t + np.einsum("mkj,k->mj", columns, coeffs)
        mean_c = means @ coeffs
    else:
        weights = np.asarray(price.weights, dtype=float)
        lam = lam_t + g0
    nu = price.price
    source = price.source
    anchor = "least_squares" if rank == theta.size else "least_squares_deficient"
    if nu is None:
        nu = float(theta[-1])
        if not np.any(classes[1]):  # no intermediate speed: H's constancy decides nu
            nu = _hamiltonian_price(scenario, plan, lam, mean_c, dt)
            anchor = "least_squares_hamiltonian"
    report = _energy_conditions(scenario, plan, lam, mean_c, nu, source="integrated",
                                anchor=anchor, speed_tol=speed_tol, floor=floor,
                                price_source=source)
    if price.weights is None:
        report = dataclasses.replace(report, fitted_weights=tuple(float(c) for c in coeffs))
    return report, weights


def energy_multiplier_costate(
    result: Result, price: EnergyPrice, weights: np.ndarray, *,
    speed_tol: float = SPEED_TOL, floor: float = COSTATE_FLOOR,
) -> CostateReport | None:
    """The NLP multipliers' costate ``lambda_i = (2 mu_i |d_i| + nu P_env'(v_i)) e_i``.

    ``mu`` of the speed rows are for maximising the NLP's own objective: for
    ``energy_efficiency`` (J / E) they are multiplied by E (``grad (J / E) =
    (grad J - q* grad E) / E``); ``P_env'`` is the NLP's smoothed envelope slope. The KKT
    residual uses the NLP's Simpson weights, C weighted by ``weights``.
    """
    raw = None if result.multipliers is None else result.multipliers.speed
    plan = result.trajectory
    sc = result.scenario
    if raw is None or price.price is None:
        return None
    mu = np.asarray(raw, dtype=float).reshape(-1)
    n = plan.n_segments
    if mu.size != n or n < 2 or not np.all(np.isfinite(mu)) or not is_uniform_grid(plan):
        return None
    if sc.objective.kind == "energy_efficiency":
        mu = mu * float(result.energy_j)
    nu = float(price.price)
    v_max = sc.uav.max_speed
    steps = plan.steps
    lengths = np.linalg.norm(steps, axis=1)
    e = steps / np.where(lengths > 0, lengths, 1.0)[:, None]
    slope = sc.propulsion.envelope_slope(plan.speeds, sc.propulsion.min_power_speed(v_max),
                                         DEFAULT_SMOOTHING)
    lam = 2.0 * mu[:, None] * steps + nu * slope[:, None] * e
    weighted = sc.with_weights(weights)
    kkt = discrete_costate_residual(weighted, plan, lam)
    _, _, mean_c = _piece_integrals(weighted, plan)
    return _energy_conditions(sc, plan, lam, mean_c, nu, source="multipliers",
                              anchor="multipliers", speed_tol=speed_tol, floor=floor,
                              price_source=price.source, kkt_residual=kkt)


__all__ = [
    "BUDGET_SLACK",
    "PRICE_RTOL",
    "EnergyPrice",
    "demand_weights",
    "energy_costate",
    "energy_multiplier_costate",
    "energy_price",
    "maximised_hamiltonian",
    "optimal_speeds",
    "piece_classes",
]
