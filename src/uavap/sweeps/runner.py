"""The runner: solve what a sweep's store lacks, committing each task's results as they come.

:func:`run_sweep` plans the run (:mod:`uavap.sweeps.plan`), submits batches of units to an
executor (:mod:`uavap.sweeps.executors`), writes every finished batch to the store in one
transaction and reports progress (:class:`Progress`) and the outcome (:class:`SweepReport`).
Only this (parent) process writes to the store.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math
import sys
import time
from collections.abc import Callable, Mapping
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, TextIO

from tqdm import tqdm

from uavap.errors import SweepError
from uavap.sweeps.cases import Case, canonical_json
from uavap.sweeps.executors import default_workers, open_executor
from uavap.sweeps.plan import next_batch, plan_sweep, work_units
from uavap.sweeps.spec import SweepSpec
from uavap.sweeps.store import SweepStore
from uavap.sweeps.worker import run_batch

# --------------------------------------------------------------------------- progress


class Progress:
    """A tqdm bar with rate and ETA on a terminal, periodic plain lines otherwise."""

    def __init__(self, total: int, *, stream: TextIO | None = None, interval: float = 10.0,
                 enabled: bool = True) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream if stream is not None else sys.stderr
        self.interval = interval
        self.enabled = enabled
        self.started = time.perf_counter()
        self.last = self.started
        self.bar: Any = None
        if enabled and total and getattr(self.stream, "isatty", lambda: False)():
            self.bar = tqdm(total=total, unit="case", file=self.stream, dynamic_ncols=True,
                            smoothing=0.1)

    def update(self, n: int, failed: int = 0) -> None:
        """Count ``n`` more finished pairs (``failed`` of them not a success)."""
        self.done += n
        self.failed += failed
        if self.bar is not None:
            self.bar.update(n)
            if self.failed:
                self.bar.set_postfix(failed=self.failed)
            return
        now = time.perf_counter()
        if self.enabled and (now - self.last >= self.interval or self.done == self.total):
            self.last = now
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def line(self) -> str:
        """``done/total (pct), failed, rate, ETA`` as one plain line."""
        elapsed = time.perf_counter() - self.started
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        pct = 100.0 * self.done / self.total if self.total else 100.0
        eta_text = f"{eta:.0f} s" if math.isfinite(eta) else "?"
        return (f"sweep: {self.done}/{self.total} ({pct:.0f} %), {self.failed} failed, "
                f"{rate:.2f} cases/s, elapsed {elapsed:.0f} s, ETA {eta_text}")

    def close(self) -> None:
        """Close the bar."""
        if self.bar is not None:
            self.bar.close()


def bar_log(stream: TextIO) -> Callable[[str], None]:
    """A logger writing one line to ``stream``."""
    def log(text: str) -> None:
        stream.write(text + "\n")
        stream.flush()

    return log


# --------------------------------------------------------------------------- the runner


@dataclass
class SweepReport:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    total : int
        Pairs in the sweep.
    skipped : int
        Pairs already stored with the current configuration.
    solved : int
        Pairs solved and committed by this run.
    failed : int
        Pairs of the sweep stored as not a success (after this run).
    stale, outdated : int
        See :class:`~uavap.sweeps.plan.SweepPlan`.
    wall_time_s : float
        Wall time of the run, pool start-up included.
    case_time_s : float
        Sum of the per-case solve times (worker side).
    startup_s : float
        Time until the executor was ready.
    interrupted : bool
        Ctrl-C, a worker that died, or a store that could not take more results (a full
        disk): the run stopped early, what was committed is kept (``aborted`` says why).
    aborted : str or None
        Why the run stopped early, when it did not stop for Ctrl-C.
    damaged : int
        Stored rows found damaged (checksum mismatch), deleted and re-solved by this run.
    lost : int
        Pairs of tasks that failed as a whole (not stored; a re-run retries them).
    stale_keys : list
        The stale pairs, sorted.
    """

    total: int
    skipped: int
    solved: int = 0
    failed: int = 0
    stale: int = 0
    outdated: int = 0
    wall_time_s: float = 0.0
    case_time_s: float = 0.0
    startup_s: float = 0.0
    interrupted: bool = False
    aborted: str | None = None
    damaged: int = 0
    lost: int = 0
    stale_keys: list[tuple[str, str]] = field(default_factory=list, repr=False)


class _Aborted(Exception):
    """The store refused a commit: the run stops (what was committed before is kept)."""


def _full_row(row: Mapping[str, Any], case: Case, options: Mapping[str, Any]) -> dict[str, Any]:
    sc = case.scenario
    return {
        **row,
        "params": canonical_json(case.params),
        "scenario": canonical_json(case.scenario_dict),
        "options": canonical_json(options),
        "horizon": sc.horizon, "max_speed": sc.uav.max_speed, "altitude": sc.uav.altitude,
        "path_loss_exponent": sc.channel.path_loss_exponent,
        "noise_power": sc.channel.noise_power, "n_users": sc.n_users,
        "seed": case.seed, "drop_index": case.drop, "success": int(bool(row["success"])),
        "finished_at": time.time(),
    }


def run_sweep(
    spec: SweepSpec,
    store: SweepStore,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    executor: Any = None,
    slots: int | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
    progress_interval: float = 10.0,
) -> SweepReport:
    """Solve every pair of the sweep missing from the store, committing results as they come.

    Parameters
    ----------
    spec : SweepSpec
    store : SweepStore
        Opened for writing; only this (parent) process writes to it.
    workers : int, optional
        Local pool size (default: every core).
    scheduler : str, optional
        A Dask scheduler address; tasks then run on that cluster.
    executor : concurrent.futures.Executor, optional
        Use this executor instead (``slots`` tasks at a time).
    retry_failed : bool
        Re-solve pairs stored as failures.
    progress : bool
        Show a progress bar (terminal) or periodic lines.
    stream : file, optional
        Where progress and notes go (default stderr).

    Returns
    -------
    SweepReport
    """
    out = stream if stream is not None else sys.stderr
    started = time.perf_counter()
    plan = plan_sweep(spec, store, retry_failed=retry_failed)
    store.set_meta("spec", canonical_json({"name": spec.name, "source": spec.source,
                                           "spec": spec.raw}))
    report = SweepReport(total=len(plan.expected), skipped=len(plan.done),
                         stale=len(plan.stale), outdated=len(plan.outdated),
                         stale_keys=sorted(plan.stale))
    if plan.damaged:  # their pairs are in the plan's to-do list: delete, then re-solve
        report.damaged = store.delete_damaged()
        out.write(f"note: {report.damaged} stored results were damaged (checksum mismatch) "
                  "and are re-solved\n")
    units = work_units(spec, plan, store)
    by_id = {c.case_id: c for c in plan.cases}
    options = {m.name: m.options for m in spec.methods}
    n_failed = len(plan.failed)
    if not units:
        report.failed = n_failed
        report.wall_time_s = time.perf_counter() - started
        return report
    # Longest chains first (they bound the makespan); pop() takes from the end.
    queue = sorted(units, key=lambda u: u["cost"])
    bar = Progress(sum(u["cost"] for u in units), stream=out, interval=progress_interval,
                   enabled=progress)
    context = (contextlib.nullcontext((executor, slots or default_workers()))
               if executor is not None else open_executor(workers, scheduler, log=bar_log(out)))
    per_case: float | None = None
    observed = [0.0, 0]
    try:
        with context as (pool, n_slots):
            report.startup_s = time.perf_counter() - started
            cap = 2 * n_slots
            pending: dict[cf.Future, list[dict[str, Any]]] = {}
            try:
                while queue or pending:
                    while queue and len(pending) < cap:
                        batch = next_batch(queue, per_case, spec.batch_seconds, cap)
                        future = pool.submit(run_batch, batch)
                        pending[future] = batch
                    finished, _ = cf.wait(list(pending), timeout=progress_interval,
                                          return_when=cf.FIRST_COMPLETED)
                    for future in finished:
                        batch = pending.pop(future)
                        try:
                            rows = future.result()
                        except BrokenProcessPool:
                            raise
                        except Exception as err:  # e.g. a Dask worker lost for good
                            lost = sum(u["cost"] for u in batch)
                            report.lost += lost
                            bar.update(0)
                            out.write(f"warning: a task of {lost} results failed "
                                      f"({type(err).__name__}: {err}); re-run to retry them\n")
                            continue
                        try:
                            store.add([_full_row(r, by_id[r["case_id"]], options[r["method"]])
                                       for r in rows])
                        except SweepError as err:  # e.g. a full disk: stop, keep the rest
                            report.aborted = str(err)
                            raise _Aborted from None
                        bad = sum(1 for r in rows if not r["success"])
                        n_failed += bad
                        report.solved += len(rows)
                        observed[0] += sum(r["wall_time_s"] or 0.0 for r in rows)
                        observed[1] += len(rows)
                        per_case = observed[0] / observed[1]
                        bar.update(len(rows), bad)
                    if not finished:
                        bar.update(0)
            except BaseException:
                for future in pending:
                    future.cancel()
                raise
    except KeyboardInterrupt:
        report.interrupted = True
    except BrokenProcessPool as err:
        report.interrupted = True
        report.aborted = f"a worker process died ({err or 'killed'})"
    except _Aborted:  # the store could not take the results (a full disk)
        report.interrupted = True
    finally:
        bar.close()
    report.case_time_s = observed[0]
    report.failed = n_failed
    report.wall_time_s = time.perf_counter() - started
    return report
