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

Objectives
----------
The paper's weighted sum (any objective additive over time with non-negative rate
weights) is the time integral of one rate function C and gets the sum-rate minoriser;
``max_min``, ``proportional_fair`` and ``capped_sum``, concave non-decreasing functions of
the per-user bits, get that function of every user's own minoriser
(:mod:`~uavap.solvers.sca.fair`; an objective outside uavap can declare one through an
``sca_form`` method). ``min_time`` (horizon-free) and objectives without a form are
refused through ``accepts``.

No-fly zones and an area get the convex restriction of :mod:`~uavap.solvers.sca.zones`
(a separating half-plane per obstacle and step at the current iterate), so every iterate
stays admissible.

Modules
-------
:mod:`~uavap.solvers.sca.options` (the options, the usable conic solvers),
:mod:`~uavap.solvers.sca.surrogate` (the sum-rate minoriser and its DPP sub-problem),
:mod:`~uavap.solvers.sca.fair` (the per-user minorisers and the concave forms) and
:mod:`~uavap.solvers.sca.solver` (the iteration, registered as ``"sca"``).
"""

from __future__ import annotations

from uavap.solvers.sca.fair import (
    ConcaveForm,
    FairSurrogateProblem,
    concave_form,
    minorised_bits,
)
from uavap.solvers.sca.options import ScaOptions, conic_solvers
from uavap.solvers.sca.solver import solve_sca
from uavap.solvers.sca.surrogate import SurrogateProblem, linearise, surrogate_rate, user_slopes
from uavap.solvers.transcription import quadrature_points, simpson_weights

__all__ = [
    "ConcaveForm",
    "FairSurrogateProblem",
    "ScaOptions",
    "SurrogateProblem",
    "concave_form",
    "conic_solvers",
    "linearise",
    "minorised_bits",
    "quadrature_points",
    "simpson_weights",
    "solve_sca",
    "surrogate_rate",
    "user_slopes",
]
