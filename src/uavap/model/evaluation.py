"""Solver-independent evaluation of a plan: throughput, per-user bits and feasibility.

Quadrature rule
---------------
Each segment is split into ``ceil(length / (altitude / 4))`` equal pieces (one piece for a
hover segment) and each piece is integrated with 10-point Gauss-Legendre quadrature
(exact for polynomials of degree 19). C varies on the length scale of the altitude and is
analytic in a strip of that width, so the error of a piece decays like (1/8)^20: relative
error well below 1e-10 on every smooth case we test against a much finer rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavap.model.channel import _CHUNK_ENTRIES, rates
from uavap.model.constraints import (
    POSITION_TOLERANCE,
    SPEED_TOLERANCE,  # noqa: F401  (re-exported: the evaluator's tolerances)
    ConstraintCheck,
    FixedEndpoints,
    SpeedLimit,
)
from uavap.model.energy_problems import objective_value, plan_energy
from uavap.model.limits import check_memory, evaluation_peak_bytes
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.util import gauss_legendre

GAUSS_ORDER = 10
PIECES_PER_ALTITUDE = 4

_NODES, _WEIGHTS = gauss_legendre(GAUSS_ORDER)


@dataclass(frozen=True)
class FeasibilityReport:
    """How well a plan meets the constraints of its scenario.

    Attributes
    ----------
    start_error, end_error : float
        Distance of the first/last waypoint from the scenario's start/end.
    horizon_error : float
        |times[-1] - horizon|.
    max_speed_ratio : float
        max over segments of |step| / (max_speed * dt); <= 1 means within the limit.
    violating_segments : tuple of int
        Segments whose ratio exceeds ``1 + SPEED_TOLERANCE``.
    feasible : bool
        Every constraint of the scenario met (endpoints and horizon within
        ``POSITION_TOLERANCE``, no segment over the speed limit, every further constraint).
    checks : tuple of ConstraintCheck
        One entry per constraint of the scenario (``Scenario.all_constraints``).
    """

    start_error: float
    end_error: float
    horizon_error: float
    max_speed_ratio: float
    violating_segments: tuple[int, ...]
    feasible: bool
    checks: tuple[ConstraintCheck, ...] = ()

    def summary(self) -> str:
        """One line for humans."""
        if self.feasible:
            return f"feasible (max speed ratio {self.max_speed_ratio:.9f})"
        parts = []
        endpoints = next((c for c in self.checks if c.name == FixedEndpoints.kind), None)
        wrong = (endpoints.violating if endpoints is not None else tuple(
            i for i, e in enumerate((self.start_error, self.end_error, self.horizon_error))
            if e > POSITION_TOLERANCE))
        if 0 in wrong:
            parts.append(f"start off by {self.start_error:.3g}")
        if 1 in wrong:
            parts.append(f"end off by {self.end_error:.3g}")
        if 2 in wrong:
            parts.append(f"ends at the wrong time (off by {self.horizon_error:.3g})")
        if self.violating_segments:
            parts.append(
                f"{len(self.violating_segments)} segment(s) over the speed limit "
                f"(max ratio {self.max_speed_ratio:.9f})"
            )
        implied = (FixedEndpoints.kind, SpeedLimit.kind)
        for check in self.checks:
            if not check.feasible and check.name not in implied:
                parts.append(f"{check.name} violated on {len(check.violating)} item(s) "
                             f"(worst margin {check.worst_margin:.3g})")
        return "infeasible: " + "; ".join(parts)


@dataclass(frozen=True)
class Evaluation:
    """Throughput, objective value, per-user bits and feasibility of a plan.

    ``throughput`` is always the plain weighted sum ``w . bits``; ``objective`` is the value
    of the scenario's objective (the same number for the paper's weighted sum).
    """

    throughput: float
    per_user_bits: np.ndarray
    feasibility: FeasibilityReport
    objective: float
    #: The exact propulsion energy in J (None without a propulsion model).
    energy_j: float | None = None


def quadrature_nodes(scenario: Scenario, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Points and weights of the evaluator's quadrature along ``trajectory``.

    Returns
    -------
    points : ndarray, shape (M, 2)
    weights : ndarray, shape (M,)
        ``sum(weights * f(points))`` approximates the time integral of f along the path.
    """
    piece_length = scenario.uav.altitude / PIECES_PER_ALTITUDE
    lengths = trajectory.step_lengths
    pieces_float = np.maximum(1.0, np.ceil(lengths / piece_length))
    # Refuse before allocating: a plan far longer than V T (a damaged result file) would
    # need more nodes than memory holds.
    n_pieces = float(pieces_float.sum())
    check_memory(evaluation_peak_bytes(n_pieces * GAUSS_ORDER, trajectory.n_segments),
                 "trajectory",
                 f"{trajectory.n_segments} segments, length {float(lengths.sum()):.6g}",
                 f"evaluating the plan ({n_pieces:.3g} quadrature pieces of altitude / "
                 f"{PIECES_PER_ALTITUDE})",
                 "a feasible plan is at most max_speed * horizon long; use fewer segments")
    pieces = pieces_float.astype(np.int64)
    segment = np.repeat(np.arange(trajectory.n_segments), pieces)
    first_piece = np.cumsum(pieces) - pieces
    index_in_segment = np.arange(segment.size) - np.repeat(first_piece, pieces)
    # Fractions along each segment of every quadrature node: (n_pieces, GAUSS_ORDER).
    share = 1.0 / pieces[segment]
    frac = (index_in_segment[:, None] + (_NODES[None, :] + 1.0) / 2.0) * share[:, None]
    starts = trajectory.waypoints[:-1][segment]
    steps = trajectory.steps[segment]
    points = starts[:, None, :] + frac[..., None] * steps[:, None, :]
    weights = (trajectory.durations[segment] * share)[:, None] * (_WEIGHTS[None, :] / 2.0)
    return points.reshape(-1, 2), weights.reshape(-1)


def per_user_bits(scenario: Scenario, trajectory: Trajectory) -> np.ndarray:
    """Integral of each user's rate R_k over the flight (unweighted), shape (K,)."""
    points, weights = quadrature_nodes(scenario, trajectory)
    bits = np.zeros(scenario.n_users)
    step = max(1, _CHUNK_ENTRIES // scenario.n_users)
    for lo in range(0, points.shape[0], step):
        hi = lo + step
        bits += weights[lo:hi] @ rates(scenario, points[lo:hi])
    return bits


def throughput(scenario: Scenario, trajectory: Trajectory) -> float:
    """Throughput: the integral of C(s(t)) dt over the plan (see module docstring)."""
    return float(per_user_bits(scenario, trajectory) @ scenario.weights)


def check_feasibility(scenario: Scenario, trajectory: Trajectory) -> FeasibilityReport:
    """Check every constraint of the scenario on every segment (endpoints, speed, more)."""
    checks = tuple(c.check(scenario, trajectory) for c in scenario.all_constraints)
    start_error = math.dist(trajectory.waypoints[0], scenario.uav.start)
    end_error = math.dist(trajectory.waypoints[-1], scenario.uav.end)
    horizon_error = abs(trajectory.horizon - scenario.horizon)
    ratios = trajectory.step_lengths / (scenario.uav.max_speed * trajectory.durations)
    max_ratio = float(ratios.max()) if ratios.size else 0.0
    speed = next(c for c in checks if c.name == SpeedLimit.kind)
    feasible = all(c.feasible for c in checks)
    return FeasibilityReport(start_error, end_error, horizon_error, max_ratio, speed.violating,
                             feasible, checks)


def evaluate(scenario: Scenario, trajectory: Trajectory) -> Evaluation:
    """Throughput, objective value, per-user bits and feasibility report in one call."""
    bits = per_user_bits(scenario, trajectory)
    return Evaluation(
        throughput=float(bits @ scenario.weights),
        per_user_bits=bits,
        feasibility=check_feasibility(scenario, trajectory),
        objective=objective_value(scenario, bits, trajectory),
        energy_j=plan_energy(scenario, trajectory),
    )
