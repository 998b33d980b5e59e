"""The ``uavap`` command line: a thin layer over the library, one function per subcommand.

Exit codes: 0 success, 1 solver failure (a non-success status), 2 bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uavap import __version__
from uavap.analysis.static import static_optimum
from uavap.analysis.timesharing import time_sharing
from uavap.errors import SweepError, UavapError
from uavap.io import exports
from uavap.io.results import load_result, result_to_json, write_result
from uavap.io.scenarios import load_scenario
from uavap.io.template import UNITS, write_template
from uavap.model import units
from uavap.model.energy import power_model_summary
from uavap.model.energy_problems import scenario_cheapest_flight
from uavap.model.limits import check_memory
from uavap.model.objective import objective_kinds
from uavap.solvers import DEFAULT_METHOD, Result, methods, options_type, solve
from uavap.solvers.certify import certify_line
from uavap.util import format_si, jsonable

if TYPE_CHECKING:  # the sweep subsystem loads when a sweep subcommand runs
    from uavap import sweeps

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(Exception):
    """A command-line argument is wrong (exit 2)."""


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


_EXIT_CODES = """exit codes:
  0  success (the method succeeded and the plan is feasible)
  1  the method did not succeed (the result is still printed and written)
  2  bad input: a missing or invalid file, field or flag (one line on stderr)"""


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


def _plural(count: int, word: str) -> str:
    return f"{count} {word}" + ("" if count == 1 else "s")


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


def cmd_check(args: argparse.Namespace) -> int:
    """Check a result file against Props. 1-3 and Pontryagin's conditions (exit 1 on a FAIL)."""
    from uavap.checks import check_result, format_report  # only this command needs them

    result = load_result(args.result)
    report = check_result(result)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(format_report(report, result.scenario))
    return EXIT_OK if report.passed else EXIT_FAILURE


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Reproduce the paper's Figs. 3-6, the large-T properties and a summary (exit 1: a FAIL)."""
    from uavap.reproduce import reproduce  # only this command needs it

    report = reproduce(args.out, quick=args.quick, scenario=args.scenario,
                       log=None if args.quiet else _print_flush)
    return EXIT_OK if report.passed else EXIT_FAILURE


def _print_flush(line: str) -> None:
    print(line, flush=True)


_PLOT_KINDS = ("trajectory", "speed", "rates", "power")
MAX_FRAMES = 10_000


def _beside(path: str | Path, tail: str) -> Path:
    """``dir/name.ext`` -> ``dir/name{tail}``: the default output next to an input file."""
    source = Path(path)
    if not source.name:
        raise UsageError(f"{str(path)!r} is not a file name")
    return source.with_name(f"{source.stem}{tail}")


def cmd_plot(args: argparse.Namespace) -> int:
    """Draw a figure of a result file: trajectory on the rate map, speed, or per-user rates."""
    from uavap import plotting

    out = args.out or str(_beside(args.result, f"-{args.kind}.png"))
    plotting.figure_format(out)
    result = load_result(args.result)
    if args.kind == "trajectory":
        figure = plotting.plot_trajectory(result).ax.figure
    elif args.kind == "speed":
        figure = plotting.plot_speed(result)[0].axes.figure
    elif args.kind == "power":
        if result.scenario.propulsion is None:
            raise UsageError(f"{args.result}: --kind power needs a scenario with a "
                             "propulsion model ([uav.propulsion])")
        figure = plotting.plot_power(result)[0].figure
    else:
        figure = plotting.plot_user_rates(result).axes[0].figure
    plotting.save_figure(figure, out)
    plotting.close(figure)
    print(f"figure      {out}")
    return EXIT_OK


def cmd_animate(args: argparse.Namespace) -> int:
    """Write an animated GIF of a result file's flight."""
    from uavap import plotting

    if not (2 <= args.frames <= MAX_FRAMES and 1 <= args.fps <= 100 and 10 <= args.dpi <= 1000):
        raise UsageError(f"--frames must be in [2, {MAX_FRAMES}], --fps in [1, 100] and --dpi "
                         "in [10, 1000]")
    # Pillow keeps every frame in memory until the file is written (RGBA, 5 x 4.4 inches).
    frame_bytes = 4 * (5.0 * args.dpi) * (4.4 * args.dpi)
    check_memory(args.frames * frame_bytes + 2**27, "--frames", args.frames,
                 f"{args.frames} frames at {args.dpi} dpi", "use fewer frames or a lower --dpi")
    plotting.animation_format(args.out)
    result = load_result(args.result)
    movie = plotting.animate(result, args.out, frames=args.frames, fps=args.fps, dpi=args.dpi)
    plotting.close(movie.figure)
    print(f"animation   {args.out} ({movie.n_frames} frames)")
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    """Export a result file for other software: CSV, GeoJSON, KML or a QGroundControl plan."""
    result = load_result(args.result)
    origin = None if args.origin is None else exports.Origin.parse(args.origin)
    start = exports.DEFAULT_START
    if args.start_time is not None:
        try:
            start = datetime.fromisoformat(args.start_time.replace("Z", "+00:00"))
        except ValueError:
            raise UsageError(f"--start-time must be ISO 8601 (2025-06-01T12:00:00Z), got "
                             f"{args.start_time!r}") from None
        if start.tzinfo is None:
            start = start.replace(tzinfo=UTC)
    if not 0 <= args.max_loss < 1:
        raise UsageError(f"--max-loss must be in [0, 1), got {args.max_loss}")
    out = args.out or str(exports.default_export_path(args.result, args.format))
    report = exports.export_result(result, args.format, out, origin=origin,
                                   max_loss=args.max_loss, start_time=start,
                                   firmware=args.firmware)
    print(f"{'export':<11} {report.summary()}")
    if args.format in ("geojson", "kml") and origin is None:
        print(f"{'note':<11} origin 0, 0 (the default): give --origin LAT,LON for the real "
              "place of the scenario's (0, 0)")
    if report.simplification is not None:
        simple = report.simplification
        sc = result.scenario
        print(f"{'mission':<11} {units.format_throughput(sc, simple.throughput_after)} as "
              f"flown against {units.format_throughput(sc, simple.throughput_before)} "
              f"(loss {100 * simple.loss:.4f} %, allowed {100 * simple.max_loss:g} %)")
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run or resume a parameter sweep (``--status``, ``--export`` report on it).

    Exit 0 when every pair of the sweep is stored as a success, 1 when some failed or the
    run was interrupted; a bad sweep file, store or argument exits 2.
    """
    from uavap import sweeps  # sqlite3, multiprocessing, tqdm: loaded for sweeps only

    try:
        spec = sweeps.load_sweep(args.sweep)
        path = (Path(args.store) if args.store is not None
                else sweeps.default_store_path(args.sweep))
        if args.workers is not None and args.workers < 1:
            raise UsageError(f"--workers must be >= 1, got {args.workers}")
        if args.status or args.export:
            return _sweep_status_export(spec, path, args.status, args.export)
        return _sweep_run(spec, path, args)
    except SweepError as err:
        raise UsageError(str(err)) from None


def _sweep_status_export(spec: sweeps.SweepSpec, path: Path, status: bool,
                         export_path: str | None) -> int:
    """``uavap sweep --status`` / ``--export``: read the store only."""
    from uavap import sweeps  # sqlite3, multiprocessing, tqdm: loaded for sweeps only

    if not path.exists():
        if export_path:
            raise SweepError(f"{path}: no such sweep store (run the sweep first)")
        with sweeps.SweepStore(path, memory=True) as empty:
            print(sweeps.status_table(spec, empty))
        return EXIT_OK
    with sweeps.SweepStore(path, readonly=True) as store:
        if status:
            print(sweeps.status_table(spec, store))
        if export_path:
            n = sweeps.export(spec, store, export_path)
            print(f"exported {n} results to {export_path}")
            expected = len(sweeps.plan_sweep(spec, store).expected)
            if n < expected:
                damaged = f", {len(store.damaged)} of them damaged" if store.damaged else ""
                print(f"{expected - n} of the sweep's {expected} results are missing (not "
                      f"solved yet{damaged}); run the sweep to complete it", file=sys.stderr)
    return EXIT_OK


def _sweep_run(spec: sweeps.SweepSpec, path: Path, args: argparse.Namespace) -> int:
    """``uavap sweep``: run or resume the sweep on its store (one runner per store)."""
    from uavap import sweeps  # sqlite3, multiprocessing, tqdm: loaded for sweeps only

    with sweeps.store_lock(path), sweeps.SweepStore(path) as store:
        if args.prune:
            stale = sweeps.plan_sweep(spec, store).stale
            print(f"pruned {store.delete(stale)} stale results")
        report = sweeps.run_sweep(spec, store, workers=args.workers, scheduler=args.scheduler,
                                  retry_failed=args.retry_failed, progress=not args.quiet,
                                  stream=sys.stderr)
    rate = report.solved / report.wall_time_s if report.wall_time_s > 0 else 0.0
    print(f"sweep {spec.name}: {report.total} results: {report.solved} solved now, "
          f"{report.skipped} already stored, {report.failed} failed (store {path})")
    if report.solved:
        print(f"wall time {report.wall_time_s:.1f} s ({rate:.1f} results/s)")
    for line in sweeps.stale_lines(report.stale_keys, ()):
        print(line)
    if report.lost:
        print(f"{report.lost} results were lost with failed tasks; re-run to retry them")
    if report.interrupted:
        why = f"stopped: {report.aborted}" if report.aborted else "interrupted"
        print(f"{why}; committed results are kept; re-run to resume", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_FAILURE if report.failed or report.lost else EXIT_OK


def cmd_sweep_plot(args: argparse.Namespace) -> int:
    """Plot throughput and gap of a sweep store against one swept parameter.

    Per method, the mean over the rows sharing a value of ``--x`` with its 95 % interval
    (:func:`uavap.sweeps.summarise`); the gap panel only when the store has gaps.
    """
    from uavap import plotting, sweeps

    try:
        with sweeps.SweepStore(args.store, readonly=True) as store:
            records = sweeps.summary_records(store, args.x)
    except SweepError as err:
        raise UsageError(str(err)) from None
    x = args.x
    # Physical units with a bandwidth: throughput in bits.
    y = "throughput_bits" if all("throughput_bits" in r for r in records) else "throughput"
    has_gap = any(r["gap"] is not None for r in records)
    fig, axes = plotting.new_figure(1, 2 if has_gap else 1,
                                    figsize=(10.0 if has_gap else 5.5, 4.0))
    axes = np.atleast_1d(axes)
    plotting.plot_sweep(sweeps.summarise(records, x, y), x, y=y, ax=axes[0])
    if has_gap:
        plotting.plot_sweep(sweeps.summarise(records, x, "gap"), x, y="gap", ax=axes[1])
    store_path = Path(args.store)
    target = (Path(args.out) if args.out is not None
              else _beside(store_path, f"-{x}.png"))
    plotting.save_figure(fig, target)
    plotting.close(fig)
    print(f"figure {target}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = argparse.ArgumentParser(
        prog="uavap", description="Throughput-optimal trajectories for a UAV access point."
    )
    parser.add_argument("--version", action="version", version=f"uavap {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "solve", help="solve a scenario file", epilog=_EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Solve a scenario file and print a summary: the verdict (what is known\n"
                    "about the plan), the status, the throughput, the upper bound and the gap.\n"
                    "A method flag given to a method that does not take it exits with 2.")
    p.add_argument("scenario", help="scenario file (.toml or .json; 'uavap new' writes one)")
    p.add_argument("--method", default=DEFAULT_METHOD, choices=methods(),
                   help=f"solution method (default {DEFAULT_METHOD})")
    p.add_argument("--horizon", type=float, metavar="T",
                   help="override the scenario's horizon T [every method; default: the file's]")
    p.add_argument("--objective", choices=objective_kinds(), metavar="KIND",
                   help="override the scenario's [objective] kind: "
                        f"{', '.join(objective_kinds())} [every method that can solve it; "
                        "default: the file's, else weighted_sum]")
    p.add_argument("--intervals", type=int, metavar="N", help=_flag_help("intervals"))
    p.add_argument("--init", metavar="INIT", help=_flag_help("init"))
    p.add_argument("--grid-step", dest="grid_step", type=float, metavar="G",
                   help=_flag_help("grid_step"))
    p.add_argument("--stencil", type=_stencil, metavar="S", help=_flag_help("stencil"))
    p.add_argument("--out", metavar="JSON",
                   help="write the result JSON here, atomically (default: not written)")
    p.add_argument("--plot", metavar="FIG",
                   help="write a trajectory figure here, PNG, SVG or PDF by the suffix "
                        "(default: not drawn)")
    p.add_argument("--json", action="store_true",
                   help="print the result JSON instead of the summary")
    p.add_argument("--certify", type=float, metavar="TOL",
                   help="after the method, refine the relaxed-lattice bound (and re-start the "
                        "NLP where it points) until the gap is <= TOL, e.g. 0.002 [additive "
                        "objectives; default: off]; prints a 'certify' line: met or not")
    p.add_argument("--time-limit", dest="time_limit", type=float, metavar="S",
                   help="seconds for the whole solve with --certify (default 60)")
    p.set_defaults(handler=cmd_solve)

    p = sub.add_parser("new", help="write a commented scenario file to start from")
    p.add_argument("file", help="the TOML file to write (e.g. my-scenario.toml)")
    p.add_argument("--users", type=int, default=5,
                   help="number of users K >= 1 (default 5: the paper's setting)")
    p.add_argument("--units", choices=UNITS, default="normalised",
                   help="normalised (default; lengths in h, times in h/V); si is not "
                        "supported yet and exits with 2")
    p.add_argument("--force", action="store_true", help="replace an existing file")
    p.set_defaults(handler=cmd_new)

    p = sub.add_parser("optimum", help="static optimum x*, C* and all local maxima of C")
    p.add_argument("scenario")
    p.add_argument("--objective", choices=("weighted_sum", "max_min"), default="weighted_sum",
                   help="max_min: the large-T time sharing (hover points and time fractions; "
                        "shares from the file's objective)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=cmd_optimum)

    p = sub.add_parser("power-model", help="the propulsion power model of a scenario: P0, "
                       "Pi, hover power, speeds of minimum power and maximum range")
    p.add_argument("scenario", help="scenario file with a [uav.propulsion] table")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.add_argument("--plot", metavar="FIG", help="write a figure of P(v) and P(v)/v here")
    p.set_defaults(handler=cmd_power_model)

    p = sub.add_parser("validate", help="check a scenario file")
    p.add_argument("scenario")
    p.set_defaults(handler=cmd_validate)

    p = sub.add_parser("check", help="check a result file against the optimality conditions")
    p.add_argument("result", help="result JSON written by 'uavap solve --out'")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(handler=cmd_check)

    p = sub.add_parser("reproduce", help="reproduce the paper: Figs. 3-6, large-T checks, summary")
    p.add_argument("--out", default="uavap-out", help="output folder (default uavap-out)")
    p.add_argument("--quick", action="store_true", help="coarse grids, small figures (tests)")
    p.add_argument("--scenario", help="scenario file (default: the packaged default scenario)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=cmd_reproduce)

    p = sub.add_parser("plot", help="draw a figure of a result file")
    p.add_argument("result", help="result JSON (uavap solve --out, uavap reproduce)")
    p.add_argument("--kind", choices=_PLOT_KINDS, default="trajectory",
                   help="trajectory on the rate map (default), speed, per-user rates, or "
                        "power and cumulative energy (needs [uav.propulsion])")
    p.add_argument("--out", help="figure file (default RESULT-KIND.png next to the result)")
    p.set_defaults(handler=cmd_plot)

    p = sub.add_parser("animate", help="animated GIF of a result file's flight")
    p.add_argument("result", help="result JSON")
    p.add_argument("--out", required=True, help="GIF to write (atomically)")
    p.add_argument("--frames", type=int, default=60, help="number of frames (default 60)")
    p.add_argument("--fps", type=int, default=12, help="frames per second (default 12)")
    p.add_argument("--dpi", type=int, default=72, help="frame resolution (default 72)")
    p.set_defaults(handler=cmd_animate)

    p = sub.add_parser("export", help="export a result: csv, geojson, kml or a QGroundControl "
                                      "plan (qgc-plan)")
    p.add_argument("result", help="result JSON (uavap solve --out)")
    p.add_argument("--format", required=True, choices=exports.EXPORT_FORMATS,
                   help="csv (table per waypoint), geojson / kml (time-stamped path), "
                        "qgc-plan (QGroundControl mission for PX4 / ArduPilot)")
    p.add_argument("--origin", metavar="LAT,LON",
                   help="LAT,LON[,HEIGHT] of the scenario's (0, 0) (x east, y north; "
                        "required for qgc-plan, default 0,0)")
    p.add_argument("--out", metavar="FILE",
                   help="file to write (default RESULT.csv/.geojson/.kml/.plan)")
    p.add_argument("--max-loss", dest="max_loss", type=float, metavar="FRACTION",
                   default=exports.DEFAULT_MAX_LOSS,
                   help="qgc-plan: largest throughput loss of the simplified mission, as a "
                        "fraction (default 0.001 = 0.1 %%)")
    p.add_argument("--start-time", dest="start_time", metavar="ISO",
                   help="ISO 8601 instant of t = 0 for the time stamps (default "
                        "1970-01-01T00:00:00Z)")
    p.add_argument("--firmware", choices=tuple(exports.FIRMWARE_TYPES), default="px4",
                   help="qgc-plan: firmwareType of the plan (default px4)")
    p.set_defaults(handler=cmd_export)

    p = sub.add_parser("sweep", help="run or resume a parameter sweep / Monte Carlo study")
    p.add_argument("sweep", help="sweep file (.toml or .json, see docs/sweeps.md)")
    p.add_argument("--store", help="SQLite result store (default: SWEEP.sqlite in the current "
                        "directory)")
    p.add_argument("--workers", type=int, help="local worker processes (default: every core)")
    p.add_argument("--scheduler", help="run on a Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--status", action="store_true", help="print done / failed / remaining")
    p.add_argument("--export", help="write the results to CSV or PARQUET (by suffix)")
    p.add_argument("--retry-failed", dest="retry_failed", action="store_true",
                   help="re-solve the pairs stored as failures")
    p.add_argument("--prune", action="store_true",
                   help="delete stored results that no longer belong to the sweep")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p.set_defaults(handler=cmd_sweep)

    p = sub.add_parser("sweep-plot", help="plot a sweep store against one parameter")
    p.add_argument("store", help="SQLite store written by 'uavap sweep'")
    p.add_argument("--x", default="horizon", help="parameter on the x axis (default horizon)")
    p.add_argument("--out", help="figure file (default: STORE-X.png next to the store)")
    p.set_defaults(handler=cmd_sweep_plot)
    # --debug before or after the subcommand: the traceback of an error, not only its line.
    parser.add_argument("--debug", action="store_true",
                        help="print the traceback of an error (for bug reports)")
    for subparser in sub.choices.values():
        subparser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                               help="print the traceback of an error (for bug reports)")
    return parser


def _one_line(text: str, limit: int = 2000) -> str:
    """``text`` on one line (line breaks become ``"; "``), at most ``limit`` characters."""
    line = "; ".join(part.strip() for part in str(text).splitlines() if part.strip())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _os_error_text(err: OSError) -> str:
    """An OSError as ``FILE: REASON`` (the file it concerns and the system's words)."""
    reason = err.strerror or str(err) or type(err).__name__
    if err.filename is not None:
        return f"{err.filename}: {reason}"
    return reason


def _error(command: str, text: str) -> None:
    print(f"uavap {command}: error: {_one_line(text)}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code instead of exiting.

    Every failure is one line on stderr: bad input (files, paths, numbers, sizes, a full
    disk, exhausted memory) exits 2 naming what is wrong; Ctrl-C exits 1; an unexpected
    internal error exits 1 with "run with --debug for the traceback" (``--debug`` prints it).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits on --help/--version and on usage errors
        return int(exc.code or 0) if isinstance(exc.code, int) else EXIT_BAD_INPUT
    handler: Callable[[argparse.Namespace], int] = args.handler
    debug = bool(getattr(args, "debug", False))
    command = args.command
    try:
        with warnings.catch_warnings():
            if not debug:  # CVXPY's accuracy notes: the result's status already says so
                warnings.filterwarnings("ignore", "Solution may be inaccurate", UserWarning)
            return handler(args)
    except (UavapError, UsageError) as err:
        if debug:
            traceback.print_exc()
        _error(command, str(err))
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # stdout closed early (``uavap ... | head``): stop quietly
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAILURE
    except OSError as err:  # a file or folder the user named, or the disk
        if debug:
            traceback.print_exc()
        _error(command, _os_error_text(err))
        return EXIT_BAD_INPUT
    except MemoryError:
        if debug:
            traceback.print_exc()
        _error(command, "out of memory; make the problem smaller (fewer intervals or users, a "
                        "coarser grid step, fewer cases)")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"uavap {command}: interrupted", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as err:
        if debug:
            traceback.print_exc()
        print(f"uavap {command}: internal error: {_one_line(f'{type(err).__name__}: {err}')} "
              "(run with --debug for the traceback)", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
