"""SCA for objectives that are concave, non-decreasing functions of the users' bits.

Max-min fairness, proportional fairness and the capped sum are functions ``F(b_1, ..., b_K)``
of the per-user Simpson bits, not time integrals of one rate function, so the weighted
sum-rate minoriser of :mod:`~uavap.solvers.sca.surrogate` does not apply. Each user's bits
have their own concave minoriser, and a concave non-decreasing ``F`` of concave minorisers
is a concave minoriser of ``F(b)`` (``docs/theory.md``, section "Fair objectives").

Per-user minoriser
------------------
With the tangent of ``R_k`` in ``z = |s - u_k|^2`` (the weighted-sum derivation, per user),

    b~_k(d) = b_k(p^0) + delta sum_q c_q beta_qk (2 (u_k - q^0) . d_q - |d_q|^2)  <=  b_k(p^0 + d),

with equality at ``d = 0``; ``beta_qk = -dR_k / dz`` at ``q^0``, ``c_q`` the Simpson weights
(:func:`~uavap.solvers.transcription.simpson_weights`), ``d_q`` the displacement of the
quadrature point ``q``.

CVXPY formulation (DPP, factorised)
-----------------------------------
The K x M gradient coefficients ``beta_qk (u_k - q^0)`` would be 3 K M parameter entries,
and CVXPY's compilation grows with (parameter entries) x (variables), so they are
factorised. With every position relative to a fixed ``origin`` (the centre of the map),

    2 (u_k - q^0) . d_q - |d_q|^2 = 2 u_k . d_q - v_q,   v_q >= |d_q|^2 + 2 q^0 . d_q,

so ``y_k = b~_k / n_k`` is ``a_k + 2 u_k,x (B d_x)_k + 2 u_k,y (B d_y)_k - (B v)_k`` with the
parameters ``a = b(p^0) / n`` (K), ``B = delta c_q beta_qk / n_k`` (nonneg, K x M) and
``q^0`` (M x 2), the users constants, and one extra variable ``v`` (M) bounded below by the
M rotated cones ``|d_q|^2 <= v_q - 2 q^0 . d_q``. Since ``B >= 0`` and the outer function
is non-decreasing, slack in ``v`` can only lower the minoriser: the optimum is that of the
composed minoriser. The normalisers ``n_k`` (the current bits for proportional fairness,
the share times the current minimum for max-min, the demands for the capped sum) keep
every ``y_k`` of order one; they are values of the expansion point, so they enter through
``a`` and ``B`` and the problem stays DPP. Three choices keep the compilation small:

* the speed cones and the rotated cones are one ``SOC`` constraint of 4-cones written
  explicitly (no auxiliary variables: 2 (N - 1) + M + O(K) variables in all);
* the quadrature points' moves and the steps are constant sparse maps of the displacement
  (no constant offsets: CVXPY's ``COO`` canonicalisation backend, its default at this many
  parameter entries, fails on ``multiply(constant, parameter @ expression)`` when the
  expression carries one);
* proportional fairness takes the logarithms of lifted variables ``z_k <= y_k`` (as the
  NLP does), which also halved the compilation's memory.

Measured at N = 240 (CVXPY 1.9, Clarabel 0.11; wall times on a shared, loaded 2-core
machine, CPU times about half): the compilation (first solve) takes 0.1-0.4 s at K = 5,
0.6-1.9 s at K = 20 and 2-4 s at K = 50 (peak memory ~0.5 GB for max-min, ~0.75 GB for
proportional fairness at K = 50), every later sub-problem 40-60 ms at K = 5, ~110 ms at
K = 20 and 180-250 ms at K = 50 (the weighted sum: 0.1-0.4 s and 25-30 ms at any K).

Robust sub-problem solves
-------------------------
CVXPY re-solves a compiled problem by updating the previous Clarabel instance in place.
Clarabel occasionally stalls on these sub-problems (``InsufficientProgress`` at once, seen
with proportional fairness before the lifting); the same data then solve from a fresh
instance, or without equilibration. A failed sub-problem is therefore solved again from
scratch, and with Clarabel once more with ``equilibrate_enable=False`` (unless
``solver_options`` sets it); ``stats["subproblem_retries"]`` counts these extra solves.

Declaring a form
----------------
An objective outside uavap can be solved by sca by giving it a method
``sca_form(scenario) -> ConcaveForm``; its ``outer`` must be concave (CVXPY checks it: DCP)
and non-decreasing in every ``y_k`` (not checked; without it the sub-problem is no longer a
minoriser and the iteration stops at the first candidate that does not improve).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavap.model.objective import CappedSum, MaxMin, Objective, ProportionalFair
from uavap.model.scenario import Scenario
from uavap.solvers.sca.surrogate import quiet_inaccuracy, user_slopes
from uavap.solvers.transcription import quadrature_points, simpson_bits, simpson_weights


def _relative(value: float) -> float:
    return max(abs(value), 1e-300)


@dataclass(frozen=True)
class ConcaveForm:
    """An objective as a concave, non-decreasing function of normalised bits, for SCA.

    The sub-problem maximises ``outer(y)`` with ``y_k = b~_k / n_k`` the minorised bits of
    user ``users[k]`` divided by ``normaliser(bits)[k]``.

    Attributes
    ----------
    users : tuple of int
        The users whose bits enter (typically those with ``w_k > 0``).
    normaliser : callable
        ``bits (K,) -> n (len(users),)``, positive, evaluated at every expansion point:
        scales that keep every ``y_k`` of order one (the value of ``outer`` may shift or
        scale with them; SCA only needs its maximiser).
    outer : callable
        ``(y, cp) -> (objective, constraints)``: a concave CVXPY expression of the affine
        expression ``y`` (shape ``(len(users),)``) to maximise, and extra constraints (for
        example an epigraph). ``cp`` is the cvxpy module. Built once per solve; it must not
        create CVXPY parameters.
    gain_scale : callable
        ``value -> float > 0``: the improvement of the true objective is divided by it for
        the relative stop test (default ``|value|``).
    """

    users: tuple[int, ...]
    normaliser: Callable[[np.ndarray], np.ndarray]
    outer: Callable[[Any, Any], tuple[Any, list[Any]]]
    gain_scale: Callable[[float], float] = _relative


def _served(scenario: Scenario) -> np.ndarray:
    return np.flatnonzero(scenario.weights > 0)


def _floor(values: np.ndarray) -> np.ndarray:
    """Keep normalisers positive (bits are > 0 whenever the powers are, but be safe)."""
    values = np.asarray(values, dtype=float)
    return np.maximum(values, 1e-12 * max(1.0, float(np.max(values, initial=0.0))))


def max_min_form(scenario: Scenario, objective: MaxMin) -> ConcaveForm:
    """``min_k b_k / s_k``: maximise ``t`` subject to ``y_k >= t`` (the epigraph, exact)."""
    served = _served(scenario)
    shares = objective.share_vector(scenario)[served]

    def normaliser(bits: np.ndarray) -> np.ndarray:
        low = float(np.min(np.asarray(bits, dtype=float)[served] / shares))
        return _floor(shares * low)

    def outer(y: Any, cp: Any) -> tuple[Any, list[Any]]:
        level = cp.Variable(name="t")
        return level, [y >= level]

    return ConcaveForm(tuple(int(k) for k in served), normaliser, outer)


def proportional_fair_form(scenario: Scenario, objective: ProportionalFair) -> ConcaveForm:
    """``sum_k w_k log b_k``: maximise ``sum_k (w_k / W) log y_k``, ``y_k = b~_k / b_k^0``.

    The stop test divides the improvement by ``W = sum_k w_k``: the relative growth of the
    weighted geometric mean of the bits (the value itself may be near zero).
    """
    served = _served(scenario)
    weights = scenario.weights[served]
    total = float(weights.sum())
    fractions = weights / total

    def normaliser(bits: np.ndarray) -> np.ndarray:
        return _floor(np.asarray(bits, dtype=float)[served])

    def outer(y: Any, cp: Any) -> tuple[Any, list[Any]]:
        lifted = cp.Variable(len(served), name="z")
        return cp.sum(cp.multiply(fractions, cp.log(lifted))), [lifted <= y]

    return ConcaveForm(tuple(int(k) for k in served), normaliser, outer,
                       gain_scale=lambda value: total)


def capped_sum_form(scenario: Scenario, objective: CappedSum) -> ConcaveForm:
    """``sum_k w_k min(b_k, D_k)``: maximise ``sum_k (w_k D_k / sum w D) min(y_k, 1)``."""
    served = _served(scenario)
    demands = scenario.demands[served]
    share = scenario.weights[served] * demands
    share = share / share.sum()

    def normaliser(bits: np.ndarray) -> np.ndarray:
        return demands

    def outer(y: Any, cp: Any) -> tuple[Any, list[Any]]:
        return cp.sum(cp.multiply(share, cp.minimum(y, 1.0))), []

    return ConcaveForm(tuple(int(k) for k in served), normaliser, outer)


#: The built-in objectives sca solves through a concave form (exact types: a subclass may
#: change the value, so it declares its own ``sca_form``).
BUILTIN_FORMS: Mapping[type, Callable[[Scenario, Any], ConcaveForm]] = {
    MaxMin: max_min_form,
    ProportionalFair: proportional_fair_form,
    CappedSum: capped_sum_form,
}


def concave_form(scenario: Scenario) -> ConcaveForm | None:
    """The concave form of ``scenario``'s objective, or None when it has none.

    An objective's own ``sca_form(scenario)`` method comes first, then :data:`BUILTIN_FORMS`.
    """
    objective: Objective = scenario.objective
    declared = getattr(objective, "sca_form", None)
    if callable(declared):
        return declared(scenario)
    factory = BUILTIN_FORMS.get(type(objective))
    return None if factory is None else factory(scenario, objective)


def map_origin(scenario: Scenario) -> np.ndarray:
    """The centre of the box around the users, the start and the end (coordinates' origin)."""
    points = np.vstack([scenario.user_positions, scenario.start, scenario.end])
    return (points.min(axis=0) + points.max(axis=0)) / 2.0


def minorised_bits(
    scenario: Scenario, expansion: np.ndarray, waypoints: np.ndarray,
    users: np.ndarray | None = None,
) -> np.ndarray:
    """The per-user minorisers ``b~_k`` built at ``expansion``, evaluated at ``waypoints``.

    Both are uniform plans (N+1, 2) with the same end points. ``b~_k <= b_k`` (the Simpson
    bits, :func:`~uavap.solvers.transcription.simpson_bits`) everywhere, with equality at
    ``waypoints = expansion``.
    """
    users = np.arange(scenario.n_users) if users is None else np.asarray(users, dtype=int)
    p0 = np.asarray(expansion, dtype=float)
    n = p0.shape[0] - 1
    q0 = quadrature_points(p0)
    d = quadrature_points(np.asarray(waypoints, dtype=float)) - q0
    beta = user_slopes(scenario, q0, users)  # (k, M)
    c = simpson_weights(n) * (scenario.horizon / n)
    offsets = scenario.user_positions[users][:, None, :] - q0[None, :, :]
    change = 2.0 * np.einsum("kmj,mj->km", offsets, d) - (d * d).sum(axis=1)[None, :]
    return simpson_bits(scenario, p0)[users] + (beta * change) @ c


def _selection_matrices(n: int) -> tuple[Any, Any]:
    """Sparse maps from the interior waypoints' moves (N-1, 2) to the quadrature points'.

    ``select`` (M, N-1) gives the moves of the interior nodes, then of the midpoints (the
    end points are fixed); ``difference`` (N, N-1) the change of the N steps.
    """
    import scipy.sparse as sps  # heavy: loaded only when sca is used

    halves = sps.diags([0.5, 0.5], [0, -1], shape=(n, n - 1))
    select = sps.vstack([sps.identity(n - 1), halves]).tocsr()
    difference = sps.diags([1.0, -1.0], [0, -1], shape=(n, n - 1)).tocsr()
    return select, difference


class FairSurrogateProblem:
    """The convex sub-problem for a :class:`ConcaveForm`, built once, re-solved by parameters.

    Parameters
    ----------
    n_intervals : int
        N.
    scenario : Scenario
        Gives the user positions (constants of the problem) and the map origin.
    form : ConcaveForm

    Attributes
    ----------
    problem : cvxpy.Problem
        DPP-compliant; maximises ``form.outer(y)``.
    displacement : cvxpy.Variable, shape (N-1, 2)
        Move of the interior waypoints from the expansion point.
    normalised_bits : cvxpy.Expression, shape (len(form.users),)
        ``y``, the minorised bits over the normalisers.
    normalisers : ndarray
        ``n`` at the current expansion point.
    retries : int
        Extra solves of sub-problems that failed (see "Robust sub-problem solves" above).
    """

    def __init__(self, n_intervals: int, scenario: Scenario, form: ConcaveForm) -> None:
        import cvxpy as cp  # heavy: loaded only when sca is used

        n = int(n_intervals)
        m = 2 * n - 1
        self.n_intervals = n
        self.form = form
        self.users = np.asarray(form.users, dtype=int)
        k = self.users.size
        self.origin = map_origin(scenario)
        relative = scenario.user_positions[self.users] - self.origin
        self.displacement = cp.Variable((n - 1, 2), name="displacement")
        lifted = cp.Variable(m, name="v")
        # Constant sparse maps, no constant offsets: CVXPY's COO backend (its default for
        # this many parameters) mishandles multiply(parameter, expression with a constant).
        select, difference = _selection_matrices(n)
        moved = select @ self.displacement  # d_q of the M quadrature points
        self.offset = cp.Parameter(k, name="a")
        self.curvature = cp.Parameter((k, m), nonneg=True, name="B")
        self.points = cp.Parameter((m, 2), name="q0")
        self.steps0 = cp.Parameter((n, 2), name="steps0")
        self.limit = cp.Parameter(nonneg=True, name="limit")
        # v_q - 2 q0 . d_q >= |d_q|^2: so 2 u . d_q - v_q <= 2 (u - q0) . d_q - |d_q|^2.
        slack = lifted - 2.0 * cp.sum(cp.multiply(self.points, moved), axis=1)
        self.normalised_bits = (
            self.offset
            + cp.multiply(2.0 * relative[:, 0], self.curvature @ moved[:, 0])
            + cp.multiply(2.0 * relative[:, 1], self.curvature @ moved[:, 1])
            - self.curvature @ lifted
        )
        objective, extra = form.outer(self.normalised_bits, cp)
        steps = self.steps0 + difference @ self.displacement
        # Both families of cones written as SOC rows: no auxiliary variables, and the
        # compilation cost grows with (variables x parameter entries).
        rotated = cp.hstack([2.0 * moved, cp.reshape(slack - 1.0, (m, 1), order="C")])
        padded = cp.hstack([steps, np.zeros((n, 1))])
        self.problem = cp.Problem(cp.Maximize(objective), [
            # One block of 4-cones: |p_{i+1} - p_i| <= V delta, then |d_q|^2 <= slack_q.
            cp.SOC(cp.hstack([self.limit * np.ones(n), slack + 1.0]),
                   cp.vstack([padded, rotated]), axis=1),
            *extra,
        ])
        self.normalisers = np.ones(k)
        self.retries = 0

    def set_expansion(self, scenario: Scenario, waypoints: np.ndarray, limit: float) -> None:
        """Assign the parameters for the minorisers at ``waypoints`` (N+1, 2), ``limit = V delta``.

        The normalisers are ``form.normaliser`` of the Simpson bits there.
        """
        p = np.asarray(waypoints, dtype=float)
        n = self.n_intervals
        bits = simpson_bits(scenario, p)
        norm = np.asarray(self.form.normaliser(bits), dtype=float).reshape(-1)
        q0 = quadrature_points(p)
        c = simpson_weights(n) * (scenario.horizon / n)
        beta = user_slopes(scenario, q0, self.users)
        self.normalisers = norm
        self.offset.value = bits[self.users] / norm
        self.curvature.value = beta * c[None, :] / norm[:, None]
        self.points.value = q0 - self.origin
        self.steps0.value = np.diff(p, axis=0)
        self.limit.value = float(limit)

    def solve(self, solver: str, verbose: bool, options: Mapping[str, Any]) -> str:
        """Solve for the current parameters; return CVXPY's status (may raise SolverError).

        A sub-problem that fails is solved again from scratch (a new solver instance instead
        of CVXPY's in-place update of the last one), with Clarabel then once more without
        equilibration (unless ``options`` sets it); :attr:`retries` counts the extra solves.
        """
        import cvxpy as cp  # heavy: loaded only when sca is used

        attempts: list[dict[str, Any]] = [{}, {"warm_start": False}]
        if solver == "CLARABEL" and "equilibrate_enable" not in options:
            attempts.append({"warm_start": False, "equilibrate_enable": False})
        status = "not solved"
        for number, attempt in enumerate(attempts):
            if number:
                self.retries += 1
            last = number == len(attempts) - 1
            try:
                with quiet_inaccuracy():
                    self.problem.solve(solver=solver, verbose=verbose, enforce_dpp=True,
                                       **{**options, **attempt})
            except cp.error.SolverError:
                if last:
                    raise
                continue
            status = str(self.problem.status)
            if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                break
        return status


__all__ = [
    "BUILTIN_FORMS",
    "ConcaveForm",
    "FairSurrogateProblem",
    "capped_sum_form",
    "concave_form",
    "map_origin",
    "max_min_form",
    "minorised_bits",
    "proportional_fair_form",
]
