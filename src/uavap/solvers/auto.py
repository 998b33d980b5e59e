"""``method="auto"``: near-global answers from many seeds polished by the NLP.

The problem is non-convex: the NLP from a naive start often lands in a poor local optimum
(on the default scenario the straight start detours to the secondary pair of users and
loses 11-20 % for T = 12..24). ``auto`` therefore

1. builds seeds: ``straight``; ``flyhover`` through x* and through every other significant
   local maximum of C that can be visited; tours through two or three of the best local
   maxima where the horizon allows; a DP solution on a coarse lattice sized to the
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
   the NLP polish of the large-T plan); and returns the best feasible answer.

For max-min fairness the seeds also include the fly-hover tour through the time-sharing
hover points (:func:`uavap.solvers.baselines.time_sharing_tour`).

A seed that fails is recorded in ``stats["candidates"]`` and skipped, never fatal.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from uavap.analysis.static import StaticOptimum, static_optimum
from uavap.errors import ValidationError
from uavap.model.energy_problems import energy_budgets
from uavap.model.limits import check_memory, nlp_peak_bytes
from uavap.model.objective import MaxMin
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import ERROR, Result, make_result
from uavap.solvers.base import get_method, problem_filter, register, run
from uavap.solvers.baselines import (
    check_intervals,
    default_hover_point,
    default_n_intervals,
    straight_trajectory,
    time_sharing_tour,
    tour_trajectory,
)
from uavap.solvers.energy_plans import energy_seeds
from uavap.util import with_progress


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
        Tours visit 2..max_tour_stops of the best local maxima (0 or 1: no tours).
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

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_intervals", check_intervals(self.n_intervals))
        object.__setattr__(self, "coarse_intervals", check_intervals(self.coarse_intervals))
        if self.n_intervals is not None and self.n_intervals < 2:
            raise ValidationError("n_intervals", "must be >= 2", self.n_intervals)
        for name, low in (("n_final", 1), ("max_hover_seeds", 1), ("max_tour_stops", 0),
                          ("tour_candidates", 1),
                          ("dp_cells", 10), ("n_random", 0), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValidationError(name, f"must be an integer >= {low}", value)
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
    for stops in range(2, options.max_tour_stops + 1):
        for order in itertools.permutations(range(len(best)), stops):
            points = [best[i] for i in order]
            nodes = [scenario.start, *points, scenario.end]
            length = sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(nodes))
            if length <= scenario.uav.max_speed * scenario.horizon * (1 - 1e-9):
                label = "tour:" + "-".join(f"max{i}" for i in order)
                seeds.append((label, lambda p=points: tour_trajectory(scenario, p)))
    if isinstance(scenario.objective, MaxMin):
        seeds.append(("timeshare", lambda: time_sharing_tour(scenario)[0]))
    if options.dp and get_method("dp").accepts(scenario) is None:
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


def _random_reachable_point(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    centre = (scenario.start + scenario.end) / 2
    half = scenario.uav.max_speed * scenario.horizon / 2
    for _ in range(1000):
        point = centre + rng.uniform(-half, half, 2)
        if _reachable(scenario, point):
            return point
    return centre


def _dp_seed(scenario: Scenario, options: AutoOptions) -> Trajectory:
    reach = scenario.uav.max_speed * scenario.horizon
    grid_step = reach / options.dp_cells
    result = run(scenario, "dp", {"grid_step": grid_step, "stencil": ("disk", options.dp_radius),
                                  "progress": False})
    if not result.success:
        raise RuntimeError(f"DP seed failed: {result.status}: {result.message}")
    return result.trajectory


@register(
    "auto", AutoOptions,
    accepts=problem_filter(smooth=True, constraints=("energy_budget",), method="auto"),
    summary="near-global: many seeds polished by one coarse NLP, the best re-solved at full N",
    refine_with="nlp",
)
def solve_auto(scenario: Scenario, options: AutoOptions) -> Result:
    """Seeds polished by a coarse NLP; the best re-solved at full N (module docstring)."""
    n_full = options.n_intervals or default_n_intervals(scenario)
    # A coarse step longer than ~2 altitudes no longer sees the features of C and can polish
    # a seed into the wrong basin (seen at K = 50, 100 altitudes wide, T = 8 T_min).
    resolving = math.ceil(scenario.uav.max_speed * scenario.horizon / (2 * scenario.uav.altitude))
    n_coarse = options.coarse_intervals or max(20, math.ceil(n_full / 4), resolving)
    n_coarse = min(n_coarse, n_full)
    # Both NLPs are alive at the end (multilevel grids add ~1/3): refuse before any work.
    check_memory(nlp_peak_bytes(scenario.n_users, [math.ceil(4 * n / 3) for n in
                                                  {n_coarse, n_full}], expanded=False),
                 "n_intervals", n_full, f"the NLPs of auto ({n_coarse:,} and {n_full:,} "
                 f"intervals, {scenario.n_users:,} users)",
                 "use fewer intervals (n_intervals, coarse_intervals)")
    optimum = static_optimum(scenario)
    nlp_options = dict(options.nlp_options)
    nlp = get_method("nlp")

    def prepared(n: int) -> Any:
        return nlp.prepare(scenario, nlp.parse_options({**nlp_options, "n_intervals": n}))

    # The objective in the direction of better (min_energy is minimised).
    sign = 1.0 if scenario.objective.sense == "max" else -1.0
    coarse = prepared(n_coarse)
    candidates: list[dict[str, Any]] = []
    polished: list[tuple[float, Result, dict[str, Any]]] = []
    for name, factory in with_progress(_seeds(scenario, options, optimum), "auto: seeds",
                                       unit="seed"):
        started = time.perf_counter()
        record: dict[str, Any] = {"seed": name}
        try:
            seed_plan = factory()
            result = coarse.solve(init=seed_plan)
            record.update(coarse_throughput=result.throughput, coarse_status=result.status,
                          coarse_objective=result.objective)
            if result.success:
                polished.append((sign * result.objective, result, record))
        except Exception as err:  # a failing seed is skipped, never fatal
            record.update(error=f"{type(err).__name__}: {err}")
        record["time_s"] = time.perf_counter() - started
        candidates.append(record)

    finals: list[tuple[float, Result, dict[str, Any]]] = []
    polished.sort(key=lambda item: -item[0])
    distinct: list[tuple[float, Result, dict[str, Any]]] = []
    for item in polished:
        # Seeds that end in the same local optimum need only one re-solve.
        if all(abs(item[0] - other[0]) > 1e-7 * max(1.0, abs(other[0])) for other in distinct):
            distinct.append(item)
        if len(distinct) == options.n_final:
            break
    full = coarse if n_full == n_coarse else None
    for _, result, record in distinct:
        started = time.perf_counter()
        try:
            if full is None:
                full = prepared(n_full)
            final = full.solve(init=result.trajectory) if full is not coarse else result
            record.update(final_throughput=final.throughput, final_status=final.status,
                          final_objective=final.objective)
            if final.success:
                finals.append((sign * final.objective, final, record))
        except Exception as err:
            record.update(final_error=f"{type(err).__name__}: {err}")
        record["time_s"] += time.perf_counter() - started

    direct_records: list[dict[str, Any]] = []
    if options.direct:
        # Full-N solves from the starts auto must never be worse than.
        # Their records come first in stats["candidates"] (the seeds' keep their order).
        direct: list[tuple[str, Any]] = [("nlp", None)]
        if isinstance(scenario.objective, MaxMin):
            direct.append(("timeshare:full", lambda: time_sharing_tour(scenario)[0]))
        for name, factory in direct:
            started = time.perf_counter()
            record = {"seed": name, "direct": True}
            try:
                if full is None:
                    full = prepared(n_full)
                final = full.solve() if factory is None else full.solve(init=factory())
                record.update(final_throughput=final.throughput, final_status=final.status,
                              final_objective=final.objective)
                if final.success:
                    finals.append((sign * final.objective, final, record))
            except Exception as err:
                record.update(final_error=f"{type(err).__name__}: {err}")
            record["time_s"] = time.perf_counter() - started
            direct_records.append(record)
        candidates = direct_records + candidates

    stats: dict[str, Any] = {
        "n_intervals": n_full,
        "coarse_intervals": n_coarse,
        "n_seeds": len(candidates),
        "candidates": candidates,
        "static_optimum": list(optimum.point),
    }
    if not finals:
        fallback = tour_trajectory(scenario, [default_hover_point(scenario, optimum)],
                                   n_intervals=n_full)
        return make_result(scenario, fallback, method="auto", status=ERROR,
                           message="every candidate failed; returning the fly-hover-fly plan",
                           stats={**stats, "winner": None})
    _, best, record = max(finals, key=lambda item: item[0])
    stats.update(
        winner=record["seed"],
        iterations=sum(int(r.stats.get("iterations", 0)) for _, r, _ in finals),
        final_nlp_stats=dict(best.stats),
    )
    return replace(
        best, method="auto", stats=stats,
        message=f"best of {len(candidates)} seeds: {record['seed']} ({best.message})",
    )
