"""Solution quality of ``method="auto"`` against NLP starts and multistart (prints a table).

Not a test: a fixed-seed benchmark that prints one row per random scenario and a summary.

Scenario generator
------------------
Case ``i`` of ``n`` (``--cases``, default 30; ``--seed``, default 2024) is drawn from
``numpy.random.default_rng([seed, i])``. Every parameter is stratified over the cases
(Latin hypercube: parameter ``j`` of case ``i`` uses the quantile ``(perm_j[i] + U) / n``,
with one random permutation ``perm_j`` of the cases per parameter), so that each range is
covered from end to end even by 30 cases. Lengths are in altitude units (``h = 1``, V = 1):

* K, the number of users: log-uniform in [2, 50], rounded;
* W, the width of the square map ``[0, W]^2``: log-uniform in [8, 100], i.e. altitude/width
  from 1/8 (with many users: merged, flat rate maps) to 1/100 (isolated users: very peaked
  maps with many local maxima; column ``nmax`` counts them);
* layout: users uniform over the map, or (every third case) in 1-4 Gaussian clusters of
  width W/10 around uniform centres, clipped to the map;
* alpha, the path-loss exponent: uniform in [2, 4];
* gamma = P / sigma^2, the SNR at distance 1 (directly below the UAV): log-uniform in
  [0.1, 100], the same for every user;
* weights: uniform in [0.1, 1] per user;
* start and end: uniform over the map, redrawn until ``|end - start| >= W / 5``;
* T: ``rho * |end - start| / V`` with rho log-uniform in [1.05, 8].

Columns
-------
K, W, alpha, gamma, rho   the scenario (rho = T / T_min)
nmax            local maxima of C (``static_optimum``)
N               intervals of every NLP: ``min(default_n_intervals, 200)`` (``--max-n``)
straight        throughput of ``nlp`` with ``init="straight"``
flyhover        throughput of ``nlp`` with ``init="flyhover"``
sca             throughput of ``sca`` (successive convex approximation, CVXPY + Clarabel) with
                ``init="flyhover"``, the start of the NLP column above (counts towards the best
                like every column)
multi16         best of 16 NLP solves (one ``DirectSolver`` built once, all at N) from random
                feasible starts: fly-hover-fly tours at max speed through 1-3 random points
                of the reachable ellipse (within the bounding box of users, start and end),
                with random hover times (``--multistart``)
auto            throughput of ``auto`` (``n_intervals = N``, other options default)
d_auto          auto / best column - 1 (0 when auto is the best; ``*`` marks a miss, i.e.
                below -1e-6)
UB, gap         ``result.upper_bound`` and the gap of auto
t_str, t_fh, t_auto, t_multi   wall times in seconds (NLP build included)
t_sca, it_sca   wall time of ``sca`` (CVXPY build included) and its number of sub-problems
winner          the seed auto's answer came from

Columns whose solve failed (not a success status) are shown with ``!`` and left out of the
best.

Run: ``.venv/bin/python benchmarks/quality.py`` (about 10-15 minutes on 2 cores with
``--jobs 2``; ``--quick`` is a smoke run of 4 small cases). ``--json PATH`` also writes every
case (scenario included) for later inspection.

Speed (issue 16): each case also times one careful plain CasADi solve from the straight line
(``benchmarks/nlp_scaling.py``'s ``careful_casadi``, same N) in the same worker, and the
summary prints auto's time against it (target: median ratio <= 3). Run with ``--jobs 1``
for that measurement, so that auto's seed threads have the cores to themselves. The default
run (seed 2024, 30 cases, N <= 200) also asserts that auto is nowhere worse than before the
speed work: ``benchmarks/data/auto_baseline.json`` holds auto's throughput per case at
commit c0ec93f. ``--speed`` runs only those two columns (the careful solve and auto) and the
same assertion: the ratio in minutes instead of the full table's hour.

Certified gaps
--------------
``--certify TOL [--time-limit S]`` runs only ``auto`` per case and prints its gap with the lens
bound alone (``lens_gap``), with the default solve's bound (``gap``: the smaller of the lens
bound and a relaxed lattice within a fixed budget; ``bound`` says which) and after
``certify(TOL)`` (``cgap``, ``met``, ``t_cert`` from the start of the solve, the finest
lattice ``g``/``n``, NLP re-seeds, ``+`` when one improved the answer); then the medians.
Measured (seed 2024, 30 cases, ``--certify 0.005 --time-limit 30 --jobs 2``, quiet 2-core
machine, 226 s, at the commit that added this sentence): median gap 9.9 % with the lens bound
alone, 2.68 % with the default solve's bound (max 17.0 %), 0.90 % after certify (max
13.4 %; TOL met in 11 of 30 cases; the NLP started from the bound's relaxed path improved
the answer in 1; two earlier runs with the same certify schedules, and 8 lens rounds in
the default solve, gave 0.79 %: the limit is in seconds, so the machine's speed moves
it). Before an improvement had to beat round-off (1e-9), 8 such re-seeds were counted as
improvements. With the potential bound on short horizons (T <= 1.25 T_min: cases 8 and
13; 2-core machine, 303 s): median 0.76 %, max 4.62 % (case 1, the lattice's; 3.80 % in an
earlier run: the limit is in seconds), case 8 6.85 -> 0.74 %, TOL met in 12. With the
potential also beside the lattice up to 3 T_min (``--jobs 1``, 594 s): median 0.74 %, max
3.80 % (case 1, now the potential's), case 2 3.98 -> 1.14 %, TOL met in 12.

Other objectives
----------------
``--objectives max_min proportional_fair capped_sum min_time`` runs, for each case and
objective, the methods that accept it and compares their *objective* values (for
``min_time``: the mission time, smaller is better): ``nlp`` from ``straight``, ``nlp`` from
``flyhover`` (the default start), ``nlp`` from the objective's own ``flyhover`` plan (the
time-sharing tour for max-min, column ``ts``), ``sca`` and ``auto``. Demands: ``capped_sum``
uses ``D_k`` = the median of the per-user bits of the straight line at constant speed (some
users above, some below), ``min_time`` uses ``D_k = 0.8 min_j b_j`` of that line (so the
straight line meets them: the answer is at most T). Every answer is checked: feasible,
demands met where the kind says so, objective on the right side of its bound; the summary
counts the cases where ``auto`` is worse than the best other column. Each row is printed
as it finishes (per-column progress on stderr); with ``--json PATH`` the file is rewritten
after every row and rows already in it for other (kind, case) pairs are kept, so a run in
chunks (``--only``) adds up, and ``--report PATH [--objectives ...]`` prints the table and
summary of such a file without solving. ``t_nlp`` is ``nlp`` from ``flyhover``, ``t_max``
the slowest column of the row.

No-fly zones
------------
``--zones`` adds to each case 1-4 random no-fly zones (circles and star-shaped, often
non-convex polygons with 5-7 vertices; radius 0.5 to max(1, W / 10)), a third of them
centred on x*, a third on a random user, the rest anywhere on the map (none may contain
the start or the end), and, in every other case, an operating area (the bounding box of
users, start and end, widened by W / 10). T becomes at least 1.1 times the shortest
admissible time. Columns ``straight``, ``flyhover``, ``nlp`` (default start), ``dp`` (grid
step V T / 100), ``sca`` and ``auto`` are the methods' throughputs; each answer is checked exactly
on every segment (``ok``: every success is feasible); ``d_auto`` is auto against the best
other column (``*``: below it by more than 1e-6).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import uavap.solvers.auto  # noqa: E402  (registers nlp, dp, auto)
import uavap.solvers.dp  # noqa: E402
import uavap.solvers.nlp  # noqa: E402, F401
from uavap.analysis.static import static_optimum  # noqa: E402
from uavap.model.evaluation import per_user_bits  # noqa: E402
from uavap.model.scenario import Channel, Scenario, Uav, User  # noqa: E402
from uavap.solvers import get_method, solve  # noqa: E402
from uavap.solvers.baselines import default_n_intervals, tour_trajectory  # noqa: E402
from uavap.solvers.nlp import DirectSolver  # noqa: E402

MISS_TOL = 1e-6
BASELINE = Path(__file__).resolve().parent / "data" / "auto_baseline.json"


def load_baseline() -> dict[str, float] | None:
    """auto's throughput per case before issue 16 (seed 2024, 30 cases, N <= 200), or None."""
    if not BASELINE.exists():
        return None
    data = json.loads(BASELINE.read_text())
    return {case: entry["throughput"] for case, entry in data["auto"].items()}
N_PARAMS = 8
COLUMNS = ("straight", "flyhover", "sca", "multi", "auto")


def _log_uniform(u: float, low: float, high: float) -> float:
    return float(math.exp(math.log(low) + u * (math.log(high) - math.log(low))))


def make_scenario(seed: int, index: int, n_cases: int) -> tuple[Scenario, float]:
    """Case ``index`` of the stratified random set (module docstring) and its map width."""
    perms = np.random.default_rng([seed, n_cases]).permuted(
        np.tile(np.arange(n_cases), (N_PARAMS, 1)), axis=1)
    rng = np.random.default_rng([seed, index])
    q = (perms[:, index] + rng.uniform(size=N_PARAMS)) / n_cases  # stratified quantiles
    k = round(_log_uniform(q[0], 2, 50))
    width = _log_uniform(q[1], 8, 100)
    alpha = float(2 + 2 * q[2])
    gamma = _log_uniform(q[3], 0.1, 100)
    rho = _log_uniform(q[4], 1.05, 8)
    if index % 3 == 2:
        n_clusters = int(rng.integers(1, 5))
        centres = rng.uniform(0, width, (n_clusters, 2))
        which = rng.integers(0, n_clusters, k)
        positions = np.clip(centres[which] + rng.normal(0, width / 10, (k, 2)), 0, width)
    else:
        positions = rng.uniform(0, width, (k, 2))
    weights = rng.uniform(0.1, 1.0, k)
    while True:
        start, end = rng.uniform(0, width, (2, 2))
        if np.linalg.norm(end - start) >= width / 5:
            break
    distance = float(np.linalg.norm(end - start))
    users = tuple(User(tuple(p), weight=float(w), power=gamma)
                  for p, w in zip(positions, weights, strict=True))
    scenario = Scenario(
        users=users,
        channel=Channel(noise_power=1.0, path_loss_exponent=alpha),
        uav=Uav(tuple(start), tuple(end), altitude=1.0, max_speed=1.0),
        horizon=rho * distance,
        name=f"case{index}",
    )
    return scenario, width


def random_start(scenario: Scenario, rng: np.random.Generator):
    """A random feasible plan: tour at max speed through 1-3 random reachable points."""
    reach = scenario.uav.max_speed * scenario.horizon
    s, e = scenario.start, scenario.end
    box = np.vstack([scenario.user_positions, s, e])
    low, high = box.min(axis=0), box.max(axis=0)
    centre, half = (s + e) / 2, reach / 2
    low, high = np.maximum(low, centre - half), np.minimum(high, centre + half)
    stops: list[np.ndarray] = []
    for _ in range(int(rng.integers(1, 4))):
        for _ in range(200):
            p = rng.uniform(low, high)
            nodes = [s, *stops, p, e]
            length = sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(nodes))
            if length <= reach * (1 - 1e-9):
                stops.append(p)
                break
    if not stops:
        stops = [centre]
    nodes = [s, *stops, e]
    length = sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(nodes))
    slack = max(0.0, scenario.horizon - length / scenario.uav.max_speed)
    hover = rng.dirichlet(np.ones(len(stops))) * slack * rng.uniform(0.5, 1.0)
    return tour_trajectory(scenario, stops, list(hover))


def run_case(args: tuple[int, int, int, int, int]) -> dict[str, Any]:
    """Every column for one case (runs in a worker process)."""
    seed, index, n_cases, max_n, n_multi = args
    sc, width = make_scenario(seed, index, n_cases)
    n = min(default_n_intervals(sc), max_n)
    opt = static_optimum(sc)
    row: dict[str, Any] = {
        "case": index, "K": sc.n_users, "W": width, "N": n,
        "alpha": sc.channel.path_loss_exponent, "gamma": float(sc.snr_gains[0]),
        "rho": sc.horizon / sc.min_horizon, "nmax": len(opt.local_maxima),
        "scenario": sc.to_dict(),
    }
    for key, init in (("straight", "straight"), ("flyhover", "flyhover")):
        r = solve(sc, "nlp", {"n_intervals": n, "init": init})
        row[key] = r.throughput
        row[f"{key}_ok"] = r.success
        row[f"t_{key}"] = r.stats["wall_time_s"]
    r = solve(sc, "sca", {"n_intervals": n, "init": "flyhover"})
    row.update(sca=r.throughput, sca_ok=r.success, t_sca=r.stats["wall_time_s"],
               it_sca=r.stats.get("iterations"), sca_status=r.status)
    rng = np.random.default_rng([seed, index, 1])
    started = time.perf_counter()
    solver = DirectSolver(sc, n)
    best, best_start, ok = -math.inf, -1, False
    multi_values = []
    for j in range(n_multi):
        r = solver.solve(init=random_start(sc, rng))
        multi_values.append(r.throughput if r.success else None)
        if r.success and r.throughput > best:
            best, best_start, ok = r.throughput, j, True
    row.update(multi=best, multi_ok=ok, multi_start=best_start, multi_values=multi_values,
               t_multi=time.perf_counter() - started)
    # The reference of issue 16: one careful plain CasADi solve from the straight line.
    from nlp_scaling import careful_casadi

    from uavap.solvers.baselines import straight_trajectory

    plain = careful_casadi(sc, n, straight_trajectory(sc, n).waypoints)
    row.update(t_careful=plain["wall"], careful=plain["throughput"])
    r = solve(sc, "auto", {"n_intervals": n})
    row.update(auto=r.throughput, auto_ok=r.success, t_auto=r.stats["wall_time_s"],
               UB=r.upper_bound, gap=r.gap, winner=r.stats.get("winner"),
               n_seeds=r.stats.get("n_seeds"), coarse=r.stats.get("coarse_intervals"),
               candidates=r.stats.get("candidates"))
    cols = [row[c] for c in COLUMNS if row[f"{c}_ok"]]
    row["best"] = max(cols) if cols else math.nan
    row["d_auto"] = row["auto"] / row["best"] - 1 if row["auto_ok"] else math.nan
    row["best_col"] = max((c for c in COLUMNS if row[f"{c}_ok"]),
                          key=lambda c: row[c], default=None)
    return row


def run_speed_case(args: tuple[int, int, int, int]) -> dict[str, Any]:
    """The careful plain CasADi solve and auto on one case (``--speed``)."""
    from nlp_scaling import careful_casadi

    from uavap.solvers.baselines import straight_trajectory

    seed, index, n_cases, max_n = args
    sc, width = make_scenario(seed, index, n_cases)
    n = min(default_n_intervals(sc), max_n)
    plain = careful_casadi(sc, n, straight_trajectory(sc, n).waypoints)
    r = solve(sc, "auto", {"n_intervals": n})
    return {"case": index, "K": sc.n_users, "W": width, "N": n, "t_careful": plain["wall"],
            "careful": plain["throughput"], "auto": r.throughput, "auto_ok": r.success,
            "t_auto": r.stats["wall_time_s"], "gap": r.gap, "winner": r.stats.get("winner")}


def print_speed(rows: list[dict[str, Any]], baseline: dict[str, float] | None) -> None:
    """The ``--speed`` table, its ratio and auto against the stored answers."""
    print(f"{'case':>4} {'K':>3} {'W':>6} {'N':>4} {'t_careful':>9} {'t_auto':>7} {'ratio':>6} "
          f"{'auto':>12} {'baseline':>12} {'gap':>7}  winner")
    for r in rows:
        base = (baseline or {}).get(str(r["case"]), math.nan)
        print(f"{r['case']:>4} {r['K']:>3} {r['W']:>6.1f} {r['N']:>4} {r['t_careful']:>9.3f} "
              f"{r['t_auto']:>7.3f} {r['t_auto'] / r['t_careful']:>6.2f} {r['auto']:>12.7g} "
              f"{base:>12.7g} {r['gap'] if r['gap'] is not None else math.nan:>7.4f}  "
              f"{r['winner']}")
    t_auto = statistics.median(r["t_auto"] for r in rows)
    t_careful = statistics.median(r["t_careful"] for r in rows)
    ratios = [r["t_auto"] / r["t_careful"] for r in rows if r["t_careful"] > 0]
    print(f"median auto {t_auto:.3f} s, median careful {t_careful:.3f} s: median auto / median "
          f"careful = {t_auto / t_careful:.2f}; median of per-case ratios = "
          f"{statistics.median(ratios):.2f} (target <= 3)")
    if baseline is not None:
        check_against_baseline(rows, baseline)


def check_against_baseline(rows: list[dict[str, Any]], baseline: dict[str, float]) -> None:
    """Print and assert that auto is nowhere worse than :data:`BASELINE`'s answers."""
    worse = [(r["case"], r["auto"], baseline[str(r["case"])]) for r in rows
             if str(r["case"]) in baseline and r["auto"] < baseline[str(r["case"])]
             * (1 - MISS_TOL)]
    print(f"auto against {BASELINE.name} (auto before the speed work of issue 16): "
          f"worse in {len(worse)} of {sum(str(r['case']) in baseline for r in rows)} cases"
          + "".join(f"\n  case {c}: {a:.9g} < {b:.9g}" for c, a, b in worse))
    assert not worse, "auto is worse than before the speed work on some case"


def _value(row: dict[str, Any], key: str) -> str:
    mark = "" if row[f"{key}_ok"] else "!"
    return f"{row[key]:.7g}{mark}"


def print_table(rows: list[dict[str, Any]]) -> None:
    head = (f"{'case':>4} {'K':>3} {'W':>6} {'alpha':>5} {'gamma':>7} {'rho':>5} {'nmax':>4} "
            f"{'N':>4} {'straight':>12} {'flyhover':>12} {'sca':>12} {'multi16':>12} {'auto':>12} "
            f"{'d_auto':>10} {'UB':>12} {'gap':>7} {'t_str':>6} {'t_fh':>6} {'t_auto':>6} "
            f"{'t_multi':>7} {'t_sca':>6} {'it_sca':>6}  winner")
    print(head)
    print("-" * len(head))
    for r in rows:
        miss = "*" if r["d_auto"] < -MISS_TOL else " "
        gap = f"{r['gap']:.4f}" if r["gap"] is not None else "-"
        print(f"{r['case']:>4} {r['K']:>3} {r['W']:>6.1f} {r['alpha']:>5.2f} {r['gamma']:>7.3g} "
              f"{r['rho']:>5.2f} {r['nmax']:>4} {r['N']:>4} {_value(r, 'straight'):>12} "
              f"{_value(r, 'flyhover'):>12} {_value(r, 'sca'):>12} {_value(r, 'multi'):>12} "
              f"{_value(r, 'auto'):>12} "
              f"{r['d_auto']:>9.2e}{miss} {r['UB']:>12.7g} {gap:>7} {r['t_straight']:>6.2f} "
              f"{r['t_flyhover']:>6.2f} {r['t_auto']:>6.2f} {r['t_multi']:>7.2f} "
              f"{r['t_sca']:>6.2f} {r['it_sca']:>6}  {r['winner']}")


def print_summary(rows: list[dict[str, Any]],
                  baseline: dict[str, float] | None = None) -> None:
    misses = [r for r in rows if not r["d_auto"] >= -MISS_TOL]
    print()
    print(f"cases: {len(rows)}; auto below the best column by more than {MISS_TOL:g} relative: "
          f"{len(misses)}")
    for r in misses:
        print(f"  case {r['case']}: auto {r['auto']:.7g} vs best {r['best']:.7g} "
              f"({r['best_col']}), relative {r['d_auto']:.3e}; auto winner {r['winner']}")
    for col in ("straight", "flyhover", "sca", "multi"):
        below = [r[col] / r["best"] - 1 for r in rows if r[f"{col}_ok"]]
        worse = [d for d in below if d < -MISS_TOL]
        print(f"  {col:>8}: below the best in {len(worse)} cases"
              + (f" (median {statistics.median(worse):.2e}, worst {min(worse):.2e})"
                 if worse else ""))
    t_str = statistics.median(r["t_straight"] for r in rows)
    t_fh = statistics.median(r["t_flyhover"] for r in rows)
    t_auto = statistics.median(r["t_auto"] for r in rows)
    t_multi = statistics.median(r["t_multi"] for r in rows)
    ratios = [r["t_auto"] / r["t_straight"] for r in rows if r["t_straight"] > 0]
    t_careful = statistics.median(r["t_careful"] for r in rows)
    careful_ratios = [r["t_auto"] / r["t_careful"] for r in rows if r["t_careful"] > 0]
    print(f"median times [s]: straight {t_str:.3f}, flyhover {t_fh:.3f}, auto {t_auto:.3f}, "
          f"multistart {t_multi:.3f}")
    print(f"median auto / median straight = {t_auto / t_str:.2f}; median of "
          f"per-case t_auto / t_straight = {statistics.median(ratios):.2f}; "
          f"median multistart / median auto = {t_multi / t_auto:.2f}")
    print(f"careful plain CasADi from straight (issue 16): median {t_careful:.3f} s; median "
          f"auto / median careful = {t_auto / t_careful:.2f}; median of per-case t_auto / "
          f"t_careful = {statistics.median(careful_ratios):.2f} (target <= 3)")
    if baseline is not None:
        check_against_baseline(rows, baseline)
    print_sca_summary(rows)
    gaps = [r["gap"] for r in rows if r["gap"] is not None]
    if gaps:
        print(f"gap of auto to UB: median {statistics.median(gaps):.4f}, max {max(gaps):.4f}")


def print_sca_summary(rows: list[dict[str, Any]]) -> None:
    """SCA against the NLP from the same start (flyhover) and against auto."""
    both = [r for r in rows if r["sca_ok"] and r["flyhover_ok"]]
    statuses = statistics.multimode(r["sca_status"] for r in rows)
    print(f"sca: success in {sum(r['sca_ok'] for r in rows)}/{len(rows)} cases (most common "
          f"status {', '.join(statuses)}); median sub-problems "
          f"{statistics.median(r['it_sca'] for r in rows):g}, max "
          f"{max(r['it_sca'] for r in rows)}")
    if both:
        rel = [r["sca"] / r["flyhover"] - 1 for r in both]
        worse = sum(d < -MISS_TOL for d in rel)
        better = sum(d > MISS_TOL for d in rel)
        print(f"  sca / nlp(flyhover) - 1: median {statistics.median(rel):.2e}, min "
              f"{min(rel):.2e}, max {max(rel):.2e}; sca worse in {worse}, better in {better} "
              f"cases (beyond {MISS_TOL:g})")
        to_auto = [r["sca"] / r["auto"] - 1 for r in both if r["auto_ok"]]
        if to_auto:
            print(f"  sca / auto - 1: median {statistics.median(to_auto):.2e}, min "
                  f"{min(to_auto):.2e}")
        t_ratio = [r["t_sca"] / r["t_flyhover"] for r in both if r["t_flyhover"] > 0]
        print(f"  median times [s]: sca {statistics.median(r['t_sca'] for r in rows):.3f}; "
              f"median per-case t_sca / t_flyhover = {statistics.median(t_ratio):.2f}")


def run_certify_case(args: tuple[int, int, int, int, float, float]) -> dict[str, Any]:
    """``auto`` and its certified gap (``--certify TOL --time-limit S``), in a worker."""
    from uavap.solvers.base import scenario_upper_bound
    from uavap.solvers.certify import certify

    seed, index, n_cases, max_n, tol, limit = args
    sc, width = make_scenario(seed, index, n_cases)
    n = min(default_n_intervals(sc), max_n)
    started = time.perf_counter()
    r = solve(sc, "auto", {"n_intervals": n})
    t_auto = time.perf_counter() - started
    lens = scenario_upper_bound(sc)
    c = certify(r, tol, limit, started)
    record = c.stats["certify"]
    bound = c.stats["bound"]
    res = bound.get("lattice_resolution") or {}
    return {"case": index, "K": sc.n_users, "W": width, "N": n,
            "rho": sc.horizon / sc.min_horizon, "auto": r.throughput, "auto_ok": r.success,
            "lens_gap": (lens - r.throughput) / lens, "gap": r.gap,
            "bound_method": r.stats.get("bound", {}).get("method"), "t_auto": t_auto,
            "cert": c.objective, "cgap": record["gap"], "met": record["met"],
            "t_cert": record["time_s"], "cert_method": bound.get("method"),
            "g": res.get("grid_step"), "n": res.get("n_steps"),
            "reseeds": len(record["reseeds"]),
            "improved": any(x["improved"] for x in record["reseeds"])}


def _short_method(method: str | None) -> str:
    """The bound's method in a column: lens, lattice, potential."""
    return {"relaxed lattice": "lattice"}.get(method or "lens", method or "lens")


def print_certify_table(rows: list[dict[str, Any]], tol: float, limit: float) -> None:
    """One line per case, then the medians of the gaps."""
    head = (f"{'case':>4} {'K':>3} {'W':>6} {'rho':>5} {'N':>4} {'auto':>12} {'lens_gap':>8} "
            f"{'gap':>8} {'bound':>8} {'t_auto':>6} {'cgap':>8} {'met':>4} {'t_cert':>6} "
            f"{'g':>8} {'n':>5} reseed")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['case']:>4} {r['K']:>3} {r['W']:>6.1f} {r['rho']:>5.2f} {r['N']:>4} "
              f"{r['auto']:>12.7g} {r['lens_gap']:>8.4f} {r['gap']:>8.4f} "
              f"{_short_method(r['bound_method']):>8} "
              f"{r['t_auto']:>6.2f} {r['cgap']:>8.4f} {'yes' if r['met'] else 'no':>4} "
              f"{r['t_cert']:>6.1f} {r['g'] if r['g'] is not None else math.nan:>8.3g} "
              f"{r['n'] if r['n'] is not None else 0:>5} {r['reseeds']}"
              f"{'+' if r['improved'] else ''}")
    print()
    for key, label in (("lens_gap", "lens bound only"), ("gap", "default solve"),
                       ("cgap", f"--certify {tol:g} --time-limit {limit:g}")):
        values = [r[key] for r in rows if r[key] is not None]
        print(f"gap, {label}: median {statistics.median(values):.4f}, max {max(values):.4f}")
    longest = max(rows, key=lambda r: r["t_cert"])
    print(f"certify met in {sum(r['met'] for r in rows)}/{len(rows)} cases; median time "
          f"{statistics.median(r['t_cert'] for r in rows):.1f} s, longest "
          f"{longest['t_cert']:.1f} s of {limit:g} (case {longest['case']}); NLP re-seeds "
          f"improved the answer in {sum(r['improved'] for r in rows)} cases")


OBJECTIVE_COLUMNS = ("straight", "flyhover", "ts", "sca", "auto")


def objective_scenario(sc: Scenario, kind: str) -> Scenario:
    """``sc`` with objective ``kind`` (and demands for the kinds that need them)."""
    from dataclasses import replace

    if kind in ("capped_sum", "min_time"):
        from uavap.solvers.baselines import straight_trajectory

        bits = per_user_bits(sc, straight_trajectory(sc, 1))
        level = float(np.median(bits)) if kind == "capped_sum" else 0.8 * float(bits.min())
        sc = replace(sc, users=tuple(replace(u, demand=level) for u in sc.users))
    return sc.with_objective(kind)


def run_objective_case(args: tuple[int, int, int, int, str]) -> dict[str, Any]:
    """Every method that accepts objective ``kind`` on one case (runs in a worker)."""
    seed, index, n_cases, max_n, kind = args
    base, width = make_scenario(seed, index, n_cases)
    sc = objective_scenario(base, kind)
    n = min(default_n_intervals(base), max_n)
    sense = sc.objective.sense
    row: dict[str, Any] = {"case": index, "kind": kind, "K": sc.n_users, "W": width, "N": n,
                           "rho": sc.horizon / sc.min_horizon, "sense": sense}
    runs: dict[str, tuple[str, dict[str, Any]]] = {
        "straight": ("nlp", {"n_intervals": n, "init": "straight"}),
        "flyhover": ("nlp", {"n_intervals": n, "init": "flyhover"}),
        "sca": ("sca", {"n_intervals": n, "init": "flyhover"}),
        "auto": ("auto", {"n_intervals": n}),
    }
    inner = sc.with_objective(sc.objective.surrogate(sc))
    if get_method("flyhover").accepts(inner) is None:
        started = time.perf_counter()
        plan = solve(inner, "flyhover", {"n_intervals": n})
        row["t_ts_plan"] = time.perf_counter() - started
        runs["ts"] = ("nlp", {"n_intervals": n, "init": plan})
    for col in OBJECTIVE_COLUMNS:
        if col not in runs or get_method(runs[col][0]).accepts(inner) is not None:
            row[col], row[f"{col}_ok"] = math.nan, False
            continue
        method, options = runs[col]
        started = time.perf_counter()
        try:
            r = solve(sc, method, options)
        except Exception as err:  # a benchmark row, not a test: record and go on
            row[col], row[f"{col}_ok"], row[f"{col}_error"] = math.nan, False, repr(err)
            row[f"t_{col}"] = time.perf_counter() - started
            continue
        row[f"t_{col}"] = time.perf_counter() - started
        row[f"{col}_status"] = r.status
        print(f"    {kind} case {index} {col}: {r.objective:.7g} {r.status} in "
              f"{row[f't_{col}']:.1f} s", file=sys.stderr, flush=True)
        row[col], row[f"{col}_ok"] = r.objective, bool(r.success)
        bound_ok = r.upper_bound is None or (
            r.objective <= r.upper_bound * (1 + 1e-9) + 1e-12 if sense == "max"
            else r.objective >= r.upper_bound * (1 - 1e-9) - 1e-12)
        demands_ok = True
        if kind in ("min_time",) and r.success:
            demands_ok = bool(np.all(r.per_user_bits >= r.scenario.demands * (1 - 1e-9)))
        row[f"{col}_checks"] = bool(r.feasibility.feasible and bound_ok and demands_ok)
        if col == "auto":
            row.update(UB=r.upper_bound, gap=r.gap, winner=r.stats.get("winner"))
    sign = 1.0 if sense == "max" else -1.0
    others = [row[c] for c in OBJECTIVE_COLUMNS if c != "auto" and row.get(f"{c}_ok")]
    row["best_other"] = (max(others, key=lambda v: sign * v) if others else math.nan)
    row["d_auto"] = (sign * (row["auto"] - row["best_other"]) / abs(row["best_other"])
                     if row.get("auto_ok") and others and row["best_other"] != 0 else math.nan)
    return row


def _objective_header() -> str:
    return (f"{'kind':>17} {'case':>4} {'K':>3} {'W':>6} {'rho':>5} {'N':>4} "
            + " ".join(f"{c:>12}" for c in OBJECTIVE_COLUMNS)
            + f" {'d_auto':>10} {'bound':>12} {'gap':>7} {'t_auto':>6} {'t_nlp':>6} "
            f"{'t_max':>6} {'checks':>6}  winner")


def _objective_checks(r: dict[str, Any]) -> bool:
    return all(r.get(f"{c}_checks", True) for c in OBJECTIVE_COLUMNS if r.get(f"{c}_ok"))


def format_objective_row(r: dict[str, Any]) -> str:
    """One line of the objectives table (``t_max``: the slowest column of the row)."""
    vals = " ".join(f"{(f'{r[c]:.7g}' + ('' if r.get(f'{c}_ok') else '!')):>12}"
                    for c in OBJECTIVE_COLUMNS)
    miss = "*" if r["d_auto"] < -MISS_TOL else " "
    gap = f"{r['gap']:.4f}" if r.get("gap") is not None else "-"
    ub = f"{r['UB']:.7g}" if r.get("UB") is not None else "-"
    t_max = max((r[f"t_{c}"] for c in OBJECTIVE_COLUMNS if f"t_{c}" in r), default=math.nan)
    return (f"{r['kind']:>17} {r['case']:>4} {r['K']:>3} {r['W']:>6.1f} {r['rho']:>5.2f} "
            f"{r['N']:>4} {vals} {r['d_auto']:>9.2e}{miss} {ub:>12} {gap:>7} "
            f"{r.get('t_auto', math.nan):>6.2f} {r.get('t_flyhover', math.nan):>6.2f} "
            f"{t_max:>6.2f} {'ok' if _objective_checks(r) else 'FAIL':>6}  {r.get('winner')}")


def print_objective_table(rows: list[dict[str, Any]]) -> None:
    """One line per (case, objective), then the per-objective summary."""
    head = _objective_header()
    print(head)
    print("-" * len(head))
    for r in rows:
        print(format_objective_row(r))
    print_objective_summary(rows)


def print_objective_summary(rows: list[dict[str, Any]]) -> None:
    """Per objective: cases, misses of auto, failed checks, gaps and times."""
    print()
    for kind in dict.fromkeys(r["kind"] for r in rows):
        mine = sorted((r for r in rows if r["kind"] == kind), key=lambda r: r["case"])
        misses = [r for r in mine if not r["d_auto"] >= -MISS_TOL]
        failed = [r for r in mine if not _objective_checks(r)]
        gaps = [r["gap"] for r in mine if r.get("gap") is not None]
        t_auto = [r["t_auto"] for r in mine if "t_auto" in r]
        t_fh = [r["t_flyhover"] for r in mine if "t_flyhover" in r]
        t_max = [max(r[f"t_{c}"] for c in OBJECTIVE_COLUMNS if f"t_{c}" in r) for r in mine]
        print(f"{kind}: {len(mine)} cases; auto worse than the best other column (beyond "
              f"{MISS_TOL:g}) or not compared: {len(misses)}; answers failing a check: "
              f"{len(failed)}; auto success {sum(bool(r.get('auto_ok')) for r in mine)}/"
              f"{len(mine)}"
              + (f"; gap median {statistics.median(gaps):.4f}, max {max(gaps):.4f}"
                 if gaps else "")
              + (f"; median t_auto {statistics.median(t_auto):.2f} s, t_nlp(flyhover) "
                 f"{statistics.median(t_fh):.2f} s" if t_auto and t_fh else "")
              + (f"; slowest single solve {max(t_max):.1f} s" if t_max else ""))
        for r in misses:
            print(f"  case {r['case']}: auto {r['auto']:.7g} vs best other "
                  f"{r['best_other']:.7g} ({r['d_auto']:.2e})")
        for r in failed:
            bad = [c for c in OBJECTIVE_COLUMNS if r.get(f"{c}_ok") and not r[f"{c}_checks"]]
            print(f"  case {r['case']}: failing checks in {', '.join(bad)}")


def load_rows(path: str) -> list[dict[str, Any]]:
    """The rows of a ``--json`` file, or none when it does not exist yet."""
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return json.load(f)


def save_rows(path: str, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` to ``path`` atomically (a run killed mid-write keeps the old file)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(rows, f, indent=1, default=float)
    os.replace(tmp, path)


def merge_row(rows: list[dict[str, Any]], row: dict[str, Any]) -> None:
    """Put ``row`` into ``rows``, replacing the one of the same kind and case."""
    key = (row.get("kind"), row["case"])
    rows[:] = [r for r in rows if (r.get("kind"), r["case"]) != key] + [row]


ZONE_COLUMNS = ("straight", "flyhover", "nlp", "sca", "dp", "auto")


def _zone_table(rng: np.random.Generator, centre: np.ndarray, radius: float) -> dict[str, Any]:
    if rng.uniform() < 0.5:
        return {"kind": "no_fly_zone",
                "circle": {"center": [float(v) for v in centre], "radius": float(radius)}}
    m = int(rng.integers(5, 8))
    angles = np.sort(rng.uniform(0, 2 * np.pi, m))
    radii = radius * rng.uniform(0.5, 1.0, m)
    vertices = centre + np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    return {"kind": "no_fly_zone", "polygon": [[float(x), float(y)] for x, y in vertices]}


def zone_scenario(sc: Scenario, width: float, seed: int, index: int) -> Scenario:
    """``sc`` with 1-4 random zones and (every other case) an area (module docstring)."""
    from dataclasses import replace

    from uavap.errors import ValidationError
    from uavap.model.airspace import points_free
    from uavap.model.geodesic import shortest_admissible_length

    rng = np.random.default_rng([seed, index, 7])
    wide_horizon = min(50 * sc.horizon, 5000 * sc.uav.altitude / sc.uav.max_speed)
    x_star = np.asarray(static_optimum(sc).point)
    tables: list[dict[str, Any]] = []
    if index % 2 == 0:
        box = np.vstack([sc.user_positions, sc.start, sc.end])
        pad = width / 10
        tables.append({"kind": "area", "box": [[float(v) for v in box.min(axis=0) - pad],
                                               [float(v) for v in box.max(axis=0) + pad]]})
    wanted = int(rng.integers(1, 5))
    for j in range(wanted):
        for _ in range(50):
            radius = float(rng.uniform(0.5, max(1.0, width / 10)))
            pick = j % 3 if j < 3 else int(rng.integers(0, 3))
            centre = (x_star if pick == 0 else sc.user_positions[rng.integers(sc.n_users)]
                      if pick == 1 else rng.uniform(0, width, 2))
            table = _zone_table(rng, np.asarray(centre, dtype=float), radius)
            try:
                trial = replace(sc, constraints=tuple(
                    Scenario.from_dict({**sc.to_dict(), "constraints": [*tables, table],
                                        "horizon": wide_horizon}).constraints),
                                horizon=wide_horizon)
            except ValidationError:
                continue
            if points_free(trial, np.array([sc.start, sc.end])).all():
                tables.append(table)
                break
    data = {**sc.to_dict(), "constraints": tables, "horizon": wide_horizon}
    wide = Scenario.from_dict(data)
    shortest = shortest_admissible_length(wide) / sc.uav.max_speed
    data["horizon"] = max(sc.horizon, 1.1 * shortest)
    return Scenario.from_dict(data)


def run_zones_case(args: tuple[int, int, int, int]) -> dict[str, Any]:
    """Every method on one case with zones (runs in a worker)."""
    seed, index, n_cases, max_n = args
    base, width = make_scenario(seed, index, n_cases)
    sc = zone_scenario(base, width, seed, index)
    n = min(default_n_intervals(sc), max_n)
    kinds = [c.to_dict() for c in sc.constraints]
    label = "".join("c" if "circle" in k else "p" if k["kind"] == "no_fly_zone" else "A"
                    for k in kinds)
    row: dict[str, Any] = {"case": index, "K": sc.n_users, "W": width, "N": n,
                           "rho": sc.horizon / sc.min_horizon, "zones": label,
                           "scenario": sc.to_dict()}
    reach = sc.uav.max_speed * sc.horizon
    runs = {"straight": ("straight", {}), "flyhover": ("flyhover", {}),
            "nlp": ("nlp", {"n_intervals": n}),
            "sca": ("sca", {"n_intervals": n}),
            "dp": ("dp", {"grid_step": reach / 100, "progress": False}),
            "auto": ("auto", {"n_intervals": n})}
    for col, (method, options) in runs.items():
        started = time.perf_counter()
        try:
            r = solve(sc, method, options)
        except Exception as err:  # a benchmark row: record and go on
            row.update({col: math.nan, f"{col}_ok": False, f"{col}_feasible": True,
                        f"{col}_error": repr(err), f"t_{col}": time.perf_counter() - started})
            continue
        row.update({col: r.throughput, f"{col}_ok": bool(r.success),
                    f"{col}_feasible": bool(r.feasibility.feasible),
                    f"t_{col}": time.perf_counter() - started})
        if col == "auto":
            row.update(UB=r.upper_bound, gap=r.gap, winner=r.stats.get("winner"))
    others = [row[c] for c in ZONE_COLUMNS if c != "auto" and row[f"{c}_ok"]]
    row["best_other"] = max(others) if others else math.nan
    row["d_auto"] = (row["auto"] / row["best_other"] - 1 if row["auto_ok"] and others
                     else math.nan)
    # A success must be feasible; a failure must say so (never an infeasible success).
    row["checks"] = all(row[f"{c}_feasible"] or not row[f"{c}_ok"] for c in ZONE_COLUMNS)
    return row


def print_zones_table(rows: list[dict[str, Any]]) -> None:
    """One line per case with zones, then the summary."""
    head = (f"{'case':>4} {'K':>3} {'W':>6} {'rho':>5} {'zones':>6} {'N':>4} "
            + " ".join(f"{c:>12}" for c in ZONE_COLUMNS)
            + f" {'d_auto':>10} {'gap':>7} {'t_nlp':>6} {'t_sca':>6} {'t_dp':>6} {'t_auto':>6}"
            f" {'ok':>4}"
            "  winner")
    print(head)
    print("-" * len(head))
    for r in rows:
        vals = " ".join(f"{(f'{r[c]:.7g}' + ('' if r[f'{c}_ok'] else '!')):>12}"
                        for c in ZONE_COLUMNS)
        miss = "*" if r["d_auto"] < -MISS_TOL else " "
        gap = f"{r['gap']:.4f}" if r.get("gap") is not None else "-"
        print(f"{r['case']:>4} {r['K']:>3} {r['W']:>6.1f} {r['rho']:>5.2f} {r['zones']:>6} "
              f"{r['N']:>4} {vals} {r['d_auto']:>9.2e}{miss} {gap:>7} {r['t_nlp']:>6.2f} "
              f"{r['t_sca']:>6.2f} {r['t_dp']:>6.2f} {r['t_auto']:>6.2f} "
              f"{'ok' if r['checks'] else 'FAIL':>4}  {r.get('winner')}")
    print()
    misses = [r for r in rows if not r["d_auto"] >= -MISS_TOL]
    failed = [r for r in rows if not r["checks"]]
    print(f"cases: {len(rows)}; answers that are successes but infeasible: {len(failed)}; "
          f"auto below the best other column by more than {MISS_TOL:g}: {len(misses)}")
    for col in ZONE_COLUMNS:
        ok = sum(bool(r[f"{col}_ok"]) for r in rows)
        feasible = sum(bool(r[f"{col}_ok"] and r[f"{col}_feasible"]) for r in rows)
        errors = [r[f"{col}_error"] for r in rows if f"{col}_error" in r]
        print(f"  {col:>8}: success {ok}/{len(rows)}, of them exactly feasible {feasible}"
              + (f"; errors: {errors[:2]}" if errors else ""))
    for r in misses:
        print(f"  case {r['case']}: auto {r['auto']:.7g} vs best other {r['best_other']:.7g} "
              f"({r['d_auto']:.2e})")
    t_auto = [r["t_auto"] for r in rows]
    print(f"median times [s]: nlp {statistics.median(r['t_nlp'] for r in rows):.2f}, sca "
          f"{statistics.median(r['t_sca'] for r in rows):.2f}, dp "
          f"{statistics.median(r['t_dp'] for r in rows):.2f}, auto "
          f"{statistics.median(t_auto):.2f}")


def _run_cases(function: Any, tasks: list[Any], jobs: int, started: float,
               label: str = "case") -> list[dict[str, Any]]:
    """``function`` over ``tasks`` on ``jobs`` worker processes, a line on stderr per row."""
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max(1, jobs)) as pool:
        for row in pool.map(function, tasks):
            rows.append(row)
            print(f"[{time.perf_counter() - started:7.1f} s] {label} {row['case']} done "
                  f"({len(rows)}/{len(tasks)})", file=sys.stderr, flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=30, help="number of cases (default 30)")
    parser.add_argument("--quick", action="store_true", help="smoke run: 4 cases, N <= 40")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--max-n", type=int, default=200, help="cap on N (default 200)")
    parser.add_argument("--multistart", type=int, default=16, help="random starts (default 16)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--only", type=int, nargs="*", help="run only these case indices")
    parser.add_argument("--json", help="also write every case to this JSON file")
    parser.add_argument("--zones", action="store_true",
                        help="add 1-4 random no-fly zones to every case (module docstring)")
    parser.add_argument("--objectives", nargs="*",
                        help="compare the methods on these objectives instead (module docstring)")
    parser.add_argument("--report", metavar="PATH",
                        help="print the objectives table and summary of a --json file "
                             "(no solves; with --objectives: only those, in that order)")
    parser.add_argument("--certify", type=float, metavar="TOL",
                        help="only auto: its gap with the default bound, and after "
                             "certify(TOL) (the certified-gap columns)")
    parser.add_argument("--speed", action="store_true",
                        help="only the careful CasADi solve and auto: issue 16's ratio and "
                             "the check against the stored answers")
    parser.add_argument("--time-limit", type=float, default=30.0,
                        help="time limit of --certify per case (default 30 s)")
    args = parser.parse_args(argv)
    n_cases, max_n, n_multi = args.cases, args.max_n, args.multistart
    if args.quick:
        n_cases, max_n, n_multi = 4, min(max_n, 40), min(n_multi, 4)
    indices = args.only if args.only else list(range(n_cases))
    started = time.perf_counter()
    if args.certify is not None:
        tasks = [(args.seed, i, n_cases, max_n, args.certify, args.time_limit) for i in indices]
        rows = _run_cases(run_certify_case, tasks, args.jobs, started)
        print(f"seed {args.seed}, {len(rows)} cases, N <= {max_n}, certify {args.certify:g}, "
              f"time limit {args.time_limit:g} s, {args.jobs} jobs")
        print_certify_table(rows, args.certify, args.time_limit)
        print(f"total wall time {time.perf_counter() - started:.1f} s")
        if args.json:
            save_rows(args.json, rows)
        return 0
    if args.speed:
        tasks = [(args.seed, i, n_cases, max_n) for i in indices]
        rows = _run_cases(run_speed_case, tasks, args.jobs, started)
        print(f"seed {args.seed}, {len(rows)} cases, N <= {max_n}, {args.jobs} jobs (--speed)")
        same_run = (args.seed, n_cases, max_n) == (2024, 30, 200)
        print_speed(rows, load_baseline() if same_run else None)
        print(f"total wall time {time.perf_counter() - started:.1f} s")
        if args.json:
            save_rows(args.json, rows)
        return 0
    if args.zones:
        tasks = [(args.seed, i, n_cases, max_n) for i in indices]
        rows = _run_cases(run_zones_case, tasks, args.jobs, started, label="zones case")
        print(f"seed {args.seed}, {len(rows)} cases with zones, N <= {max_n}, {args.jobs} jobs")
        print_zones_table(rows)
        print(f"total wall time {time.perf_counter() - started:.1f} s")
        if args.json:
            save_rows(args.json, rows)
        return 0
    if args.report:
        rows = load_rows(args.report)
        order = {kind: i for i, kind in enumerate(args.objectives or [])}
        rows = [r for r in rows if not args.objectives or r["kind"] in order]
        rows.sort(key=lambda r: (order.get(r["kind"], 0), r["case"]))
        print(f"{len(rows)} rows from {args.report}")
        print_objective_table(rows)
        return 0
    if args.objectives:
        tasks = [(args.seed, i, n_cases, max_n, kind) for kind in args.objectives
                 for i in indices]
        print(f"seed {args.seed}, {len(indices)} cases, N <= {max_n}, objectives "
              f"{', '.join(args.objectives)}, {args.jobs} jobs", flush=True)
        head = _objective_header()
        print(head)
        print("-" * len(head), flush=True)
        # Each row as it finishes, and with --json the file rewritten after each (rows of
        # other cases already in it are kept): a run in chunks with --only adds up.
        saved = load_rows(args.json) if args.json else []
        rows = []
        with ProcessPoolExecutor(max(1, args.jobs)) as pool:
            for row in pool.map(run_objective_case, tasks):
                rows.append(row)
                print(format_objective_row(row), flush=True)
                print(f"[{time.perf_counter() - started:7.1f} s] {row['kind']} case "
                      f"{row['case']} done ({len(rows)}/{len(tasks)})", file=sys.stderr,
                      flush=True)
                if args.json:
                    merge_row(saved, row)
                    save_rows(args.json, saved)
        print_objective_summary(rows)
        print(f"total wall time {time.perf_counter() - started:.1f} s")
        return 0
    jobs = [(args.seed, i, n_cases, max_n, n_multi) for i in indices]
    rows = _run_cases(run_case, jobs, args.jobs, started)
    print(f"seed {args.seed}, {len(rows)} cases, N <= {max_n}, {n_multi} random starts, "
          f"{args.jobs} jobs")
    print_table(rows)
    # The stored values are those of the default run (seed 2024, 30 cases, N <= 200).
    same_run = (args.seed, n_cases, max_n) == (2024, 30, 200)
    print_summary(rows, load_baseline() if same_run else None)
    print(f"total wall time {time.perf_counter() - started:.1f} s")
    if args.json:
        save_rows(args.json, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
