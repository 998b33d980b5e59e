"""Scaling of the direct method ``nlp`` against a plain CasADi Opti model and scipy SLSQP.

Default scenario, T = 24, N in {100, 240, 500, 1000, 2000}, inits straight and flyhover.

* ``nlp``: :class:`uavap.solvers.nlp.DirectSolver` (vectorised ``nlpsol``, expanded to SX),
  multilevel from N = 480 (``levels``: grid, c = cold / w = warm start, iterations); ``iter``
  is the total over the levels, ``solve s`` includes all of them.
* ``1-level``: the same DirectSolver with ``multilevel=False`` (one cold IPOPT run at N).
* ``opti``: the same NLP (same Simpson objective and scaling, same squared constraints, same
  IPOPT options) written the straightforward way with ``casadi.Opti``: one constraint per
  step in a Python loop, MX expressions, no expansion. ``opti solve`` is IPOPT's own wall
  time (``t_wall_total``), so Opti's lazy nlpsol construction is not counted against it.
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
from uavap.solvers.baselines import flyhover_trajectory, straight_trajectory
from uavap.solvers.nlp import DirectSolver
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


def plain_opti(scenario: Scenario, n: int, init: str) -> dict:
    """The NLP as a user would write it by hand with casadi.Opti."""
    started = time.perf_counter()
    delta = scenario.horizon / n
    c_ref = rate_reference(scenario)
    users, gains, w = scenario.user_positions, scenario.snr_gains, scenario.weights
    h2 = scenario.uav.altitude**2
    opti = ca.Opti()
    inner = opti.variable(2, n - 1)
    points = [ca.DM(scenario.start)] + [inner[:, i] for i in range(n - 1)]
    points.append(ca.DM(scenario.end))

    def rate(s):
        total = 0
        for k in range(scenario.n_users):
            z = h2 + (s[0] - users[k, 0]) ** 2 + (s[1] - users[k, 1]) ** 2
            total += w[k] * ca.log(1 + gains[k] / z) / math.log(2.0)
        return total

    objective = 0
    for i in range(n):
        a, b = points[i], points[i + 1]
        objective += (rate(a) + 4 * rate((a + b) / 2) + rate(b)) / 6
        opti.subject_to(ca.sumsqr(b - a) <= (scenario.uav.max_speed * delta) ** 2)
    opti.minimize(-objective / c_ref)
    opti.set_initial(inner, initial(scenario, init, n)[1:-1].T)
    opti.solver("ipopt", {"print_time": False}, IPOPT)
    build = time.perf_counter() - started
    started = time.perf_counter()
    try:
        sol = opti.solve()
        x = np.asarray(sol.value(inner))
        stats = sol.stats()
    except RuntimeError:
        x = np.asarray(opti.debug.value(inner))
        stats = opti.stats()
    wall = time.perf_counter() - started
    plan_points = np.vstack([scenario.start, x.T.reshape(n - 1, 2), scenario.end])
    plan_points, _ = project_to_feasible(plan_points, scenario.start, scenario.end,
                                         scenario.uav.max_speed * delta)
    return {
        "build": build,
        "solve": float(stats.get("t_wall_total", wall)),
        "wall": wall,
        "iterations": int(stats.get("iter_count", -1)),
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


def _best_of(solver: DirectSolver, init: str):
    """Fastest of two solves after a warm-up (the first call allocates IPOPT's workspace)."""
    solver.solve(init=init)
    return min((solver.solve(init=init) for _ in range(2)), key=lambda r: r.stats["solve_time_s"])


def main() -> None:
    quick = "--quick" in sys.argv
    scenario = load_default().with_horizon(24.0)
    sizes = [100, 240, 500] if quick else [100, 240, 500, 1000, 2000]
    header = (f"{'N':>5} {'init':>8} | {'iter':>4} {'build s':>7} {'solve s':>7} {'throughput':>12}"
              f" {'levels':>19} | {'1-level it':>10} {'solve s':>7}"
              f" | {'opti it':>7} {'build s':>7} {'solve s':>7} {'ratio':>5} {'throughput':>12}"
              f" | {'slsqp it':>8} {'solve s':>7} {'throughput':>12}")
    print(header)
    print("-" * len(header))
    solve_times: dict[tuple[int, str], float] = {}
    ratios = []
    for n in sizes:
        solver = DirectSolver(scenario, n)
        single = DirectSolver(scenario, n, options={"multilevel": False})
        for init in ("straight", "flyhover"):
            best, one = (_best_of(s, init) for s in (solver, single))
            ours = best.stats
            levels = "/".join(f"{lv['n_intervals']}{'w' if lv['warm_start'] else 'c'}"
                              f"{lv['iterations']}" for lv in ours["levels"])
            solve_times[(n, init)] = ours["solve_time_s"]
            opti = plain_opti(scenario, n, init)
            ratio = ours["solve_time_s"] / opti["solve"]
            ratios.append(ratio)
            line = (f"{n:>5} {init:>8} | {ours['iterations']:>4} {ours['build_time_s']:>7.3f}"
                    f" {ours['solve_time_s']:>7.3f} {best.throughput:>12.6f} {levels:>19}"
                    f" | {one.stats['iterations']:>10} {one.stats['solve_time_s']:>7.3f}"
                    f" | {opti['iterations']:>7} {opti['build']:>7.3f} {opti['solve']:>7.3f}"
                    f" {ratio:>5.2f} {opti['throughput']:>12.6f}")
            if n <= 200:
                ref = slsqp(scenario, n, init)
                flag = "" if ref["ok"] else "*"
                line += (f" | {ref['iterations']:>7}{flag:1} {ref['solve']:>7.3f}"
                         f" {ref['throughput']:>12.6f}")
            else:
                line += f" | {'-':>8} {'-':>7} {'-':>12}"
            print(line, flush=True)
    print()
    print(f"max solve-time ratio nlp / plain Opti: {max(ratios):.2f} (target <= 1.0)")
    if 240 in sizes and 2000 in sizes:
        growth = solve_times[(2000, "flyhover")] / solve_times[(240, "flyhover")]
        print(f"flyhover solve time N=2000 / N=240: {growth:.2f} "
              f"(linear would be {2000 / 240:.2f})")
    print("SLSQP '*': did not report success. Opti 'solve s' is IPOPT's t_wall_total.")


if __name__ == "__main__":
    main()
