"""Prop. 3 over growing horizons: the time spent away from x* stays bounded as T grows.

For one plan Prop. 3 is checked through its loss (:func:`uavap.checks.props.prop3_report`).
Here :func:`time_away_vs_horizon` solves the scenario for a growing list of horizons and
:func:`bounded_verdict` checks that the time away from x* stops growing over the last
doubling of T.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavap.analysis.static import static_optimum
from uavap.checks.props import grid_step, prop1_report
from uavap.model.scenario import Scenario
from uavap.solvers import methods, solve
from uavap.util import jsonable

#: Prop. 3 verdict: the time away may grow by ``BOUNDED_RTOL`` of its value over the last
#: doubling of T, plus twice the largest :func:`grid_step` of the plans.
BOUNDED_RTOL = 0.1


@dataclass(frozen=True)
class HorizonPoint:
    """One horizon of :func:`time_away_vs_horizon`.

    Attributes
    ----------
    horizon : float
    time_away : float
        ``T`` minus the time spent within the distance tolerance of x*.
    throughput : float
        J of the solver's plan.
    loss : float
        ``C* T - J``.
    status : str
        The solver's status word.
    grid_step : float
        :func:`grid_step` of the plan (0 for an exact construction).
    """

    horizon: float
    time_away: float
    throughput: float
    loss: float
    status: str
    grid_step: float


@dataclass(frozen=True)
class BoundedVerdict:
    """Whether the time away stays bounded (Prop. 3).

    Attributes
    ----------
    reference_horizon, last_horizon : float
        The largest horizon <= half the last one (or the first, if the list spans less
        than a doubling) and the last horizon.
    increase : float
        Time away at the last horizon minus at the reference one.
    tolerance : float
        ``rel_tol * time_away(reference) + abs_tol``.
    spans_doubling : bool
        Whether the horizons span at least a doubling.
    bounded : bool
        ``increase <= tolerance``.
    """

    reference_horizon: float
    last_horizon: float
    increase: float
    tolerance: float
    spans_doubling: bool
    bounded: bool


@dataclass(frozen=True)
class HorizonSweep:
    """Result of :func:`time_away_vs_horizon`."""

    method: str
    points: tuple[HorizonPoint, ...]
    verdict: BoundedVerdict

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return jsonable(dataclasses.asdict(self))


def bounded_verdict(
    horizons: Sequence[float], time_away: Sequence[float], *, rel_tol: float = BOUNDED_RTOL,
    abs_tol: float = 0.0,
) -> BoundedVerdict:
    """Verdict on a sequence of times away: whether it stops growing over the last doubling.

    Parameters
    ----------
    horizons : sequence of float
        Increasing horizons (at least two).
    time_away : sequence of float
        Time away from x* at each horizon.
    rel_tol, abs_tol : float
        Allowed increase ``rel_tol * time_away(T_ref) + abs_tol``.

    Notes
    -----
    A finite sequence cannot prove boundedness; this flags growth that is visible over the
    last doubling (linear or square-root growth is; logarithmic growth may not be).
    """
    t = np.asarray(horizons, dtype=float)
    a = np.asarray(time_away, dtype=float)
    if t.size < 2 or t.shape != a.shape:
        raise ValueError("need at least two horizons with one time away each")
    order = np.argsort(t)
    t, a = t[order], a[order]
    half = t[-1] / 2.0
    candidates = np.flatnonzero(t <= half * (1 + 1e-12))
    spans = candidates.size > 0
    ref = int(candidates[-1]) if spans else 0
    increase = float(a[-1] - a[ref])
    tol = rel_tol * abs(float(a[ref])) + abs_tol
    return BoundedVerdict(float(t[ref]), float(t[-1]), increase, tol, spans, increase <= tol)


def _default_method() -> str:
    return "auto" if "auto" in methods() else "nlp"


def time_away_vs_horizon(
    scenario: Scenario,
    horizons: Sequence[float],
    method: str | None = None,
    options: Mapping[str, Any] | None = None,
    *,
    distance_tol: float | None = None,
    rel_tol: float = BOUNDED_RTOL,
) -> HorizonSweep:
    """Solve for growing horizons and check that the time away from x* stays bounded.

    Parameters
    ----------
    scenario : Scenario
        Its horizon is replaced by each of ``horizons``.
    horizons : sequence of float
        At least two; ideally spanning a doubling (e.g. ``[16, 24, 40, 80]``).
    method : str, optional
        Solver method; default ``"auto"`` if registered, else ``"nlp"``.
    options : mapping, optional
        Method options, passed unchanged to every solve.
    distance_tol : float, optional
        Radius of "at x*" (default ``altitude * DISTANCE_TOL_PER_ALTITUDE``).
    rel_tol : float
        Relative allowance of :func:`bounded_verdict`; the absolute one is twice the largest
        :func:`grid_step` of the plans (a grid step at each end of the hover arc).

    Returns
    -------
    HorizonSweep
    """
    method = _default_method() if method is None else method
    optimum = static_optimum(scenario)
    x = optimum.array
    points = []
    for horizon in horizons:
        sc = scenario.with_horizon(float(horizon))
        res = solve(sc, method, options)
        p1 = prop1_report(sc, res.trajectory, x, distance_tol)
        points.append(HorizonPoint(float(horizon), p1.time_away, res.throughput,
                                   optimum.value * sc.horizon - res.throughput, res.status,
                                   grid_step(res.trajectory)))
    abs_tol = 2.0 * max(p.grid_step for p in points)
    verdict = bounded_verdict([p.horizon for p in points], [p.time_away for p in points],
                              rel_tol=rel_tol, abs_tol=abs_tol)
    return HorizonSweep(method, tuple(points), verdict)


__all__ = [
    "BOUNDED_RTOL",
    "BoundedVerdict",
    "HorizonPoint",
    "HorizonSweep",
    "bounded_verdict",
    "time_away_vs_horizon",
]
