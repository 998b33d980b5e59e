"""Commands on a scenario file: ``validate``, ``new``, ``optimum``, ``power-model``."""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

from uavap.analysis.static import static_optimum
from uavap.analysis.timesharing import time_sharing
from uavap.commands.common import EXIT_OK, UsageError, _plural
from uavap.io.scenarios import load_scenario
from uavap.io.template import write_template
from uavap.model import units
from uavap.model.energy import power_model_summary
from uavap.model.energy_problems import scenario_cheapest_flight
from uavap.util import format_si, jsonable


def cmd_optimum(args: argparse.Namespace) -> int:
    """Print x*, C* and every local maximum of C (max_min: the time-sharing optimum)."""
    scenario = load_scenario(args.scenario)
    if args.objective == "max_min":
        return _print_time_sharing(scenario, args.json)
    optimum = static_optimum(scenario)
    if args.json:
        print(json.dumps(jsonable(dataclasses.asdict(optimum)), indent=2))
        return EXIT_OK
    unit = units.length_unit(scenario)
    print(f"x*  = ({optimum.point[0]:.6f}, {optimum.point[1]:.6f}) {unit}")
    print(f"C*  = {units.format_rate(scenario, optimum.value, 7)}")
    if optimum.tie:
        print("warning: the best two local maxima tie; the static optimum is not unique")
    print(f"{len(optimum.local_maxima)} local maxima:")
    for m in optimum.local_maxima:
        print(f"  ({m.point[0]:10.6f}, {m.point[1]:10.6f}) {unit}  C = {m.value:.6f} "
              f"{units.BPS_PER_HZ}")
    return EXIT_OK


def _print_time_sharing(scenario: Any, as_json: bool) -> int:
    """The large-T optimum of max-min fairness: hover points and their time fractions."""
    sharing = time_sharing(scenario)
    if as_json:
        print(json.dumps(jsonable(sharing.to_dict()), indent=2))
        return EXIT_OK
    served = [k for k, share in enumerate(sharing.shares) if share == share]  # not NaN
    print(f"max-min time sharing (shares: {sharing.share_kind}): the best average rates as "
          "T grows")
    print(f"value = {sharing.value:.6f} bit/s/Hz per unit share (min_k E[R_k] / s_k; a plan "
          "of horizon T tends to T x value)")
    print(f"{len(sharing.fractions)} hover points (fractions of the time):")
    for point, fraction in zip(sharing.points, sharing.fractions, strict=True):
        print(f"  ({point[0]:10.6f}, {point[1]:10.6f})  {fraction:.6f}")
    print("average rates E[R_k], dual weights lambda_k:")
    for k in served:
        print(f"  user {k}: {sharing.rates[k]:.6f}  lambda = {sharing.dual[k]:.6f}")
    print(f"column generation gap {sharing.gap:.1e} ({sharing.rounds} LP solves, "
          f"{sharing.n_candidates} candidate points)")
    return EXIT_OK


def cmd_power_model(args: argparse.Namespace) -> int:
    """Print the characteristic numbers of a scenario's propulsion model (and draw P(v))."""
    if args.plot:
        from uavap import plotting

        plotting.figure_format(args.plot)
    scenario = load_scenario(args.scenario)
    propulsion = scenario.propulsion
    if propulsion is None:
        raise UsageError(f"{args.scenario}: uav.propulsion is missing: the scenario has no "
                         "propulsion model (add a [uav.propulsion] table, model = "
                         "\"rotary_wing\")")
    summary = power_model_summary(propulsion, scenario.uav.max_speed)
    if args.plot:
        from uavap import plotting

        figure = plotting.plot_power_model(propulsion, scenario.uav.max_speed).figure
        plotting.save_figure(figure, args.plot)
        plotting.close(figure)
    if args.json:
        print(json.dumps(jsonable(summary), indent=2))
        return EXIT_OK
    rows = [("model", propulsion.model)]
    if "P0_w" in summary:
        rows += [("P0", f"{summary['P0_w']:.6g} W (blade profile power)"),
                 ("Pi", f"{summary['Pi_w']:.6g} W (induced power in hover)")]
    rows += [
        ("hover", f"P(0) = {summary['hover_power_w']:.6g} W"),
        ("min power", f"v = {summary['min_power_speed_m_s']:.6g} m/s, "
                      f"P = {summary['min_power_w']:.6g} W (endurance)"),
        ("max range", f"v = {summary['max_range_speed_m_s']:.6g} m/s, "
                      f"{summary['max_range_energy_j_per_m']:.6g} J/m"),
        ("max speed", f"V = {summary['max_speed_m_s']:.6g} m/s, "
                      f"P(V) = {summary['power_at_max_speed_w']:.6g} W"),
    ]
    for speed, name in ((summary["min_power_speed_m_s"], "min-power"),
                        (summary["max_range_speed_m_s"], "max-range")):
        if speed > scenario.uav.max_speed:
            rows.append(("note", f"the {name} speed is above V: the UAV flies at most V"))
    for label, text in rows:
        print(f"{label:<11} {text}")
    if args.plot:
        print(f"{'figure':<11} {args.plot}")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    """Check a scenario file."""
    scenario = load_scenario(args.scenario)
    bandwidth = scenario.channel.bandwidth_hz
    print(
        f"{args.scenario}: valid: {scenario.n_users} users, horizon "
        f"{units.format_time(scenario, scenario.horizon)} (shortest feasible "
        f"{units.format_time(scenario, scenario.min_horizon)}), {scenario.units} units"
        + ("" if bandwidth is None else f", bandwidth {format_si(bandwidth, 'Hz')}")
    )
    if scenario.propulsion is not None:
        least = scenario_cheapest_flight(scenario)
        speeds = " and ".join(f"{v:.4g} m/s" for v in least.speeds)
        print(f"{args.scenario}: energy: {scenario.propulsion.model}, the cheapest admissible "
              f"flight of the horizon needs {least.energy:.6g} J ({least.path_length:.6g} m "
              f"at {speeds})")
    return EXIT_OK


def cmd_new(args: argparse.Namespace) -> int:
    """Write a commented scenario template (every field with its rule and default)."""
    path = write_template(args.file, args.users, units=args.units, overwrite=args.force)
    setting = "the paper's setting" if args.units == "normalised" else "an urban cell, SI units"
    print(f"{path}: a scenario with {_plural(args.users, 'user')} ({setting}); "
          f"next: uavap validate {path}")
    return EXIT_OK
