"""The options of ``method="nlp"`` (:class:`NlpOptions`) and how uavap talks to IPOPT.

IPOPT's return status as uavap's status words, the options uavap reserves, the warm-start
options of the multilevel solves, the check of a user's extra IPOPT option (a one-variable
probe NLP), and the Ctrl-C and stdout guards around a solve. See :mod:`uavap.solvers.nlp`.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca

from uavap.errors import ValidationError
from uavap.model.trajectory import Trajectory
from uavap.result import (
    ERROR,
    INFEASIBLE,
    MAX_ITERATIONS,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    Result,
)
from uavap.solvers._checks import check_bool, check_int, check_passthrough, check_positive
from uavap.solvers.transcription import (
    check_init,
)

#: IPOPT return_status -> uavap status word.
IPOPT_STATUS = {
    "Solve_Succeeded": OPTIMAL,
    "Solved_To_Acceptable_Level": OPTIMAL_INACCURATE,
    "Maximum_Iterations_Exceeded": MAX_ITERATIONS,
    # ``ipopt_options={"max_wall_time": S}`` (certify's NLP re-starts) or max_cpu_time: a
    # limit like the iteration limit (the last iterate, not converged).
    "Maximum_WallTime_Exceeded": MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": MAX_ITERATIONS,
    "Infeasible_Problem_Detected": INFEASIBLE,
}

#: Options uavap sets itself; ``ipopt_options`` may not override them.
_RESERVED_IPOPT = frozenset(
    {"linear_solver", "hessian_approximation", "bound_relax_factor", "max_iter", "tol",
     "print_level"}
)

#: Multilevel solves (see :class:`DirectSolver`): each grid this many times coarser than
#: the next, none coarser than ``MULTILEVEL_MIN`` intervals.
MULTILEVEL_FACTOR = 4
MULTILEVEL_MIN = 120

#: IPOPT options of the warm-started finer levels: start from the given primal-dual point
#: with a barrier parameter near the end of the barrier path (the point is within
#: O(coarse delta^2) of the optimum) and keep it where it is.
WARM_START_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-9,
    "warm_start_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
}


#: Held while CasADi expressions and solvers are built: CasADi's symbolic objects share
#: reference-counted nodes that are not safe to create from two threads at once (``auto``
#: builds one NLP per worker thread; a benchmark run once crashed inside CasADi). Solves
#: run side by side; only the builds (a few hundredths of a second each) wait.
CASADI_BUILD_LOCK = threading.RLock()


@contextlib.contextmanager
def _interrupts() -> Iterator[Any]:
    """Note Ctrl-C (SIGINT) during a block; yields a function that says whether it came.

    IPOPT runs inside CasADi, which catches the KeyboardInterrupt raised by Python's
    handler and reports a failed solve (``NonIpopt_Exception_Thrown``); callers that loop
    over solves (``auto``'s seeds) would go on. The block's caller re-raises instead.
    Outside the main thread, or where SIGINT is ignored (pool workers), nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    previous = signal.getsignal(signal.SIGINT)
    if not callable(previous):  # SIG_IGN or SIG_DFL: leave it alone
        yield lambda: False
        return
    hits: list[bool] = []

    def handler(signum: int, frame: Any) -> None:
        hits.append(True)
        previous(signum, frame)

    signal.signal(signal.SIGINT, handler)
    try:
        yield lambda: bool(hits)
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _captured_stdout() -> Iterator[list[str]]:
    """Capture what IPOPT prints (its option messages) instead of letting it reach stdout.

    CasADi sends its output to Python's ``sys.stdout``; anything printed by C code goes to
    file descriptor 1. Both are redirected for the block; the lines go into the yielded list.
    """
    lines: list[str] = []
    text = io.StringIO()
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no file descriptor 1 at all
        saved = None
    with tempfile.TemporaryFile() as sink, contextlib.redirect_stdout(text):
        if saved is not None:
            os.dup2(sink.fileno(), 1)
        try:
            yield lines
        finally:
            with contextlib.suppress(Exception):
                ctypes.CDLL(None).fflush(None)
            if saved is not None:
                os.dup2(saved, 1)
                os.close(saved)
        sink.seek(0)
        lines.extend(sink.read().decode("utf-8", "replace").splitlines())
    lines.extend(text.getvalue().splitlines())


def _check_ipopt_option(key: str, value: Any) -> None:
    """Refuse an IPOPT option IPOPT does not know or whose value it refuses.

    IPOPT checks options when the solver is created, so a one-variable NLP is built with
    the option alone (a few milliseconds); its complaint becomes the ValidationError.
    """
    with CASADI_BUILD_LOCK, _captured_stdout() as printed:
        x = ca.SX.sym("x")
        try:
            ca.nlpsol("uavap_option_probe", "ipopt", {"x": x, "f": x * x},
                      {"ipopt": {key: value, "print_level": 0, "sb": "yes"},
                       "print_time": False})
            problem = None
        except (RuntimeError, NotImplementedError, TypeError) as err:
            problem = str(err)
    if problem is None:
        return
    if "No such IPOPT option" in problem:
        raise ValidationError(f"ipopt_options.{key}", "is not an IPOPT option (see IPOPT's "
                              "option reference)", key)
    if "type mismatch" in problem or "is_" in problem:
        raise ValidationError(f"ipopt_options.{key}", "has the wrong type for this IPOPT "
                              "option", value)
    detail = next((line.strip() for line in printed if "not a valid setting" in line), "")
    raise ValidationError(f"ipopt_options.{key}", "is not a valid setting"
                          + (f" ({detail})" if detail else " for this IPOPT option"), value)


def _status_word(ipopt_status: str) -> str:
    return IPOPT_STATUS.get(ipopt_status, ERROR)


@dataclass(frozen=True)
class NlpOptions:
    """Options of ``method="nlp"``.

    Attributes
    ----------
    n_intervals : int or None
        Number N >= 2 of uniform time intervals; default ``default_n_intervals(scenario)``
        (smallest N with ``V T / N <= h / 10``, within [20, 5000]).
    init : {"straight", "flyhover"} or Trajectory or Result
        Initial guess. A trajectory (or a Result's trajectory) is rescaled in time to the
        horizon, resampled onto the N-grid (:meth:`Trajectory.resample`), pinned to start
        and end and projected to feasibility if needed.
    max_iter : int or None
        IPOPT iteration limit (>= 0) of each run; default (None) 3000, or
        :data:`FAIR_MAX_ITER` for an objective that is not additive over time (max-min,
        proportional fairness, capped sum, min_time's trials) without energy: such a solve
        that has not converged by then rarely does (see :data:`FAIR_MAX_ITER`), and the
        answer is still a feasible plan with the status ``max_iterations``.
    tol : float
        IPOPT's convergence tolerance ``tol`` (> 0) on the scaled NLP (see module docstring).
    verbose : bool
        Print IPOPT's iteration log.
    ipopt_options : mapping or None
        Extra IPOPT options (e.g. ``{"mu_strategy": "adaptive"}``). The linear solver
        (MUMPS), the exact Hessian, ``bound_relax_factor``, ``max_iter``, ``tol`` and
        ``print_level`` are set by uavap and may not appear here. They apply to every
        level; the warm-start options of the finer levels override them there.
    multilevel : bool
        Solve on coarser grids first (nested iteration, see :class:`DirectSolver`) when
        N >= ``MULTILEVEL_FACTOR * MULTILEVEL_MIN`` (480). ``max_iter`` and ``tol`` apply
        to each level.
    threads : int or None
        CPU threads that evaluate the rate function over the waypoints (CasADi's
        ``map(n, "thread", threads)``; the answer is the same). Default (None): the
        environment variable ``UAVAP_THREADS``, else the cores this process may use (at most
        4); NLPs with ``K (2N + 1)`` below :data:`THREADS_MIN_SIZE` stay on one thread, where
        starting threads costs more than it saves. Sweep workers run with one thread.
    """

    n_intervals: int | None = None
    init: str | Trajectory | Result = "flyhover"
    max_iter: int | None = None
    tol: float = 1e-9
    verbose: bool = False
    ipopt_options: Mapping[str, Any] | None = field(default=None, compare=False)
    multilevel: bool = True
    threads: int | None = None

    def __post_init__(self) -> None:
        n = check_int(self.n_intervals, "n_intervals", 2, allow_none=True)
        object.__setattr__(self, "n_intervals", n)
        check_init(self.init, "init")
        object.__setattr__(self, "max_iter", check_int(self.max_iter, "max_iter", 0,
                                                       allow_none=True))
        object.__setattr__(self, "tol", check_positive(self.tol, "tol"))
        object.__setattr__(self, "verbose", check_bool(self.verbose, "verbose"))
        extra = check_passthrough(self.ipopt_options, "ipopt_options", _RESERVED_IPOPT)
        for key, value in (extra or {}).items():
            _check_ipopt_option(key, value)
        object.__setattr__(self, "ipopt_options", extra)
        object.__setattr__(self, "multilevel", check_bool(self.multilevel, "multilevel"))
        threads = check_int(self.threads, "threads", 1, allow_none=True)
        if threads is not None and threads > MAX_THREADS:
            raise ValidationError("threads", f"must be an integer in [1, {MAX_THREADS}]",
                                  threads)
        object.__setattr__(self, "threads", threads)


#: IPOPT's iteration limit by default (:attr:`NlpOptions.max_iter`).
DEFAULT_MAX_ITER = 3000

#: The default limit for an objective that is not additive (its epigraph or lifted form).
#: On the 30 random cases of benchmarks/quality.py, max-min solves that converged took
#: 24-176 iterations; from poor starts (the sum-rate fly-hover tour on 39 users, or any
#: start on 49 users flown on a grid of 0.8 altitudes per step) IPOPT took giant steps
#: along directions without curvature (waypoints that serve no binding user), then crawled
#: through 3000 iterations at 0.1 s each (5 min) without converging.
FAIR_MAX_ITER = 400

#: Most evaluation threads, and the smallest NLP (K (2N + 1)) that uses more than one.
MAX_THREADS = 64
THREADS_MIN_SIZE = 4000
