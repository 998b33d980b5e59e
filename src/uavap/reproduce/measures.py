"""Solving one horizon with every method, and the numbers kept of each plan (Props. 1-3)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from uavap.analysis.static import StaticOptimum
from uavap.checks import OptimalityReport, speed_classes
from uavap.model.scenario import Scenario
from uavap.reproduce.config import Settings
from uavap.solvers import Result, options_type, solve


def _label(horizon: float) -> str:
    return f"T{horizon:g}"


def _hover_point(result: Result) -> np.ndarray | None:
    """Mean position of the longest hover arc (speed <= SPEED_TOL V), or None."""
    hover, _ = speed_classes(result.scenario, result.trajectory)
    if not hover.any():
        return None
    best, best_time, start = None, -1.0, None
    durations = result.trajectory.durations
    for i, flag in enumerate([*hover.tolist(), False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            arc_time = float(durations[start:i].sum())
            if arc_time > best_time:
                best, best_time = (start, i), arc_time
            start = None
    assert best is not None
    return result.trajectory.waypoints[best[0] : best[1] + 1].mean(axis=0)


def _fraction_away_at_max_speed(report: OptimalityReport) -> float:
    """Share of the moving time away from x* spent at max speed (Prop. 2's quantity).

    The moving time away is the non-hover time minus the time at an intermediate speed
    within the distance tolerance of x* (a discrete optimum slows down geometrically over
    its last steps into x*; :mod:`uavap.checks` counts that as "at x*").
    """
    p2 = report.prop2
    moving_away = report.horizon - p2.hover_time - (p2.slow_time - p2.slow_time_away)
    if moving_away <= 0:
        return 1.0
    return float(min(1.0, max(0.0, 1.0 - p2.slow_time_away / moving_away)))


def _method_entry(result: Result, report: OptimalityReport) -> dict[str, Any]:
    return {
        "throughput": result.throughput,
        "status": result.status,
        "verdict": result.verdict,
        "success": result.success,
        "n_segments": result.trajectory.n_segments,
        "wall_time_s": result.stats.get("wall_time_s"),
        "gap": result.gap,
        "checks_passed": report.passed,
        "failed_checks": [c.name for c in report.failed],
    }


def _properties(result: Result, report: OptimalityReport, optimum: StaticOptimum) -> dict:
    """The large-T quantities of one plan (Props. 1-3)."""
    hover = _hover_point(result)
    return {
        "distance_to_xstar": report.prop1.distance,
        "hover_point": None if hover is None else hover.tolist(),
        "hover_distance_to_xstar": (
            None if hover is None else float(np.linalg.norm(hover - optimum.array))),
        "hover_time": report.prop2.hover_time,
        "time_away": report.prop1.time_away,
        "travel_time": report.prop1.travel_time,
        "fraction_non_hover_at_max_speed": report.prop2.fraction_at_max_speed,
        "fraction_away_at_max_speed": _fraction_away_at_max_speed(report),
        "loss": report.prop3.loss,
        "flyhover_loss": report.prop3.reference_loss,
        "asymptotic": report.asymptotic,
        "checks": {c.name: c.verdict for c in report.checks},
        "passed": report.passed,
    }


def _solve_all(
    scenario: Scenario, horizon: float, settings: Settings, compare: Sequence[str]
) -> dict[str, Result]:
    sc = scenario.with_horizon(horizon)
    n = settings.n_intervals(horizon)
    sized = {} if n is None else {"n_intervals": n}
    options: dict[str, dict[str, Any]] = {
        "straight": {},
        "flyhover": {},
        "nlp": {"init": "flyhover", **sized},
        "dp": {"grid_step": settings.dp_grid_step, "stencil": settings.dp_stencil,
               "progress": False},
        "auto": dict(sized),
    }
    out: dict[str, Result] = {}
    for method in compare:
        if method not in options:  # e.g. sca: its defaults, on the same time grid
            known = {f.name for f in dataclasses.fields(options_type(method))}
            options[method] = {k: v for k, v in sized.items() if k in known}
        out[method] = solve(sc, method, options[method])
    return out
