"""What an NLP is built and scaled from, and the multilevel grids.

The structure key, the general objective's scale, the multilevel grids and the
multipliers carried between them.

See :mod:`uavap.solvers.nlp` (module docstring: "Build once, solve many", "Scaling",
"Multilevel solves").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from uavap.model.airspace import has_airspace
from uavap.model.energy_problems import energy_budgets
from uavap.model.scenario import Scenario
from uavap.solvers.energy_plans import (
    uses_energy,
)
from uavap.solvers.nlp.options import MULTILEVEL_FACTOR, MULTILEVEL_MIN
from uavap.solvers.transcription import (
    rate_reference,
)


def structure_key(scenario: Scenario) -> tuple:
    """What fixes the compiled NLP: everything but horizon, speed and (weighted-sum) weights.

    An additive objective enters only through its rate weights, an NLP parameter; any other
    objective's smooth form is compiled in, with the users it reads (weights, demands).
    """
    key: tuple = (
        tuple(u.position for u in scenario.users),
        tuple(u.power for u in scenario.users),
        scenario.channel.noise_power,
        scenario.channel.path_loss_exponent,
        scenario.uav.altitude,
        scenario.uav.start,
        scenario.uav.end,
    )
    if not scenario.objective.additive:
        key += (repr(scenario.objective), scenario.users)
    if has_airspace(scenario):  # zones and area are compiled in
        key += (scenario.constraints,)
    if uses_energy(scenario):  # the propulsion model and the budgets are compiled in
        key += (scenario.uav.propulsion, tuple(energy_budgets(scenario)))
    return key


def _sensitivity(scenario: Scenario, bits: np.ndarray) -> np.ndarray:
    """|d objective / d b_k| at ``bits``, the weights of the general path's scale.

    The objective is divided by ``delta * C_ref`` with these weights, as the weighted sum is
    by ``delta * C_ref``: each waypoint's share of the scaled objective is O(1) whatever N
    (dividing by the objective's total made it O(1/N): at N = 500 IPOPT then stopped at a
    KKT point 20 % below the optimum). Max-min has no gradient at a kink: the average of
    the subgradients ``e_k / s_k`` of the users within a factor 2 of the minimum (the mean of
    1 / share over every served user let the near users set the scale: on wide maps the
    scaled objective was then 10^3 too small and IPOPT stopped 1.5e-3 short).
    """
    objective = scenario.objective
    gradient = objective.bits_gradient(scenario, bits)
    served = scenario.weights > 0
    if gradient is None or not np.all(np.isfinite(gradient)) or not np.any(gradient):
        shares = getattr(objective, "share_vector", None)
        values = shares(scenario) if shares is not None else scenario.weights
        inverse = np.where(served, 1.0 / np.where(served, values, 1.0), 0.0)
        ratio = np.where(served, np.asarray(bits, dtype=float) * inverse, np.inf)
        low = float(np.min(ratio)) if np.any(served) else 0.0
        active = served & (ratio <= 2.0 * low) if low > 0 else served
        gradient = np.where(active, inverse / max(int(active.sum()), 1), 0.0)
    return np.abs(np.asarray(gradient, dtype=float))


def _general_scale(scenario: Scenario, bits: np.ndarray) -> float:
    """The rate scale of a general objective, as :func:`objective_scale` for the sum.

    ``rate_reference`` with the sensitivities as weights, unless the sensitivity-weighted
    mean rate of the initial plan is below 1 % of it: then that mean, floored at 1e-9 of it.
    """
    sensitivity = _sensitivity(scenario, bits)
    bound = rate_reference(scenario, sensitivity)
    mean = float(sensitivity @ np.asarray(bits, dtype=float)) / scenario.horizon
    if not math.isfinite(mean):
        return bound
    return bound if mean >= 0.01 * bound else max(mean, 1e-9 * bound)


def _casadi_ops() -> Any:
    """The ``ops`` namespace of :class:`~uavap.model.objective.SmoothForm` for CasADi."""
    return type("CasadiOps", (), {"log": staticmethod(ca.log), "sqrt": staticmethod(ca.sqrt),
                                  "exp": staticmethod(ca.exp)})()


@dataclass
class _Run:
    """What one IPOPT run on one level returned (before projection)."""

    points: np.ndarray  # (N+1, 2), start and end pinned
    multipliers: np.ndarray  # (N,), unscaled (see module docstring)
    aux: np.ndarray  # the objective's auxiliary variables (empty for the weighted sum)
    aux_multipliers: np.ndarray  # multipliers of the objective's own constraints
    objective: float  # J, or nan if IPOPT raised
    ipopt_status: str
    iterations: int
    solve_time_s: float
    message: str
    scale: float = 1.0  # the objective's divisor: scaled multipliers times it are unscaled


def multilevel_sizes(n_intervals: int) -> list[int]:
    """The grids of a multilevel solve, coarsest first, ending with ``n_intervals``.

    A grid of at least ``MULTILEVEL_FACTOR * MULTILEVEL_MIN`` intervals gets a coarser one
    of ``ceil(N / MULTILEVEL_FACTOR)``, recursively: ``240 -> [240]``, ``500 -> [125, 500]``,
    ``2000 -> [125, 500, 2000]``.
    """
    sizes = [int(n_intervals)]
    while sizes[0] >= MULTILEVEL_FACTOR * MULTILEVEL_MIN:
        sizes.insert(0, math.ceil(sizes[0] / MULTILEVEL_FACTOR))
    return sizes


def interpolate_multipliers(
    coarse_points: np.ndarray, coarse_multipliers: np.ndarray, fine_points: np.ndarray
) -> np.ndarray:
    """Speed multipliers for a finer grid from those of a coarser solution.

    The costate ``Lambda_i = 2 mu_i (p_{i+1} - p_i)`` (bits per length) does not depend on
    N: it is interpolated linearly in time (at the step midpoints) onto the fine steps
    ``d``, and ``mu = max(0, Lambda . d) / (2 |d|^2)`` there (0 on steps shorter than
    1e-3 of the longest: hover arcs carry no multiplier).
    """
    coarse_steps = np.diff(coarse_points, axis=0)
    costate = 2.0 * np.asarray(coarse_multipliers, dtype=float)[:, None] * coarse_steps
    n_coarse, n_fine = coarse_steps.shape[0], fine_points.shape[0] - 1
    t_coarse = (np.arange(n_coarse) + 0.5) / n_coarse
    t_fine = (np.arange(n_fine) + 0.5) / n_fine
    fine_costate = np.column_stack(
        [np.interp(t_fine, t_coarse, costate[:, j]) for j in range(2)]
    )
    steps = np.diff(fine_points, axis=0)
    sq = np.sum(steps * steps, axis=1)
    moving = sq > (1e-3 * np.sqrt(sq.max(initial=0.0))) ** 2
    along = np.maximum(0.0, np.sum(fine_costate * steps, axis=1))
    return np.where(moving, along / (2.0 * np.where(moving, sq, 1.0)), 0.0)
