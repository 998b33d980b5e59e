"""``uavap sweep`` and ``uavap sweep-plot``: run, resume, report on and plot a sweep store."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from uavap.commands.common import EXIT_FAILURE, EXIT_OK, UsageError, _beside
from uavap.errors import SweepError

if TYPE_CHECKING:  # the sweep subsystem loads when a sweep subcommand runs
    from uavap import sweeps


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
