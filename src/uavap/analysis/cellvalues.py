"""Upper bounds of C over square cells dilated by radii: the relaxed lattice's node rewards.

:func:`_cell_bounds` is used by :mod:`uavap.analysis.cellbound` for every distinct cell of
a level (the work grows with the cells and the users, not with the time steps).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from uavap.analysis import cellkernel
from uavap.analysis.cellpasses import OutOfTime
from uavap.analysis.taylor import curvature_sum, taylor_bound
from uavap.model.channel import _CHUNK_ENTRIES, user_rate_profile
from uavap.model.scenario import Scenario
from uavap.util import Stop

_SAFETY = 1e-12
_MARGIN = 1e-10


#: The separable bound is evaluated for a chunk of cells only where, on every SAMPLE_STRIDE-th
#: of its cells, it is below the Taylor bound by more than SEPARABLE_GAIN (relative): on
#: fine levels Taylor's is the smaller on every cell (second order against first), and the
#: separable bound took a third of the time. Either bound alone is rigorous.
SAMPLE_STRIDE = 16
SEPARABLE_GAIN = 1e-6


def _cell_bounds(scenario: Scenario, centres: np.ndarray, half: float,
                 radii: np.ndarray, pool: ThreadPoolExecutor | None = None,
                 compiled: bool = False, deadline: float = math.inf,
                 stop: Stop | None = None) -> np.ndarray:
    """Upper bounds of C over each square (centre, half-side) dilated by each radius: (P, m).

    The set lies in the disk of radius ``rho = half sqrt 2 + r`` around the centre c. Two
    bounds, the smaller returned (rounded outward): Taylor's ``C(c) + h + max(M, 0) rho^2 /
    2``, ``h = half (|gx| + |gy|) + r |grad C(c)|`` the set's support function in the
    direction of ``grad C(c) = (gx, gy)`` (at most ``|grad C(c)| rho``), with ``M = sum_k
    w_k M_k`` and ``M_k = 4 r_max^2 phi''_max + 2 phi'(z_max)`` bounding the largest
    eigenvalue of user k's Hessian over the disk
    (:mod:`uavap.analysis.taylor`, its powers bounded from the centre's), and the separable
    bound ``sum_k w_k f_k(dist(u_k, set))`` where a sample of the cells says it may be the
    smaller (:data:`SAMPLE_STRIDE`). Hybrids (the separable bound for the users within
    ``kappa rho`` of c, Taylor's for the others; kappa = 1, 2, 4) were measured: 0.002 %
    tighter on the default scenario at 3x the cost. ``compiled``: the curvature sums by
    :func:`uavap.analysis.cellkernel.curvature_sums` (loaded; the same bound up to the last
    bits, which its margin covers). Past ``deadline`` (``time.perf_counter()``), or once
    ``stop`` is set, no chunk of cells starts: :class:`~uavap.analysis.cellpasses.OutOfTime`
    is raised.
    """
    users = scenario.user_positions
    weights = scenario.weights
    gamma = scenario.snr_gains
    b = scenario.channel.path_loss_exponent / 2.0
    h = scenario.uav.altitude
    ln2 = math.log(2.0)
    n_cells, m = centres.shape[0], radii.size
    out = np.empty((n_cells, m))
    step = max(1, _CHUNK_ENTRIES // (4 * max(scenario.n_users, 1)))
    rho_all = (half * math.sqrt(2.0) + radii) * (1 + _SAFETY)
    ones = np.ones(users.shape[0])

    def chunk(lo: int) -> None:
        if time.perf_counter() > deadline or (stop is not None and stop.is_set()):
            raise OutOfTime(None)
        block = centres[lo : lo + step]
        dx = block[:, 0, None] - users[None, :, 0]
        dy = block[:, 1, None] - users[None, :, 1]
        # sqrt of the sum of squares, not hypot (10x slower): both within an ulp or two,
        # which the margins cover.
        to_centre = np.sqrt(dx * dx + dy * dy)
        z = h * h + to_centre * to_centre
        zb = z**b
        value = np.log1p(gamma / zb) @ (weights / ln2)
        slope = (-2.0 * b / ln2) * gamma * weights / (z * (zb + gamma))  # 2 w_k phi'(z)
        gx, gy = (slope * dx) @ ones, (slope * dy) @ ones
        grad_norm = np.sqrt(gx * gx + gy * gy)
        bounds = out[lo : lo + step]
        if compiled:
            curvature = cellkernel.curvature_sums(scenario, to_centre, z, zb, rho_all)
        else:
            curvature = np.column_stack([curvature_sum(scenario, to_centre, z, zb, rho)
                                         for rho in rho_all])
        # The linear term over the square dilated by r, exactly: its support function
        # half (|gx| + |gy|) + r |grad C| (up to 1 - 1/sqrt 2 of the cell's share less than
        # |grad C| rho, which bounds it over the circumscribed disk).
        square = half * (np.abs(gx) + np.abs(gy))
        for i in range(m):
            linear = (square + grad_norm * radii[i]) * (1 + _SAFETY)
            bounds[:, i] = taylor_bound(value, grad_norm, curvature[:, i], rho_all[i], linear)
        ex = np.maximum(np.abs(dx) - half, 0.0)
        ey = np.maximum(np.abs(dy) - half, 0.0)
        to_cell = np.sqrt(ex * ex + ey * ey)

        def separable(rows: slice, radius: float) -> np.ndarray:
            dist = np.maximum(to_cell[rows] * (1 - _SAFETY) - radius * (1 + _SAFETY)
                              - _SAFETY * h, 0.0)
            return (user_rate_profile(scenario, dist) @ weights) * (1 + _MARGIN) * (1 + 1e-12)

        sample = slice(None, None, SAMPLE_STRIDE)
        for i, radius in enumerate(radii):
            if np.any(separable(sample, radius) < bounds[sample, i] * (1 - SEPARABLE_GAIN)):
                np.minimum(bounds[:, i], separable(slice(None), radius), out=bounds[:, i])

    starts = range(0, n_cells, step)
    if pool is None or len(starts) < 2:
        for lo in starts:
            chunk(lo)
    else:  # the same chunks, on threads (numpy releases the GIL inside its loops)
        list(pool.map(chunk, starts))
    return out


__all__: list[str] = []
