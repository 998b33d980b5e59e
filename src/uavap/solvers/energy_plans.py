"""Constructed plans with energy in mind: fly at a chosen speed, loiter, fly on.

With a propulsion model, "fly to x* at V and hover" is no longer the natural large-T
plan: hovering costs P(0) (168 W at Table I) while circling at the speed of minimum power
v_mp costs P(v_mp) (126 W), and the legs are cheapest per metre at the speed of maximum
range v_mr. The plans here are the seeds of ``auto`` and the nlp's default start when the
problem has energy in it (an ``energy_budget`` or an energy objective):

- :func:`loiter_plan`: start -> point at ``leg_speed``, loiter there (hover, or circle of
  radius ``radius`` through the point at ``loiter_speed``), point -> end at ``leg_speed``;
- :func:`energy_seeds`: a family of them (legs at V and at v_mr, hover or circle at v_mp;
  on a budget the fastest legs whose plan fits it, through x* or a point between x* and
  the straight line), and the cheapest admissible flight
  (:func:`uavap.model.energy.cheapest_flight`);
- :func:`best_energy_seed`: the one of those with the best exact objective among the
  feasible ones (every plan is scored by the evaluator).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from uavap.analysis.static import static_optimum
from uavap.model.energy import realise_slow_segments, trajectory_energy
from uavap.model.energy_problems import energy_budgets, scenario_cheapest_flight
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result, make_result
from uavap.solvers.baselines import default_hover_point

#: Circle radius of a loiter, in altitudes (the rate barely changes within h / 4 of x*).
LOITER_RADIUS = 0.25


def loiter_plan(scenario: Scenario, point: Any, leg_speed: float, loiter_speed: float,
                radius: float | None = None) -> Trajectory:
    """Fly to ``point`` at ``leg_speed``, loiter until it is time to leave, fly to the end.

    The loiter hovers (``loiter_speed = 0``) or circles at ``loiter_speed`` on a circle of
    ``radius`` (default ``LOITER_RADIUS * altitude``) through ``point``, drawn as a polygon
    of 24 sides flown in whole laps at the constant speed nearest ``loiter_speed`` that
    fills the loiter time (a hover when not even one lap fits).
    ``leg_speed`` is raised to what the horizon needs when it is too slow.
    """
    sc = scenario
    p = np.asarray(point, dtype=float)
    d1 = float(np.hypot(*(p - sc.start)))
    d2 = float(np.hypot(*(sc.end - p)))
    legs = d1 + d2
    speed = min(max(float(leg_speed), legs / sc.horizon if sc.horizon > 0 else 0.0),
                sc.uav.max_speed)
    t1 = d1 / speed if speed > 0 else 0.0
    t2 = d2 / speed if speed > 0 else 0.0
    loiter = max(sc.horizon - t1 - t2, 0.0)
    times = [0.0]
    points = [sc.start]
    if t1 > 0:
        times.append(t1)
        points.append(p)
    if loiter > 0:
        r = LOITER_RADIUS * sc.uav.altitude if radius is None else float(radius)
        v = min(float(loiter_speed), sc.uav.max_speed)
        if v > 0 and r > 0:
            side = 2.0 * r * math.sin(math.pi / 24)  # polygon of 24 sides
            laps = round(loiter * v / (24 * side))
            if laps * 24 * side / loiter > sc.uav.max_speed:
                laps -= 1
            if laps > 0:  # whole laps, at the speed that fills the loiter exactly
                pace = loiter / (24 * laps)
                centre = p + np.array([r, 0.0])
                angles = math.pi + 2.0 * math.pi * np.arange(1, 24 * laps) / 24
                corners = centre + r * np.column_stack([np.cos(angles), np.sin(angles)])
                for j, corner in enumerate(corners, start=1):
                    times.append(t1 + j * pace)
                    points.append(corner)
        times.append(t1 + loiter)
        points.append(p)
    if t2 > 0:
        times.append(sc.horizon)
        points.append(sc.end)
    times[-1] = sc.horizon
    t = np.array(times)
    keep = np.concatenate([[True], np.diff(t) > 1e-9 * max(1.0, sc.horizon)])
    pts = np.array(points)[keep]
    t = t[keep]
    t[-1] = sc.horizon
    pts[-1] = sc.end
    return Trajectory(t, pts)


def _loiter_energy(scenario: Scenario, legs: float, leg_speed: float,
                   loiter_speed: float) -> float:
    prop = scenario.propulsion
    flying = legs / leg_speed
    return (float(prop.power(leg_speed)) * flying
            + float(prop.power(loiter_speed)) * max(scenario.horizon - flying, 0.0))


def fastest_affordable_speed(scenario: Scenario, legs: float, loiter_speed: float,
                             budget: float) -> float | None:
    """The fastest leg speed whose loiter plan (legs of total length ``legs``) fits ``budget``.

    The energy ``legs (P(v) - P_l) / v + P_l T`` is smallest at the tangent speed from
    (0, P_l) to P and grows on both sides: a bisection above that speed. None when even
    the cheapest leg speed does not fit (or the legs cannot be flown within the horizon).
    """
    sc = scenario
    lo = legs / sc.horizon
    if lo > sc.uav.max_speed * (1 + 1e-12):
        return None
    v = np.linspace(max(lo, 1e-6), sc.uav.max_speed, 2001)
    energies = np.array([_loiter_energy(sc, legs, s, loiter_speed) for s in v])
    best = int(np.argmin(energies))
    if energies[best] > budget:
        return None
    if energies[-1] <= budget:
        return float(sc.uav.max_speed)
    a, b = float(v[best]), float(sc.uav.max_speed)
    for _ in range(60):
        mid = 0.5 * (a + b)
        if _loiter_energy(sc, legs, mid, loiter_speed) <= budget:
            a = mid
        else:
            b = mid
    return a


def energy_seeds(scenario: Scenario) -> list[tuple[str, Trajectory]]:
    """Named energy-aware plans (see the module docstring); needs a propulsion model."""
    sc = scenario
    prop = sc.propulsion
    v_max = sc.uav.max_speed
    v_mp = prop.min_power_speed(v_max)
    v_mr = prop.max_range_speed(v_max)
    optimum = static_optimum(sc)
    target = default_hover_point(sc, optimum)
    seeds: list[tuple[str, Trajectory]] = []
    for leg_name, leg in (("V", v_max), ("vmr", v_mr)):
        for loiter_name, loiter in (("hover", 0.0), ("circle", v_mp)):
            seeds.append((f"loiter:{leg_name}:{loiter_name}",
                          loiter_plan(sc, target, leg, loiter)))
    budgets = energy_budgets(sc)
    if budgets:
        budget = min(b.joules for b in budgets) * (1 - 1e-6)
        middle = 0.5 * (sc.start + sc.end)
        for share in (1.0, 0.75, 0.5, 0.25):
            point = middle + share * (target - middle)
            legs = float(np.hypot(*(point - sc.start)) + np.hypot(*(sc.end - point)))
            aim = budget
            for _ in range(5):  # the laps' pace differs a little from v_mp: aim lower
                speed = fastest_affordable_speed(sc, legs, v_mp, aim)
                if speed is None:
                    break
                plan = loiter_plan(sc, point, speed, v_mp)
                spent = trajectory_energy(prop, plan)
                if spent <= budget:
                    seeds.append((f"budget:{share:g}", plan))
                    break
                aim -= 1.5 * (spent - budget)
            if seeds[-1][0].startswith("budget"):
                break
    cheapest = scenario_cheapest_flight(sc)
    seeds.append(("cheapest", cheapest.trajectory(sc.start, sc.end)))
    return seeds


def _rank(result: Result) -> tuple[bool, float]:
    sign = 1.0 if result.scenario.objective.sense == "max" else -1.0
    value = result.objective
    return (result.success, sign * value if math.isfinite(value) else -math.inf)


def best_energy_seed(scenario: Scenario) -> tuple[str, Result]:
    """The energy seed with the best exact objective (feasible ones first)."""
    scored = []
    for name, plan in energy_seeds(scenario):
        result = make_result(scenario, plan, method="seed", status="heuristic",
                             message=name)
        scored.append((name, result))
    return max(scored, key=lambda item: _rank(item[1]))


def uses_energy(scenario: Scenario) -> bool:
    """The propulsion energy is in the problem: an energy objective or an energy budget."""
    return scenario.propulsion is not None and (scenario.objective.uses_energy
                                                or bool(energy_budgets(scenario)))


def budget_row_scale(scenario: Scenario) -> float:
    """The divisor of a gradient method's budget rows ``E_max - E``: the smallest budget."""
    budgets = energy_budgets(scenario)
    return min(b.joules for b in budgets) if budgets else 1.0


def energy_plan_choice(sc: Scenario, plan: Trajectory, seed: Result | None,
                       floor_speed: float) -> tuple[Trajectory, str]:
    """A gradient method's plan as it is, or with its slow segments flown at v_mp, or the seed.

    The NLP costs a segment slower than v_mp at P(v_mp) (the convex envelope); flown as a
    detour at v_mp (``floor_speed``) it costs exactly that, flown as it is more. Of the two
    the one with the better exact objective among the feasible ones is kept (as it is when
    a budget is generous: the answer of the problem without energy); should neither be
    feasible while the energy seed is (IPOPT failed), the seed's plan is returned.
    """
    def rank(trajectory: Trajectory) -> tuple[bool, float]:
        result = make_result(sc, trajectory, method="nlp", status="optimal")
        sign = 1.0 if sc.objective.sense == "max" else -1.0
        value = result.objective
        return (bool(result.feasibility.feasible and math.isfinite(value)),
                sign * value if math.isfinite(value) else -math.inf)

    options = [("as solved", plan)]
    realised = realise_slow_segments(plan, floor_speed)
    if realised is not plan:
        options.append(("slow segments flown at v_mp", realised))
    ranked = [(rank(p), name, p) for name, p in options]
    best = max(ranked, key=lambda item: item[0])
    if not best[0][0] and seed is not None and seed.feasibility.feasible:
        return seed.trajectory, "the energy seed (the NLP's plans are infeasible)"
    return best[2], best[1]


def plan_summary(scenario: Scenario, trajectory: Trajectory) -> dict[str, float]:
    """Energy, mean power, and the cruise and loiter parts of a plan.

    ``cruise_speed_m_s``: the time-weighted mean speed of the segments flown faster than
    1.01 v_mp (the legs; NaN when there are none), ``cruise_time_s`` their duration;
    ``loiter_time_s``: the time at most 1.01 v_mp (hover or circling).
    """
    prop = scenario.propulsion
    v_mp = prop.min_power_speed(scenario.uav.max_speed)
    speeds = trajectory.speeds
    durations = trajectory.durations
    cruise = speeds > 1.01 * v_mp
    cruise_time = float(durations[cruise].sum())
    energy = trajectory_energy(prop, trajectory)
    return {"energy_j": energy, "mean_power_w": energy / trajectory.horizon,
            "cruise_speed_m_s": (float((speeds * durations)[cruise].sum() / cruise_time)
                                 if cruise_time > 0 else math.nan),
            "cruise_time_s": cruise_time,
            "loiter_time_s": float(durations[~cruise].sum())}


__all__ = [
    "LOITER_RADIUS",
    "best_energy_seed",
    "budget_row_scale",
    "energy_plan_choice",
    "energy_seeds",
    "fastest_affordable_speed",
    "loiter_plan",
    "plan_summary",
    "uses_energy",
]
