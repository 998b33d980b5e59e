"""From the DP's lattice path to a plan: its value, the solution record, the trajectory.

:class:`DpSolution` is what :func:`uavap.solvers.dp.solve_lattice` returns;
:func:`lattice_trajectory` turns its path (the lattice steps, then the final leg) into a
:class:`~uavap.model.trajectory.Trajectory`; :func:`path_value` scores any lattice path
under the problem's reward rule (for checking the DP).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavap.model.channel import sum_rate
from uavap.model.trajectory import Trajectory
from uavap.solvers.dp.lattice import LatticeProblem


@dataclass(frozen=True, eq=False)
class DpSolution:
    """Raw output of :func:`uavap.solvers.dp.solve_lattice`.

    Attributes
    ----------
    problem : LatticeProblem
    nodes : ndarray, shape (N + 1, 2), int64
        Optimal lattice path n_0 = (0, 0) .. n_N (lattice coordinates).
    value : float
        The optimal lattice value J_0(start).
    hover_at_end : bool
        Whether the final leg hovers its spare time at the end.
    stats : dict
        Plain-type statistics.
    """

    problem: LatticeProblem
    nodes: np.ndarray
    value: float
    hover_at_end: bool
    stats: dict[str, Any]


def path_value(problem: LatticeProblem, nodes: np.ndarray) -> float:
    """Value of a lattice path under the lattice problem's reward rule (for checking).

    Parameters
    ----------
    problem : LatticeProblem
    nodes : ndarray, shape (N + 1, 2)
        Lattice path from (0, 0) to a terminal node.

    Returns
    -------
    float
        Its value; -inf when the path does not end at a terminal node.
    """
    nodes = np.asarray(nodes, dtype=np.int64)
    c = sum_rate(problem.scenario, problem.points(nodes[:-1])) if len(nodes) > 1 else []
    weights = [problem.node_weight(i) for i in range(len(nodes) - 1)]
    last = np.flatnonzero(np.all(problem.terminal_nodes == nodes[-1], axis=1))
    if not last.size:
        return -math.inf
    return float(np.dot(weights, c) + problem.terminal_values[last[0]])


def lattice_trajectory(
    problem: LatticeProblem, nodes: np.ndarray, hover_at_end: bool
) -> Trajectory:
    """The plan of a lattice path: the lattice steps, then the final leg to the end.

    Consecutive hovers are merged. Every segment respects the speed limit: lattice moves
    take delta = longest move / V, the leg flies ``|n_N - end|`` at speed V after or
    before hovering the spare time.

    Parameters
    ----------
    problem : LatticeProblem
    nodes : ndarray, shape (N + 1, 2)
        Lattice path n_0 = (0, 0) .. n_N, n_N a terminal node.
    hover_at_end : bool
        Whether the leg hovers its spare time at the end (else at n_N).

    Returns
    -------
    Trajectory
    """
    scenario = problem.scenario
    horizon, end = scenario.horizon, scenario.end
    delta, n = problem.step_duration, problem.n_steps
    pts = problem.points(nodes)
    times = list(np.arange(n + 1) * delta)
    points = list(pts)
    fly = float(np.hypot(*(end - pts[-1]))) / scenario.uav.max_speed
    t_n = times[-1]
    if hover_at_end:
        times += [t_n + fly, horizon]
        points += [end, end]
    else:
        times += [horizon - fly, horizon]
        points += [pts[-1], end]
    # Drop zero-length time intervals (keep the later point: they coincide within tolerance).
    tol = 1e-12 * max(1.0, horizon)
    keep_t, keep_p = [times[0]], [points[0]]
    for t, p in zip(times[1:], points[1:], strict=True):
        if t - keep_t[-1] > tol:
            keep_t.append(t)
            keep_p.append(p)
        else:
            keep_p[-1] = p if len(keep_t) > 1 else keep_p[-1]
    if len(keep_t) == 1:  # pragma: no cover - horizon > 0
        keep_t.append(horizon)
        keep_p.append(end)
    keep_t[-1], keep_p[-1] = horizon, end
    # Merge runs of identical waypoints (hovers) into one segment.
    out_t, out_p = [keep_t[0]], [keep_p[0]]
    for j in range(1, len(keep_t)):
        same = np.array_equal(keep_p[j], out_p[-1])
        if same and len(out_p) >= 2 and np.array_equal(out_p[-1], out_p[-2]):
            out_t[-1] = keep_t[j]
            continue
        out_t.append(keep_t[j])
        out_p.append(keep_p[j])
    return Trajectory(np.array(out_t), np.array(out_p))
