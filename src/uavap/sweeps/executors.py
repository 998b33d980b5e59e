"""Where a sweep runs: a local process pool or the executor of a running Dask cluster.

:func:`open_executor` yields a :class:`concurrent.futures.Executor` and its number of
slots. The local pool uses ``forkserver`` (uavap preloaded) and workers that ignore Ctrl-C
and exit when their parent vanishes (within milliseconds on Linux); on an error or Ctrl-C
its workers are terminated rather than waited for. Dask (``uavap[sweep]``) is imported only
for a scheduler address.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from uavap.errors import SweepError


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def configure_dask() -> None:
    """Import distributed and stop nannies from setting ``MALLOC_TRIM_THRESHOLD_``.

    Dask's default ``distributed.nanny.pre-spawn-environ`` sets it to 65536 for every
    worker, which disables glibc's dynamic mmap threshold and slows CasADi by 25-35 %.
    This affects workers spawned by this process (e.g. a ``LocalCluster``); workers of a
    running cluster keep the environment they were started with (see ``docs/sweeps.md``).
    """
    import dask
    import distributed  # noqa: F401  (registers distributed's config defaults)

    dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None})
    # A nanny started earlier in this process leaks the variable into os.environ.
    if os.environ.get("MALLOC_TRIM_THRESHOLD_") == "65536":
        del os.environ["MALLOC_TRIM_THRESHOLD_"]


# --------------------------------------------------------------------------- in the workers


def _parent_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - pid reused by another user's process
        return False
    return True


def _watch_parent(pid: int, period: float) -> None:
    while True:
        time.sleep(period)
        if not _parent_alive(pid):
            os._exit(1)


def _die_with_parent() -> None:
    """Linux: ask the kernel to SIGKILL this process when its parent process ends.

    A pool worker's parent is the forkserver, which exits as soon as the process that owns
    the pool is gone (its pipe closes), so the workers go within milliseconds, even while
    they run a long solve that holds the GIL (where a watching thread cannot run).
    """
    if not sys.platform.startswith("linux"):  # pragma: no cover
        return
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))


_PR_SET_PDEATHSIG = 1


def _worker_init(parent: int | None = None, period: float = 0.2) -> None:
    """Pool worker set-up: Ctrl-C goes to the parent only; exit when the parent is gone.

    A parent killed with SIGKILL cannot shut its pool down, and a pool worker waiting for
    work would wait for ever. On Linux the kernel kills the worker when its parent (the
    forkserver, which follows the pool's owner) ends (:func:`_die_with_parent`); elsewhere,
    and as a fallback, a daemon thread checks every ``period`` seconds that ``parent`` still
    exists and ends the worker otherwise.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent is not None:
        _die_with_parent()
        threading.Thread(target=_watch_parent, args=(parent, period), daemon=True,
                         name="uavap-parent-watch").start()


def _ready(_: int) -> int:
    """A no-op task: the worker is up."""
    return os.getpid()


def _worker_trim_threshold() -> str | None:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


# --------------------------------------------------------------------------- the local pool


class _RecordingContext:
    """A multiprocessing context that records the processes it creates.

    :class:`~concurrent.futures.ProcessPoolExecutor` launches its workers through its
    ``mp_context``; through this wrapper the pool's owner knows its workers and can
    terminate them without reaching into the executor.
    """

    def __init__(self, context: Any) -> None:
        self._context = context
        self.processes: list[Any] = []

    def Process(self, *args: Any, **kwargs: Any) -> Any:
        """A process of the wrapped context (named as in the context API), recorded."""
        process = self._context.Process(*args, **kwargs)
        self.processes.append(process)
        return process

    def __getattr__(self, name: str) -> Any:
        return getattr(self._context, name)


def _terminate(pool: cf.ProcessPoolExecutor, processes: list[Any]) -> None:
    """Shut ``pool`` down now: cancel what is queued, terminate its worker ``processes``."""
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            if process.is_alive():
                process.terminate()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(5)


@contextlib.contextmanager
def _process_pool(workers: int | None) -> Iterator[tuple[cf.ProcessPoolExecutor, int]]:
    """A started local process pool of ``workers`` (default: every core) and its size."""
    n = workers or default_workers()
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() \
        else "spawn"
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        context.set_forkserver_preload(["uavap.sweeps", "uavap.solvers"])
    recorder = _RecordingContext(context)
    pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=recorder,  # type: ignore[arg-type]
                                  initializer=_worker_init, initargs=(os.getpid(),))
    try:
        # Start the workers now (forkserver start-up and imports), not inside the first
        # batches: start-up is a one-time cost, reported apart from the per-case cost.
        list(pool.map(_ready, range(n)))
        yield pool, n
    except BaseException:
        _terminate(pool, recorder.processes)  # Ctrl-C or an error: do not wait for batches
        raise
    else:
        pool.shutdown(wait=True)


# --------------------------------------------------------------------------- Dask


@contextlib.contextmanager
def _dask_executor(scheduler: str,
                   log: Callable[[str], None] | None) -> Iterator[tuple[Any, int]]:
    """The executor of the Dask cluster at ``scheduler`` and its number of threads."""
    try:
        configure_dask()
        from distributed import Client
    except ImportError:
        raise SweepError("--scheduler needs dask.distributed: pip install 'uavap[sweep]'") \
            from None
    try:
        client = Client(scheduler, timeout=30)
    except OSError as err:
        raise SweepError(f"cannot connect to the Dask scheduler {scheduler}: {err}") from None
    try:
        info = client.scheduler_info(n_workers=-1)["workers"]
        slots = max(1, sum(int(w.get("nthreads", 1)) for w in info.values()))
        trims = {v for v in client.run(_worker_trim_threshold).values() if v is not None}
        if trims and log is not None:
            log(f"warning: Dask workers run with MALLOC_TRIM_THRESHOLD_={', '.join(trims)}, "
                "which slows CasADi by 25-35 %; start the workers with "
                "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_ set to null "
                "(see docs/sweeps.md)")
        yield client.get_executor(pure=False), slots
    finally:
        client.close()


@contextlib.contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None,
                  log: Callable[[str], None] | None = None) -> Iterator[tuple[Any, int]]:
    """Yield ``(executor, slots)``: a process pool, or a Dask cluster's executor.

    Parameters
    ----------
    workers : int, optional
        Pool size (default: every core). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    log : callable, optional
        Receives warnings (e.g. workers started with ``MALLOC_TRIM_THRESHOLD_``).

    Raises
    ------
    SweepError
        Without dask.distributed for a ``scheduler``, or when it cannot be reached.
    """
    with (_process_pool(workers) if scheduler is None
          else _dask_executor(scheduler, log)) as (executor, slots):
        yield executor, slots
