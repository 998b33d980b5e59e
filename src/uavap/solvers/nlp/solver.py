""":class:`DirectSolver`: the NLP (11) built once for a structure and N, solved many times.

The transcription, its scaling, the multilevel solves, feasibility and the multipliers are
described in :mod:`uavap.solvers.nlp`. Built solvers are kept in a per-process cache
(:func:`clear_solver_cache`).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from uavap.errors import ValidationError
from uavap.model.airspace import has_airspace, plan_admissible
from uavap.model.energy import DEFAULT_SMOOTHING, trajectory_energy
from uavap.model.energy_problems import energy_budgets, scenario_cheapest_flight
from uavap.model.limits import check_intervals_size, check_memory, nlp_peak_bytes
from uavap.model.objective import NUMPY_OPS as _NUMPY
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import (
    INFEASIBLE,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    Multipliers,
    Result,
    make_result,
)
from uavap.solvers.airspace_plans import blend_to_admissible
from uavap.solvers.base import parse_options
from uavap.solvers.baselines import default_n_intervals, straight_trajectory
from uavap.solvers.energy_plans import (
    best_energy_seed,
    budget_row_scale,
    energy_plan_choice,
    uses_energy,
)
from uavap.solvers.nlp.airspace import AirspaceRows
from uavap.solvers.nlp.derivatives import weighted_sum_derivatives
from uavap.solvers.nlp.levels import (
    _casadi_ops,
    _general_scale,
    _Run,
    interpolate_multipliers,
    multilevel_sizes,
    structure_key,
)
from uavap.solvers.nlp.options import (
    CASADI_BUILD_LOCK,
    DEFAULT_MAX_ITER,
    FAIR_MAX_ITER,
    THREADS_MIN_SIZE,
    WARM_START_OPTIONS,
    NlpOptions,
    _interrupts,
    _status_word,
)
from uavap.solvers.transcription import (
    SHORTEST_HORIZON_MESSAGE,
    admissible_seeds,
    check_init,
    init_label,
    initial_waypoints,
    is_shortest_horizon,
    objective_scale,
    project_to_feasible,
    simpson_bits,
    simpson_objective,
)
from uavap.util import default_threads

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
        self.max_iter = (opts.max_iter if opts.max_iter is not None
                         else FAIR_MAX_ITER if not scenario.objective.additive
                         and not self.energy else DEFAULT_MAX_ITER)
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
                      self.max_iter, options.verbose,
                      repr(sorted((options.ipopt_options or {}).items())))
            with _SOLVER_CACHE_LOCK:
                entry = _SOLVER_CACHE.get(shared)
                if entry is not None:
                    _SOLVER_CACHE.move_to_end(shared)
            if entry is None:
                with CASADI_BUILD_LOCK:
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
            "max_iter": self.max_iter,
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
