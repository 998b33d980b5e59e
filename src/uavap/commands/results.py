"""Commands on a result file: ``check``, ``plot``, ``animate``, ``export``."""

from __future__ import annotations

import argparse
import json
from datetime import UTC, datetime

from uavap.commands.common import EXIT_FAILURE, EXIT_OK, UsageError, _beside
from uavap.io import exports
from uavap.io.results import load_result
from uavap.model import units
from uavap.model.limits import check_memory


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


_PLOT_KINDS = ("trajectory", "speed", "rates", "power")
MAX_FRAMES = 10_000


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
