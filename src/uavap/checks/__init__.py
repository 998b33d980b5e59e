"""Checks of an answer: does a plan look optimal? Props. 1-3 and Pontryagin, checked.

Problem: maximise ``J = int_0^T C(s(t)) dt`` with ``|s'| <= V``, ``s(0) = start``,
``s(T) = end``. Section IV of the paper gives properties of the optimum:

* **Prop. 1** (T -> infinity): the optimal trajectory passes through x* = argmax C.
  Checked by the exact distance from the piecewise-linear path to x* (point-to-segment) and
  reported with the time spent within ``distance_tol`` of x*.
* **Prop. 2**: except at x*, the UAV flies at the maximum speed V. Checked by the time flown
  at an intermediate speed (neither hovering nor at V).
* **Prop. 3**: the time spent away from x* stays bounded as T grows. For one plan this is
  checked through its loss ``C* T - J``: an optimal plan does at least as well as the
  fly-hover-fly plan, whose loss is a constant once T exceeds the travel time, so the loss
  (and every time spent away from x* at a rate below C*) is bounded.
  :func:`time_away_vs_horizon` solves for a growing list of horizons and checks that the
  time away does not grow.
* **Pontryagin** (Sec. IV-B): with ``H = C(s) + lambda . u`` maximised over ``|u| <= V``,
  the costate obeys ``lambda' = -grad C``, the heading is ``lambda / |lambda|``, the speed
  is V wherever ``lambda != 0``, a hover arc needs ``lambda = 0`` (so it sits at a critical
  point of C), and ``H = C(s) + V |lambda|`` is constant along the plan (autonomous problem).

The checks sit above the solvers (they solve for the fly-hover-fly reference and, in the
horizon study, for each T) and below ``io``, ``plotting``, ``reproduce`` and the CLI.

Modules
-------
:mod:`uavap.checks.props`
    Props. 1-3 for one plan (:func:`prop1_report`, :func:`prop2_report`,
    :func:`prop3_report`) and their geometry; the tolerances ``DISTANCE_TOL_PER_ALTITUDE``,
    ``SPEED_TOL`` and ``LOSS_RTOL``.
:mod:`uavap.checks.costate`
    Pontryagin's conditions on the integrated costate and on the NLP multipliers
    (:func:`integrated_costate`, :func:`multiplier_costate`); how the costates are built and
    the Pontryagin thresholds.
:mod:`uavap.checks.energy_costate`
    The same conditions with the propulsion energy priced in the Hamiltonian (energy
    budgets, bits per joule, min_energy): the price nu, the optimal speed
    ``argmax |lambda| v - nu P(v)`` and loiter arcs at v_mp.
:mod:`uavap.checks.report`
    :func:`check_result` (every check of one plan, each threshold overridable) and
    :func:`format_report`.
:mod:`uavap.checks.horizon`
    Prop. 3 over growing horizons (:func:`time_away_vs_horizon`, :func:`bounded_verdict`,
    ``BOUNDED_RTOL``).
"""

from uavap.checks.costate import (
    COSTATE_FLOOR,
    HAMILTONIAN_RTOL,
    HOVER_COSTATE_RTOL,
    KKT_RTOL,
    MAX_ANGLE_DEG,
    PIECES_PER_ALTITUDE,
    RMS_ANGLE_DEG,
    CostateReport,
    integrated_costate,
    multiplier_costate,
)
from uavap.checks.horizon import (
    BOUNDED_RTOL,
    BoundedVerdict,
    HorizonPoint,
    HorizonSweep,
    bounded_verdict,
    time_away_vs_horizon,
)
from uavap.checks.props import (
    DISTANCE_TOL_PER_ALTITUDE,
    LOSS_RTOL,
    SPEED_TOL,
    Prop1Report,
    Prop2Report,
    Prop3Report,
    distance_to_point,
    grid_step,
    prop1_report,
    prop2_report,
    prop3_report,
    speed_classes,
    time_within,
)
from uavap.checks.report import (
    Check,
    OptimalityReport,
    check_result,
    equivalent_weights,
    format_report,
)

__all__ = [
    "BOUNDED_RTOL",
    "COSTATE_FLOOR",
    "DISTANCE_TOL_PER_ALTITUDE",
    "HAMILTONIAN_RTOL",
    "HOVER_COSTATE_RTOL",
    "KKT_RTOL",
    "LOSS_RTOL",
    "MAX_ANGLE_DEG",
    "PIECES_PER_ALTITUDE",
    "RMS_ANGLE_DEG",
    "SPEED_TOL",
    "BoundedVerdict",
    "Check",
    "CostateReport",
    "HorizonPoint",
    "HorizonSweep",
    "OptimalityReport",
    "Prop1Report",
    "Prop2Report",
    "Prop3Report",
    "bounded_verdict",
    "check_result",
    "distance_to_point",
    "equivalent_weights",
    "format_report",
    "grid_step",
    "integrated_costate",
    "multiplier_costate",
    "prop1_report",
    "prop2_report",
    "prop3_report",
    "speed_classes",
    "time_away_vs_horizon",
    "time_within",
]
