"""The tangent minoriser of the weighted sum-rate and its CVXPY sub-problem.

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
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from uavap.model.channel import _CHUNK_ENTRIES, sum_rate
from uavap.model.scenario import Scenario
from uavap.solvers.transcription import quadrature_points, simpson_weights


@contextlib.contextmanager
def quiet_inaccuracy() -> Iterator[None]:
    """Silence CVXPY's "Solution may be inaccurate" warning: the status word reports it."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate",
                                category=UserWarning)
        yield

_LN2 = math.log(2.0)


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


def user_slopes(scenario: Scenario, points: np.ndarray, users: np.ndarray) -> np.ndarray:
    """Every user's tangent slope ``beta_qk = -dR_k / dz_k >= 0`` at ``points``.

    Parameters
    ----------
    scenario : Scenario
    points : ndarray, shape (M, 2)
        Expansion points ``q^0``.
    users : ndarray of int, shape (k,)
        The users.

    Returns
    -------
    ndarray, shape (k, M)
        Unweighted: ``R_k(q^0 + d) >= R_k(q^0) + beta_qk (2 (u_k - q^0) . d - |d|^2)``.
    """
    q = np.asarray(points, dtype=float).reshape(-1, 2)
    idx = np.asarray(users, dtype=int)
    positions = scenario.user_positions[idx]
    gains = scenario.snr_gains[idx]
    h2 = scenario.uav.altitude**2
    half = scenario.channel.path_loss_exponent / 2.0
    out = np.empty((idx.size, q.shape[0]))
    step = max(1, _CHUNK_ENTRIES // max(1, idx.size))
    for lo in range(0, q.shape[0], step):
        offsets = positions[:, None, :] - q[None, lo : lo + step, :]  # (k, m, 2)
        z = h2 + np.einsum("kmj,kmj->km", offsets, offsets)
        out[:, lo : lo + step] = (half / _LN2) * gains[:, None] / (
            z ** (half + 1.0) + gains[:, None] * z)
    return out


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
        with quiet_inaccuracy():
            self.problem.solve(solver=solver, verbose=verbose, enforce_dpp=True, **options)
        return str(self.problem.status)


__all__ = ["SurrogateProblem", "linearise", "surrogate_rate", "user_slopes"]
