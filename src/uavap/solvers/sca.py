"""Successive convex approximation (SCA) on CVXPY: ``method="sca"``.

The approach of most UAV-trajectory work (Wu, Zeng and Zhang): maximise a concave
minoriser of the objective, move the expansion point there, repeat.

Problem
-------
The discretisation is the direct method's (:mod:`uavap.solvers.nlp`): waypoints
``p_0 = start, ..., p_N = end`` on the uniform grid ``delta = T / N``, the speed limit as the
``N`` second-order cones ``|p_{i+1} - p_i| <= V delta``, and the objective the same
composite Simpson rule,

    J(p) = sum_i delta / 6 * (C(p_i) + 4 C(m_i) + C(p_{i+1})),   m_i = (p_i + p_{i+1}) / 2,

so that SCA and NLP optima are directly comparable.

Surrogate
---------
With ``z_k = |s - u_k|^2``, each rate ``R_k = log2(1 + g_k (h^2 + z_k)^(-alpha/2))`` is
convex in ``z_k`` (``docs/theory.md``, section "SCA surrogate"), so its tangent at the
current ``z_k^0`` is a global lower bound,

    R_k >= R_k(z_k^0) - beta_k (z_k - z_k^0),     beta_k = -dR_k/dz_k (z_k^0) >= 0,

and ``-z_k`` is concave in ``s``. Summed with the weights and the Simpson weights ``c_q``
over the quadrature points ``q`` (the interior nodes and the midpoints, all affine in the
waypoints; the fixed end nodes only add constants), the surrogate is a concave quadratic
that equals J at the expansion point and lies below it everywhere. In the displacement
``d_q = q - q^0`` it reads, up to a constant,

    S(d) = sum_q c_q (G_q . d_q - B_q |d_q|^2),
    B_q = sum_k w_k beta_qk,   G_q = 2 sum_k w_k beta_qk (u_k - q^0) = grad C(q^0),

i.e. a gradient step with the surrogate's curvature as the (exact, global) step control.

CVXPY formulation (DPP)
-----------------------
The variable is the displacement ``D`` of the interior waypoints (shape (N-1, 2)); the
expansion point enters only through parameters, so the problem is built and compiled once
per solve and each iteration only assigns values:

* ``r`` (nonneg, shape (M, 1)) = ``sqrt(c_q B_q / (delta C_ref))`` and ``g`` (shape
  (M, 2)) = ``c_q G_q / (delta C_ref)``; the objective is
  ``minimize sum_squares(multiply(r, DQ)) - sum(multiply(g, DQ))`` with ``DQ`` the
  displacements of the M = 2N - 1 quadrature points (an affine expression of ``D``). A
  parameter times a parameter-free expression inside ``sum_squares`` is DPP, whereas
  ``multiply(B, sum_squares(...))`` is not;
* ``steps0`` (shape (N, 2)) = ``p_{i+1}^0 - p_i^0`` and ``limit`` (nonneg) = ``V delta``; one
  vectorised cone constraint ``norm(steps0 + diff(D_full), 2, axis=1) <= limit``.

The one-off compilation grows faster than N (measured: ~0.6 s at N = 500, ~8 s at
N = 2000, one core); every later sub-problem costs ~10 ms per 250 intervals.

Working in displacements keeps the problem well scaled whatever the map coordinates
(``|p|^2`` would be ~1e4 on a 100-altitude map while the improvements are ~1e-9). The
objective is scaled by ``1 / (delta C_ref)`` as the NLP's (:func:`nlp.rate_reference`).

Feasibility and monotonicity
----------------------------
The conic solver's answer may exceed the cones by ~1e-10 relative. Every candidate is
therefore projected with :func:`uavap.solvers.nlp.project_to_feasible` (a blend with the
straight line of ~1e-10) and its true J evaluated; the candidate is accepted only if J
increased. In exact arithmetic the minoriser guarantees ``J(new) >= S(new) >= S(old) =
J(old)``; the test only guards against solver noise, and a rejected candidate means the
iteration has converged to noise level. So every iterate is feasible (it passes
:func:`~uavap.model.evaluation.check_feasibility`) and ``stats["objective_history"]``
never decreases.

Termination and status
----------------------
Stop when the relative improvement of J is below ``tol`` or a candidate brings none
(``optimal``; ``optimal_inaccurate`` when that last sub-problem was solved inaccurately),
after ``max_iter`` sub-problems (``max_iterations``), or when the conic solver fails
(``error``). A failed solve never raises: the best iterate so far is returned.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavap.errors import ValidationError
from uavap.model.channel import _CHUNK_ENTRIES, sum_rate
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import ERROR, MAX_ITERATIONS, OPTIMAL, OPTIMAL_INACCURATE, Result, make_result
from uavap.solvers._checks import check_bool, check_int, check_passthrough, check_positive
from uavap.solvers.base import problem_filter, register
from uavap.solvers.baselines import default_n_intervals, straight_trajectory
from uavap.solvers.transcription import (
    SHORTEST_HORIZON_MESSAGE,
    check_init,
    init_label,
    initial_waypoints,
    is_shortest_horizon,
    project_to_feasible,
    quadrature_points,
    rate_reference,
    simpson_objective,
    simpson_weights,
)

_LN2 = math.log(2.0)

#: Keywords of ``Problem.solve`` that uavap sets itself.
_RESERVED_SOLVE = frozenset({"solver", "verbose", "ignore_dpp", "enforce_dpp", "warm_start"})


def conic_solvers() -> list[str]:
    """Installed CVXPY solvers that handle second-order cones (valid ``solver`` values)."""
    import cvxpy as cp  # heavy: loaded only when sca is used
    from cvxpy.constraints import SOC
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC

    installed = set(cp.installed_solvers())
    return sorted(
        name for name, solver in SOLVER_MAP_CONIC.items()
        if name in installed and SOC in solver.SUPPORTED_CONSTRAINTS
    )


@dataclass(frozen=True)
class ScaOptions:
    """Options of ``method="sca"``.

    Attributes
    ----------
    n_intervals : int or None
        Number N >= 2 of uniform time intervals; default ``default_n_intervals(scenario)``.
    init : {"straight", "flyhover"} or Trajectory or Result
        Initial guess, handled exactly as by ``nlp`` (rescaled to the horizon, resampled on
        the N-grid, pinned and projected to feasibility).
    max_iter : int
        Maximum number of convex sub-problems (>= 0; 0 returns the projected guess). Most
        cases converge in 3-30; crossing a flat stretch of C can take a few hundred.
    tol : float
        Stop when the relative improvement of the discretised throughput J is below this
        (> 0).
    solver : str
        A CVXPY solver that handles second-order cones (:func:`conic_solvers`); default
        ``"CLARABEL"``.
    verbose : bool
        Print the conic solver's log of every sub-problem.
    solver_options : mapping or None
        Extra keyword arguments of ``cvxpy.Problem.solve`` for the solver (e.g.
        ``{"tol_gap_rel": 1e-10}`` for Clarabel); ``solver``, ``verbose`` and the DPP and
        warm-start switches are set by uavap.
    """

    n_intervals: int | None = None
    init: str | Trajectory | Result = "flyhover"
    max_iter: int = 1000
    tol: float = 1e-9
    solver: str = "CLARABEL"
    verbose: bool = False
    solver_options: Mapping[str, Any] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        n = check_int(self.n_intervals, "n_intervals", 2, allow_none=True)
        object.__setattr__(self, "n_intervals", n)
        check_init(self.init, "init")
        object.__setattr__(self, "max_iter", check_int(self.max_iter, "max_iter", 0))
        object.__setattr__(self, "tol", check_positive(self.tol, "tol"))
        if not isinstance(self.solver, str):
            raise ValidationError("solver", "must be a string", self.solver)
        name = self.solver.upper()
        valid = conic_solvers()
        if name not in valid:
            raise ValidationError(
                "solver", f"must be an installed CVXPY conic solver ({', '.join(valid)})",
                self.solver,
            )
        object.__setattr__(self, "solver", name)
        object.__setattr__(self, "verbose", check_bool(self.verbose, "verbose"))
        extra = check_passthrough(self.solver_options, "solver_options", _RESERVED_SOLVE)
        object.__setattr__(self, "solver_options", extra)


# --------------------------------------------------------------------------- the surrogate


def linearise(scenario: Scenario, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Curvature and gradient of the tangent minoriser of C at ``points``.

    Parameters
    ----------
    scenario : Scenario
    points : ndarray, shape (M, 2)
        Expansion points ``q^0``.

    Returns
    -------
    curvature : ndarray, shape (M,)
        ``B_q = sum_k w_k beta_qk >= 0`` with ``beta_qk = -dR_k / dz_k`` at ``q^0``.
    gradient : ndarray, shape (M, 2)
        ``G_q = 2 sum_k w_k beta_qk (u_k - q^0)``, the gradient of C (and of the
        minoriser) at ``q^0``. The minoriser at ``q^0 + d`` is
        ``C(q^0) + G_q . d - B_q |d|^2 <= C(q^0 + d)``.
    """
    q = np.asarray(points, dtype=float).reshape(-1, 2)
    users = scenario.user_positions
    gains = scenario.snr_gains
    weights = scenario.weights
    h2 = scenario.uav.altitude**2
    half = scenario.channel.path_loss_exponent / 2.0
    curvature = np.empty(q.shape[0])
    gradient = np.empty((q.shape[0], 2))
    step = max(1, _CHUNK_ENTRIES // scenario.n_users)
    for lo in range(0, q.shape[0], step):
        block = q[lo : lo + step]
        offsets = users[None, :, :] - block[:, None, :]  # u_k - q, (m, K, 2)
        z = h2 + np.einsum("mkj,mkj->mk", offsets, offsets)
        # -dR/dz = (b / ln 2) g / (z^(b+1) + g z), the channel's phi' with the sign flipped.
        beta = (half / _LN2) * gains / (z ** (half + 1.0) + gains * z) * weights
        curvature[lo : lo + step] = beta.sum(axis=1)
        gradient[lo : lo + step] = 2.0 * np.einsum("mk,mkj->mj", beta, offsets)
    return curvature, gradient


def surrogate_rate(
    scenario: Scenario, expansion: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """The minoriser of C built at ``expansion`` evaluated at ``points`` (both (M, 2)).

    ``surrogate_rate(s, q0, q) <= sum_rate(s, q)`` everywhere, with equality at ``q = q0``.
    """
    q0 = np.asarray(expansion, dtype=float).reshape(-1, 2)
    d = np.asarray(points, dtype=float).reshape(-1, 2) - q0
    curvature, gradient = linearise(scenario, q0)
    return sum_rate(scenario, q0) + np.einsum("mj,mj->m", gradient, d) - curvature * (d * d).sum(1)


class SurrogateProblem:
    """The convex sub-problem of SCA for N intervals, built once, re-solved by parameters.

    Parameters
    ----------
    n_intervals : int
        N (the problem has ``2 (N - 1)`` variables and N second-order cones).

    Attributes
    ----------
    problem : cvxpy.Problem
        DPP-compliant (``problem.is_dpp()``): after the first solve, CVXPY reuses the
        compiled program and only substitutes the parameter values.
    displacement : cvxpy.Variable, shape (N-1, 2)
        Move of the interior waypoints from the expansion point.
    """

    def __init__(self, n_intervals: int) -> None:
        import cvxpy as cp  # heavy: loaded only when sca is used

        n = int(n_intervals)
        m = 2 * n - 1
        self.n_intervals = n
        self.displacement = cp.Variable((n - 1, 2), name="displacement")
        zero = np.zeros((1, 2))
        full = cp.vstack([zero, self.displacement, zero])
        moved = cp.vstack([self.displacement, (full[1:] + full[:-1]) / 2.0])
        self.root_curvature = cp.Parameter((m, 1), nonneg=True, name="r")
        self.gradient = cp.Parameter((m, 2), name="g")
        self.steps0 = cp.Parameter((n, 2), name="steps0")
        self.limit = cp.Parameter(nonneg=True, name="limit")
        objective = cp.sum_squares(cp.multiply(self.root_curvature, moved)) - cp.sum(
            cp.multiply(self.gradient, moved)
        )
        steps = self.steps0 + full[1:] - full[:-1]
        self.problem = cp.Problem(
            cp.Minimize(objective), [cp.norm(steps, 2, axis=1) <= self.limit]
        )

    def set_expansion(
        self, scenario: Scenario, waypoints: np.ndarray, scale: float, limit: float
    ) -> None:
        """Assign the parameters for the minoriser at ``waypoints`` (N+1, 2).

        ``scale`` multiplies the Simpson weights (``1 / C_ref``: the objective is the
        surrogate divided by ``delta C_ref``); ``limit`` is ``V delta``.
        """
        c = simpson_weights(self.n_intervals) * scale
        curvature, gradient = linearise(scenario, quadrature_points(waypoints))
        self.root_curvature.value = np.sqrt(c * curvature)[:, None]
        self.gradient.value = c[:, None] * gradient
        self.steps0.value = np.diff(np.asarray(waypoints, dtype=float), axis=0)
        self.limit.value = float(limit)

    def solve(self, solver: str, verbose: bool, options: Mapping[str, Any]) -> str:
        """Solve for the current parameters; return CVXPY's status (may raise SolverError)."""
        self.problem.solve(solver=solver, verbose=verbose, enforce_dpp=True, **options)
        return str(self.problem.status)


# --------------------------------------------------------------------------- the solver


@register(
    "sca", ScaOptions,
    accepts=problem_filter(additive=True, method="sca"),
    summary="successive convex approximation (CVXPY + Clarabel) of the Simpson objective",
)
def solve_sca(scenario: Scenario, options: ScaOptions) -> Result:
    """Successive convex approximation with a tangent minoriser (see module docstring)."""
    import cvxpy as cp  # heavy: loaded only when sca is used

    weights = scenario.objective.rate_weights(scenario)
    # The surrogate is built for C with the objective's rate weights.
    sc = scenario if weights is scenario.weights else scenario.with_weights(weights)
    n = options.n_intervals or default_n_intervals(sc)
    delta = sc.horizon / n
    limit = sc.uav.max_speed * delta
    init = options.init
    base_stats: dict[str, Any] = {
        "n_intervals": n,
        "init": init_label(init),
        "solver": options.solver,
    }
    if is_shortest_horizon(sc):
        plan = straight_trajectory(sc, n)
        value = simpson_objective(sc, plan.waypoints)
        return make_result(
            scenario, plan, method="sca", status=OPTIMAL, message=SHORTEST_HORIZON_MESSAGE,
            stats={**base_stats, "iterations": 0, "objective": value,
                   "objective_history": [value], "solve_times_s": [], "solve_time_s": 0.0,
                   "build_time_s": 0.0, "dpp": True, "subproblem_statuses": []},
        )

    current, init_blend = project_to_feasible(
        initial_waypoints(sc, init, n), sc.start, sc.end, limit
    )
    value = simpson_objective(sc, current)
    started = time.perf_counter()
    sub = SurrogateProblem(n)
    build_time = time.perf_counter() - started
    scale = 1.0 / rate_reference(sc)
    extra = dict(options.solver_options or {})

    history = [value]
    candidates: list[float] = []
    solve_times: list[float] = []
    solver_times: list[float | None] = []
    statuses: list[str] = []
    blends: list[float] = []
    status, message = MAX_ITERATIONS, f"no convergence within max_iter = {options.max_iter}"
    for _ in range(options.max_iter):
        sub.set_expansion(sc, current, scale, limit)
        tick = time.perf_counter()
        try:
            sub_status = sub.solve(options.solver, options.verbose, extra)
        except Exception as err:  # a solver failure must never escape: keep the best iterate
            solve_times.append(time.perf_counter() - tick)
            statuses.append(f"exception: {type(err).__name__}")
            status = ERROR
            message = f"{options.solver} raised {type(err).__name__}: {err}"
            break
        solve_times.append(time.perf_counter() - tick)
        stats = sub.problem.solver_stats
        solver_times.append(float(stats.solve_time) if stats and stats.solve_time else None)
        statuses.append(sub_status)
        move = sub.displacement.value
        if sub_status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or move is None or not np.all(
            np.isfinite(move)
        ):
            status = ERROR
            message = f"{options.solver}: sub-problem {sub_status}"
            break
        raw = current.copy()
        raw[1:-1] += move
        candidate, blend = project_to_feasible(raw, sc.start, sc.end, limit)
        blends.append(blend)
        new_value = simpson_objective(sc, candidate)
        candidates.append(new_value)
        inaccurate = sub_status == cp.OPTIMAL_INACCURATE
        if not new_value > value:
            status = OPTIMAL_INACCURATE if inaccurate else OPTIMAL
            message = "converged: the last sub-problem brought no improvement"
            break
        gain = (new_value - value) / max(abs(value), 1e-300)
        current, value = candidate, new_value
        history.append(value)
        if gain < options.tol:
            status = OPTIMAL_INACCURATE if inaccurate else OPTIMAL
            message = f"converged: relative improvement {gain:.2e} < tol = {options.tol:g}"
            break
    if statuses:
        message += f" ({len(statuses)} sub-problems)"
    plan = Trajectory.uniform(current, sc.horizon)
    stats_out = {
        **base_stats,
        "iterations": len(statuses),
        "accepted": len(history) - 1,
        "objective": value,
        "objective_history": history,
        "candidate_history": candidates,
        "subproblem_statuses": statuses,
        "solve_times_s": solve_times,
        "solver_times_s": solver_times,
        "solve_time_s": float(sum(solve_times)),
        "build_time_s": build_time,
        "dpp": bool(sub.problem.is_dpp()),
        "projection_blend": max(blends, default=0.0),
        "init_projection_blend": init_blend,
    }
    return make_result(scenario, plan, method="sca", status=status, message=message,
                       stats=stats_out)


__all__ = [
    "ScaOptions",
    "SurrogateProblem",
    "conic_solvers",
    "linearise",
    "quadrature_points",
    "simpson_weights",
    "solve_sca",
    "surrogate_rate",
]
