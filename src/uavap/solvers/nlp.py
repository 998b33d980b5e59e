"""The direct method (paper Sec. V-A, eq. 11): the discretised trajectory as one NLP for IPOPT.

Discretisation
--------------
``[0, T]`` is split into ``N`` intervals of length ``delta = T / N``. The waypoints
``p_0 = start`` and ``p_N = end`` are fixed; ``p_1 .. p_{N-1}`` are the ``2 (N - 1)``
decision variables. Between waypoints the UAV flies straight at constant speed, exactly the
plan :class:`~uavap.model.trajectory.Trajectory` describes, and the speed limit becomes the
``N`` convex constraints, written in the squared, unscaled form

    |p_{i+1} - p_i|^2 <= (V delta)^2,        i = 0, ..., N - 1.

(The scaled form ``|d|^2 / (V delta)^2 <= 1`` was seen to make IPOPT fail at large N.)

Quadrature
----------
The objective is the **composite Simpson rule along each straight segment**: with the
midpoint ``m_i = (p_i + p_{i+1}) / 2``,

    J = sum_i delta / 6 * (C(p_i) + 4 C(m_i) + C(p_{i+1})),

which integrates C along the piecewise-linear path with error O(delta^4) (the paper's
eq. 11a is the left rectangle rule, O(delta)). So the NLP maximises, up to O(delta^4), the
very quantity the evaluator reports, and the evaluator's throughput of the optimum converges
to the continuous optimum at the rate of the path discretisation alone.

Scaling
-------
IPOPT minimises ``f = -J / (delta * C_ref)`` where ``C_ref = sum_k w_k log2(1 + g_k h^-alpha)``
bounds C from above, or, when the rates along the initial guess are below 1 % of that bound,
their mean (:func:`objective_scale`). Each waypoint's share of ``f`` is then O(1) whatever
the horizon, N, the powers or the weights, so IPOPT's absolute tolerances mean the same in
every scenario. ``delta`` does not appear in ``f``, only in the constraint bound
``(V delta)^2``, which is a solve-time input of ``nlpsol``.

Derivatives are exact (CasADi algorithmic differentiation, exact Hessian of the Lagrangian,
block-tridiagonal); the linear solver is IPOPT's bundled MUMPS.

Build once, solve many
----------------------
:class:`DirectSolver` builds the NLP once for the *structure*: user positions and powers,
the number of users, altitude, path-loss exponent, noise, start, end and N. Without a
rebuild one may change the **horizon**, the **maximum speed** (both enter only through the
bound ``(V T / N)^2``) and the **initial guess**; new **user weights** build a new NLP (the
weights are constants of the rate function, see below), kept for the next solve.

How the graph is built
----------------------
The rate of one point is a CasADi SX function with the weights as constants, mapped
(``map(n, "serial")``, or ``"thread"`` on the cores available, :class:`NlpOptions`) over
the interior waypoints and the midpoints, and the NLP is not
expanded: the build costs ~0.02 s at N = 240 and grows slowly with N and K. (Weights as a
parameter vector inside the mapped function made the build ~6x and every IPOPT iteration
~2x slower at K = 50, N = 240; expanding the graph to scalar expressions saved ~35 % per
iteration but cost 0.8 s to build at K = 5, N = 240, paid back only after ~300
iterations.) Built solvers are kept in a small per-process cache keyed by the structure,
the weights, N and the IPOPT options (:func:`clear_solver_cache`), so repeated solves of
one structure (``auto``'s seeds, horizon sweeps, bisections) build once.

Multilevel solves
-----------------
From N = 480 on, a solve runs on grids 4x coarser first (:func:`multilevel_sizes`:
2000 -> 125, 500, 2000): the initial guess goes to the coarsest grid, and each finer grid
starts from the coarser solution resampled in time together with its speed multipliers
(the costate ``2 mu_i (p_{i+1} - p_i)`` does not depend on N, so it is interpolated and
turned back into multipliers, :func:`interpolate_multipliers`), warm-started with a
barrier parameter of 1e-9. Cold starts took 15 IPOPT iterations at N = 240 from the
fly-hover plan and 46 at N = 2000 (the waypoints near the hover arc must slide by ~50
steps, which an interior point method does in many short steps); the warm-started finest
grid takes ~6. Switch it off with ``multilevel=False``.

Feasibility
-----------
IPOPT's default ``bound_relax_factor = 1e-8`` lets ``|d|^2`` exceed ``(V delta)^2`` by
~1e-8 absolute, i.e. a relative speed excess far above the evaluator's 1e-9 at large N;
we set it to 0 (``honor_original_bounds`` only concerns variable bounds, of which there are
none, and is set for safety). IPOPT then ends strictly inside (max speed ratio ~1 - 1e-8 at
N = 2000, a throughput loss ~ T * mu * C_ref ~ 1e-7). Any residual excess (from the slack
equations, or from a non-converged iterate) is removed by a final projection
(:func:`project_to_feasible`): the plan is blended with the straight line at constant speed
by the smallest factor that brings every step within the limit (a factor of ~1e-10 moves
waypoints by ~1e-9); ``stats["projection_blend"]`` records it. The returned plan, success or
not, is therefore always feasible, and it is re-checked by the evaluator (``make_result``).

Failures
--------
A failed solve never raises: the status word says what happened (IPOPT return_status ->
optimal / optimal_inaccurate / max_iterations / infeasible / error) and the trajectory is
IPOPT's last iterate, projected. Should ``nlpsol`` itself raise, or return a non-finite
iterate, the (projected) initial guess is returned with status ``error``.

Multipliers
-----------
``Result.multipliers.speed`` holds the N multipliers ``lambda_i >= 0`` of the constraints
``|p_{i+1} - p_i|^2 <= (V delta)^2`` for *maximising J itself* (unscaled, in bits per
squared length): ``grad J = sum_i lambda_i grad |p_{i+1} - p_i|^2`` at a KKT point.

Other objectives
----------------
An objective that is not additive over time is transcribed through its smooth form
(:class:`~uavap.model.objective.SmoothForm`): every user's Simpson bits (a K-vector of
expressions in the waypoints), the objective's auxiliary (epigraph) variables appended to
the decision vector, its constraints appended to ``g`` (``>= 0``). The objective is divided
by its magnitude at the initial guess, and ``Result.multipliers.objective`` holds the
multipliers of its constraints (for max-min, the weights at which the plan is a
weighted-sum KKT point). The multilevel machinery carries the auxiliary variables and
their multipliers from grid to grid.

Energy
------
With a propulsion model and an ``energy_budget`` or an energy objective
(:mod:`uavap.model.energy_problems`) the general path above carries the energy
``E = delta sum_i P_env(|p_{i+1} - p_i|^2 / delta^2)``: a function of the squared step
(no square root of a zero speed), the lower convex envelope of P (constant below v_mp)
with the parasite term smoothed to ``c u sqrt(u + eps^2)`` (an upper bound, error at most
``c eps^2 V T / 2``, ``stats["energy_smoothing_error_bound_j"]``). A budget is the row
``(E_max - E) / E_max >= 0``; its multiplier unscaled, dJ/dE_max (the price of the energy
Hamiltonian, :mod:`uavap.checks.energy_costate`), is ``stats["energy_budget_prices"]``.
Segments slower than v_mp are flown as detours at v_mp when that is better
(:func:`uavap.solvers.energy_plans.energy_plan_choice`; the grid's multipliers are then
dropped), the default start is the best energy-aware plan, and a budget below the
cheapest admissible flight returns ``infeasible`` at once. See
docs/theory.md, "Energy".
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import math
import os
import signal
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from uavap.errors import ValidationError
from uavap.model.airspace import AIRSPACE_KINDS, has_airspace, plan_admissible
from uavap.model.energy import DEFAULT_SMOOTHING, trajectory_energy
from uavap.model.energy_problems import energy_budgets, scenario_cheapest_flight
from uavap.model.limits import check_intervals_size, check_memory, nlp_peak_bytes
from uavap.model.objective import NUMPY_OPS as _NUMPY
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import (
    ERROR,
    INFEASIBLE,
    MAX_ITERATIONS,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    Multipliers,
    Result,
    make_result,
)
from uavap.solvers._checks import check_bool, check_int, check_passthrough, check_positive
from uavap.solvers.airspace_plans import blend_to_admissible, solve_with_airspace
from uavap.solvers.base import parse_options, problem_filter, register
from uavap.solvers.baselines import default_n_intervals, straight_trajectory
from uavap.solvers.energy_plans import (
    best_energy_seed,
    budget_row_scale,
    energy_plan_choice,
    uses_energy,
)
from uavap.solvers.nlp_airspace import AirspaceRows
from uavap.solvers.nlp_derivatives import weighted_sum_derivatives
from uavap.solvers.transcription import (
    SHORTEST_HORIZON_MESSAGE,
    admissible_seeds,
    check_init,
    init_label,
    initial_waypoints,
    is_shortest_horizon,
    objective_scale,
    project_to_feasible,
    rate_reference,
    simpson_bits,
    simpson_objective,
)
from uavap.util import default_threads

#: IPOPT return_status -> uavap status word.
IPOPT_STATUS = {
    "Solve_Succeeded": OPTIMAL,
    "Solved_To_Acceptable_Level": OPTIMAL_INACCURATE,
    "Maximum_Iterations_Exceeded": MAX_ITERATIONS,
    "Infeasible_Problem_Detected": INFEASIBLE,
}

#: Options uavap sets itself; ``ipopt_options`` may not override them.
_RESERVED_IPOPT = frozenset(
    {"linear_solver", "hessian_approximation", "bound_relax_factor", "max_iter", "tol",
     "print_level"}
)

#: Built nlpsol objects kept per process (see the module docstring), and the largest
#: NLP cached, in units of K (2N + 1) (bigger ones are rebuilt: they are rare and large).
SOLVER_CACHE_SIZE = 16
SOLVER_CACHE_MAX_SIZE = 2_000_000
_SOLVER_CACHE: OrderedDict[tuple, Any] = OrderedDict()
_SOLVER_CACHE_LOCK = threading.Lock()


def clear_solver_cache() -> None:
    """Forget every built NLP of this process (each is rebuilt on its next use)."""
    with _SOLVER_CACHE_LOCK:
        _SOLVER_CACHE.clear()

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
    x = ca.SX.sym("x")
    with _captured_stdout() as printed:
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
    max_iter : int
        IPOPT iteration limit (>= 0).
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
    max_iter: int = 3000
    tol: float = 1e-9
    verbose: bool = False
    ipopt_options: Mapping[str, Any] | None = field(default=None, compare=False)
    multilevel: bool = True
    threads: int | None = None

    def __post_init__(self) -> None:
        n = check_int(self.n_intervals, "n_intervals", 2, allow_none=True)
        object.__setattr__(self, "n_intervals", n)
        check_init(self.init, "init")
        object.__setattr__(self, "max_iter", check_int(self.max_iter, "max_iter", 0))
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


#: Most evaluation threads, and the smallest NLP (K (2N + 1)) that uses more than one.
MAX_THREADS = 64
THREADS_MIN_SIZE = 4000




# --------------------------------------------------------------------------- the solver


def structure_key(scenario: Scenario) -> tuple:
    """What fixes the compiled NLP: everything but horizon, speed and (weighted-sum) weights.

    An additive objective enters only through its rate weights, an NLP parameter; any other
    objective's smooth form is compiled in, with the users it reads (weights, demands).
    """
    key: tuple = (
        tuple(u.position for u in scenario.users),
        tuple(u.power for u in scenario.users),
        scenario.channel.noise_power,
        scenario.channel.path_loss_exponent,
        scenario.uav.altitude,
        scenario.uav.start,
        scenario.uav.end,
    )
    if not scenario.objective.additive:
        key += (repr(scenario.objective), scenario.users)
    if has_airspace(scenario):  # zones and area are compiled in
        key += (scenario.constraints,)
    if uses_energy(scenario):  # the propulsion model and the budgets are compiled in
        key += (scenario.uav.propulsion, tuple(energy_budgets(scenario)))
    return key


def _sensitivity(scenario: Scenario, bits: np.ndarray) -> np.ndarray:
    """|d objective / d b_k| at ``bits``, the weights of the general path's scale.

    The objective is divided by ``delta * C_ref`` with these weights, as the weighted sum is
    by ``delta * C_ref``: each waypoint's share of the scaled objective is O(1) whatever N
    (dividing by the objective's total made it O(1/N): at N = 500 IPOPT then stopped at a
    KKT point 20 % below the optimum). Max-min has no gradient at a kink: the average of
    the subgradients ``e_k / s_k`` of the users within a factor 2 of the minimum (the mean of
    1 / share over every served user let the near users set the scale: on wide maps the
    scaled objective was then 10^3 too small and IPOPT stopped 1.5e-3 short).
    """
    objective = scenario.objective
    gradient = objective.bits_gradient(scenario, bits)
    served = scenario.weights > 0
    if gradient is None or not np.all(np.isfinite(gradient)) or not np.any(gradient):
        shares = getattr(objective, "share_vector", None)
        values = shares(scenario) if shares is not None else scenario.weights
        inverse = np.where(served, 1.0 / np.where(served, values, 1.0), 0.0)
        ratio = np.where(served, np.asarray(bits, dtype=float) * inverse, np.inf)
        low = float(np.min(ratio)) if np.any(served) else 0.0
        active = served & (ratio <= 2.0 * low) if low > 0 else served
        gradient = np.where(active, inverse / max(int(active.sum()), 1), 0.0)
    return np.abs(np.asarray(gradient, dtype=float))


def _general_scale(scenario: Scenario, bits: np.ndarray) -> float:
    """The rate scale of a general objective, as :func:`objective_scale` for the sum.

    ``rate_reference`` with the sensitivities as weights, unless the sensitivity-weighted
    mean rate of the initial plan is below 1 % of it: then that mean, floored at 1e-9 of it.
    """
    sensitivity = _sensitivity(scenario, bits)
    bound = rate_reference(scenario, sensitivity)
    mean = float(sensitivity @ np.asarray(bits, dtype=float)) / scenario.horizon
    if not math.isfinite(mean):
        return bound
    return bound if mean >= 0.01 * bound else max(mean, 1e-9 * bound)


def _casadi_ops() -> Any:
    """The ``ops`` namespace of :class:`~uavap.model.objective.SmoothForm` for CasADi."""
    return type("CasadiOps", (), {"log": staticmethod(ca.log), "sqrt": staticmethod(ca.sqrt),
                                  "exp": staticmethod(ca.exp)})()


@dataclass
class _Run:
    """What one IPOPT run on one level returned (before projection)."""

    points: np.ndarray  # (N+1, 2), start and end pinned
    multipliers: np.ndarray  # (N,), unscaled (see module docstring)
    aux: np.ndarray  # the objective's auxiliary variables (empty for the weighted sum)
    aux_multipliers: np.ndarray  # multipliers of the objective's own constraints
    objective: float  # J, or nan if IPOPT raised
    ipopt_status: str
    iterations: int
    solve_time_s: float
    message: str
    scale: float = 1.0  # the objective's divisor: scaled multipliers times it are unscaled


def multilevel_sizes(n_intervals: int) -> list[int]:
    """The grids of a multilevel solve, coarsest first, ending with ``n_intervals``.

    A grid of at least ``MULTILEVEL_FACTOR * MULTILEVEL_MIN`` intervals gets a coarser one
    of ``ceil(N / MULTILEVEL_FACTOR)``, recursively: ``240 -> [240]``, ``500 -> [125, 500]``,
    ``2000 -> [125, 500, 2000]``.
    """
    sizes = [int(n_intervals)]
    while sizes[0] >= MULTILEVEL_FACTOR * MULTILEVEL_MIN:
        sizes.insert(0, math.ceil(sizes[0] / MULTILEVEL_FACTOR))
    return sizes


def interpolate_multipliers(
    coarse_points: np.ndarray, coarse_multipliers: np.ndarray, fine_points: np.ndarray
) -> np.ndarray:
    """Speed multipliers for a finer grid from those of a coarser solution.

    The costate ``Lambda_i = 2 mu_i (p_{i+1} - p_i)`` (bits per length) does not depend on
    N: it is interpolated linearly in time (at the step midpoints) onto the fine steps
    ``d``, and ``mu = max(0, Lambda . d) / (2 |d|^2)`` there (0 on steps shorter than
    1e-3 of the longest: hover arcs carry no multiplier).
    """
    coarse_steps = np.diff(coarse_points, axis=0)
    costate = 2.0 * np.asarray(coarse_multipliers, dtype=float)[:, None] * coarse_steps
    n_coarse, n_fine = coarse_steps.shape[0], fine_points.shape[0] - 1
    t_coarse = (np.arange(n_coarse) + 0.5) / n_coarse
    t_fine = (np.arange(n_fine) + 0.5) / n_fine
    fine_costate = np.column_stack(
        [np.interp(t_fine, t_coarse, costate[:, j]) for j in range(2)]
    )
    steps = np.diff(fine_points, axis=0)
    sq = np.sum(steps * steps, axis=1)
    moving = sq > (1e-3 * np.sqrt(sq.max(initial=0.0))) ** 2
    along = np.maximum(0.0, np.sum(fine_costate * steps, axis=1))
    return np.where(moving, along / (2.0 * np.where(moving, sq, 1.0)), 0.0)


class DirectSolver:
    """The NLP (11) built once for a scenario's structure and N, solved many times.

    Parameters
    ----------
    scenario : Scenario
        Fixes the structure (user positions and powers, K, altitude, alpha, noise, start,
        end) and the defaults of horizon, maximum speed and weights.
    n_intervals : int, optional
        N; default ``options.n_intervals`` or else ``default_n_intervals(scenario)``.
    options : NlpOptions or mapping, optional
        Solver options (``init`` is only the default initial guess of :meth:`solve`).

    Notes
    -----
    Reusable without rebuild: horizon, maximum speed, weights, initial guess. The IPOPT
    options are fixed at construction. Not thread-safe: use one instance per thread.

    With ``options.multilevel`` (the default) and N of at least
    ``MULTILEVEL_FACTOR * MULTILEVEL_MIN``, one NLP is built per grid of
    :func:`multilevel_sizes` and a solve runs them coarsest first: the initial guess goes to
    the coarsest (a cold IPOPT start, exactly as a single-level solve), and each finer grid
    starts from the interpolated primal-dual solution of the coarser one (IPOPT warm start,
    ``WARM_START_OPTIONS``: barrier parameter 1e-9). Nested iteration: the finest solve
    needs a few Newton steps whatever N, so the whole solve costs about 4/3 of them, linear
    in N; a cold start at N = 2000 took three times the iterations of one at N = 240.
    Fallbacks: a warm level that does not succeed is re-solved cold from the same
    interpolated point (its cold NLP built then), and a coarsest level that does not
    succeed is replaced by the plain cold solve at N from the initial guess.

    Examples
    --------
    >>> solver = DirectSolver(scenario, 240)                          # doctest: +SKIP
    >>> results = [solver.solve(horizon=t) for t in (16.0, 20.0, 24.0)]  # doctest: +SKIP
    """

    def __init__(
        self,
        scenario: Scenario,
        n_intervals: int | None = None,
        *,
        options: NlpOptions | Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(scenario, Scenario):
            raise ValidationError("scenario", "must be a Scenario", type(scenario).__name__)
        opts = parse_options(NlpOptions, options, "nlp")
        if n_intervals is not None:
            opts = replace(opts, n_intervals=n_intervals)
        if opts.n_intervals is None:
            opts = replace(opts, n_intervals=default_n_intervals(scenario))
        self.scenario = scenario
        self.options = opts
        self.n_intervals = int(opts.n_intervals)  # type: ignore[arg-type]
        self.airspace = has_airspace(scenario)
        # With zones the NLP carries separating multipliers per step: one level only.
        self.levels = (multilevel_sizes(self.n_intervals) if opts.multilevel
                       and not self.airspace else [self.n_intervals])
        self._rows: dict[int, AirspaceRows] = {}
        check_intervals_size(self.n_intervals, "nlp")
        check_memory(nlp_peak_bytes(scenario.n_users, self.levels, False), "n_intervals",
                     self.n_intervals, f"the NLP with {self.n_intervals:,} intervals and "
                     f"{scenario.n_users:,} users", "use fewer intervals (or fewer users)")
        self._key = structure_key(scenario)
        # Waypoints are solved for in units of the altitude (C's length scale) and the speed
        # rows divided by its square, so that a scenario in metres is the same NLP as its
        # normalised twin (exactly the same numbers for altitude 1).
        self._length = float(scenario.uav.altitude)
        self._origin = np.array(scenario.start, dtype=float)  # the NLP's coordinate origin
        # The weighted-sum graph (weights as a parameter) unless the objective needs its form.
        # With energy in the problem the general path carries it (delta is a parameter).
        self.energy = uses_energy(scenario)
        self.budgets = [b.joules for b in energy_budgets(scenario)] if self.energy else []
        # Slower segments cost P(v_mp) and are flown as detours at v_mp (realise_slow_segments).
        self.floor_speed = (scenario.propulsion.min_power_speed(scenario.uav.max_speed)
                            if self.energy else 0.0)
        self.form = (None if scenario.objective.additive and not self.energy
                     else scenario.objective.smooth_form(scenario))
        self.n_aux = 0 if self.form is None else self.form.n_aux
        self._hover_cache: dict = {}
        self.n_solves = 0
        self.expanded = False
        self.n_builds = 0  # NLPs this instance built (not found in the process's cache)
        started = time.perf_counter()
        # (n, warm, weights) -> nlpsol; cold NLPs of the finer levels are built only if
        # needed, and so are those of other weights.
        self._solvers: dict[tuple, Any] = {}
        weights = self._rate_weights(scenario)
        self._nlp(self.levels[0], warm=False, weights=weights)
        for n in self.levels[1:]:
            self._nlp(n, warm=True, weights=weights)
        self.build_time_s = time.perf_counter() - started

    def _rate_weights(self, scenario: Scenario) -> np.ndarray | None:
        """The weights the rate function compiles in (None for a general objective)."""
        if self.form is not None:
            return None
        return np.asarray(scenario.objective.rate_weights(scenario), dtype=float)

    # ------------------------------------------------------------------ construction

    def _nlp(self, n: int, *, warm: bool, weights: np.ndarray | None) -> Any:
        """The compiled NLP on ``n`` intervals (built on first use, or from the cache)."""
        weights_key = None if weights is None else weights.tobytes()
        key = (n, warm, weights_key)
        if key not in self._solvers:
            options = self.options
            # The thread too: a worker thread of auto's seed pool gets its own IPOPT.
            shared = (self._key, n, warm, weights_key, self._threads(n),
                      threading.get_ident(), options.tol,
                      options.max_iter, options.verbose,
                      repr(sorted((options.ipopt_options or {}).items())))
            with _SOLVER_CACHE_LOCK:
                entry = _SOLVER_CACHE.get(shared)
                if entry is not None:
                    _SOLVER_CACHE.move_to_end(shared)
            if entry is None:
                entry = (self._build(n, warm, weights), self._rows.get(n))
                self.n_builds += 1
                if self.scenario.n_users * (2 * n + 1) <= SOLVER_CACHE_MAX_SIZE:
                    with _SOLVER_CACHE_LOCK:
                        _SOLVER_CACHE[shared] = entry
                        while len(_SOLVER_CACHE) > SOLVER_CACHE_SIZE:
                            _SOLVER_CACHE.popitem(last=False)
            solver, zone_rows = entry
            if zone_rows is not None:  # the zone rows the NLP was built with
                self._rows[n] = zone_rows
            self._solvers[key] = solver
        return self._solvers[key]

    def _threads(self, n: int) -> int:
        """Evaluation threads of the NLP on ``n`` intervals (see :class:`NlpOptions`)."""
        if self.scenario.n_users * (2 * n + 1) < THREADS_MIN_SIZE:
            return 1
        return self.options.threads or default_threads()

    def _map(self, function: Any, n: int, size: int) -> Any:
        """``function`` mapped over ``size`` points, on the NLP's threads."""
        threads = self._threads(n)
        if threads == 1:
            return function.map(size, "serial")
        return function.map(size, "thread", min(threads, size))

    def _build(self, n: int, warm: bool, weights: np.ndarray | None) -> Any:
        sc = self.scenario
        # Coordinates relative to the start (the structure fixes it): far from the origin,
        # absolute coordinates would leave IPOPT only the float spacing there to work with.
        origin = self._origin
        users = sc.user_positions - origin
        gains = np.asarray(sc.snr_gains, dtype=float)
        h2 = sc.uav.altitude**2
        half = sc.channel.path_loss_exponent / 2.0

        s = ca.SX.sym("s", 2)
        z = h2 + (s[0] - ca.DM(users[:, 0])) ** 2 + (s[1] - ca.DM(users[:, 1])) ** 2
        snr = ca.DM(gains) / z if half == 1.0 else ca.DM(gains) * z ** (-half)
        user_rates = ca.log1p(snr) / math.log(2.0)  # R_k(s), shape (K, 1)

        zone_rows = AirspaceRows(sc, n, origin, self._length) if self.airspace else None
        n_lambda = 0 if zone_rows is None else zone_rows.n_lambda
        x = ca.MX.sym("x", 2 * (n - 1) + self.n_aux + n_lambda)
        inner = ca.reshape(x[: 2 * (n - 1)], 2, n - 1) * self._length
        start = ca.DM(sc.start - origin)
        end = ca.DM(sc.end - origin)
        path = ca.horzcat(start, inner, end)
        steps = path[:, 1:] - path[:, :-1]
        mids = (path[:, 1:] + path[:, :-1]) / 2
        # |p_{i+1} - p_i|^2 / h^2, shape (N, 1)
        speed_rows = ca.transpose(ca.sum1(steps**2)) / self._length**2
        if self.form is None:
            # C(s) for one point s, the weights compiled in (module docstring); 1 / C_ref is
            # the parameter.
            weighted = ca.dot(ca.DM(weights), user_rates)
            rate = ca.Function("rate", [s], [weighted])
            inverse_scale = ca.MX.sym("inverse_scale")
            sum_inner = ca.sum2(self._map(rate, n, n - 1)(inner))
            sum_mids = ca.sum2(self._map(rate, n, n)(mids))
            ends = rate(start) + rate(end)
            # f = -J / (delta C_ref): Simpson's 1-4-1 per segment, interior nodes counted twice.
            objective = -inverse_scale * (ends + 2.0 * sum_inner + 4.0 * sum_mids) / 6.0
            constraints = speed_rows
            parameters = inverse_scale
            # Gradient and Hessian assembled from one-point derivatives (half the time).
            derivatives = weighted_sum_derivatives(
                s, weighted, n, start, end, self._length,
                lambda function, size: self._map(function, n, size))
        else:
            derivatives = {}
            # Every user's Simpson bits, then the objective's smooth form of them.
            rate = ca.Function("rates", [s], [user_rates])
            # delta, objective scale (and with energy: the scale of the budget rows)
            params = ca.MX.sym("p", 3 if self.energy else 2)
            sum_inner = ca.sum2(self._map(rate, n, n - 1)(inner))
            sum_mids = ca.sum2(self._map(rate, n, n)(mids))
            bits = params[0] * (rate(start) + rate(end) + 2.0 * sum_inner + 4.0 * sum_mids) / 6.0
            bit_list = [bits[i] for i in range(sc.n_users)]
            aux = [x[2 * (n - 1) + i] for i in range(self.n_aux)]
            ops = _casadi_ops()
            extra: list[Any] = []
            if self.energy:
                # Energy per step from the squared step length (no square root of a speed
                # that may be zero): delta * P_smooth(|d_i|^2 / delta^2), >= the exact one.
                squared_speeds = ca.transpose(ca.sum1(steps**2)) / params[0] ** 2
                # The lower convex envelope of P on [0, V] (slow segments are flown as
                # detours at v_mp afterwards): the budget row is convex in the waypoints.
                energy = params[0] * ca.sum1(sc.propulsion.envelope_power(
                    squared_speeds, ops, lambda c, a, b: ca.if_else(c, a + 0 * b, b),
                    self.floor_speed, DEFAULT_SMOOTHING))
                extra = [energy] if self.form.uses_energy else []
            objective = -self.form.objective(bit_list, aux, ops, *extra) / params[1]
            rows = self.form.constraints(bit_list, aux, ops, *extra)
            budget_rows = ([(joules - energy) / params[2] for joules in self.budgets]
                           if self.energy else [])
            constraints = ca.vertcat(speed_rows, *[row / params[1] for row in rows],
                                     *budget_rows)
            parameters = params
        if zone_rows is not None:
            derivatives = {}  # the assembled ones know the speed rows only
            self._rows[n] = zone_rows
            lam = x[2 * (n - 1) + self.n_aux:]
            constraints = ca.vertcat(constraints, zone_rows.rows(path / self._length, lam))

        ipopt: dict[str, Any] = {
            "linear_solver": "mumps",
            "hessian_approximation": "exact",
            "bound_relax_factor": 0.0,
            "honor_original_bounds": "yes",
            "max_iter": self.options.max_iter,
            "tol": self.options.tol,
            "print_level": 5 if self.options.verbose else 0,
            "sb": "yes",
        }
        if self.airspace:
            # Seeds hover on zone borders: a large barrier parameter first pushes such a
            # start far from its active rows (from 41.4 to a 34.7 optimum in a test where
            # mu_init = 1e-4 reaches 42.3 in a third of the iterations).
            ipopt["mu_init"] = 1e-4
        ipopt.update(self.options.ipopt_options or {})
        if warm:
            ipopt.update(WARM_START_OPTIONS)
        return ca.nlpsol(
            f"uavap_nlp_{n}{'_warm' if warm else ''}",
            "ipopt",
            {"x": x, "p": parameters, "f": objective, "g": constraints},
            {
                "ipopt": ipopt,
                "expand": False,
                "print_time": False,
                "error_on_fail": False,
                "verbose_init": False,
                **derivatives,
            },
        )

    # ------------------------------------------------------------------ solving

    def _flyhover_fits(self, sc: Scenario) -> bool:
        """An objective of the bits alone whose fly-hover start fits every budget."""
        if sc.objective.uses_energy:
            return False
        plan = Trajectory.uniform(initial_waypoints(sc, "flyhover", self.n_intervals,
                                                    self._hover_cache), sc.horizon)
        return trajectory_energy(sc.propulsion, plan) <= min(self.budgets)

    def _energy_plan(self, sc: Scenario, plan: Trajectory, seed: Result | None,
                     status: str) -> tuple[Trajectory, str]:
        return energy_plan_choice(sc, plan, seed, min(self.floor_speed, sc.uav.max_speed))

    def scenario_for(
        self,
        scenario: Scenario | None = None,
        *,
        horizon: float | None = None,
        weights: Sequence[float] | None = None,
        max_speed: float | None = None,
    ) -> Scenario:
        """The scenario a :meth:`solve` call with these arguments solves (validated)."""
        sc = self.scenario if scenario is None else scenario
        if not isinstance(sc, Scenario):
            raise ValidationError("scenario", "must be a Scenario", type(sc).__name__)
        if max_speed is not None:
            sc = replace(sc, uav=replace(sc.uav, max_speed=max_speed))
        if horizon is not None:
            sc = sc.with_horizon(horizon)
        if weights is not None:
            sc = sc.with_weights(weights)
        # After the overrides: a non-additive objective compiles the weights in.
        if structure_key(sc) != self._key:
            raise ValidationError(
                "scenario",
                "differs from the built one in structure (user positions/powers, channel, "
                "altitude, start or end, or the weights and demands a non-additive objective "
                "compiles in); build a new DirectSolver",
                sc.name,
            )
        return sc

    def _run(
        self, sc: Scenario, n: int, points: np.ndarray, *, warm: bool,
        multipliers: np.ndarray | None = None, aux: np.ndarray | None = None,
        aux_multipliers: np.ndarray | None = None,
    ) -> _Run:
        """One IPOPT run on ``n`` intervals from feasible ``points`` (N+1, 2)."""
        solver = self._nlp(n, warm=warm, weights=self._rate_weights(sc))
        delta = sc.horizon / n
        limit = sc.uav.max_speed * delta
        length2 = self._length**2
        x0 = ((points[1:-1] - self._origin) / self._length).reshape(-1)
        n_rows = n
        if self.form is None:
            weights = sc.objective.rate_weights(sc)
            rated = sc if weights is sc.weights else sc.with_weights(weights)
            c_ref = objective_scale(rated, points)
            scale = delta * c_ref  # the objective is -J / (delta C_ref)
            parameters = np.array([1.0 / c_ref])
            lbg: Any = np.full(n, -np.inf)
            ubg: Any = np.full(n, limit**2 / length2)
        else:
            bits = simpson_bits(sc, points)
            energy_args: list[float] = []
            if self.energy:
                energy0 = trajectory_energy(sc.propulsion, Trajectory.uniform(points,
                                                                              sc.horizon))
                energy_args = [energy0] if self.form.uses_energy else []
            if aux is None:
                aux = self.form.aux_start(bits, *energy_args)
            if self.form.scale is not None:
                scale = self.form.scale(bits, energy_args[0] if energy_args else math.nan,
                                        delta)
            else:
                scale = delta * _general_scale(sc, bits)
            parameters = np.array([delta, scale])
            if self.energy:  # the budget rows are divided by the smallest budget
                parameters = np.append(parameters, budget_row_scale(sc))
            aux = np.asarray(aux, dtype=float)
            if math.isfinite(self.form.aux_lower):
                aux = np.maximum(aux, self.form.aux_lower + 1e-12 * np.maximum(1.0, abs(aux)))
            x0 = np.concatenate([x0, aux])
            n_extra = len(self.form.constraints(list(bits), list(aux), _NUMPY, *energy_args))
            n_extra += len(self.budgets)
            lbg = np.concatenate([np.full(n, -np.inf), np.zeros(n_extra)])
            ubg = np.concatenate([np.full(n, limit**2 / length2), np.full(n_extra, np.inf)])
            n_rows = n + n_extra
        n_decide = x0.size
        zone_rows = self._rows.get(n)
        if zone_rows is not None:  # the separating multipliers (>= 0) and the zone rows
            x0 = np.concatenate([x0, zone_rows.lambda_start(points)])
            low = zone_rows.lbg
            lbg = np.concatenate([lbg, low])
            ubg = np.concatenate([ubg, np.full(low.size, np.inf)])
        inputs: dict[str, Any] = {"x0": x0, "p": parameters, "lbg": lbg, "ubg": ubg}
        if self.form is not None and math.isfinite(self.form.aux_lower):
            inputs["lbx"] = np.concatenate([np.full(n_decide - self.n_aux, -np.inf),
                                            np.full(self.n_aux, self.form.aux_lower)])
        if zone_rows is not None:
            lower = inputs.get("lbx", np.full(n_decide, -np.inf))
            inputs["lbx"] = np.concatenate([lower, np.zeros(zone_rows.n_lambda)])
        if multipliers is not None and zone_rows is None:
            lam0 = np.zeros(n_rows)
            lam0[:n] = multipliers * length2 / scale  # to the scaled NLP's units
            if aux_multipliers is not None and aux_multipliers.size == n_rows - n:
                lam0[n:] = -aux_multipliers  # CasADi's sign for active lower bounds
            inputs["lam_g0"] = lam0
        started = time.perf_counter()
        try:
            with _interrupts() as interrupted:
                sol = solver(**inputs)
            if interrupted():  # CasADi turned Ctrl-C into a failed solve: stop for real
                raise KeyboardInterrupt
            stats = solver.stats()
            ipopt_status = str(stats.get("return_status", "unknown"))
            iterations = int(stats.get("iter_count", 0))
            x_opt = np.asarray(sol["x"], dtype=float).reshape(-1)
            lam_all = np.asarray(sol["lam_g"], dtype=float).reshape(-1)
            f_opt = float(sol["f"])
            message = f"IPOPT: {ipopt_status}"
        except Exception as err:  # nlpsol rarely raises; never let a failed solve escape
            ipopt_status = f"exception: {type(err).__name__}"
            iterations = 0
            x_opt = x0
            lam_all = np.zeros(len(inputs["lbg"]))
            f_opt = float("nan")
            message = f"IPOPT raised {type(err).__name__}: {err}; returning the initial guess"
        solve_time = time.perf_counter() - started
        if not np.all(np.isfinite(x_opt)):
            ipopt_status, x_opt = "non-finite iterate", x0
            message += "; non-finite iterate, returning the initial guess"
        m = 2 * (n - 1)
        out = np.vstack([sc.start, x_opt[:m].reshape(n - 1, 2) * self._length + self._origin,
                         sc.end])
        lam = lam_all[:n] * scale / length2
        objective = -f_opt * scale if math.isfinite(f_opt) else float("nan")
        return _Run(out, lam, x_opt[m:m + self.n_aux], -lam_all[n:n_rows], objective,
                    ipopt_status, iterations, solve_time, message, scale)

    def solve(
        self,
        scenario: Scenario | None = None,
        *,
        horizon: float | None = None,
        weights: Sequence[float] | None = None,
        max_speed: float | None = None,
        init: str | Trajectory | Result | None = None,
    ) -> Result:
        """Solve for a scenario of the built structure.

        Parameters
        ----------
        scenario : Scenario, optional
            Same structure as the built one (default: the built one); its horizon, speed
            and weights are used.
        horizon, weights, max_speed : optional
            Override those of ``scenario``.
        init : optional
            Initial guess (default ``options.init``), see :class:`NlpOptions`.

        Returns
        -------
        Result
            Never raises for a failed solve; ``status`` says what happened. The plan is
            always feasible (see :func:`project_to_feasible`). ``stats["levels"]`` lists
            the IPOPT runs (grid, warm or cold, iterations, status, time);
            ``stats["iterations"]`` is their total.
        """
        sc = self.scenario_for(scenario, horizon=horizon, weights=weights, max_speed=max_speed)
        init = self.options.init if init is None else init
        check_init(init, "init")
        seed_name, seed = None, None
        if self.energy and isinstance(init, str) and init == "flyhover" \
                and not self._flyhover_fits(sc):
            # With energy in the problem the fly-hover start becomes the best energy-aware
            # constructed plan (uavap.solvers.energy_plans: legs at V or v_mr, hover or
            # circle at v_mp, the plan that spends a budget best, the cheapest flight),
            # unless the objective is of the bits alone and the fly-hover plan fits.
            key = ("energy", sc.horizon, sc.uav.max_speed, *sc.weights.tolist())
            if key not in self._hover_cache:
                self._hover_cache[key] = best_energy_seed(sc)
            seed_name, seed = self._hover_cache[key]
            init = seed.trajectory
        n = self.n_intervals
        limit = sc.uav.max_speed * sc.horizon / n
        base_stats: dict[str, Any] = {
            "n_intervals": n,
            "init": f"energy seed {seed_name}" if seed_name else init_label(init),
            "build_time_s": self.build_time_s,
            "reused_build": self.n_solves > 0 or self.n_builds == 0,
            "expanded": False,
            "threads": self._threads(n),
        }
        self.n_solves += 1
        if self.energy and self.budgets and not is_shortest_horizon(sc):
            cheapest = scenario_cheapest_flight(sc)
            if min(self.budgets) < cheapest.lower_bound:
                return make_result(
                    sc, cheapest.trajectory(sc.start, sc.end), method="nlp", status=INFEASIBLE,
                    message=(f"no plan fits the energy budget of {min(self.budgets):.6g} J: "
                             f"the cheapest admissible flight of T = {sc.horizon:.6g} s needs "
                             f"{cheapest.energy:.6g} J (returned)"),
                    stats={**base_stats, "iterations": 0, "ipopt_status": "not_run",
                           "minimum_energy_j": cheapest.energy, "levels": []})
        if is_shortest_horizon(sc):
            plan = straight_trajectory(sc, n)
            return make_result(
                sc, plan, method="nlp", status=OPTIMAL, message=SHORTEST_HORIZON_MESSAGE,
                stats={**base_stats, "iterations": 0, "ipopt_status": "not_run",
                       "solve_time_s": 0.0, "max_constraint_violation": 0.0,
                       "objective": simpson_objective(sc, plan.waypoints), "levels": [],
                       "projection_blend": 0.0},
                multipliers=Multipliers(np.zeros(n)),
            )

        started = time.perf_counter()
        runs: list[tuple[int, bool, _Run]] = []
        init_blend = 0.0

        def step_limit(m: int) -> float:
            return sc.uav.max_speed * sc.horizon / m

        def start_points(m: int, guess: str | Trajectory | Result) -> np.ndarray:
            nonlocal init_blend
            raw = initial_waypoints(sc, guess, m, self._hover_cache)
            if self.airspace:  # start inside the circle rows (a seed may touch a border)
                self._nlp(m, warm=False, weights=self._rate_weights(sc))
                raw = self._rows[m].push_out(raw, step_limit(m))
            pts, blend = project_to_feasible(raw, sc.start, sc.end, step_limit(m))
            if m == self.levels[0] or m == n:
                init_blend = blend
            return pts

        run = self._run(sc, self.levels[0], start_points(self.levels[0], init), warm=False)
        runs.append((self.levels[0], False, run))
        if len(self.levels) > 1 and _status_word(run.ipopt_status) not in (OPTIMAL,
                                                                            OPTIMAL_INACCURATE):
            # The coarsest grid did not converge: solve the plain way instead.
            run = self._run(sc, n, start_points(n, init), warm=False)
            runs.append((n, False, run))
        else:
            for m in self.levels[1:]:
                coarse = run
                pts = Trajectory.uniform(coarse.points, sc.horizon).resample(m).waypoints
                pts, _ = project_to_feasible(pts, sc.start, sc.end, step_limit(m))
                lam0 = interpolate_multipliers(coarse.points, coarse.multipliers, pts)
                run = self._run(sc, m, pts, warm=True, multipliers=lam0, aux=coarse.aux,
                                aux_multipliers=coarse.aux_multipliers)
                runs.append((m, True, run))
                if _status_word(run.ipopt_status) not in (OPTIMAL, OPTIMAL_INACCURATE):
                    run = self._run(sc, m, pts, warm=False, aux=coarse.aux)
                    runs.append((m, False, run))
        solve_time = time.perf_counter() - started

        status = _status_word(run.ipopt_status)
        message = run.message
        if len(runs) > 1:
            message += f" (multilevel: {' -> '.join(str(m) for m, _, _ in runs)} intervals)"
        sq = np.sum(np.diff(run.points, axis=0) ** 2, axis=1)
        violation = float(max(0.0, (sq - limit**2).max()))
        plan_points, blend = project_to_feasible(run.points, sc.start, sc.end, limit)
        airspace_blend = None
        if self.airspace and not plan_admissible(sc, plan_points):
            # The blend with the straight line may cross a zone: blend towards an admissible
            # plan on the same grid instead (the initial guess, else a constructed one).
            found = None
            for seed in admissible_seeds(sc, init, n):
                found = blend_to_admissible(sc, run.points, seed)
                if found is not None:
                    break
            if found is not None:
                plan_points, airspace_blend = found
                message += f"; blended by {airspace_blend:.3g} towards an admissible plan"
            else:
                message += "; no admissible plan on this grid to project onto"
        plan = Trajectory.uniform(plan_points, sc.horizon)
        objective = (run.objective if math.isfinite(run.objective)
                     else simpson_objective(sc, plan_points))
        stats_out = {
            **base_stats,
            "iterations": sum(r.iterations for _, _, r in runs),
            "ipopt_status": run.ipopt_status,
            "solve_time_s": solve_time,
            "max_constraint_violation": violation,
            "objective": float(objective),
            "projection_blend": blend,
            "init_projection_blend": init_blend,
            **({"airspace_blend": airspace_blend} if self.airspace else {}),
            "levels": [
                {"n_intervals": m, "warm_start": warm, "iterations": r.iterations,
                 "ipopt_status": r.ipopt_status, "solve_time_s": r.solve_time_s}
                for m, warm, r in runs
            ],
        }
        extra = None if self.form is None else run.aux_multipliers
        if self.energy:
            plan, choice = self._energy_plan(sc, plan, seed, status)
            stats_out["energy_plan"] = choice
            n_budgets = len(self.budgets)
            if n_budgets:
                stats_out["energy_budget_multipliers"] = [
                    float(v) for v in extra[extra.size - n_budgets:]] if extra.size else []
                # The same unscaled: d(objective)/d(joule) at the KKT point (the price nu
                # of the energy Hamiltonian, uavap.checks.energy_costate).
                stats_out["energy_budget_prices"] = [
                    v * run.scale / budget_row_scale(sc)
                    for v in stats_out["energy_budget_multipliers"]]
                extra = extra[: extra.size - n_budgets]
            stats_out["energy_smoothing_eps_m_s"] = DEFAULT_SMOOTHING
            stats_out["energy_smoothing_error_bound_j"] = (
                sc.propulsion.smoothing_error_bound(sc.uav.max_speed, DEFAULT_SMOOTHING)
                * sc.horizon)
            if extra is not None and extra.size == 0 and self.form.n_aux == 0 \
                    and sc.objective.additive:
                extra = None
        multipliers: Multipliers | None = Multipliers(run.multipliers, extra)
        if plan.n_segments != n:
            # The plan is no longer the N-grid (slow segments flown as detours, or the
            # seed): the grid's multipliers do not belong to it.
            multipliers = None
            message += f"; {stats_out['energy_plan']}"
        return make_result(sc, plan, method="nlp", status=status, message=message,
                           stats=stats_out, multipliers=multipliers)


def _prepare(scenario: Scenario, options: NlpOptions) -> DirectSolver:
    return DirectSolver(scenario, options=options)


def _key(scenario: Scenario, options: NlpOptions) -> tuple:
    n = options.n_intervals or default_n_intervals(scenario)
    return (structure_key(scenario), n)


@register(
    "nlp", NlpOptions,
    accepts=problem_filter(smooth=True, constraints=(*AIRSPACE_KINDS, "energy_budget"),
                           method="nlp"),
    prepare=_prepare,
    structure_key=_key,
    summary="the direct method: N waypoints, Simpson quadrature, CasADi + IPOPT",
)
def solve_nlp(scenario: Scenario, options: NlpOptions) -> Result:
    """The direct method: the discretised problem (11) solved by IPOPT (see module docstring)."""
    if has_airspace(scenario):
        return solve_with_airspace(scenario, lambda sc: DirectSolver(sc, options=options).solve())
    return DirectSolver(scenario, options=options).solve()


__all__ = [
    "IPOPT_STATUS",
    "DirectSolver",
    "NlpOptions",
    "interpolate_multipliers",
    "multilevel_sizes",
    "solve_nlp",
    "structure_key",
]
