"""The ``uavap`` command line: a thin layer over the library, one function per subcommand.

This module builds the parser, dispatches to the subcommands (:mod:`uavap.commands`) and
turns every error into one line on stderr. Exit codes: 0 success, 1 solver failure (a
non-success status), 2 bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence

from uavap import __version__
from uavap.commands.common import EXIT_BAD_INPUT, EXIT_FAILURE, UsageError
from uavap.commands.reproduce import cmd_reproduce
from uavap.commands.results import _PLOT_KINDS, cmd_animate, cmd_check, cmd_export, cmd_plot
from uavap.commands.scenario import cmd_new, cmd_optimum, cmd_power_model, cmd_validate
from uavap.commands.solve import _flag_help, _stencil, cmd_solve
from uavap.commands.sweep import cmd_sweep, cmd_sweep_plot
from uavap.errors import UavapError
from uavap.io import exports
from uavap.io.template import UNITS
from uavap.model.objective import objective_kinds
from uavap.solvers import DEFAULT_METHOD, methods

_EXIT_CODES = """exit codes:
  0  success (the method succeeded and the plan is feasible)
  1  the method did not succeed (the result is still printed and written)
  2  bad input: a missing or invalid file, field or flag (one line on stderr)"""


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
