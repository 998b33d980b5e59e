"""``uavap solve``: method flags and their help, the printed summary of a result."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

from uavap.commands.common import EXIT_FAILURE, EXIT_OK, UsageError, _plural
from uavap.io.results import load_result, result_to_json, write_result
from uavap.io.scenarios import load_scenario
from uavap.model import units
from uavap.solvers import Result, options_type, solve
from uavap.solvers.certify import certify_line
from uavap.util import format_si


def _stencil(text: str) -> Any:
    """``paper`` or ``disk:R``."""
    if text.startswith("disk:"):
        try:
            return ("disk", float(text.split(":", 1)[1]))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--stencil disk:R needs a number R, got {text!r}"
            ) from None
    return text


def _init(text: str) -> Any:
    """``straight``, ``flyhover`` or a result JSON to start from."""
    if text in {"straight", "flyhover"}:
        return text
    return load_result(text)


# CLI flag -> option name; a flag is passed only to methods whose options have that field.
_OPTION_FLAGS = {
    "intervals": "n_intervals",
    "init": "init",
    "grid_step": "grid_step",
    "stencil": "stencil",
}

# What each method flag does, for which methods, and its default there (written out so that
# --help loads no solver; tests/test_cli.py checks it against the options dataclasses).
_FLAG_HELP = {
    "intervals": ("number of time intervals N of the plan", {
        "auto, nlp, sca": "default: the smallest N with V T / N <= h / 10, at least 20",
        "straight, flyhover": "default: the exact plan (1 or 3 segments)",
    }),
    "init": ("initial guess: straight, flyhover or a result JSON", {
        "nlp, sca": "default: flyhover",
    }),
    "grid_step": ("lattice step", {"dp": "default: h / 10"}),
    "stencil": ("moves: paper (hover + 8 neighbours) or disk:R (R in steps)", {
        "dp": "default: paper",
    }),
}


def _flag_help(flag: str) -> str:
    what, per_method = _FLAG_HELP[flag]
    return f"{what} [" + "; ".join(f"{m}: {d}" for m, d in per_method.items()) + "]"


def _method_options(args: argparse.Namespace) -> dict[str, Any]:
    known = {f.name for f in dataclasses.fields(options_type(args.method))}
    options: dict[str, Any] = {}
    for flag, name in _OPTION_FLAGS.items():
        value = getattr(args, flag, None)
        if value is None:
            continue
        if name not in known:
            raise UsageError(f"--{flag.replace('_', '-')} does not apply to method {args.method!r}")
        options[name] = _init(value) if flag == "init" else value
    return options


def _throughput_line(result: Result) -> str:
    """``9.997 Gbit  (9996.72 bit/Hz x 1 MHz)`` with a bandwidth, else ``32.009461 bit/Hz``."""
    sc = result.scenario
    if result.throughput_bits is None:
        return f"{result.throughput:.6f} {units.BIT_PER_HZ}"
    return (f"{units.format_throughput(sc, result.throughput)}  ({result.throughput:.6g} "
            f"{units.BIT_PER_HZ} x {format_si(sc.channel.bandwidth_hz, 'Hz')})")


def _summary(result: Result) -> str:
    sc = result.scenario
    lines = [
        f"method      {result.method}",
        f"verdict     {result.verdict}",
        f"status      {result.status}" + (f" ({result.message})" if result.message else ""),
        f"throughput  {_throughput_line(result)}",
        f"average     {units.format_rate(sc, result.average_rate)}",
    ]
    if sc.objective.kind != "weighted_sum":
        lines.append(f"objective   {sc.objective.kind.replace('_', '-')} = "
                     f"{units.format_objective(sc, result.objective)}")
    if result.upper_bound is not None:
        label = "lower bound" if sc.objective.sense == "min" else "upper bound"
        gap = "" if result.gap is None else f"  (gap {100 * result.gap:.3f} %)"
        lines.append(f"{label:<11} {units.format_objective(sc, result.upper_bound)}{gap}")
    if result.feasibility is not None:
        traj = result.trajectory
        lines.append(
            f"plan        {result.feasibility.summary()}, "
            f"{_plural(traj.n_segments, 'straight segment')}, "
            f"length {units.format_length(sc, traj.length, 7)}, "
            f"horizon {units.format_time(sc, traj.horizon)}"
        )
    if result.energy_j is not None:
        text = (f"energy      {result.energy_j:.6g} J (mean power "
                f"{result.energy_j / result.trajectory.horizon:.4g} W")
        if result.throughput_bits is not None and result.energy_j > 0:
            text += f", {format_si(result.throughput_bits / result.energy_j, 'bit/J')}"
        lines.append(text + ")")
    wall = result.stats.get("wall_time_s")
    if wall is not None:
        lines.append(f"wall time   {wall:.3f} s")
    return "\n".join(lines)


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve a scenario file."""
    if args.plot:  # refuse a figure type matplotlib cannot write before solving
        from uavap import plotting

        plotting.figure_format(args.plot)
    scenario = load_scenario(args.scenario)
    if args.horizon is not None:
        scenario = scenario.with_horizon(args.horizon)
    if args.objective is not None:
        scenario = scenario.with_objective(args.objective)
    result = solve(scenario, method=args.method, options=_method_options(args),
                   certify=args.certify, time_limit=args.time_limit)
    if args.out:
        write_result(args.out, result)
    if args.plot:
        from uavap import plotting

        handles = plotting.plot_trajectory(result)
        plotting.save_figure(handles.ax.figure, args.plot)
        plotting.close(handles.ax.figure)
    if args.json:
        sys.stdout.write(result_to_json(result))
    else:
        print(_summary(result))
        line = certify_line(result)
        if line:
            print(line)
        for label, path in (("result", args.out), ("figure", args.plot)):
            if path:
                print(f"{label:<11} {path}")
    return EXIT_OK if result.success else EXIT_FAILURE
