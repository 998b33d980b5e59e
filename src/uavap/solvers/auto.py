"""``method="auto"``: near-global answers from many seeds polished by the NLP.

The problem is non-convex: the NLP from a naive start often lands in a poor local optimum
(on the default scenario the straight start detours to the secondary pair of users and
loses 11-20 % for T = 12..24). ``auto`` therefore

1. builds seeds: ``straight``; ``flyhover`` through x* and through every other significant
   local maximum of C that can be visited; tours through two or three of the best local
   maxima where the horizon allows (not for an additive objective whose DP seed already
   contains them); a DP solution on a coarse lattice sized to the
   reachable region (about ``dp_cells`` cells across, disk stencil of radius
   ``dp_radius``); and ``n_random`` random fly-hover-fly plans through random reachable
   points;
2. polishes every seed with one NLP built once on a coarse grid of ``coarse_intervals``;
3. re-solves the ``n_final`` best distinct coarse optima on the full grid of
   ``n_intervals``;
4. solves on the full grid from the starts that make ``auto`` never worse than they are:
   the NLP's own default start (so ``auto`` is at least plain ``nlp``; on the default
   scenario's proportional fairness the coarse stage had led elsewhere, 8.3432 against
   nlp's 8.3978 at T = 24) and, for max-min, the time-sharing tour (so ``auto`` is at least
   the NLP polish of the large-T plan), and for an objective that is not additive the
   straight line (the coarse ranking of kinked objectives can miss its optimum); and
   returns the best feasible answer, or the exact
   ``flyhover`` or ``straight`` plan (its own breakpoints, off the NLP's grid) when that is
   better.

For max-min fairness the seeds also include the fly-hover tour through the time-sharing
hover points (:func:`uavap.solvers.baselines.time_sharing_tour`).

A seed that fails is recorded in ``stats["candidates"]`` and skipped, never fatal.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from uavap.analysis.airspace import reachable
from uavap.analysis.cellbound import lattice_applies
from uavap.analysis.static import StaticOptimum, static_optimum
from uavap.errors import ValidationError
from uavap.model.airspace import AIRSPACE_KINDS, has_airspace
from uavap.model.energy_problems import energy_budgets
from uavap.model.limits import check_memory, memory_budget, nlp_peak_bytes
from uavap.model.objective import MaxMin
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import ERROR, Result, make_result
from uavap.solvers.airspace_plans import solve_with_airspace
from uavap.solvers.base import (
    get_method,
    problem_filter,
    register,
    run,
    scenario_upper_bound,
    with_upper_bound,
)
from uavap.solvers.baselines import (
    check_intervals,
    default_hover_point,
    default_n_intervals,
    straight_trajectory,
    time_sharing_tour,
    tour_trajectory,
)
from uavap.solvers.energy_plans import energy_seeds
from uavap.solvers.lattice import default_lattice, with_lattice_bound
from uavap.util import default_threads, progress_bar, with_progress


@dataclass(frozen=True)
class AutoOptions:
    """Options of ``auto``.

    Attributes
    ----------
    n_intervals : int or None
        N of the final NLP; default ``default_n_intervals(scenario)``.
    coarse_intervals : int or None
        N of the polishing NLP; default ``max(20, ceil(N / 4), ceil(V T / (2 h)))`` (steps
        no longer than two altitudes), never above N.
    n_final : int
        How many of the best distinct coarse optima are re-solved at full N.
    significance : float
        A local maximum of C seeds a fly-hover-fly plan when its value is at least this
        fraction of C*.
    max_hover_seeds : int
        At most this many of the best such maxima seed fly-hover-fly plans (many-user maps
        can have hundreds of local maxima; each seed costs one coarse NLP solve).
    max_tour_stops : int
        Tours visit 2..max_tour_stops of the best local maxima (0 or 1: no tours). An
        additive objective without zones or budgets skips them when the DP seed is
        included: the lattice optimum already contains every tour.
    tour_candidates : int
        How many of the best local maxima tours are drawn from.
    dp : bool
        Include the coarse-lattice DP seed.
    dp_cells : int
        Lattice cells across the reachable region for the DP seed.
    dp_radius : float
        Disk-stencil radius of the DP seed, in lattice steps (>= 1).
    n_random : int
        Extra random fly-hover-fly seeds through random reachable points.
    direct : bool
        Also solve at full N from the NLP's default start (and, for max-min, from the
        time-sharing tour): ``auto`` is then never worse than those (costs one or two
        full-N solves).
    seed : int
        Seed of the random generator for ``n_random``.
    nlp_options : dict
        Extra options for the NLPs (``max_iter``, ``tol``, ...).
    screen_size : int
        When ``K * coarse_intervals`` exceeds this (many users), every seed is first
        polished on a grid 4x coarser and only the best seed of each of the
        ``screen_keep`` best distinct optima there goes on to the coarse grid; 0: never.
    screen_keep : int
        How many distinct screened optima go on to the coarse grid.
    workers : int or None
        Threads that polish seeds and run the full-N solves side by side (CasADi releases
        the GIL while IPOPT runs; each NLP then evaluates on one thread). Default: the
        environment variable ``UAVAP_THREADS``, else the cores this process may use (at
        most 4). The answer does not depend on it.
    """

    n_intervals: int | None = None
    coarse_intervals: int | None = None
    n_final: int = 2
    significance: float = 0.5
    max_hover_seeds: int = 8
    max_tour_stops: int = 3
    tour_candidates: int = 3
    dp: bool = True
    dp_cells: int = 150
    dp_radius: float = 3.0
    n_random: int = 0
    seed: int = 0
    direct: bool = True
    nlp_options: dict[str, Any] = field(default_factory=dict, compare=False)
    screen_size: int = 20_000
    screen_keep: int = 4
    workers: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_intervals", check_intervals(self.n_intervals))
        object.__setattr__(self, "coarse_intervals", check_intervals(self.coarse_intervals))
        if self.n_intervals is not None and self.n_intervals < 2:
            raise ValidationError("n_intervals", "must be >= 2", self.n_intervals)
        for name, low in (("n_final", 1), ("max_hover_seeds", 1), ("max_tour_stops", 0),
                          ("tour_candidates", 1),
                          ("dp_cells", 10), ("n_random", 0), ("seed", 0),
                          ("screen_size", 0), ("screen_keep", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValidationError(name, f"must be an integer >= {low}", value)
        if self.workers is not None and (
                isinstance(self.workers, bool) or not isinstance(self.workers, (int, np.integer))
                or not 1 <= self.workers <= 64):
            raise ValidationError("workers", "must be an integer in [1, 64]", self.workers)
        if not isinstance(self.direct, bool):
            raise ValidationError("direct", "must be true or false", self.direct)
        _check_seed_counts(self)
        if isinstance(self.significance, bool) or not (
                isinstance(self.significance, (int, float)) and 0 <= self.significance <= 1):
            raise ValidationError("significance", "must be a number in [0, 1]", self.significance)
        if isinstance(self.dp_radius, bool) or not (
                isinstance(self.dp_radius, (int, float)) and self.dp_radius < 1e300
                and self.dp_radius >= 1):
            raise ValidationError("dp_radius", "must be a finite number >= 1", self.dp_radius)
        if not isinstance(self.nlp_options, dict):
            raise ValidationError("nlp_options", "must be a mapping", self.nlp_options)
        for key in ("n_intervals", "init"):
            if key in self.nlp_options:
                raise ValidationError(f"nlp_options.{key}", "is set by auto itself; use the "
                                      "auto options", self.nlp_options[key])
        try:  # the NLP's own checks (unknown keys, IPOPT option names), before any work
            get_method("nlp").parse_options(self.nlp_options)
        except ValidationError as err:
            name = err.field.removeprefix("options.")
            raise ValidationError(f"nlp_options.{name}", err.rule, err.value) from None


#: Most seeds ``auto`` polishes (each costs one coarse NLP solve).
MAX_SEEDS = 2000


def _check_seed_counts(options: AutoOptions) -> None:
    """Refuse options that would make more than :data:`MAX_SEEDS` seeds."""
    for name, high in (("max_tour_stops", 8), ("tour_candidates", 64),
                       ("max_hover_seeds", MAX_SEEDS), ("n_random", MAX_SEEDS)):
        if getattr(options, name) > high:
            raise ValidationError(name, f"must be <= {high} (auto polishes at most "
                                  f"{MAX_SEEDS} seeds, one coarse NLP solve each)",
                                  getattr(options, name))
    best = min(options.tour_candidates, options.max_hover_seeds)
    tours = sum(math.perm(best, stops) for stops in range(2, options.max_tour_stops + 1))
    total = 2 + options.max_hover_seeds + tours + options.n_random + int(options.dp)
    if total > MAX_SEEDS:
        raise ValidationError("n_random" if options.n_random else "max_tour_stops",
                              f"would make up to {total:,} seeds; auto polishes at most "
                              f"{MAX_SEEDS} (one coarse NLP solve each)",
                              options.n_random if options.n_random else options.max_tour_stops)


def _reachable(scenario: Scenario, point: np.ndarray) -> bool:
    if has_airspace(scenario):  # free, and reachable around the zones
        return reachable(scenario, point, 1e-9 * scenario.uav.max_speed * scenario.horizon)
    detour = np.linalg.norm(point - scenario.start) + np.linalg.norm(scenario.end - point)
    return bool(detour <= scenario.uav.max_speed * scenario.horizon * (1 - 1e-9))


def _seeds(
    scenario: Scenario, options: AutoOptions, optimum: StaticOptimum
) -> list[tuple[str, Any]]:
    """(name, factory) pairs; each factory returns a Trajectory (may raise)."""
    seeds: list[tuple[str, Any]] = [("straight", lambda: straight_trajectory(scenario, 1))]
    seeds.append(("flyhover", lambda: tour_trajectory(
        scenario, [default_hover_point(scenario, optimum)])))
    threshold = options.significance * optimum.value
    maxima = [np.asarray(m.point) for m in optimum.local_maxima if m.value >= threshold]
    maxima = maxima[: options.max_hover_seeds]
    for index, point in enumerate(maxima[1:], start=1):
        if _reachable(scenario, point):
            seeds.append((f"flyhover:max{index}", lambda p=point: tour_trajectory(scenario, [p])))
    best = maxima[: options.tour_candidates]
    dp_seed = options.dp and get_method("dp").accepts(scenario) is None
    most_stops = 1 if _tours_redundant(scenario, dp_seed) else options.max_tour_stops
    for stops in range(2, most_stops + 1):
        for order in itertools.permutations(range(len(best)), stops):
            points = [best[i] for i in order]
            nodes = [scenario.start, *points, scenario.end]
            length = sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(nodes))
            if length <= scenario.uav.max_speed * scenario.horizon * (1 - 1e-9):
                label = "tour:" + "-".join(f"max{i}" for i in order)
                seeds.append((label, lambda p=points: tour_trajectory(scenario, p)))
    if isinstance(scenario.objective, MaxMin):
        seeds.append(("timeshare", lambda: time_sharing_tour(scenario)[0]))
    if dp_seed:
        seeds.append(("dp", lambda: _dp_seed(scenario, options)))
    if scenario.propulsion is not None and (scenario.objective.uses_energy
                                            or energy_budgets(scenario)):
        # Energy in the problem: legs at V or v_mr, hover or circle at v_mp, the plan that
        # spends the budget best, the cheapest flight (uavap.solvers.energy_plans).
        for name, plan in energy_seeds(scenario):
            seeds.append((f"energy:{name}", lambda p=plan: p))
    rng = np.random.default_rng(options.seed)
    for index in range(options.n_random):
        point = _random_reachable_point(scenario, rng)
        seeds.append((f"random{index}", lambda p=point: tour_trajectory(scenario, [p])))
    return seeds


def _tours_redundant(scenario: Scenario, dp_seed: bool) -> bool:
    """True when the DP seed makes the tours of local maxima redundant.

    For an additive objective (the weighted sum) the lattice DP is the exact optimum over
    every lattice path, tours through the maxima included; on the 30 random scenarios of
    benchmarks/quality.py no tour reached a coarse optimum that a fly-hover or DP seed did
    not also reach, and on the default scenario they were 12 of 17 seeds. Fair objectives
    need tours (time sharing); zones and energy keep them too.
    """
    return (dp_seed and lattice_applies(scenario) and not has_airspace(scenario)
            and not energy_budgets(scenario))


def _random_reachable_point(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    centre = (scenario.start + scenario.end) / 2
    half = scenario.uav.max_speed * scenario.horizon / 2
    for _ in range(1000):
        point = centre + rng.uniform(-half, half, 2)
        if _reachable(scenario, point):
            return point
    return centre


def _in_parallel(function: Any, items: list[Any], workers: int, desc: str,
                 unit: str) -> list[Any]:
    """``[function(item) for item in items]`` on up to ``workers`` threads, in order.

    CasADi releases the GIL while IPOPT runs, so seeds polish side by side. A progress bar
    (``desc``) after two seconds. Ctrl-C cancels what has not started and waits for the
    running solves (each a short coarse NLP) before it propagates.
    """
    if workers <= 1 or len(items) <= 1:
        return list(with_progress(map(function, items), desc, unit=unit) if desc
                    else map(function, items))
    out: list[Any] = [None] * len(items)
    pool = ThreadPoolExecutor(max_workers=min(workers, len(items)),
                              thread_name_prefix="uavap-auto")
    try:
        futures = {pool.submit(function, item): index for index, item in enumerate(items)}
        with progress_bar(len(items) if desc else 0, desc or "auto", unit=unit) as bar:
            for future in as_completed(futures):
                out[futures[future]] = future.result()
                bar.update(1)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return out


def _dp_seed(scenario: Scenario, options: AutoOptions) -> Trajectory:
    reach = scenario.uav.max_speed * scenario.horizon
    grid_step = reach / options.dp_cells
    # The method itself, not run(): a seed needs no upper bound (the lens bound would be
    # computed here, beside the bound's own thread).
    dp = get_method("dp")
    result = dp.solve(scenario, dp.parse_options(
        {"grid_step": grid_step, "stencil": ("disk", options.dp_radius), "progress": False,
         "duality_gap": 1e-3}))  # a budget's price: a seed needs no tighter lattice optimum
    if not result.success:
        raise RuntimeError(f"DP seed failed: {result.status}: {result.message}")
    return result.trajectory


#: The start of auto's SCA candidate (a marker among the full-N jobs).
SCA_START = object()


@register(
    "auto", AutoOptions,
    accepts=problem_filter(smooth=True, constraints=(*AIRSPACE_KINDS, "energy_budget"),
                           method="auto"),
    summary="near-global: many seeds polished by one coarse NLP, the best re-solved at full N",
    refine_with="nlp",
)
def solve_auto(scenario: Scenario, options: AutoOptions) -> Result:
    """Seeds polished by a coarse NLP; the best re-solved at full N (module docstring)."""
    if has_airspace(scenario):  # without the zones first: if admissible, that is the answer
        result = solve_with_airspace(scenario, lambda sc: _solve_auto(sc, options))
    else:
        result = _solve_auto(scenario, options, bound=True)
    return _with_exact_plans(scenario, result)


def _with_exact_plans(scenario: Scenario, result: Result) -> Result:
    """``result``, or the exact ``flyhover`` or ``straight`` plan if that is better.

    The constructed plans on their own breakpoints (the arrival at the hover point exact;
    with zones, arcs as fine polygons) can beat the NLP's uniform grid by ~1e-5 (cases 20
    and 27 of ``benchmarks/quality.py --zones``): auto is never worse than they are. With
    zones this runs after :func:`solve_with_airspace`, whose relaxed answer, when
    admissible, is returned as it is; and it runs without zones too, so that a zone away
    from the answer still changes nothing.
    """
    sign = 1.0 if scenario.objective.sense == "max" else -1.0
    best, winner = result, None
    records = []
    for name in ("flyhover", "straight"):
        if get_method(name).accepts(scenario) is not None:
            continue
        started = time.perf_counter()
        record: dict[str, Any] = {"seed": f"{name}:exact", "direct": True}
        try:
            final = run(scenario, name, None)
            record.update(final_throughput=final.throughput, final_status=final.status,
                          final_objective=final.objective)
            if final.success and final.feasibility.feasible and (
                    not best.success or sign * final.objective > sign * best.objective):
                best, winner = final, record["seed"]
        except Exception as err:  # a failing construction is skipped, never fatal
            record.update(final_error=f"{type(err).__name__}: {err}")
        record["time_s"] = time.perf_counter() - started
        records.append(record)
    # Direct solves come first in stats["candidates"], the seeds keep their order.
    candidates = [*records, *result.stats.get("candidates", [])]
    stats = {**result.stats, "candidates": candidates, "n_seeds": len(candidates)}
    if winner is None:
        return replace(result, stats=stats)
    stats.update(winner=winner, iterations=result.stats.get("iterations", 0))
    # The bound (lens and lattice) of ``result`` holds for every plan of the scenario.
    return replace(best, method="auto", upper_bound=result.upper_bound, stats=stats,
                   message=f"best of {len(candidates)} seeds: {winner} ({best.message})")


class _NoThreshold(Exception):
    """No coarse plan came out feasible: the lattice waiting for its threshold stops."""


def _solve_auto(scenario: Scenario, options: AutoOptions, *, bound: bool = False) -> Result:
    """The seeds and solves of ``auto``.

    ``bound``: also the default solve's upper bound (the lens bound and the relaxed
    lattice), computed while the full-N solves run.
    """
    n_full = options.n_intervals or default_n_intervals(scenario)
    # A coarse step longer than ~2 altitudes no longer sees the features of C and can polish
    # a seed into the wrong basin (seen at K = 50, 100 altitudes wide, T = 8 T_min).
    resolving = math.ceil(scenario.uav.max_speed * scenario.horizon / (2 * scenario.uav.altitude))
    n_coarse = options.coarse_intervals or max(20, math.ceil(n_full / 4), resolving)
    n_coarse = min(n_coarse, n_full)
    # Both NLPs are alive at the end (multilevel grids add ~1/3): refuse before any work.
    peak = nlp_peak_bytes(scenario.n_users, [math.ceil(4 * n / 3) for n in
                                             {n_coarse, n_full}], expanded=False)
    check_memory(peak, "n_intervals", n_full, f"the NLPs of auto ({n_coarse:,} and "
                 f"{n_full:,} intervals, {scenario.n_users:,} users)",
                 "use fewer intervals (n_intervals, coarse_intervals)")
    optimum = static_optimum(scenario)
    # Every worker thread holds its own pair of NLPs: fewer workers where memory is short.
    workers = max(1, min(options.workers or default_threads(),
                         int(memory_budget() // max(peak, 1.0))))
    nlp_options = dict(options.nlp_options)
    if workers > 1:
        # The seeds run side by side: one evaluation thread per NLP (the same answer).
        nlp_options.setdefault("threads", 1)
    nlp = get_method("nlp")
    local = threading.local()

    def prepared(n: int) -> Any:
        """The solver of the calling thread on ``n`` intervals (DirectSolver is not thread-safe)."""
        solvers = local.__dict__.setdefault("solvers", {})
        if n not in solvers:
            solvers[n] = nlp.prepare(scenario, nlp.parse_options({**nlp_options,
                                                                  "n_intervals": n}))
        return solvers[n]

    # The default solve's bound runs on threads of its own, beside the seeds and the
    # full-N solves: the lens bound from the start, the relaxed lattice from the moment the
    # polished fly-hover seed's value (which prunes it) is known. One worker: both after
    # the full-N solves, with the same threshold (the same bound).
    lattice: list[Any] = []
    bound_runs: list[Any] = []
    bound_errors: list[BaseException] = []
    bound_wanted = bound and lattice_applies(scenario)

    def in_background(job: Any, *args: Any) -> None:
        def guarded() -> None:
            try:
                job(*args)
            except BaseException as err:  # re-raised at the join
                bound_errors.append(err)

        if workers > 1:
            thread = threading.Thread(target=guarded, daemon=True, name="uavap-auto-bound")
            thread.start()
            bound_runs.append(thread)
        else:
            bound_runs.append(guarded)

    # With workers, the lattice starts at once: its first level does not need the threshold
    # (the polished fly-hover seed's value), which it waits for only then.
    known = threading.Event()
    given: list[float | None] = []
    lattice_started = False

    def waited_threshold() -> float:
        known.wait()
        if given[0] is None:  # no feasible coarse plan: no lattice
            raise _NoThreshold
        return given[0]

    def lattice_job(threshold: Any) -> None:
        try:
            lattice.append(default_lattice(scenario, threshold))
        except _NoThreshold:
            lattice.append(None)

    def start_bound(threshold: float | None) -> None:
        nonlocal lattice_started
        if workers > 1 and bound_wanted:
            if not known.is_set():
                given.append(threshold)
                known.set()
        elif not lattice_started and threshold is not None:
            in_background(lattice_job, threshold)
        lattice_started = True

    if bound_wanted:
        in_background(scenario_upper_bound, scenario)  # cached for the result
        if workers > 1:
            in_background(lattice_job, waited_threshold)

    # The objective in the direction of better (min_energy is minimised).
    sign = 1.0 if scenario.objective.sense == "max" else -1.0
    prepared(n_coarse)  # bad NLP options fail here, before any seed

    def polish(item: tuple[str, Any], n: int = n_coarse) -> tuple[dict[str, Any], Any]:
        name, factory = item
        started = time.perf_counter()
        record: dict[str, Any] = {"seed": name}
        found = None
        try:
            seed_plan = factory()
            result = prepared(n).solve(init=seed_plan)
            record.update(coarse_throughput=result.throughput, coarse_status=result.status,
                          coarse_objective=result.objective)
            if result.success:
                found = (sign * result.objective, result, record)
                if bound_wanted and name == "flyhover" and n == n_coarse:
                    start_bound(result.objective)
        except Exception as err:  # a failing seed is skipped, never fatal
            record.update(error=f"{type(err).__name__}: {err}")
        record["time_s"] = time.perf_counter() - started
        return record, found

    try:
        seeds = _seeds(scenario, options, optimum)
        n_screen = max(10, n_coarse // 4)
        screening = (options.screen_size > 0 and len(seeds) > options.screen_keep
                     and scenario.n_users * n_coarse > options.screen_size and n_screen < n_coarse)
        screened: list[dict[str, Any]] = []
        if screening:
            # Many users make every coarse polish expensive: polish every seed on a grid 4x
            # coarser first, and only the best seed of each of the best distinct optima there
            # on the coarse grid (at K = 1000 the 22 seeds ended in 2 optima).
            first = _in_parallel(lambda item: polish(item, n_screen), seeds, workers,
                                 "auto: screening seeds", "seed")
            ranked = sorted(((found[0], index) for index, (_, found) in enumerate(first)
                             if found is not None), key=lambda item: -item[0])
            keep: list[tuple[float, int]] = []
            for value, index in ranked:
                if all(abs(value - other) > 1e-6 * max(1.0, abs(other)) for other, _ in keep):
                    keep.append((value, index))
                if len(keep) == options.screen_keep:
                    break
            chosen = {index for _, index in keep}
            for index, (record, found) in enumerate(first):
                record = {"seed": record["seed"], "screen_intervals": n_screen,
                          **{f"screen_{key.removeprefix('coarse_')}": value
                             for key, value in record.items() if key != "seed"}}
                screened.append(record)
                if index in chosen:
                    plan = found[1].trajectory
                    seeds[index] = (seeds[index][0], lambda plan=plan: plan)
            seeds = [seed for index, seed in enumerate(seeds) if index in chosen]
        outcomes = _in_parallel(polish, seeds, workers, "auto: seeds", "seed")
        candidates = [record for record, _ in outcomes]
        polished = [found for _, found in outcomes if found is not None]
        if screening:  # every seed's screening record; the ones left behind have only that
            by_name = {record["seed"]: record for record in candidates}
            candidates = [
                {**record, **by_name.get(record["seed"], {}),
                 "time_s": record["screen_time_s"]
                 + by_name.get(record["seed"], {}).get("time_s", 0.0)}
                for record in screened]

        polished.sort(key=lambda item: -item[0])
        distinct: list[tuple[float, Result, dict[str, Any]]] = []
        for item in polished:
            # Seeds that end in the same local optimum need only one re-solve.
            if all(abs(item[0] - other[0]) > 1e-7 * max(1.0, abs(other[0])) for other in distinct):
                distinct.append(item)
            if len(distinct) == options.n_final:
                break

        # The full-N solves: the best distinct coarse optima, then the starts auto must never
        # be worse than (the NLP's default start; for max-min, the time-sharing tour).
        jobs: list[tuple[dict[str, Any], Any]] = []
        for _, result, record in distinct:
            jobs.append((record, result if n_full == n_coarse else result.trajectory))
        direct_records: list[dict[str, Any]] = []
        if options.direct:
            direct_records.append({"seed": "nlp", "direct": True})
            jobs.append((direct_records[-1], None))
            if isinstance(scenario.objective, MaxMin):
                direct_records.append({"seed": "timeshare:full", "direct": True})
                jobs.append((direct_records[-1], lambda: time_sharing_tour(scenario)[0]))
            if not scenario.objective.additive:
                # A kinked or capped objective ranks the coarse optima less faithfully: the
                # straight start at full N too (max-min case 23 of quality.py: its coarse optimum
                # was not among the best two, and auto ended 7e-5 below nlp from straight).
                direct_records.append({"seed": "straight:full", "direct": True})
                jobs.append((direct_records[-1], "straight"))
            if not scenario.objective.additive and get_method("sca").accepts(scenario) is None:
                # SCA's convex sub-problems climb where IPOPT's Newton steps on an epigraph
                # stall (max-min case 7 of quality.py, 49 users: every NLP start ended at its
                # iteration limit near 0.5, SCA from fly-hover reached 2.049 in 5 s): its plan
                # is a candidate, and so is the NLP polished from it at full N.
                direct_records.append({"seed": "sca", "direct": True})
                jobs.append((direct_records[-1], SCA_START))

        def sca_solve(record: dict[str, Any]) -> Any:
            """SCA from fly-hover at full N, then the NLP from its plan: the better of both."""
            started = time.perf_counter()
            found = None
            try:
                sca = get_method("sca")  # the method itself: no bound needed here
                first = sca.solve(scenario, sca.parse_options({"n_intervals": n_full,
                                                               "init": "flyhover"}))
                record.update(sca_objective=first.objective, sca_status=first.status)
                if first.success:
                    found = (sign * first.objective, first, record)
                final = prepared(n_full).solve(init=first.trajectory)
                record.update(final_throughput=final.throughput, final_status=final.status,
                              final_objective=final.objective)
                if final.success and (found is None or sign * final.objective > found[0]):
                    found = (sign * final.objective, final, record)
            except Exception as err:  # a failing candidate is skipped, never fatal
                record.update(final_error=f"{type(err).__name__}: {err}")
            record["time_s"] = time.perf_counter() - started
            return found

        def final_solve(job: tuple[dict[str, Any], Any]) -> Any:
            record, start = job
            if start is SCA_START:
                return sca_solve(record)
            started = time.perf_counter()
            found = None
            try:
                if isinstance(start, Result):  # n_full == n_coarse: the coarse optimum itself
                    final = start
                else:
                    init = start() if callable(start) else start
                    solver = prepared(n_full)
                    final = solver.solve() if init is None else solver.solve(init=init)
                record.update(final_throughput=final.throughput, final_status=final.status,
                              final_objective=final.objective)
                if final.success:
                    found = (sign * final.objective, final, record)
            except Exception as err:
                record.update(final_error=f"{type(err).__name__}: {err}")
            record["time_s"] = record.get("time_s", 0.0) + time.perf_counter() - started
            return found

        if bound_wanted and not lattice_started and polished:
            # No polished fly-hover seed: any feasible plan's value may prune the lattice.
            start_bound(max(polished, key=lambda item: item[0])[1].objective)
        finals = [found for found in _in_parallel(final_solve, jobs, workers, "", "solve")
                  if found is not None]
    finally:
        if not known.is_set():  # never leave the lattice thread waiting
            given.append(None)
            known.set()
    for thread_or_job in bound_runs:
        if isinstance(thread_or_job, threading.Thread):
            thread_or_job.join()
        else:
            thread_or_job()
    if bound_errors:
        raise bound_errors[0]
    # Their records come first in stats["candidates"] (the seeds' keep their order).
    candidates = direct_records + candidates
    stats: dict[str, Any] = {
        "workers": workers,
        "n_intervals": n_full,
        "coarse_intervals": n_coarse,
        "n_seeds": len(candidates),
        "candidates": candidates,
        "static_optimum": list(optimum.point),
    }
    if not finals:
        try:
            fallback = tour_trajectory(scenario, [default_hover_point(scenario, optimum)],
                                       n_intervals=n_full)
        except ValidationError:  # no admissible fly-hover-fly plan fits (zones)
            fallback = straight_trajectory(scenario, n_full)
        return make_result(scenario, fallback, method="auto", status=ERROR,
                           message="every candidate failed; returning the fly-hover-fly plan",
                           stats={**stats, "winner": None})
    _, best, record = max(finals, key=lambda item: item[0])
    stats.update(
        winner=record["seed"],
        iterations=sum(int(r.stats.get("iterations", 0)) for _, r, _ in finals),
        final_nlp_stats=dict(best.stats),
    )
    result = replace(
        best, method="auto", stats=stats,
        message=f"best of {len(candidates)} seeds: {record['seed']} ({best.message})",
    )
    if lattice and lattice[0] is not None:
        result = with_lattice_bound(with_upper_bound(result), lattice=lattice[0])
    return result
