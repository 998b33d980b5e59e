"""Cold ``nlp`` solves against a careful plain CasADi formulation, and scipy SLSQP.

T = 24, K in {5 (the default scenario), 50, 300 (random users)}, N in {100, 240, 1000,
2000}, from the fly-hover plan and from the straight line (the same waypoints for all).

* ours: one ``solve(scenario, "nlp", {"n_intervals": N, "init": waypoints})`` with nothing
  built before (the per-process solver cache cleared), in a warm Python process; ``build``
  and ``b+s`` (build + solve) from its stats, ``call`` the whole call (the upper bound of the
  scenario computed once before, as a sweep would); ``levels``: grid, c = cold / w = warm
  start, iterations (multilevel from N = 480).
* careful: the same NLP (Simpson objective scaled by C_ref, squared speed rows, same IPOPT
  options) as a careful user writes it: the rate of one point as an SX function, mapped with
  ``map(n, "serial")``, ``expand=False``, exact Hessian; its build + solve.
* ``slsqp``: scipy SLSQP with analytic gradients (model's ``sum_rate_gradient``), N <= 200.

Run: ``.venv/bin/python benchmarks/nlp_scaling.py [--quick]``. Prints a table; not a test.
"""

from __future__ import annotations

import math
import sys
import time
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from uavap.model.channel import sum_rate, sum_rate_gradient
from uavap.model.evaluation import throughput
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.solvers import nlp, solve
from uavap.solvers.baselines import flyhover_trajectory, straight_trajectory
from uavap.solvers.transcription import project_to_feasible, rate_reference

ROOT = Path(__file__).resolve().parents[1]
IPOPT = {"linear_solver": "mumps", "bound_relax_factor": 0.0, "honor_original_bounds": "yes",
         "tol": 1e-9, "max_iter": 3000, "print_level": 0, "sb": "yes"}


def load_default() -> Scenario:
    with (ROOT / "examples" / "scenarios" / "default.toml").open("rb") as handle:
        return Scenario.from_dict(tomllib.load(handle))


def initial(scenario: Scenario, init: str, n: int) -> np.ndarray:
    if init == "straight":
        return straight_trajectory(scenario, n).waypoints
    return flyhover_trajectory(scenario, n).waypoints


def scenario_with_users(n_users: int) -> Scenario:
    """The default scenario at T = 24 (K = 5), or K random users over [-1, 9]^2 (seed K)."""
    scenario = load_default().with_horizon(24.0)
    if n_users == scenario.n_users:
        return scenario
    rng = np.random.default_rng(n_users)
    data = scenario.to_dict()
    template = data["users"][0]
    data["users"] = [dict(template, position=[float(x), float(y)])
                     for x, y in rng.uniform(-1.0, 9.0, (n_users, 2))]
    return Scenario.from_dict(data)


def careful_casadi(scenario: Scenario, n: int, waypoints: np.ndarray) -> dict:
    """The same NLP as a careful CasADi user writes it (the formulation of issue 16).

    The weighted rate of one point as an SX function (weights as constants), mapped over
    the waypoints and the midpoints with ``map(n, "serial")``, ``expand=False``, IPOPT with
    the exact Hessian and the same options, the same Simpson objective scaled by C_ref and
    the same squared speed rows. Timed from the first CasADi call to the solution (build +
    solve), after the same initial waypoints were made.
    """
    started = time.perf_counter()
    users, gains, w = scenario.user_positions, scenario.snr_gains, scenario.weights
    h2 = scenario.uav.altitude**2
    c_ref = rate_reference(scenario)
    s = ca.SX.sym("s", 2)
    z = h2 + (s[0] - ca.DM(users[:, 0])) ** 2 + (s[1] - ca.DM(users[:, 1])) ** 2
    rate = ca.Function("rate", [s], [ca.dot(ca.DM(w), ca.log1p(ca.DM(gains) / z))
                                      / math.log(2.0) / c_ref])
    x = ca.MX.sym("x", 2, n - 1)
    path = ca.horzcat(ca.DM(scenario.start), x, ca.DM(scenario.end))
    nodes = rate.map(n + 1, "serial")(path)
    mids = rate.map(n, "serial")((path[:, 1:] + path[:, :-1]) / 2)
    objective = -(2 * ca.sum2(nodes) - nodes[0] - nodes[n] + 4 * ca.sum2(mids)) / 6
    speed_rows = ca.transpose(ca.sum1((path[:, 1:] - path[:, :-1]) ** 2))
    solver = ca.nlpsol("careful", "ipopt", {"x": ca.vec(x), "f": objective, "g": speed_rows},
                       {"expand": False, "print_time": False, "ipopt": IPOPT})
    build = time.perf_counter() - started
    limit2 = (scenario.uav.max_speed * scenario.horizon / n) ** 2
    sol = solver(x0=waypoints[1:-1].reshape(-1), ubg=limit2)
    wall = time.perf_counter() - started
    x_opt = np.asarray(sol["x"]).reshape(n - 1, 2)
    plan_points, _ = project_to_feasible(np.vstack([scenario.start, x_opt, scenario.end]),
                                         scenario.start, scenario.end, math.sqrt(limit2))
    return {
        "build": build,
        "wall": wall,
        "iterations": int(solver.stats()["iter_count"]),
        "throughput": throughput(scenario, Trajectory.uniform(plan_points, scenario.horizon)),
    }


def slsqp(scenario: Scenario, n: int, init: str) -> dict:
    """scipy SLSQP on the same NLP with analytic gradients."""
    delta = scenario.horizon / n
    limit2 = (scenario.uav.max_speed * delta) ** 2
    scale = 1.0 / (6.0 * rate_reference(scenario))
    start, end = scenario.start, scenario.end

    def path(x):
        return np.vstack([start, x.reshape(n - 1, 2), end])

    def fun(x):
        p = path(x)
        c = sum_rate(scenario, p)
        cm = sum_rate(scenario, (p[1:] + p[:-1]) / 2)
        return -scale * (c[:-1].sum() + c[1:].sum() + 4 * cm.sum())

    def jac(x):
        p = path(x)
        gp = sum_rate_gradient(scenario, p[1:-1])
        gm = sum_rate_gradient(scenario, (p[1:] + p[:-1]) / 2)
        grad = 2 * gp + 2 * gm[:-1] + 2 * gm[1:]
        return -scale * grad.reshape(-1)

    def cons(x):
        d = np.diff(path(x), axis=0)
        return limit2 - np.sum(d * d, axis=1)

    def cons_jac(x):
        d = np.diff(path(x), axis=0)
        out = np.zeros((n, 2 * (n - 1)))
        for i in range(n):
            if i > 0:
                out[i, 2 * (i - 1): 2 * i] = 2 * d[i]
            if i < n - 1:
                out[i, 2 * i: 2 * i + 2] = -2 * d[i]
        return out

    x0 = initial(scenario, init, n)[1:-1].reshape(-1)
    started = time.perf_counter()
    res = minimize(fun, x0, jac=jac, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
                   options={"maxiter": 2000, "ftol": 1e-12})
    wall = time.perf_counter() - started
    plan_points, _ = project_to_feasible(path(res.x), start, end,
                                         scenario.uav.max_speed * delta)
    return {"solve": wall, "iterations": int(res.nit), "ok": bool(res.success),
            "throughput": throughput(scenario, Trajectory.uniform(plan_points, scenario.horizon))}


def ours_cold(scenario: Scenario, n: int, waypoints: np.ndarray) -> dict:
    """One ``solve(scenario, "nlp", ...)`` from the same waypoints, nothing built before."""
    nlp.clear_solver_cache()
    init = Trajectory.uniform(waypoints, scenario.horizon)
    started = time.perf_counter()
    result = solve(scenario, "nlp", {"n_intervals": n, "init": init})
    wall = time.perf_counter() - started
    return {"wall": wall, "build": result.stats["build_time_s"],
            "build_solve": result.stats["build_time_s"] + result.stats["solve_time_s"],
            "iterations": result.stats["iterations"], "throughput": result.throughput,
            "levels": "/".join(f"{lv['n_intervals']}{'w' if lv['warm_start'] else 'c'}"
                               f"{lv['iterations']}" for lv in result.stats["levels"])}


def main() -> None:
    quick = "--quick" in sys.argv
    sizes = [100, 240] if quick else [100, 240, 1000, 2000]
    user_counts = [5, 50] if quick else [5, 50, 300]
    repeats = 3
    header = (f"{'K':>4} {'N':>5} {'init':>8} | {'iter':>4} {'build':>6} {'b+s':>6} {'call':>6}"
              f" {'levels':>15} | {'iter':>4} {'build':>6} {'b+s':>6} | {'ratio':>5} "
              f"{'ratio call':>10} | {'d thr':>9} | {'slsqp it':>8} {'s':>6} {'d thr':>9}")
    print("# ours: solve(scenario, 'nlp', {n_intervals, init}) from nothing built (cache "
          "cleared); careful: the plain CasADi formulation of issue 16; fastest of "
          f"{repeats}, interleaved. b+s: build + solve; call: the whole solve() call (bound "
          "and evaluation included); ratio = ours b+s / careful b+s (target <= 1.0)")
    print(header)
    print("-" * len(header))
    ratios, call_ratios = [], []
    solve(load_default(), "nlp", {"n_intervals": 40})  # warm process: imports, IPOPT loaded
    careful_casadi(load_default(), 40, straight_trajectory(load_default(), 40).waypoints)
    for k in user_counts:
        scenario = scenario_with_users(k)
        solve(scenario, "straight")  # the upper bound of this scenario, computed once
        for n in sizes:
            for init in ("flyhover", "straight"):
                waypoints = initial(scenario, init, n)
                ours, plain = None, None
                for _ in range(repeats):
                    o = ours_cold(scenario, n, waypoints)
                    c = careful_casadi(scenario, n, waypoints)
                    ours = o if ours is None or o["build_solve"] < ours["build_solve"] else ours
                    plain = c if plain is None or c["wall"] < plain["wall"] else plain
                ratio = ours["build_solve"] / plain["wall"]
                call_ratio = ours["wall"] / plain["wall"]
                ratios.append(ratio)
                call_ratios.append(call_ratio)
                d_thr = ours["throughput"] / plain["throughput"] - 1
                line = (f"{k:>4} {n:>5} {init:>8} | {ours['iterations']:>4} {ours['build']:>6.3f}"
                        f" {ours['build_solve']:>6.3f} {ours['wall']:>6.3f} {ours['levels']:>15}"
                        f" | {plain['iterations']:>4} {plain['build']:>6.3f} {plain['wall']:>6.3f}"
                        f" | {ratio:>5.2f} {call_ratio:>10.2f} | {d_thr:>9.1e}")
                if n <= 200 and k <= 50:
                    ref = slsqp(scenario, n, init)
                    flag = "" if ref["ok"] else "*"
                    line += (f" | {ref['iterations']:>7}{flag:1} {ref['solve']:>6.2f}"
                             f" {ref['throughput'] / plain['throughput'] - 1:>9.1e}")
                print(line, flush=True)
    print()
    print(f"ratio ours / careful (build + solve): max {max(ratios):.2f}, median "
          f"{float(np.median(ratios)):.2f} (target <= 1.0); whole call: max "
          f"{max(call_ratios):.2f}, median {float(np.median(call_ratios)):.2f}")
    print("d thr: throughput relative to the careful formulation's. SLSQP '*': did not "
          "report success.")


if __name__ == "__main__":
    main()
