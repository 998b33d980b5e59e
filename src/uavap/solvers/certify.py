"""Certified answers: ``solve(..., certify=TOL)`` with the relaxed-lattice bound.

(The default ``auto`` solve attaches a budgeted lattice: :mod:`uavap.solvers.lattice`.)

* :func:`certify` (``solve(..., certify=TOL, time_limit=S)``, ``uavap solve --certify``):
  refines the lattice around the plans that can still beat the answer until the gap is at
  most TOL or the time is up; where the bound's best relaxed path leaves the answer's
  path, the NLP is started from it (a plan the seeds missed), and a better plan replaces
  the answer and raises the pruning threshold.

It also runs the potential bound (:mod:`uavap.analysis.potential`, no relaxed speed) and
keeps the smaller: on short horizons (T <= 1.25 T_min, a thin lens) first, with most of the
time and every core; up to 3 T_min on a thread of its own beside the lattice (each with all
the time left; the first to meet the tolerance stops the other). Where the potential is
not running beside it, the lattice uses every core (its backward passes beside its forward
ones) and, once loaded, the compiled max filter (:func:`prepare`,
:mod:`uavap.analysis.cellkernel`).

``stats["bound"]`` records which bound is attached (``method``: ``"lens"``, ``"relaxed
lattice"`` or ``"potential"``), the values and the lattice's resolution; ``stats["certify"]``
the tolerance, the achieved gap, whether it was met, the time spent, the NLP re-seeds and
(``"potential"``) the potential bound's values.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import Any

import numpy as np

from uavap.analysis import cellkernel
from uavap.analysis.cellbound import LatticeBound, lattice_applies, objective_lattice_bound
from uavap.analysis.potential_fit import PotentialRun, potential_upper_bound, stretch
from uavap.errors import ValidationError
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result
from uavap.solvers.base import get_method
from uavap.solvers.lattice import (
    DEFAULT_BUDGET,
    DEFAULT_POTENTIAL_STRETCH,
    bound_stats,
    combined,
    threshold_of,
)
from uavap.util import default_threads

#: Default time limit of ``certify`` in seconds.
DEFAULT_TIME_LIMIT = 60.0
#: The refinement schedules certify runs (options of relaxed_lattice_bound; see
#: PROBE_SHARE for the order). The first refines the lens caps twice as long as the default
#: solve's lattice (32 rounds, 16 per later level: they are exact where the plan flies
#: straight from the start or to the end) with V delta / g = 1.5 instead of 2 (less
#: dilation per cell): on the default scenario with --certify 0.002 --time-limit 10 the gap
#: went 2.91 -> 2.78 % (T = 12), 0.324 -> 0.317 % (T = 20), 0.260 -> 0.215 % (T = 24),
#: 0.159 -> 0.154 % (T = 40) against 16 rounds at ratio 2. With second-order lens caps, 6
#: sub-steps per half step instead of 4 (finer time pieces for the caps; finer reward pieces
#: alone gave nothing): 0.2015 -> 0.190 % at T = 24 (met), 2.77 -> 2.73 % at T = 12. The
#: second (time halved every other level: V delta / g grows) suits short horizons, where
#: the relaxed speed decides; the third (time halved where the level's relaxed path says
#: so, V delta / g up to 64: the max filter's work grows with it, which the time prediction
#: does not see) took quality.py's random cases (--certify 0.005 --time-limit 30) from a
#: median of 0.90 to 0.79 % and a max of 13.4 to 6.9 % (case 8, T = 1.11 T_min).
SCHEDULES: tuple[dict[str, Any], ...] = (
    {"ratio": 1.5, "lens_boxes": (20_000, 32), "substeps": 6},
    {"refine_time_every": 2},
    {"refine_time_every": 0, "max_ratio": 64.0})
#: Each schedule first runs in this share of certify's time (a probe: its coarse levels); then, the
#: smallest bound at equal time first (:func:`_ranked`), each runs again with all the time left.
#: Against the schedules in turn (two thirds of the time to the first, the rest to the next, what
#: that left to the third): the default scenario at T = 20 went 0.268 -> 0.243 % (T = 12, 24, 40
#: unchanged); the random cases improved in 6 (case 1 4.6 -> 3.6 %, 17 2.0 -> 1.4 %, 26 3.1 ->
#: 2.3 %), got worse in 1 (case 7, 2.2 -> 3.0 %, its first schedule's probe ranks it last), median
#: and max unchanged (0.79 and 6.85 %). A final run goes on from its probe (its levels, lens tiling
#: and next level: ``relaxed_lattice_bound(..., resume=)``) instead of running the probe's levels
#: again, so the finals keep the probes' share of the time (the random cases: docs/theory.md,
#: "Speed").
PROBE_SHARE = 0.1
#: On short horizons (T at most this times the direct flight's time: a thin lens, where the
#: lattice's relaxed speed decides) certify first spends POTENTIAL_SHARE of its time on the
#: potential bound (:mod:`uavap.analysis.potential`, all cores) and keeps the smaller bound:
#: on the default scenario at T = 12 (1.06 T_min) 0.15-0.16 % in 10 s where the lattice
#: gives 2.73 %; quality.py's case 8 (1.11 T_min) 6.85 -> 0.66 %, case 13 0.40 -> 0.12 %.
#: Up to POTENTIAL_BESIDE_STRETCH it runs on one core beside the lattice (which uses one),
#: both with all the time: quality.py's case 2 (1.51 T_min) 3.98 -> 1.14 %, case 24 (1.26)
#: 2.80 -> 2.33 %, case 1 (2.18) 4.62 -> 3.87 %; cases 0, 3, 16, 22, 27 (1.47-2.58) stay
#: the lattice's (measured with --jobs 1; the 0.66 -> 0.56 % of case 16 is that alone).
POTENTIAL_MAX_STRETCH = DEFAULT_POTENTIAL_STRETCH  # the default solve's (solvers.lattice)
POTENTIAL_SHARE = 0.85
POTENTIAL_BESIDE_STRETCH = 3.0
#: Beside the lattice, the potential's share of the time left (its rounds and refits are
#: predicted to end within it; the rest is the join's margin).
POTENTIAL_BESIDE_SHARE = 0.95
#: Seconds left below which the potential is not run beside the lattice: on a wide lens its
#: fit alone takes 5-15 s (default scenario, T = 20: 15 s at M = 64), and in 10 s it only
#: took a core from the lattice (T = 20: 0.243 -> 0.268 %).
POTENTIAL_BESIDE_MIN_TIME = 15.0
#: Beside the lattice, the potential stops (no refit) once a finished bound of it has a gap
#: more than this times the lattice's (or the tolerance), and the lattice takes its core
#: back from its next level on; it stops too when a fit's sampled value (at most its bound)
#: is above the best bound so far. On quality.py's case 16 (1.72 T_min) the potential's
#: bound was 1.6 % above the answer where the lattice's was 0.6 %, and the lattice on both
#: cores gave 0.53 % instead of 0.65 %. Checked after its refine rounds, not within them:
#: the first rounds are far looser (default scenario at 1.3 T_min: 2.45, 0.68, 0.30, 0.18,
#: 0.15 % above the answer), and stopped there the potential had lost a bound it would win.
POTENTIAL_HOPELESS = 2.0
#: Seconds left below which the potential is not tried (a fit cut short gives a poor phi:
#: at T = 12 the bound was 13.2 in 2.3 s and 8.65 in 8.5 s).
POTENTIAL_MIN_TIME = 4.0
#: Seconds from which certify loads the lattice's compiled kernel (:func:`prepare` during
#: the solve; certify called on its own, before its probes): ~0.6 s from numba's disk
#: cache, ~1.5 s for a first compilation.
KERNEL_MIN_TIME = 10.0
#: A relaxed path farther than this (in altitudes) from the plan at some time seeds the NLP.
SEED_DISTANCE = 0.5
#: Seconds left below which no NLP re-start is tried. Each re-start runs under IPOPT's
#: ``max_wall_time`` of the time left: quality.py's case 7 had started one with 0.95 s left
#: that took 2.9 s (certify ended at 32 s of its 30).
MIN_RESEED_TIME = 0.1
#: A re-seeded plan replaces the answer only when it is better by this relative margin: the
#: NLP from a path near the answer's returns the same optimum up to round-off (1e-15), which
#: is no better plan (quality.py counted 8 such "improvements" in 30 cases).
IMPROVE_RTOL = 1e-9


def check_certify(tol: Any, time_limit: Any) -> tuple[float | None, float | None]:
    """Validate ``certify`` and ``time_limit`` (ValidationError naming the field)."""
    out = []
    for name, value, low in (("certify", tol, 0.0), ("time_limit", time_limit, 0.0)):
        if value is None:
            out.append(None)
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValidationError(name, "must be a number", value)
        try:
            number = float(value)
        except OverflowError:
            raise ValidationError(name, "must be a finite number", value) from None
        if not math.isfinite(number) or number <= low:
            raise ValidationError(name, f"must be a finite number > {low:g}", value)
        out.append(number)
    if out[1] is not None and out[0] is None:
        raise ValidationError("time_limit", "is only used with certify (the tolerance)",
                              time_limit)
    return out[0], out[1]


def prepare(scenario: Any, time_limit: float | None) -> None:
    """Load the lattice's compiled kernel on a thread of its own, while the solve runs.

    Certify's lattices run for seconds, worth numba's load (~0.6 s, :mod:`uavap.analysis.
    cellkernel`); loaded during certify itself it takes that from certify's time, holding
    the GIL. Certify's lattices use the kernel once it is there (:func:`certify` called on
    its own loads it before its probes). Only for time limits of
    :data:`KERNEL_MIN_TIME` or more, and not on thin lenses, where the potential takes most
    of the time. The thread may outlive the solve (a daemon: it never holds the process).
    """
    limit = DEFAULT_TIME_LIMIT if time_limit is None else time_limit
    if not isinstance(scenario, Scenario) or not lattice_applies(scenario):
        return
    if stretch(scenario) <= POTENTIAL_MAX_STRETCH:
        return
    # numba's import itself is the warm-up's: the solve does not wait for it.
    if (cellkernel.AVAILABLE and limit >= KERNEL_MIN_TIME and not cellkernel.ready()
            and not cellkernel.warming()):
        threading.Thread(target=cellkernel.warm_up, daemon=True, name="uavap-kernel").start()


def _tightest(bound: float | None, potential: PotentialRun | None) -> float | None:
    """The smaller of a bound and the potential bound's value."""
    if potential is None or not math.isfinite(potential.value):
        return bound
    return potential.value if bound is None else min(bound, potential.value)


def _gap(result: Result, bound: float | None) -> float | None:
    if bound is None:
        return None
    return result.scenario.objective.gap(result.scenario, result.objective, bound)


def _seed_from(result: Result, lattice: LatticeBound) -> Trajectory | None:
    """The bound's relaxed path when it leaves the answer's path, as a plan to start from."""
    path, times = lattice.path, lattice.path_times
    if path.shape[0] < 3:
        return None
    plan = result.trajectory.sample(times)
    far = float(np.max(np.linalg.norm(path - plan, axis=1)))
    if far < SEED_DISTANCE * result.scenario.uav.altitude:
        return None
    return Trajectory(times, path)


def _ranked(probed: dict[int, LatticeBound], n_schedules: int) -> list[int]:
    """The schedules in the order of their finals: the smallest bound at equal time first.

    A probe ends where its next level would not fit in its share, so probes end at
    different times; each is ranked by the smallest value its levels had reached by the
    time the shortest probe ended. Schedules whose probe ran no level come last.
    """
    def value_by(lattice: LatticeBound, seconds: float) -> float:
        spent, best = 0.0, math.inf
        for level in lattice.levels:
            spent += level.time_s
            if spent > seconds * (1 + 1e-9) and math.isfinite(best):
                break
            best = min(best, level.value)
        return best

    common = min((sum(level.time_s for level in lattice.levels)
                  for lattice in probed.values()), default=0.0)
    key = {index: value_by(lattice, common) for index, lattice in probed.items()}
    return sorted(range(n_schedules), key=lambda i: (key.get(i, math.inf), i))


def _improves(trial: Result, best: Result) -> bool:
    """Whether ``trial`` is a successful plan better than ``best`` beyond round-off."""
    if not trial.success:
        return False
    if not best.success:  # any successful plan beats a failed or infeasible one
        return True
    margin = IMPROVE_RTOL * abs(best.objective)
    if trial.scenario.objective.sense == "max":
        return trial.objective > best.objective + margin
    return trial.objective < best.objective - margin


def certify(result: Result, tol: float, time_limit: float | None = None,
            started: float | None = None) -> Result:
    """Tighten ``result``'s bound (and maybe its plan) until the gap is at most ``tol``.

    Parameters
    ----------
    result : Result
        The answer of a solve (its bound already attached).
    tol : float
        Target relative gap.
    time_limit : float, optional
        Seconds from ``started`` (default :data:`DEFAULT_TIME_LIMIT`).
    started : float, optional
        ``time.perf_counter()`` when the solve began (default now).

    Returns
    -------
    Result
        With the tightest bound found and ``stats["certify"]``.
    """
    started = time.perf_counter() if started is None else started
    limit = DEFAULT_TIME_LIMIT if time_limit is None else time_limit
    sc = result.scenario
    prior = result.stats.get("bound") or {}
    lens = prior.get("lens", result.upper_bound)  # the lens bound, before any lattice
    record: dict[str, Any] = {"tol": tol, "time_limit": limit, "reseeds": []}
    lattice: LatticeBound | None = None
    best = result
    # The potential bound runs on a thread of its own beside the lattice (both hold the
    # GIL only between numpy's loops and HiGHS's LPs), each with all the time left; the
    # first to meet the tolerance stops the other.
    potential_stop, lattice_stop = threading.Event(), threading.Event()
    potential_runs: list[PotentialRun] = []
    potential_errors: list[BaseException] = []
    potential_thread: threading.Thread | None = None
    thin = stretch(sc)
    alone = thin <= POTENTIAL_MAX_STRETCH  # a thin lens: the potential first, all cores
    if (not alone and lattice_applies(sc) and limit >= KERNEL_MIN_TIME
            and not cellkernel.warming() and cellkernel.wanted(limit)):
        cellkernel.warm_up()  # no solve ran beside (prepare): load it before the probes
    if lattice_applies(sc) and thin <= POTENTIAL_BESIDE_STRETCH:
        remaining = limit - (time.perf_counter() - started)
        gap = _gap(best, best.upper_bound)
        needed = POTENTIAL_MIN_TIME if alone else POTENTIAL_BESIDE_MIN_TIME
        if remaining >= needed and (gap is None or gap > tol):
            weights = np.asarray(sc.objective.rate_weights(sc), dtype=float)
            budget = (POTENTIAL_SHARE if alone else POTENTIAL_BESIDE_SHARE) * remaining

            def meets(value: float) -> bool:
                gap = _gap(best, value)
                return gap is not None and gap <= tol

            def known() -> float | None:  # the best bound so far, the lattice's included
                return combined(best, lattice)

            def give_up(value: float) -> bool:
                # A finished bound too far behind the lattice's to be worth its core.
                if alone or lattice is None:
                    return False
                gap, ahead = _gap(best, value), _gap(best, lattice.value)
                return (gap is not None and ahead is not None
                        and gap > POTENTIAL_HOPELESS * max(ahead, tol))

            def potential_job() -> None:
                try:
                    found = potential_upper_bound(
                        sc, time_limit=budget, weights=weights, ceiling=known,
                        workers=None if alone else 1, stop=potential_stop, enough=meets,
                        give_up=give_up)
                    potential_runs.append(found)
                    met = _gap(best, _tightest(best.upper_bound, found))
                    if met is not None and met <= tol:
                        lattice_stop.set()
                except BaseException as err:  # re-raised at the join
                    potential_errors.append(err)
                    lattice_stop.set()

            potential_thread = threading.Thread(target=potential_job, daemon=True,
                                                name="uavap-certify-potential")
            potential_thread.start()
            if alone:
                potential_thread.join()

    def join_potential(stop_it: bool) -> PotentialRun | None:
        # ``stop_it``: the lattice met the tolerance (else the potential has its time).
        if stop_it:
            potential_stop.set()
        if potential_thread is not None:
            potential_thread.join()
        if potential_errors:
            raise potential_errors[0]
        return potential_runs[0] if potential_runs else None

    def potential_so_far() -> PotentialRun | None:
        return potential_runs[0] if potential_runs else None

    # Whatever happens to the lattice, the potential's thread ends with certify.
    try:
        if lattice_applies(sc):
            nlp = get_method("nlp")
            can_seed = nlp.accepts(sc) is None

            def run(schedule: dict[str, Any], share: float, stage: str,
                    resume: LatticeBound | None = None) -> LatticeBound | None:
                # One lattice within ``share`` seconds (a final run goes on from its probe);
                # after a final run, the NLP from its relaxed path if it leaves the plan (a
                # better plan replaces the answer, raising the threshold; a probe's path is
                # a coarse one, and its final run follows).
                nonlocal best, lattice

                def threads() -> int:  # asked per level: every core once the potential ends
                    beside = potential_thread is not None and potential_thread.is_alive()
                    return 1 if beside else default_threads()

                lattice_now = objective_lattice_bound(
                    sc, threshold_of(best), rtol=tol, time_limit=share, max_levels=14,
                    stop=lattice_stop, workers=threads,
                    compiled=cellkernel.ready(), keep_state=stage == "probe",
                    resume=resume, **schedule)
                if lattice_now is None or not lattice_now.levels:  # no time for a level
                    return None
                if lattice is None or lattice_now.value < lattice.value:
                    lattice = lattice_now
                record.setdefault("schedules", []).append(
                    {**schedule, "stage": stage, "value": lattice_now.value,
                     "levels": len(lattice_now.levels), "grid_step": lattice_now.grid_step})
                gap = _gap(best, _tightest(combined(best, lattice), potential_so_far()))
                if (gap is not None and gap <= tol) or not can_seed or stage != "final":
                    return lattice_now
                if resume is not None and len(lattice_now.levels) == len(resume.levels):
                    return lattice_now  # no level beyond its probe's: the probe's coarse path
                seed = _seed_from(best, lattice_now)
                remaining = limit - (time.perf_counter() - started)
                if seed is None or remaining < MIN_RESEED_TIME:
                    return lattice_now
                # One IPOPT run on IPOPT's own clock keeps the re-start within the time
                # limit (max_wall_time is per run: a multilevel solve makes several, and
                # falls back to another); a plan cut short replaces nothing.
                trial = nlp.solve(sc, nlp.parse_options(
                    {"n_intervals": best.n_intervals, "init": seed, "multilevel": False,
                     "ipopt_options": {"max_wall_time": remaining}}))
                improved = _improves(trial, best)
                record["reseeds"].append({"objective": float(trial.objective),
                                          "status": trial.status, "improved": bool(improved)})
                if improved:
                    best = dataclasses.replace(
                        trial, method=result.method, upper_bound=result.upper_bound,
                        message=f"{result.message}; improved by the NLP from the bound's path",
                        stats={**result.stats, "reseed_nlp": dict(trial.stats)})
                return lattice_now

            def time_left() -> float | None:
                # None once the gap is met (by either bound) or the time is up.
                gap = _gap(best, _tightest(combined(best, lattice), potential_so_far()))
                remaining = limit - (time.perf_counter() - started)
                done = (gap is not None and gap <= tol) or lattice_stop.is_set()
                return None if done or remaining <= 0 else remaining

            # Each refinement schedule first runs in a share of the time (its coarse levels
            # cost little); then, best first, each goes on from its probe with all the time
            # left: a run whose next level would not fit leaves its time to the next. A
            # schedule whose probe ran no level comes last.
            probed: dict[int, LatticeBound] = {}
            total = time_left()
            for index, schedule in enumerate(SCHEDULES):
                remaining = time_left()
                if remaining is None or total is None:
                    break
                probe = run(schedule, min(total * PROBE_SHARE, remaining), "probe")
                if probe is not None:
                    probed[index] = probe
            for index in _ranked(probed, len(SCHEDULES)):
                remaining = time_left()
                if remaining is None:
                    break
                run(SCHEDULES[index], remaining, "final", resume=probed.pop(index, None))
    except BaseException:
        potential_stop.set()
        if potential_thread is not None:
            potential_thread.join()
        raise
    lattice_gap = _gap(best, combined(best, lattice))
    potential = join_potential(lattice_gap is not None and lattice_gap <= tol)
    if potential is not None:
        record["potential"] = {
            "value": potential.value, "values": list(potential.values),
            "lp_values": [fit.lp_value for fit in potential.fits],
            "time_s": potential.time_s}
    bound = _tightest(combined(best, lattice), potential)
    gap = _gap(best, bound)
    record.update(gap=gap, met=gap is not None and gap <= tol,
                  time_s=time.perf_counter() - started)
    if lattice is not None and (result.upper_bound is None
                                or lattice.value < result.upper_bound):
        stats_bound = bound_stats(best, lens, lattice, bound)
    elif prior:  # the default solve's lattice (or the lens) is still the tightest
        stats_bound = dict(prior, value=bound)
    else:
        stats_bound = bound_stats(best, lens, None, bound)
    if potential is not None and bound == potential.value:
        stats_bound = dict(stats_bound, value=bound, method="potential",
                           potential=potential.value)
    stats = {**best.stats, "bound": stats_bound, "certify": record}
    return dataclasses.replace(best, upper_bound=bound, stats=stats)


def certify_line(result: Result) -> str | None:
    """One line for the command line: ``certified gap 0.18 % <= 0.2 %: met (...)``."""
    record = result.stats.get("certify")
    if not record:
        return None
    gap, tol = record.get("gap"), record.get("tol")
    bound = result.stats.get("bound", {})
    where = bound.get("method", "lens")
    res = bound.get("lattice_resolution")
    if where.startswith("relaxed lattice") and res:
        where += f" g={res['grid_step']:.3g}, n={res['n_steps']}, {res['levels']} levels"
    if gap is None:
        return f"certify     no bound for this objective (tolerance {100 * tol:.3g} %)"
    verdict = "met" if record.get("met") else "NOT met"
    return (f"certify     gap {100 * gap:.3f} % {'<=' if record.get('met') else '>'} "
            f"{100 * tol:.3g} %: {verdict} ({where}; {record.get('time_s', 0.0):.1f} s)")


__all__ = ["DEFAULT_BUDGET", "certify", "certify_line", "check_certify", "prepare"]
