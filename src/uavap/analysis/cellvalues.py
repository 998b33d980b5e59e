"""Upper bounds of C over square cells dilated by radii: the relaxed lattice's node rewards.

:func:`_cell_bounds` is used by :mod:`uavap.analysis.cellbound` for every distinct cell of
a level (the work grows with the cells and the users, not with the time steps).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from uavap.analysis.taylor import centre_terms, curvature_terms, taylor_sum
from uavap.model.channel import _CHUNK_ENTRIES, user_rate_profile
from uavap.model.scenario import Scenario

_SAFETY = 1e-12
_MARGIN = 1e-10


def _cell_bounds(scenario: Scenario, centres: np.ndarray, half: float,
                 radii: np.ndarray, pool: ThreadPoolExecutor | None = None) -> np.ndarray:
    """Upper bounds of C over each square (centre, half-side) dilated by each radius: (P, m).

    The set lies in the disk of radius ``rho = half sqrt 2 + r`` around the centre c. Two
    bounds, the smaller returned (rounded outward): the separable bound
    ``sum_k w_k f_k(dist(u_k, set))`` and Taylor's ``C(c) + |grad C(c)| rho + max(M, 0)
    rho^2 / 2`` with ``M = sum_k w_k M_k`` and ``M_k = 4 r_max^2 phi''_max + 2 phi'(z_max)``
    bounding the largest eigenvalue of user k's Hessian over the disk
    (:mod:`uavap.analysis.taylor`). Hybrids (the separable bound for the users within
    ``kappa rho`` of c, Taylor's for the others; kappa = 1, 2, 4) were measured: 0.002 %
    tighter on the default scenario at 3x the cost.
    """
    users = scenario.user_positions
    weights = scenario.weights
    n_cells, m = centres.shape[0], radii.size
    out = np.empty((n_cells, m))
    step = max(1, _CHUNK_ENTRIES // (4 * max(scenario.n_users, 1)))
    rho_all = (half * math.sqrt(2.0) + radii) * (1 + _SAFETY)

    def chunk(lo: int) -> None:
        block = centres[lo : lo + step]
        diff = block[:, None, :] - users[None]
        gap = np.maximum(np.abs(diff) - half, 0.0)
        to_cell = np.hypot(gap[..., 0], gap[..., 1])
        to_centre, value_k, grad_k = centre_terms(scenario, diff)
        value, grad = value_k.sum(axis=1), grad_k.sum(axis=1)
        for i, radius in enumerate(radii):
            rho = rho_all[i]
            dist = np.maximum(to_cell * (1 - _SAFETY) - radius * (1 + _SAFETY)
                              - _SAFETY * scenario.uav.altitude, 0.0)
            separable = (user_rate_profile(scenario, dist) @ weights) * (1 + _MARGIN) * (
                1 + 1e-12)
            curvature = curvature_terms(scenario, to_centre, rho).sum(axis=1)
            out[lo : lo + step, i] = np.minimum(
                separable, taylor_sum(value, grad, curvature, rho))

    starts = range(0, n_cells, step)
    if pool is None or len(starts) < 2:
        for lo in starts:
            chunk(lo)
    else:  # the same chunks, on threads (numpy releases the GIL inside its loops)
        list(pool.map(chunk, starts))
    return out


__all__: list[str] = []
