"""How the cost of method="dp" grows with states x steps x moves (prints a table).

Default scenario (examples/scenarios/default.toml), T = 20 and 24, grid_step 0.1 with the
stencils paper, disk:1, disk:3, disk:10, then finer lattices at T = 24.

Columns
-------
N, M            lattice steps and moves per step
states          lattice nodes that some admissible plan can visit (union of the bands)
active          sum over steps of the band sizes (state-steps the DP must touch)
cells           state-steps actually processed (bands rounded up to strips) = back-pointers
dp s            wall time of our DP (rate map + backward pass + back-tracking); the fastest
                of 3 runs (of 1 when a run takes over a second), as for ``full s``
est MiB         our peak-memory estimate (checked against memory_limit_bytes before the run)
peak MiB        our measured peak: tracemalloc's peak of traced (numpy) allocations during a
                second, untimed run of the same problem
full s, full MiB  the comparison: wall time (fastest of 3 runs, as ``dp s``), and peak
                memory as the increase of ru_maxrss
                (resource.getrusage) during its run, in a fresh spawned process after a
                tiny warm-up (its int64 back-pointers dominate); a straightforward vectorised
                numpy DP over the full bounding box of the reachable ellipse, no pruning,
                int64 back-pointers (loop over moves; ``np.where`` on the shifted view);
                skipped (and marked) when its back-pointers alone exceed 4 GiB or its
                estimated time exceeds 120 s
speedup         full s / dp s
value           lattice optimum (both methods solve the same lattice problem and agree to 1e-12)
thr             the evaluator's throughput of the returned plan
kernel          the kernel our cost model picked: compiled (numba, the exact bands) or the
                numpy ones (generic / decomposed, on rectangles around the bands)

Then the fresh-process table: ``uavap solve --method dp`` as a command (its
``stats.wall_time_s``, kernel loading included, and the process's wall time) against the
plain numpy DP above run once in a fresh process, at grid_step 0.1, T = 24.

Run: ``.venv/bin/python benchmarks/dp_scaling.py`` (about four minutes on 2 cores;
``--quick``: grid_step 0.1 rows only; ``--fresh``: only the fresh-process table).
"""

from __future__ import annotations

import math
import resource
import sys
import time
import tomllib
import tracemalloc
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FULL_MEMORY_LIMIT = 4 * 2**30
FULL_TIME_LIMIT_S = 120.0
FULL_NS_PER_CELL_MOVE = 3.0e-9  # measured on this machine at grid_step 0.1 (for skipping)
REPEATS = 3  # both methods: the fastest of 3 runs (1 when a run takes over a second)

ROWS = [
    *[(t, 0.1, s) for t in (20.0, 24.0) for s in ("paper", "disk:1", "disk:3", "disk:10")],
    (24.0, 0.05, "paper"), (24.0, 0.05, "disk:3"),
    (24.0, 0.02, "paper"), (24.0, 0.02, "disk:3"),
    (24.0, 0.01, "paper"), (24.0, 0.01, "disk:1"),
]


def load(horizon: float):
    from uavap.model.scenario import Scenario

    with (ROOT / "examples" / "scenarios" / "default.toml").open("rb") as f:
        return Scenario.from_dict(tomllib.load(f)).with_horizon(horizon)


def _maxrss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB


def ellipse_box(problem) -> tuple[np.ndarray, np.ndarray]:
    """Lattice index bounds (inclusive) of the bounding box of the reachable ellipse."""
    scenario = problem.scenario
    start, end = scenario.start, scenario.end
    a = scenario.uav.max_speed * scenario.horizon / 2
    f = np.linalg.norm(end - start) / 2
    b = math.sqrt(max(a * a - f * f, 0.0))
    u = (end - start) / (2 * f) if f > 0 else np.array([1.0, 0.0])
    half = np.sqrt(a * a * u**2 + b * b * u[::-1] ** 2)
    center = (start + end) / 2
    g = problem.grid_step
    return np.floor((center - half - start) / g).astype(int), np.ceil(
        (center + half - start) / g
    ).astype(int)


def full_box_dp(problem) -> tuple[float, np.ndarray]:
    """The comparison: plain vectorised DP over the whole ellipse bounding box."""
    from uavap.model.channel import sum_rate

    st = problem.stencil
    lo, hi = ellipse_box(problem)
    nx, ny = hi - lo + 1
    r = max(st.reach_x, st.reach_y)
    xs = np.arange(lo[0], hi[0] + 1)
    ys = np.arange(lo[1], hi[1] + 1)
    gx, gy = np.meshgrid(xs, ys)
    rate = sum_rate(problem.scenario, problem.points(np.stack([gx, gy], axis=-1)))
    n = problem.n_steps
    value = np.full((ny + 2 * r, nx + 2 * r), -np.inf)
    term = problem.terminal_nodes
    value[term[:, 1] - lo[1] + r, term[:, 0] - lo[0] + r] = problem.terminal_values
    back = np.empty((n, ny, nx), dtype=np.int64)
    for i in range(n - 1, -1, -1):
        best = np.full((ny, nx), -np.inf)
        arg = np.zeros((ny, nx), dtype=np.int64)
        for k, (dx, dy) in enumerate(st.moves):
            cand = value[r + dy : r + dy + ny, r + dx : r + dx + nx]
            better = cand > best
            best = np.where(better, cand, best)
            arg[better] = k
        value = np.full_like(value, -np.inf)
        value[r : r + ny, r : r + nx] = best + problem.node_weight(i) * rate
        back[i] = arg
    nodes = np.zeros((n + 1, 2), dtype=np.int64)
    for i in range(n):
        x, y = nodes[i]
        nodes[i + 1] = nodes[i] + st.moves[back[i, y - lo[1], x - lo[0]]]
    return float(value[r - lo[1], r - lo[0]]), nodes


def run_ours(horizon: float, grid_step: float, stencil: str) -> dict:
    from uavap.solvers import solve

    scenario = load(horizon)
    solve(load(12.0), "dp", {"grid_step": 0.5, "stencil": stencil})  # warm-up
    result, wall = None, math.inf
    for _ in range(REPEATS):
        started = time.perf_counter()
        run = solve(scenario, "dp", {"grid_step": grid_step, "stencil": stencil,
                                     "progress": False})
        if result is None or run.stats["dp_time_s"] < result.stats["dp_time_s"]:
            result = run
        wall = min(wall, time.perf_counter() - started)
        if wall > 1.0:
            break
    tracemalloc.start()
    solve(scenario, "dp", {"grid_step": grid_step, "stencil": stencil, "progress": False})
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    s = result.stats
    return {
        "N": s["n_steps"], "M": s["n_moves"], "states": s["n_states"],
        "active": s["n_active_state_steps"], "cells": s["n_cells_processed"],
        "dp_s": s["dp_time_s"], "wall_s": wall, "est": s["peak_memory_estimate_bytes"],
        "peak": peak, "value": s["lattice_value"], "thr": result.throughput,
        "feasible": result.feasibility.feasible, "kernel": s["kernel"],
    }


def run_full(horizon: float, grid_step: float, stencil: str) -> dict:
    from uavap.solvers.dp import DpOptions, build_problem

    problem = build_problem(load(horizon), DpOptions(grid_step=grid_step, stencil=stencil))
    full_box_dp(build_problem(load(12.0), DpOptions(grid_step=0.5, stencil=stencil)))  # warm-up
    lo, hi = ellipse_box(problem)
    cells = int(np.prod(hi - lo + 1))
    need = cells * problem.n_steps * 8
    est_s = cells * problem.n_steps * problem.stencil.n_moves * FULL_NS_PER_CELL_MOVE
    if need > FULL_MEMORY_LIMIT:
        return {"skip": f"skipped: int64 back-pointers {need / 2**30:.1f} GiB > 4 GiB"}
    if est_s > FULL_TIME_LIMIT_S:
        return {"skip": f"skipped: ~{est_s:.0f} s estimated"}
    base = _maxrss_bytes()
    best = math.inf
    for _ in range(REPEATS):
        started = time.perf_counter()
        value, _ = full_box_dp(problem)
        best = min(best, time.perf_counter() - started)
        if best > 1.0:
            break
    return {"full_s": best, "rss": _maxrss_bytes() - base, "value": value, "box": cells}


def run_full_cold(horizon: float, grid_step: float, stencil: str) -> dict:
    """The comparison in a fresh process: one run, no warm-up (numpy already imported)."""
    from uavap.solvers.dp import DpOptions, build_problem

    problem = build_problem(load(horizon), DpOptions(grid_step=grid_step, stencil=stencil))
    started = time.perf_counter()
    value, _ = full_box_dp(problem)
    return {"full_s": time.perf_counter() - started, "value": value}


def run_cli(horizon: float, grid_step: float, stencil: str) -> dict:
    """``uavap solve --method dp`` as a process: its ``stats.wall_time_s`` and its wall time."""
    import json
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "r.json"
        started = time.perf_counter()
        subprocess.run([str(Path(sys.executable).with_name("uavap")), "solve",
                        str(ROOT / "examples" / "scenarios" / "default.toml"),
                        "--method", "dp", "--horizon", f"{horizon:g}", "--grid-step",
                        f"{grid_step:g}", "--stencil", stencil, "--out", str(out)],
                       check=True, capture_output=True)
        process_s = time.perf_counter() - started
        stats = json.loads(out.read_text())["stats"]
    return {"wall_s": stats["wall_time_s"], "process_s": process_s, "kernel": stats["kernel"],
            "value": stats["lattice_value"]}


def fresh_table() -> None:
    """Each side in a fresh process: the cost a user of one command pays."""
    header = (f"{'T':>4} {'g':>5} {'stencil':>8} {'ours wall_time_s':>16} {'kernel':>10} "
              f"{'process s':>9} {'plain numpy s':>13} {'ratio':>6}")
    print()
    print("# fresh processes: `uavap solve --method dp` (stats.wall_time_s, kernel loading "
          "included) against the plain numpy DP in a fresh process; target ratio <= 0.5")
    print(header)
    print("-" * len(header))
    for stencil in ("paper", "disk:1", "disk:3"):
        ours = min((run_cli(24.0, 0.1, stencil) for _ in range(3)), key=lambda r: r["wall_s"])
        full = min((in_fresh_process(run_full_cold, 24.0, 0.1, stencil) for _ in range(3)),
                   key=lambda r: r["full_s"])
        assert abs(full["value"] - ours["value"]) <= 1e-12 * abs(ours["value"])
        print(f"{24:4g} {0.1:5g} {stencil:>8} {ours['wall_s']:16.3f} {ours['kernel']:>10} "
              f"{ours['process_s']:9.2f} {full['full_s']:13.3f} "
              f"{ours['wall_s'] / full['full_s']:6.2f}", flush=True)


def in_fresh_process(function, *args):
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        return pool.submit(function, *args).result()


def main() -> None:
    if "--fresh" in sys.argv:
        fresh_table()
        return
    mib = 2**20
    header = (
        f"{'T':>4} {'g':>5} {'stencil':>8} {'N':>5} {'M':>4} {'states':>9} {'active':>11} "
        f"{'cells':>11} {'dp s':>7} {'est MiB':>8} {'peak MiB':>8} {'full s':>7} "
        f"{'full MiB':>8} {'speedup':>7} {'value':>9} {'thr':>9} {'kernel':>10}"
    )
    print(f"# uavap dp scaling, default scenario; python {sys.version.split()[0]}, "
          f"numpy {np.__version__}")
    print(header)
    print("-" * len(header))
    notes = []
    rows = ROWS if "--quick" not in sys.argv else [r for r in ROWS if r[1] == 0.1]
    for horizon, g, stencil in rows:
        ours = in_fresh_process(run_ours, horizon, g, stencil)
        full = in_fresh_process(run_full, horizon, g, stencil)
        assert ours["feasible"]
        if "skip" in full:
            notes.append(f"T={horizon:g} g={g:g} {stencil}: full-box comparison {full['skip']}")
            full_s = full_mb = speed = "-"
        else:
            rel = abs(full["value"] - ours["value"]) / abs(ours["value"])
            assert rel < 1e-12, (full["value"], ours["value"])
            full_s = f"{full['full_s']:.3f}"
            full_mb = f"{full['rss'] / mib:.0f}"
            speed = f"{full['full_s'] / ours['dp_s']:.1f}x"
        print(
            f"{horizon:4g} {g:5g} {stencil:>8} {ours['N']:5d} {ours['M']:4d} "
            f"{ours['states']:9,d} {ours['active']:11,d} {ours['cells']:11,d} "
            f"{ours['dp_s']:7.3f} {ours['est'] / mib:8.0f} {ours['peak'] / mib:8.1f} "
            f"{full_s:>7} {full_mb:>8} {speed:>7} {ours['value']:9.4f} {ours['thr']:9.4f}"
            f" {ours['kernel']:>10}",
            flush=True,
        )
    for note in notes:
        print(note)
    fresh_table()


if __name__ == "__main__":
    main()
