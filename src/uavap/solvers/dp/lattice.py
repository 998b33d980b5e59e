"""The finite lattice problem the DP solves exactly: lattice, step count, terminal leg, bands.

:func:`build_problem` fixes the step duration delta, the number of lattice steps N, the
terminal nodes (within reach of the end after N steps) and their values (the exact value of
the final leg, :func:`_leg_values`); :meth:`LatticeProblem.row_spans` gives the reachable
band of every step, row by row. See :mod:`uavap.solvers.dp` for the problem statement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavap.errors import ValidationError
from uavap.model.channel import sum_rate
from uavap.model.evaluation import GAUSS_ORDER, PIECES_PER_ALTITUDE
from uavap.model.scenario import Scenario
from uavap.solvers.dp.options import DpOptions
from uavap.solvers.dp.stencil import _Stencil
from uavap.util import gauss_legendre

_SLACK = 1e-9  # lattice units: geometric tests are supersets by this much
#: Most lattice steps across the reach V T (lattice indices stay far inside int64).
MAX_LATTICE_STEPS = 1e7
_REACH_RTOL = 1e-12  # relative slack on "within reach of the end"


@dataclass(frozen=True, eq=False)
class LatticeProblem:
    """The finite problem the DP solves exactly (see :mod:`uavap.solvers.dp`).

    Attributes
    ----------
    scenario : Scenario
    grid_step, step_duration, leg_duration : float
        Lattice spacing g, lattice step duration delta and final-leg duration tau.
    n_steps : int
        Number of lattice steps N (``N delta + tau = T``).
    stencil : _Stencil
        Moves, their convex hull and the kernel tables.
    quadrature : str
        ``"trapezoid"`` or ``"left"``.
    end_index : ndarray, shape (2,)
        The end in lattice coordinates (real numbers).
    terminal_nodes : ndarray, shape (Q, 2), int64
        Nodes within reach of the end, reachable from the start in N steps.
    terminal_values : ndarray, shape (Q,)
        Their terminal reward (node weight of n_N plus the exact leg value).
    terminal_hover_at_end : ndarray of bool, shape (Q,)
        Whether the leg hovers its spare time at the end (else at n_N).
    """

    scenario: Scenario
    grid_step: float
    step_duration: float
    leg_duration: float
    n_steps: int
    stencil: _Stencil
    quadrature: str
    end_index: np.ndarray
    terminal_nodes: np.ndarray
    terminal_values: np.ndarray
    terminal_hover_at_end: np.ndarray

    def points(self, nodes: np.ndarray) -> np.ndarray:
        """Ground positions of integer lattice nodes (..., 2)."""
        return self.scenario.start + self.grid_step * np.asarray(nodes, dtype=float)

    def node_weight(self, i: int) -> float:
        """Weight of C at the node of step ``i`` (0 <= i < N) in the reward rule."""
        if self.quadrature == "trapezoid" and i == 0:
            return 0.5 * self.step_duration
        return self.step_duration

    def row_spans(self, i: int | np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inclusive column bounds ``lo <= ix <= hi`` of the band of step ``i`` on ``rows``.

        Rows outside the band get ``lo > hi``. The band is a superset of the states that
        are reachable from the start in i steps and can reach a terminal node in N - i.
        ``i`` may be an array of steps: the result then has shape ``(len(i), len(rows))``.
        """
        rows = np.asarray(rows, dtype=np.int64)
        steps = np.asarray(i, dtype=float)[..., None]
        shape = np.broadcast_shapes(steps.shape, rows.shape)
        if np.ndim(i) == 0:
            shape = rows.shape
            steps = steps[0]
        lo = np.full(shape, -np.inf)
        hi = np.full(shape, np.inf)
        ok = np.ones(shape, dtype=bool)
        st = self.stencil
        rho = self.scenario.uav.max_speed * self.leg_duration / self.grid_step
        norms = np.hypot(st.normals[:, 0], st.normals[:, 1])
        left = self.n_steps - steps
        # forward: n . x <= i b ; backward: -n . x <= (N - i) b + |n| rho - n . e
        shift = norms * rho - st.normals @ self.end_index + _SLACK
        for j, (a, b) in enumerate(st.normals):
            forward = steps * st.offsets[j] + _SLACK
            for sign, c in ((1, forward), (-1, left * st.offsets[j] + shift[j])):
                rhs = c - sign * b * rows
                aa = sign * a
                if aa > 0:
                    np.minimum(hi, np.floor(rhs / aa), out=hi)
                elif aa < 0:
                    np.maximum(lo, np.ceil(rhs / aa), out=lo)
                else:
                    ok &= rhs >= 0
        ok &= lo <= hi
        lo = np.where(ok, lo, 1.0)
        hi = np.where(ok, hi, 0.0)
        return lo.astype(np.int64), hi.astype(np.int64)


def default_grid_step(scenario: Scenario) -> float:
    """Altitude / 10: the paper's 0.1 for altitude 1."""
    return scenario.uav.altitude / 10.0


def _leg_values(
    scenario: Scenario, points: np.ndarray, duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact value of the final leg from each of ``points`` and whether it hovers at the end.

    The leg hovers its spare time where C is larger (at the point or at the end) and flies
    the rest at full speed; the flight is integrated with the evaluator's rule (pieces of
    altitude / 4, Gauss-Legendre of order GAUSS_ORDER).
    """
    end = scenario.end
    speed = scenario.uav.max_speed
    dist = np.hypot(*(end - points).T)
    fly = dist / speed
    spare = np.maximum(duration - fly, 0.0)
    c_here = sum_rate(scenario, points)
    c_end = float(sum_rate(scenario, end))
    hover_at_end = c_end > c_here
    value = spare * np.maximum(c_here, c_end)
    if dist.size and dist.max() > 0:
        pieces = max(1, math.ceil(dist.max() / (scenario.uav.altitude / PIECES_PER_ALTITUDE)))
        nodes, weights = gauss_legendre(GAUSS_ORDER)
        frac = ((np.arange(pieces)[:, None] + (nodes[None, :] + 1) / 2) / pieces).ravel()
        wts = np.tile(weights / 2 / pieces, pieces)
        along = points[:, None, :] + frac[None, :, None] * (end - points)[:, None, :]
        value = value + fly * (sum_rate(scenario, along) @ wts)
    return value, hover_at_end



def terminal_candidates(end_index: np.ndarray, radius: float, stencil: _Stencil,
                        n: int) -> np.ndarray:
    """Lattice nodes within ``radius`` steps of the end that ``n`` moves can reach, (M, 2)."""
    lo = np.floor(end_index - radius).astype(np.int64)
    hi = np.ceil(end_index + radius).astype(np.int64)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    cand = np.stack([gx.ravel(), gy.ravel()], axis=1)
    near = np.hypot(*(cand - end_index).T) <= radius
    reach = np.all(cand @ stencil.normals.T <= n * stencil.offsets, axis=1)
    return cand[near & reach]

def build_problem(scenario: Scenario, options: DpOptions | None = None) -> LatticeProblem:
    """Set up the lattice problem: delta, N, the terminal nodes and their values.

    Parameters
    ----------
    scenario : Scenario
    options : DpOptions, optional

    Returns
    -------
    LatticeProblem
    """
    options = DpOptions() if options is None else options
    g = options.grid_step if options.grid_step is not None else default_grid_step(scenario)
    st = _Stencil.build(options.stencil)
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    if speed * horizon / g > MAX_LATTICE_STEPS:
        raise ValidationError(
            "grid_step", f"must be >= {speed * horizon / MAX_LATTICE_STEPS:.6g}: the lattice "
            f"would span more than {MAX_LATTICE_STEPS:g} steps across the reach max_speed * "
            "horizon", g)
    delta = st.longest * g / speed
    end_index = (scenario.end - scenario.start) / g
    n = math.floor(horizon / delta * (1 + 1e-12))
    while True:
        tau = max(horizon - n * delta, 0.0)
        radius = speed * tau / g * (1 + _REACH_RTOL) + _SLACK
        nodes = terminal_candidates(end_index, radius, st, n)
        if nodes.size or n == 0:
            break
        n -= 1
    if not nodes.size:  # pragma: no cover - N = 0 keeps the start, valid for any Scenario
        nodes = np.zeros((1, 2), dtype=np.int64)
    pts = scenario.start + g * nodes.astype(float)
    values, at_end = _leg_values(scenario, pts, tau)
    if n > 0 and options.quadrature == "trapezoid":
        values = values + 0.5 * delta * sum_rate(scenario, pts)
    return LatticeProblem(
        scenario=scenario,
        grid_step=float(g),
        step_duration=float(delta),
        leg_duration=float(tau),
        n_steps=n,
        stencil=st,
        quadrature=options.quadrature,
        end_index=end_index,
        terminal_nodes=nodes,
        terminal_values=values,
        terminal_hover_at_end=at_end,
    )
