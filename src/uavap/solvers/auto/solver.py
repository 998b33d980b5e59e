"""``auto`` itself: the seeds polished side by side, the full-N solves, the bound's threads."""

from __future__ import annotations

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import replace
from typing import Any

from uavap.analysis.cellbound import lattice_applies
from uavap.analysis.static import static_optimum
from uavap.errors import ValidationError
from uavap.model.airspace import AIRSPACE_KINDS, has_airspace
from uavap.model.limits import check_memory, memory_budget, nlp_peak_bytes
from uavap.model.objective import MaxMin
from uavap.model.scenario import Scenario
from uavap.result import ERROR, Result, make_result
from uavap.solvers.airspace_plans import solve_with_airspace
from uavap.solvers.auto.options import AutoOptions
from uavap.solvers.auto.seeds import _seeds
from uavap.solvers.base import (
    get_method,
    problem_filter,
    register,
    run,
    scenario_upper_bound,
    with_upper_bound,
)
from uavap.solvers.baselines import (
    default_hover_point,
    default_n_intervals,
    straight_trajectory,
    time_sharing_tour,
    tour_trajectory,
)
from uavap.solvers.lattice import default_lattice, default_potential, with_lattice_bound
from uavap.util import default_threads, progress_bar, with_progress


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
    # full-N solves, both from the start: the lens bound, and the relaxed lattice, whose
    # first level needs no threshold; it waits for the polished fly-hover seed's value
    # (which prunes it) only then. One worker: both after the full-N solves, with the same
    # threshold (the same bound).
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

    def give_threshold(threshold: float | None) -> None:
        if not known.is_set():  # the first value counts
            given.append(threshold)
            known.set()

    def start_bound(threshold: float) -> None:
        nonlocal lattice_started
        if workers > 1:
            give_threshold(threshold)  # to the lattice thread started below
        elif not lattice_started:
            in_background(lattice_job, threshold)
        lattice_started = True

    potential: list[Any] = []
    if bound_wanted:
        in_background(scenario_upper_bound, scenario)  # cached for the result
        # On a thin lens also a potential, with fixed work (None elsewhere).
        in_background(lambda: potential.append(default_potential(scenario)))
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
        give_threshold(None)  # never leave the lattice thread waiting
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
    found = potential[0] if potential else None
    if lattice and lattice[0] is not None:
        result = with_lattice_bound(with_upper_bound(result), lattice=lattice[0],
                                    potential=found)
    elif found is not None:  # the lattice the front door adds where auto has none, here
        result = with_lattice_bound(with_upper_bound(result), potential=found)
    return result
