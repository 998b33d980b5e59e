"""Successive convex approximation (SCA) on CVXPY: ``method="sca"``.

The approach of most UAV-trajectory work (Wu, Zeng and Zhang): maximise a concave
minoriser of the objective, move the expansion point there, repeat.

Problem
-------
The discretisation is the direct method's (:mod:`uavap.solvers.nlp`): waypoints
``p_0 = start, ..., p_N = end`` on the uniform grid ``delta = T / N``, the speed limit as the
``N`` second-order cones ``|p_{i+1} - p_i| <= V delta``, and the objective the same
composite Simpson rule,

    J(p) = sum_i delta / 6 * (C(p_i) + 4 C(m_i) + C(p_{i+1})),   m_i = (p_i + p_{i+1}) / 2,

so that SCA and NLP optima are directly comparable.

Modules
-------
:mod:`~uavap.solvers.sca.options` (the options, the usable conic solvers),
:mod:`~uavap.solvers.sca.surrogate` (the minoriser and its DPP sub-problem) and
:mod:`~uavap.solvers.sca.solver` (the iteration, registered as ``"sca"``).
"""

from __future__ import annotations

from uavap.solvers.sca.options import ScaOptions, conic_solvers
from uavap.solvers.sca.solver import solve_sca
from uavap.solvers.sca.surrogate import SurrogateProblem, linearise, surrogate_rate
from uavap.solvers.transcription import quadrature_points, simpson_weights

__all__ = [
    "ScaOptions",
    "SurrogateProblem",
    "conic_solvers",
    "linearise",
    "quadrature_points",
    "simpson_weights",
    "solve_sca",
    "surrogate_rate",
]
