"""The lattice problem with no-fly zones and an area, solved exactly by a masked DP.

The lattice, the step duration, the moves, the rewards and the final leg are those of
:mod:`uavap.solvers.dp`; the airspace removes

* every node outside the free space,
* every move whose segment is not admissible (checked exactly, as the evaluator does),
* every terminal node whose final leg (a straight flight to the end) is not admissible.

``N`` is the largest number of lattice steps ``<= T / delta`` for which an admissible
lattice path exists (tried downwards from the N of the problem without zones). The
backward DP runs over the whole lattice box of the reachable ellipse (no bands): for each
move a boolean mask of the nodes where it is allowed, then Bellman's recursion with
``-inf`` for removed moves. The result is the exact optimum of this finite problem
(``tests/test_airspace_dp.py`` checks it against brute force on tiny lattices).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from uavap.errors import ValidationError
from uavap.model.airspace import airspace_margins
from uavap.model.channel import sum_rate, sum_rate_grid
from uavap.model.limits import check_memory
from uavap.solvers.dp.lattice import (
    _REACH_RTOL,
    _SLACK,
    LatticeProblem,
    _leg_values,
    terminal_candidates,
)

_TOL = 1e-9


def _terminal(problem: LatticeProblem, n: int) -> LatticeProblem:
    """The problem with ``n`` lattice steps: its leg, terminal nodes and values."""
    sc = problem.scenario
    st = problem.stencil
    g, delta = problem.grid_step, problem.step_duration
    speed = sc.uav.max_speed
    tau = max(sc.horizon - n * delta, 0.0)
    radius = speed * tau / g * (1 + _REACH_RTOL) + _SLACK
    end_index = problem.end_index
    nodes = terminal_candidates(end_index, radius, st, n)
    pts = sc.start + g * nodes.astype(float)
    if nodes.size:
        ends = np.repeat(sc.end[None, :], pts.shape[0], axis=0)
        ok = airspace_margins(sc, pts, ends) >= -_TOL
        nodes, pts = nodes[ok], pts[ok]
    values, at_end = _leg_values(sc, pts, tau) if nodes.size else (np.zeros(0),
                                                                   np.zeros(0, dtype=bool))
    if n > 0 and problem.quadrature == "trapezoid" and nodes.size:
        values = values + 0.5 * delta * sum_rate(sc, pts)
    return dataclasses.replace(problem, n_steps=int(n), leg_duration=float(tau),
                               terminal_nodes=nodes.reshape(-1, 2).astype(np.int64),
                               terminal_values=values, terminal_hover_at_end=at_end)


def _box(problem: LatticeProblem) -> tuple[np.ndarray, tuple[int, int]]:
    """Lattice origin (ix, iy) and shape (rows, cols) of the reachable ellipse's box."""
    sc = problem.scenario
    g = problem.grid_step
    reach = sc.uav.max_speed * sc.horizon
    centre = (sc.start + sc.end) / 2.0
    lo = np.floor((centre - reach / 2.0 - sc.start) / g).astype(np.int64) - 1
    hi = np.ceil((centre + reach / 2.0 - sc.start) / g).astype(np.int64) + 1
    return lo, (int(hi[1] - lo[1] + 1), int(hi[0] - lo[0] + 1))


def _masks(problem: LatticeProblem, origin: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``allowed[k, row, col]``: move k from that node is admissible (both nodes free)."""
    sc = problem.scenario
    g = problem.grid_step
    moves = problem.stencil.moves
    ny, nx = shape
    check_memory(float(moves.shape[0] * ny * nx * 40), "grid_step", g,
                 f"the DP's airspace masks ({moves.shape[0]} moves x {ny} x {nx} nodes)",
                 "use a larger grid_step or a smaller stencil")
    ix, iy = np.meshgrid(np.arange(nx) + origin[0], np.arange(ny) + origin[1])
    here = sc.start + g * np.column_stack([ix.ravel(), iy.ravel()]).astype(float)
    free = airspace_margins(sc, here, here) >= -_TOL
    out = np.zeros((moves.shape[0], ny, nx), dtype=bool)
    cols, rows = ix.ravel() - origin[0], iy.ravel() - origin[1]
    for k, (dx, dy) in enumerate(moves):
        c2, r2 = cols + dx, rows + dy
        inside = free & (c2 >= 0) & (c2 < nx) & (r2 >= 0) & (r2 < ny)
        idx = np.flatnonzero(inside)
        target = here[idx] + g * np.array([dx, dy], dtype=float)
        if dx == 0 and dy == 0:
            ok = np.ones(idx.size, dtype=bool)
        else:
            ok = airspace_margins(sc, here[idx], target) >= -_TOL
        flat = out[k].reshape(-1)
        flat[idx[ok]] = True
    return out


def solve_zone_lattice(problem: LatticeProblem) -> tuple[LatticeProblem, np.ndarray, float, bool]:
    """The masked DP (see the module docstring).

    Returns
    -------
    problem : LatticeProblem
        With the N, leg and terminal nodes used.
    nodes : ndarray, shape (N + 1, 2)
        The optimal lattice path (lattice coordinates).
    value : float
        Its value under the lattice reward rule.
    hover_at_end : bool
        Whether the final leg hovers at the end.

    Raises
    ------
    ValidationError
        When no admissible lattice path exists for any N (a grid too coarse for the zones).
    """
    sc = problem.scenario
    origin, shape = _box(problem)
    ny, nx = shape
    allowed = _masks(problem, origin, shape)
    moves = problem.stencil.moves
    g = problem.grid_step
    xs = sc.start[0] + g * (np.arange(nx) + origin[0]).astype(float)
    ys = sc.start[1] + g * (np.arange(ny) + origin[1]).astype(float)
    rate = sum_rate_grid(sc, xs, ys)
    start_cell = (int(-origin[1]), int(-origin[0]))
    ry = int(np.abs(moves[:, 1]).max())
    rx = int(np.abs(moves[:, 0]).max())
    for n in range(problem.n_steps, -1, -1):
        trial = _terminal(problem, n)
        if not trial.terminal_nodes.size:
            continue
        value = np.full((ny + 2 * ry, nx + 2 * rx), -np.inf)
        term = trial.terminal_nodes
        rows, cols = term[:, 1] - origin[1], term[:, 0] - origin[0]
        good = (rows >= 0) & (rows < ny) & (cols >= 0) & (cols < nx)
        value[rows[good] + ry, cols[good] + rx] = trial.terminal_values[good]
        back = np.zeros((n, ny, nx), dtype=np.int32)
        for i in range(n - 1, -1, -1):
            best = np.full((ny, nx), -np.inf)
            arg = np.zeros((ny, nx), dtype=np.int32)
            for k, (dx, dy) in enumerate(moves):
                cand = value[ry + dy: ry + dy + ny, rx + dx: rx + dx + nx]
                cand = np.where(allowed[k], cand, -np.inf)
                better = cand > best
                best = np.where(better, cand, best)
                arg = np.where(better, k, arg)
            weight = trial.node_weight(i)
            fresh = np.full_like(value, -np.inf)
            fresh[ry: ry + ny, rx: rx + nx] = best + weight * rate
            value = fresh
            back[i] = arg
        total = float(value[start_cell[0] + ry, start_cell[1] + rx])
        if not math.isfinite(total):
            continue
        path = np.zeros((n + 1, 2), dtype=np.int64)
        for i in range(n):
            r, c = path[i, 1] - origin[1], path[i, 0] - origin[0]
            path[i + 1] = path[i] + moves[int(back[i, r, c])]
        last = np.flatnonzero(np.all(trial.terminal_nodes == path[-1], axis=1))[0]
        return trial, path, total, bool(trial.terminal_hover_at_end[last])
    raise ValidationError("grid_step", "leaves no admissible lattice path around the no-fly "
                          "zones (use a smaller grid_step)", problem.grid_step)


__all__ = ["solve_zone_lattice"]
