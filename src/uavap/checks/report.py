"""The verdict on one plan: every check in one :class:`OptimalityReport`.

:func:`check_result` runs Props. 1-3 (:mod:`uavap.checks.props`) and Pontryagin's
conditions (:mod:`uavap.checks.costate`, on the integrated costate and, for NLP results, on
the multipliers; with the propulsion energy in the problem those of
:mod:`uavap.checks.energy_costate`, the energy priced in the Hamiltonian) and turns each
measured number into a :class:`Check` against its threshold; :func:`format_report` prints
the table. Props. 1-3 are statements about large T: they are "n/a" unless x* is unique and
reachable within the horizon.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavap.analysis.static import StaticOptimum, static_optimum
from uavap.checks.costate import (
    COSTATE_FLOOR,
    HAMILTONIAN_RTOL,
    HOVER_COSTATE_RTOL,
    KKT_RTOL,
    MAX_ANGLE_DEG,
    RMS_ANGLE_DEG,
    CostateReport,
    integrated_costate,
    multiplier_costate,
)
from uavap.checks.energy_costate import (
    PRICE_RTOL,
    energy_costate,
    energy_multiplier_costate,
    energy_price,
)
from uavap.checks.props import (
    LOSS_RTOL,
    SPEED_TOL,
    Prop1Report,
    Prop2Report,
    Prop3Report,
    prop1_report,
    prop2_report,
    prop3_report,
    travel_time,
)
from uavap.model import units
from uavap.model.airspace import airspace_margins, has_airspace
from uavap.model.objective import MaxMin, WeightedSumRate
from uavap.model.scenario import Scenario
from uavap.result import Result, make_result
from uavap.util import format_bits, jsonable

# --------------------------------------------------------------------------- report types


@dataclass(frozen=True)
class Check:
    """One pass/fail condition.

    Attributes
    ----------
    name : str
        Short identifier, e.g. ``"prop1_distance"``.
    description : str
        What is compared, in words.
    value : float or None
        The measured number (None when not applicable).
    threshold : float or None
        The limit it is compared with.
    comparison : str
        ``"<="`` or ``">="``: ``value comparison threshold`` must hold.
    applicable : bool
        False when the condition does not apply to this plan (it then counts as passed).
    passed : bool
        The verdict.
    detail : str
        Extra context (why not applicable, units, ...).
    """

    name: str
    description: str
    value: float | None
    threshold: float | None
    comparison: str
    applicable: bool
    passed: bool
    detail: str = ""

    @property
    def verdict(self) -> str:
        """``"PASS"``, ``"FAIL"`` or ``"n/a"``."""
        if not self.applicable:
            return "n/a"
        return "PASS" if self.passed else "FAIL"


def _check(
    name: str, description: str, value: float | None, threshold: float, comparison: str,
    *, applicable: bool = True, detail: str = "",
) -> Check:
    if not applicable or value is None or not math.isfinite(value):
        ok = not applicable
        return Check(name, description, value, threshold, comparison, applicable, ok, detail)
    ok = value <= threshold if comparison == "<=" else value >= threshold
    return Check(name, description, float(value), float(threshold), comparison, True, bool(ok),
                 detail)


@dataclass(frozen=True, eq=False)
class OptimalityReport:
    """Everything :func:`check_result` found.

    Attributes
    ----------
    method, status : str
        Of the checked result.
    horizon : float
    n_segments : int
    static_point : tuple of float
        x*.
    static_value : float
        C*.
    asymptotic : bool
        True when Props. 1-3 apply: x* is unique and reachable within T.
    prop1, prop2, prop3 : Prop1Report, Prop2Report, Prop3Report
    costate : CostateReport
        From backward integration along the plan.
    multipliers : CostateReport or None
        From the NLP multipliers, when the result carries them.
    checks : tuple of Check
    passed : bool
        All applicable checks passed.
    objective : str
        The kind of the scenario's objective.
    weights : tuple of float or None
        For an objective other than the weighted sum: the weights with which the plan was
        checked as a weighted-sum plan (:func:`equivalent_weights`); None otherwise.
    verdict : str
        The result's :attr:`~uavap.result.Result.verdict` (what its method and the bound
        establish, in words), shown in the report's first line.
    """

    method: str
    status: str
    horizon: float
    n_segments: int
    static_point: tuple[float, float]
    static_value: float
    asymptotic: bool
    prop1: Prop1Report
    prop2: Prop2Report
    prop3: Prop3Report
    costate: CostateReport
    multipliers: CostateReport | None
    checks: tuple[Check, ...]
    passed: bool
    objective: str = "weighted_sum"
    weights: tuple[float, ...] | None = None
    verdict: str = ""

    @property
    def failed(self) -> tuple[Check, ...]:
        """The applicable checks that failed."""
        return tuple(c for c in self.checks if c.applicable and not c.passed)

    def to_dict(self, *, include_costates: bool = False) -> dict[str, Any]:
        """JSON-serialisable form (NaN becomes None); costate arrays only on request."""

        def costate(rep: CostateReport | None) -> dict[str, Any] | None:
            if rep is None:
                return None
            out = {f.name: getattr(rep, f.name) for f in dataclasses.fields(rep)}
            if not include_costates:
                del out["times"], out["costates"]
            return out

        data: dict[str, Any] = {
            "method": self.method,
            "status": self.status,
            "verdict": self.verdict,
            "horizon": self.horizon,
            "n_segments": self.n_segments,
            "static_point": list(self.static_point),
            "static_value": self.static_value,
            "asymptotic": self.asymptotic,
            "passed": self.passed,
            "objective": self.objective,
            "weights": None if self.weights is None else list(self.weights),
            "prop1": dataclasses.asdict(self.prop1),
            "prop2": dataclasses.asdict(self.prop2),
            "prop3": dataclasses.asdict(self.prop3),
            "costate": costate(self.costate),
            "multipliers": costate(self.multipliers),
            "checks": [{**dataclasses.asdict(c), "verdict": c.verdict} for c in self.checks],
        }
        return jsonable(data)


def _costate_checks(
    rep: CostateReport, prefix: str, thresholds: Mapping[str, float], *, abnormal: bool = False,
    energy: bool = False,
) -> list[Check]:
    moving = not math.isnan(rep.max_angle_deg)
    hovering = not math.isnan(rep.hover_costate_ratio)
    speed_known = not math.isnan(rep.max_speed_deficit)
    why = "T is the shortest horizon: only the straight line is feasible (abnormal case)"

    def detail(ok: bool, text: str) -> str:
        return why if abnormal else ("" if ok else text)

    out = [
        _check(f"{prefix}_max_angle", "max angle(lambda, heading) on moving pieces [deg]",
               rep.max_angle_deg, thresholds["max_angle_deg"], "<=",
               applicable=moving and not abnormal,
               detail=detail(moving, "no moving piece with |lambda| > 0")),
        _check(f"{prefix}_rms_angle", "RMS angle(lambda, heading) on moving pieces [deg]",
               rep.rms_angle_deg, thresholds["rms_angle_deg"], "<=",
               applicable=moving and not abnormal,
               detail=detail(moving, "no moving piece with |lambda| > 0")),
        _check(f"{prefix}_speed", "max |speed - v*(|lambda|)| / V where |lambda| > 0 "
               "(v* maximises |lambda| v - nu P(v))" if energy else
               "max 1 - speed/V where |lambda| > 0",
               rep.max_speed_deficit, thresholds["speed_tol"], "<=",
               applicable=speed_known and not abnormal,
               detail=detail(speed_known, "no piece with |lambda| > 0")),
        _check(f"{prefix}_hover_costate", "max |lambda| / lambda_ref on loiter arcs "
               "(speed <= v_mp)" if energy else "max |lambda| / lambda_ref on hover arcs",
               rep.hover_costate_ratio, thresholds["hover_costate_rtol"], "<=",
               applicable=hovering and not abnormal,
               detail=detail(hovering, "the plan never hovers")),
        _check(f"{prefix}_hamiltonian", "spread of H = C + max_v (|lambda| v - nu P(v)) / "
               "range of C" if energy else "spread of H = C + V|lambda| / range of C",
               rep.hamiltonian_spread, thresholds["hamiltonian_rtol"], "<=",
               applicable=not abnormal, detail=detail(True, "")),
    ]
    if rep.kkt_residual is not None:
        out.append(_check(f"{prefix}_kkt_costate",
                          "max |lam_i - lam_{i-1} + dJ_S/dp_i| / max |lam|",
                          rep.kkt_residual, thresholds["kkt_rtol"], "<="))
    return out


# --------------------------------------------------------------------------- top level


def equivalent_weights(result: Result) -> np.ndarray | None:
    """Weights c with which ``result``'s plan is checked as a weighted-sum plan, or None.

    At an optimum of an objective f of the bits, the plan is a KKT point of the weighted
    sum with weights ``df/db`` (:meth:`Objective.bits_gradient`: ``w_k / b_k`` for
    proportional fairness). Max-min has a kink: there the weights are the NLP's epigraph
    multipliers ``lambda_k`` divided by the shares (they sum to 1 at a KKT point), so a
    max-min plan without multipliers has none. ``min_time`` plans are checked through
    their surrogate (max-min with the demands as shares).
    """
    scenario = result.scenario
    objective = scenario.objective.surrogate(scenario)
    if isinstance(objective, MaxMin):
        extra = None if result.multipliers is None else result.multipliers.objective
        served = np.flatnonzero(scenario.weights > 0)
        if extra is None or extra.size != served.size:
            return None
        out = np.zeros(scenario.n_users)
        out[served] = np.maximum(extra, 0.0) / objective.share_vector(scenario)[served]
        return out
    gradient = objective.bits_gradient(scenario, result.per_user_bits)
    return None if gradient is None else np.asarray(gradient, dtype=float)


def _weighted_sum_view(result: Result, weights: np.ndarray) -> Result:
    """``result`` re-scored as a plan of the weighted sum with ``weights``."""
    scenario = result.scenario.with_objective(WeightedSumRate()).with_weights(weights)
    return make_result(scenario, result.trajectory, method=result.method,
                       status=result.status, message=result.message, stats=result.stats,
                       multipliers=result.multipliers)


def check_result(
    result: Result,
    *,
    optimum: StaticOptimum | None = None,
    distance_tol: float | None = None,
    speed_tol: float = SPEED_TOL,
    loss_rtol: float = LOSS_RTOL,
    costate_floor: float = COSTATE_FLOOR,
    max_angle_deg: float = MAX_ANGLE_DEG,
    rms_angle_deg: float = RMS_ANGLE_DEG,
    hover_costate_rtol: float = HOVER_COSTATE_RTOL,
    hamiltonian_rtol: float = HAMILTONIAN_RTOL,
    kkt_rtol: float = KKT_RTOL,
) -> OptimalityReport:
    """Check a result against Props. 1-3 and Pontryagin's necessary conditions.

    Parameters
    ----------
    result : Result
        Any plan (constructed, NLP, DP, loaded from JSON).
    optimum : StaticOptimum, optional
        Precomputed ``static_optimum(result.scenario)``.
    distance_tol : float, optional
        Radius of "at x*"; default ``altitude * DISTANCE_TOL_PER_ALTITUDE``.
    speed_tol, loss_rtol, costate_floor, max_angle_deg, rms_angle_deg, hover_costate_rtol,
    hamiltonian_rtol, kkt_rtol : float
        Thresholds, see :mod:`uavap.checks.props` (distance, speed, loss) and
        :mod:`uavap.checks.costate` (Pontryagin).

    Returns
    -------
    OptimalityReport
        Props. 1-3 are "n/a" unless x* is unique and reachable within the horizon
        (they are statements about large T). An infeasible plan fails the ``feasible``
        check. A plan of another objective than the weighted sum is checked as the
        weighted-sum plan with :func:`equivalent_weights` (Props. 1-3, the weighted sum's
        large-T theory, are then "n/a"); without such weights only feasibility is checked.
    """
    thresholds = {
        "max_angle_deg": max_angle_deg, "rms_angle_deg": rms_angle_deg, "speed_tol": speed_tol,
        "hover_costate_rtol": hover_costate_rtol, "hamiltonian_rtol": hamiltonian_rtol,
        "kkt_rtol": kkt_rtol,
    }
    energy = _energy_in_problem(result.scenario)
    if energy:
        return _energy_report(result, energy, thresholds, costate_floor, {
            "distance_tol": distance_tol, "speed_tol": speed_tol, "loss_rtol": loss_rtol,
            "costate_floor": costate_floor, "max_angle_deg": max_angle_deg,
            "rms_angle_deg": rms_angle_deg, "hover_costate_rtol": hover_costate_rtol,
            "hamiltonian_rtol": hamiltonian_rtol, "kkt_rtol": kkt_rtol})
    if not result.scenario.objective.additive:
        kind = result.scenario.objective.kind
        weights = equivalent_weights(result)
        feasible_check = _feasible_check(result)
        if weights is None or not np.any(weights > 0):
            return _unchecked_report(result, feasible_check)
        view = check_result(_weighted_sum_view(result, weights), optimum=None,
                            distance_tol=distance_tol, speed_tol=speed_tol, loss_rtol=loss_rtol,
                            costate_floor=costate_floor, max_angle_deg=max_angle_deg,
                            rms_angle_deg=rms_angle_deg, hover_costate_rtol=hover_costate_rtol,
                            hamiltonian_rtol=hamiltonian_rtol, kkt_rtol=kkt_rtol)
        reason = f"Props. 1-3 are the weighted sum's large-T theory; objective {kind!r}"
        checks = [feasible_check, *(
            dataclasses.replace(c, applicable=False, passed=True, detail=reason)
            if c.name.startswith("prop") else c for c in view.checks[1:])]
        return dataclasses.replace(
            view, checks=tuple(checks), passed=all(c.passed for c in checks),
            asymptotic=False, objective=kind, weights=tuple(float(w) for w in weights),
            verdict=result.verdict)
    scenario = result.scenario
    plan = result.trajectory
    optimum = static_optimum(scenario) if optimum is None else optimum
    x = optimum.array
    travel = travel_time(scenario, x)
    reachable = travel <= scenario.horizon * (1 + 1e-12)
    asymptotic = reachable and not optimum.tie
    abnormal = scenario.uav.max_speed * scenario.horizon <= scenario.uav.travel_distance * (
        1.0 + 1e-9)
    why = "" if asymptotic else (
        "x* is not unique (tie)" if optimum.tie else
        f"x* is out of reach (needs T >= {travel:.4g})")
    p1 = prop1_report(scenario, plan, x, distance_tol)
    p2 = prop2_report(scenario, plan, x, speed_tol, distance_tol)
    p3 = prop3_report(scenario, plan, optimum)
    costate = integrated_costate(scenario, plan, speed_tol=speed_tol, floor=costate_floor)
    mult = multiplier_costate(result, speed_tol=speed_tol, floor=costate_floor)
    checks = [
        _feasible_check(result),
        _check("prop1_distance", "min distance of the path to x*", p1.distance, p1.tolerance,
               "<=", applicable=asymptotic, detail=why),
        _check("prop2_slow_time", "time at intermediate speed away from x*",
               p2.slow_time_away, p2.allowance, "<=", applicable=asymptotic, detail=why or (
                   f"{100 * p2.fraction_at_max_speed:.3f} % of non-hover time at V")),
        _check("prop3_loss", "J_flyhover - J (loss beyond the bounded fly-hover loss)",
               p3.deficit, loss_rtol * optimum.value * scenario.horizon, "<=",
               applicable=asymptotic, detail=why),
        *_costate_checks(costate, "pontryagin", thresholds, abnormal=abnormal),
    ]
    if mult is not None:
        checks.extend(_costate_checks(mult, "multipliers", thresholds, abnormal=abnormal))
    if _airspace_active(result):
        reason = ("the plan runs along a no-fly zone or the area's border: the paper's "
                  "conditions (no state constraints) do not apply there")
        checks = [checks[0], *(dataclasses.replace(c, applicable=False, passed=True,
                                                   detail=reason) for c in checks[1:])]
        asymptotic = False
    passed = all(c.passed for c in checks)
    return OptimalityReport(
        method=result.method, status=result.status, horizon=scenario.horizon,
        n_segments=plan.n_segments, static_point=optimum.point, static_value=optimum.value,
        asymptotic=asymptotic, prop1=p1, prop2=p2, prop3=p3, costate=costate,
        multipliers=mult, checks=tuple(checks), passed=passed, verdict=result.verdict,
    )


def _energy_report(result: Result, why: str, thresholds: Mapping[str, float], floor: float,
                   options: Mapping[str, Any]) -> OptimalityReport:
    """Pontryagin's conditions with the energy in the Hamiltonian (:mod:`.energy_costate`).

    A slack budget (price 0) is checked as the problem without it; Props. 1-3 (the large-T
    theory without energy) are "n/a" otherwise.
    """
    sc = result.scenario
    feasible = _feasible_check(result)
    weights = None
    if not sc.objective.uses_energy:
        weights = (sc.objective.rate_weights(sc) if sc.objective.additive
                   else equivalent_weights(result))
    price = energy_price(result, None if weights is None else np.asarray(weights, float))
    if price is None or (price.weights is not None and not np.any(price.weights > 0)):
        return _unchecked_report(result, feasible, reason=(
            f"{why}, and no weights or energy price to check it with"))
    if price.zero:  # nu = 0: the energy is not in the Hamiltonian
        free = dataclasses.replace(sc, constraints=tuple(
            c for c in sc.constraints if c.kind != "energy_budget"))
        view = make_result(free, result.trajectory, method=result.method,
                           status=result.status, message=result.message, stats=result.stats,
                           multipliers=result.multipliers)
        report = check_result(view, **options)
        checks = (feasible, *report.checks[1:])
        return dataclasses.replace(report, checks=checks, passed=all(c.passed for c in checks),
                                   verdict=result.verdict)
    plan = result.trajectory
    costate, used = energy_costate(sc, plan, price, speed_tol=thresholds["speed_tol"],
                                   floor=floor)
    mult = energy_multiplier_costate(result, price, used, speed_tol=thresholds["speed_tol"],
                                     floor=floor)
    weighted = sc.with_weights(used) if np.any(used > 0) else sc
    optimum = static_optimum(weighted)
    abnormal = sc.uav.max_speed * sc.horizon <= sc.uav.travel_distance * (1.0 + 1e-9)
    reason = f"{why}: Props. 1-3 are the large-T theory without energy"
    props = [Check(name, text, None, None, "", False, True, reason) for name, text in (
        ("prop1_distance", "min distance of the path to x*"),
        ("prop2_slow_time", "time at intermediate speed away from x*"),
        ("prop3_loss", "J_flyhover - J (loss beyond the bounded fly-hover loss)"))]
    checks = [feasible, *props,
              *_costate_checks(costate, "pontryagin", thresholds, abnormal=abnormal,
                               energy=True)]
    if mult is not None:
        checks.extend(_costate_checks(mult, "multipliers", thresholds, abnormal=abnormal,
                                      energy=True))
    fitted = ([costate.energy_price] if price.price is None
              else list(costate.fitted_weights or ()))
    if fitted:
        size = max(abs(v) for v in fitted)
        checks.append(_check(
            "pontryagin_price", "fitted price(s) >= 0: min / max |.| (nu, or mu_k of "
            "min_energy)", min(fitted) / size if size > 0 else 0.0, -PRICE_RTOL, ">="))
    if _airspace_active(result):
        checks = [checks[0], *(dataclasses.replace(
            c, applicable=False, passed=True, detail="the plan runs along a no-fly zone or "
            "the area's border") for c in checks[1:])]
    x = optimum.array
    return OptimalityReport(
        method=result.method, status=result.status, horizon=sc.horizon,
        n_segments=plan.n_segments, static_point=optimum.point, static_value=optimum.value,
        asymptotic=False, prop1=prop1_report(weighted, plan, x, None),
        prop2=prop2_report(weighted, plan, x, SPEED_TOL, None),
        prop3=prop3_report(weighted, plan, optimum), costate=costate, multipliers=mult,
        checks=tuple(checks), passed=all(c.passed for c in checks),
        objective=sc.objective.kind,
        weights=(tuple(float(w) for w in used)
                 if sc.objective.kind == "min_energy" or not (
                     sc.objective.additive or sc.objective.uses_energy) else None),
        verdict=result.verdict)


def _airspace_active(result: Result) -> bool:
    """True when the plan comes within 1e-6 altitudes of a zone or of the area's border."""
    if not has_airspace(result.scenario):
        return False
    w = result.trajectory.waypoints
    margins = airspace_margins(result.scenario, w[:-1], w[1:])
    return bool(margins.min(initial=np.inf) <= 1e-6 * result.scenario.uav.altitude)


def _feasible_check(result: Result) -> Check:
    feasible = result.feasibility.feasible if result.feasibility is not None else True
    return Check("feasible", "plan meets every constraint (endpoints, horizon, speed, ...)",
                 None, None, "", True, feasible,
                 "" if result.feasibility is None else result.feasibility.summary())


def _energy_in_problem(scenario: Scenario) -> str:
    """What puts the propulsion energy into the problem ("" when nothing does)."""
    if scenario.propulsion is None:
        return ""
    if scenario.objective.uses_energy:
        return f"objective {scenario.objective.kind!r} depends on the energy"
    if any(c.kind == "energy_budget" for c in scenario.constraints):
        return "an energy_budget constrains the plan"
    return ""


def _unchecked_report(result: Result, feasible: Check,
                      reason: str | None = None) -> OptimalityReport:
    """Only feasibility: an objective whose plans have no weighted-sum view (no weights)."""
    scenario = result.scenario
    optimum = static_optimum(scenario)
    plan = result.trajectory
    x = optimum.array
    costate = integrated_costate(scenario, plan)  # reported (not checked) for the record
    reason = reason or (f"objective {scenario.objective.kind!r} without equivalent weights "
                        "(a max-min plan needs the NLP's epigraph multipliers)")
    checks = (feasible, Check("pontryagin", "Pontryagin's conditions", None, None, "", False,
                              True, reason))
    return OptimalityReport(
        method=result.method, status=result.status, horizon=scenario.horizon,
        n_segments=plan.n_segments, static_point=optimum.point, static_value=optimum.value,
        asymptotic=False, prop1=prop1_report(scenario, plan, x, None),
        prop2=prop2_report(scenario, plan, x, SPEED_TOL, None),
        prop3=prop3_report(scenario, plan, optimum), costate=costate, multipliers=None,
        checks=checks, passed=feasible.passed, objective=scenario.objective.kind,
        verdict=result.verdict)


def _fmt(value: float | None) -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return f"{value:.4g}"


def format_report(report: OptimalityReport, scenario: Scenario | None = None) -> str:
    """A human-readable table of the report.

    With the checked ``scenario`` the numbers of the heading carry its units (metres and
    seconds or h and h/V; throughput in bits where it has a bandwidth, see
    :mod:`uavap.model.units`); without it lengths and times are in the scenario's units.
    """
    p1, p2, p3 = report.prop1, report.prop2, report.prop3
    if scenario is None:
        m, s, rate = "", " s", ""

        def data(value: float) -> str:
            return f"{value:.6f}"
    else:
        m = f" {units.length_unit(scenario)}"
        s = f" {units.time_unit(scenario)}"
        rate = f" {units.BPS_PER_HZ}"

        def data(value: float) -> str:
            text = f"{value:.6f} {units.BIT_PER_HZ}"
            bits = units.to_bits(scenario, value)
            return text if bits is None else f"{text} ({format_bits(bits)})"
    head = [
        f"method {report.method} ({report.verdict or report.status}), T = "
        f"{report.horizon:g}{s}, "
        f"{report.n_segments} segment{'' if report.n_segments == 1 else 's'}",
        *([] if report.weights is None else [
            f"objective {report.objective}: checked as the weighted sum with the equivalent "
            f"weights ({', '.join(f'{w:.4g}' for w in report.weights)})"
            + ("" if report.costate.energy_price is None else " minus nu times the energy")]),
        f"x* = ({report.static_point[0]:.6f}, {report.static_point[1]:.6f}){m}, "
        f"C* = {report.static_value:.6f}{rate}",
        f"Prop. 1: distance to x* {p1.distance:.3g}{m}; {p1.time_within:.4g}{s} within "
        f"{p1.tolerance:.3g}{m} of x*, {p1.time_away:.4g}{s} away (travel time "
        f"{p1.travel_time:.4g}{s})",
        f"Prop. 2: {100 * p2.fraction_at_max_speed:.3f} % of non-hover time at V; hover "
        f"{p2.hover_time:.4g}{s} in {p2.n_hover_arcs} arc(s), intermediate speed "
        f"{p2.slow_time:.4g}{s} ({p2.slow_time_away:.4g}{s} of it away from x*)",
        f"Prop. 3: J = {data(p3.throughput)}, fly-hover {data(p3.reference_throughput)}, "
        f"loss C*T - J = {data(p3.loss)} (fly-hover {data(p3.reference_loss)})",
    ]
    for rep in (report.costate, report.multipliers):
        if rep is None:
            continue
        head.append(
            f"costate ({rep.source}, anchor {rep.anchor}): lambda_ref {rep.lambda_ref:.4g}, "
            f"H mean {rep.hamiltonian_mean:.6f}" + ("" if rep.energy_price is None else
                                                    f", energy price nu {rep.energy_price:.6g} "
                                                    f"per J ({rep.price_source})")
        )
    rows = [("check", "verdict", "value", "threshold", "description")]
    for c in report.checks:
        limit = f"{c.comparison} {_fmt(c.threshold)}" if c.threshold is not None else ""
        desc = c.description + (f" ({c.detail})" if c.detail else "")
        rows.append((c.name, c.verdict, _fmt(c.value), limit, desc))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [
        "  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4] for r in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths) + "  " + "-" * 11)
    verdict = "PASS" if report.passed else (
        f"FAIL ({', '.join(c.name for c in report.failed)})")
    return "\n".join([*head, "", *lines, "", f"overall: {verdict}"])


__all__ = [
    "Check",
    "OptimalityReport",
    "check_result",
    "format_report",
]
