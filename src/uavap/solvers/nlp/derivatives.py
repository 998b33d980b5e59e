"""Hand-assembled exact derivatives of the weighted-sum NLP (used by :mod:`uavap.solvers.nlp`).

CasADi differentiates the mapped rate function through the whole graph: its Hessian of the
Lagrangian costs ~12 evaluations of the objective per IPOPT iteration (K = 1000 users,
N = 106: 3.9 s of a 5.7 s solve), its gradient ~3.5. The objective is a sum of one-point
terms, so both are assembled here from per-point derivatives instead, still exact: the
rate's gradient and Hessian at one point are SX expressions of the point (``ca.hessian`` on
the one-point graph, 2 x 2), mapped over the quadrature points, and placed into the
block-tridiagonal Hessian. Same values to rounding (tested against CasADi's own to 1e-15),
half the time of a solve at K = 50 and K = 1000.

Variables and terms (see the module docstring of :mod:`uavap.solvers.nlp`): ``x`` holds the
interior waypoints in units of the length ``L`` (the altitude), ``p_j = L x_j``;
``f = -c * (R(p_0) + R(p_N) + 2 sum_j R(p_j) + 4 sum_i R(m_i)) / 6`` with the midpoints
``m_i = (p_i + p_{i+1}) / 2`` and the parameter ``c = 1 / C_ref``; the speed rows are
``g_i = |x_{i+1} - x_i|^2``. For the interior point ``j`` (``p_{j+1}``) the gradient is
``-c L (2 grad R(p) + 2 grad R(m_j) + 2 grad R(m_{j+1})) / 6``; the Hessian of
``lam_f f + lam_g' g`` has the diagonal blocks
``-lam_f c L^2 (2 H(p) + H(m_j) + H(m_{j+1})) / 6 + 2 (lam_j + lam_{j+1}) I`` and, between
``p_{j+1}`` and ``p_{j+2}``, the blocks ``-lam_f c L^2 H(m_{j+1}) / 6 - 2 lam_{j+1} I``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca


def _tridiagonal_sparsity(m: int) -> ca.Sparsity:
    """Upper triangle of a block-tridiagonal matrix of ``m`` 2 x 2 blocks, column-major.

    Column ``2j`` holds rows ``2j-2, 2j-1`` (the block above) and ``2j``; column ``2j+1``
    rows ``2j-2 .. 2j+1``: 3 + 7 (m - 1) nonzeros.
    """
    colind = [0, 1, 3]
    rows = [0, 0, 1]
    for j in range(1, m):
        rows += [2 * j - 2, 2 * j - 1, 2 * j, 2 * j - 2, 2 * j - 1, 2 * j, 2 * j + 1]
        colind += [colind[-1] + 3, colind[-1] + 7]
    return ca.Sparsity(2 * m, 2 * m, colind, rows)


def weighted_sum_derivatives(
    point: ca.SX,
    rate: ca.SX,
    n: int,
    start: Any,
    end: Any,
    length: float,
    mapped: Callable[[Any, int], Any],
) -> dict[str, ca.Function]:
    """``grad_f`` and ``hess_lag`` options of ``nlpsol`` for the weighted-sum NLP.

    Parameters
    ----------
    point : casadi.SX
        The 2-vector symbol of one point (in the NLP's relative coordinates).
    rate : casadi.SX
        The weighted sum-rate C at ``point``, weights compiled in.
    n : int
        Intervals N (the NLP has 2 (N - 1) variables and N speed rows).
    start, end : casadi.DM
        The fixed end points in the relative coordinates.
    length : float
        The unit length ``L`` of the variables.
    mapped : callable
        ``mapped(function, size)``: ``function`` mapped over ``size`` points (serial or on
        threads, as the NLP's own map).

    Returns
    -------
    dict
        ``{"grad_f": (x, p) -> (f, grad f), "hess_lag": (x, p, lam_f, lam_g) -> triu H}``.
    """
    m = n - 1
    gradient = ca.gradient(rate, point)
    hessian = ca.hessian(rate, point)[0]
    value_gradient = ca.Function("rate_gradient", [point], [ca.vertcat(rate, gradient)])
    curvature = ca.Function("rate_hessian", [point],
                            [ca.vertcat(hessian[0, 0], hessian[0, 1], hessian[1, 1])])

    def path_of(x: ca.MX) -> ca.MX:
        return ca.horzcat(start, ca.reshape(x, 2, m) * length, end)

    x = ca.MX.sym("x", 2 * m)
    scale = ca.MX.sym("p")
    path = path_of(x)
    mids = (path[:, 1:] + path[:, :-1]) / 2
    nodes_vg = mapped(value_gradient, m)(path[:, 1:-1])  # (3, m): R, dR/dx, dR/dy
    mids_vg = mapped(value_gradient, n)(mids)  # (3, n)
    ends = value_gradient(path[:, 0])[0] + value_gradient(path[:, -1])[0]
    f = -scale * (ends + 2 * ca.sum2(nodes_vg[0, :]) + 4 * ca.sum2(mids_vg[0, :])) / 6
    grad = -scale * length * (2 * nodes_vg[1:, :] + 2 * mids_vg[1:, :-1]
                              + 2 * mids_vg[1:, 1:]) / 6
    grad_f = ca.Function("nlp_grad_f", [x, scale], [f, ca.vec(grad)],
                         ["x", "p"], ["f", "grad_f_x"])

    x = ca.MX.sym("x", 2 * m)
    scale = ca.MX.sym("p")
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", n)
    path = path_of(x)
    mids = (path[:, 1:] + path[:, :-1]) / 2
    at_nodes = mapped(curvature, m)(path[:, 1:-1])  # (3, m): Hxx, Hxy, Hyy
    at_mids = mapped(curvature, n)(mids)  # (3, n)
    factor = -lam_f * scale * length**2 / 6
    identity = ca.DM([1.0, 0.0, 1.0])
    rows = ca.transpose(lam_g)
    diagonal = (factor * (2 * at_nodes + at_mids[:, :-1] + at_mids[:, 1:])
                + 2 * ca.mtimes(identity, rows[:, :-1] + rows[:, 1:]))
    nonzeros = diagonal[:, 0]
    if m > 1:
        above = factor * at_mids[:, 1:-1] - 2 * ca.mtimes(identity, rows[:, 1:-1])
        columns = ca.vertcat(above[0, :], above[1, :], diagonal[0, 1:], above[1, :],
                             above[2, :], diagonal[1, 1:], diagonal[2, 1:])
        nonzeros = ca.vertcat(nonzeros, ca.vec(columns))
    hess = ca.MX(_tridiagonal_sparsity(m), nonzeros)
    hess_lag = ca.Function("nlp_hess_l", [x, scale, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"grad_f": grad_f, "hess_lag": hess_lag}


__all__ = ["weighted_sum_derivatives"]
