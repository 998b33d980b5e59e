"""The backward DP over the planned bands (:func:`solve_lattice`) and ``method="dp"``."""

from __future__ import annotations

import bisect
import dataclasses
import math
import sys
import time
from typing import Any

import numpy as np
from tqdm import tqdm

from uavap.errors import ValidationError
from uavap.model.airspace import AIRSPACE_KINDS, has_airspace, plan_admissible
from uavap.model.channel import sum_rate_grid
from uavap.model.limits import check_memory
from uavap.model.scenario import Scenario
from uavap.result import OPTIMAL, Result, make_result
from uavap.solvers.base import problem_filter, register
from uavap.solvers.dp import compiled as compiled_kernel
from uavap.solvers.dp.bands import _estimate_peak_bytes, _format_bytes, _Plan, _plan, _Strip
from uavap.solvers.dp.kernels import decomposed_max, shifted_max
from uavap.solvers.dp.lattice import LatticeProblem, build_problem
from uavap.solvers.dp.options import DpOptions
from uavap.solvers.dp.reconstruct import DpSolution, lattice_trajectory
from uavap.solvers.dp.zones import solve_zone_lattice


def _rate_box(problem: LatticeProblem, plan: _Plan) -> np.ndarray:
    """C (the weighted sum rate) on every node of the lattice box, shape ``plan.shape``."""
    ny, nx = plan.shape
    g = problem.grid_step
    xs = problem.scenario.start[0] + g * (np.arange(nx) + plan.origin[0]).astype(float)
    ys = problem.scenario.start[1] + g * (np.arange(ny) + plan.origin[1]).astype(float)
    return sum_rate_grid(problem.scenario, xs, ys)


def _show_progress(option: bool | None, est_seconds: float) -> bool:
    """Whether to show the progress bar (``DpOptions.progress``; None: on a slow tty run)."""
    if option is not None:
        return option
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty()) and est_seconds > 1.0


def _band_layout(problem: LatticeProblem, plan: _Plan) -> dict[str, np.ndarray]:
    """The bands of steps 0 .. N-1 as flat arrays for the compiled kernel (box coordinates)."""
    n = problem.n_steps
    ox, oy = plan.origin
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        zero = np.zeros(1, dtype=np.int64)
        return {"row_start": empty, "row_ptr": zero, "span_lo": empty, "span_hi": empty,
                "cell_ptr": zero}
    bands = plan.bands[:n]
    sizes = np.array([lo.size for _, lo, _ in bands], dtype=np.int64)
    row_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(sizes, out=row_ptr[1:])
    span_lo = np.concatenate([lo for _, lo, _ in bands]).astype(np.int64) - ox
    span_hi = np.concatenate([hi for _, _, hi in bands]).astype(np.int64) - ox
    cell_ptr = np.zeros(span_lo.size + 1, dtype=np.int64)
    np.cumsum(span_hi - span_lo + 1, out=cell_ptr[1:])
    return {
        "row_start": np.array([r0 - oy for r0, _, _ in bands], dtype=np.int64),
        "row_ptr": row_ptr,
        "span_lo": span_lo,
        "span_hi": span_hi,
        "cell_ptr": cell_ptr,
    }


def _backward_compiled(
    problem: LatticeProblem, plan: _Plan, rate: np.ndarray, buffers: list[np.ndarray],
    bar: Any,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The backward pass with the numba kernel (steps in chunks of ~0.2 s for the bar)."""
    st = problem.stencil
    n = problem.n_steps
    layout = _band_layout(problem, plan)
    back = np.empty(int(layout["cell_ptr"][-1]), dtype=st.index_dtype)
    factors = np.array([problem.node_weight(i) / problem.step_duration for i in range(n)])
    term = problem.terminal_nodes
    width = plan.shape[1]
    scratch = (np.empty(width), np.empty(width, dtype=st.index_dtype),
               np.arange(st.n_moves).astype(st.index_dtype))
    moves = np.ascontiguousarray(st.moves, dtype=np.int64)
    term_rows = (term[:, 1] - plan.origin[1]).astype(np.int64)
    term_cols = (term[:, 0] - plan.origin[0]).astype(np.int64)
    # Chunks of ~0.2 s: the bar moves, and Ctrl-C is seen between chunks (numba cannot).
    chunk = max(1, int(n * 0.2 / max(plan.est_seconds, 1e-9)))
    for stop in range(n, 0, -chunk):
        first = max(0, stop - chunk)
        compiled_kernel.backward_steps(
            buffers[0], buffers[1], rate, factors, layout["row_start"], layout["row_ptr"],
            layout["span_lo"], layout["span_hi"], layout["cell_ptr"], moves, st.reach_x,
            st.reach_y, term_rows, term_cols, first, stop, *scratch, back,
        )
        if bar is not None:
            bar.update(stop - first)
    return layout, back


def _check_memory_before_planning(problem: LatticeProblem, options: DpOptions) -> None:
    """Refuse a run whose estimated peak exceeds the limit before its bands are planned.

    The estimate (:func:`~uavap.solvers.dp.bands._estimate_peak_bytes`) samples the bands,
    so it costs little whatever the lattice; the limit is ``memory_limit_bytes`` or the
    memory the machine has available, whichever is smaller.
    """
    estimate = _estimate_peak_bytes(problem)
    detail = (f"~{estimate.states:,.0f} back-pointer entries over {problem.n_steps:,} steps, "
              f"lattice box ~{estimate.box[0]:,.0f} x {estimate.box[1]:,.0f}")
    if estimate.peak_bytes > options.memory_limit_bytes:
        raise ValidationError(
            "memory_limit_bytes",
            f"is below the estimated peak memory of the DP ({_format_bytes(estimate.peak_bytes)}: "
            f"{detail}); raise memory_limit_bytes, use a larger grid_step or a smaller stencil",
            options.memory_limit_bytes,
        )
    check_memory(estimate.peak_bytes, "grid_step", problem.grid_step,
                 f"the DP lattice ({detail})", "use a larger grid_step or a smaller stencil")


def solve_lattice(
    scenario: Scenario, options: DpOptions | None = None, *, kernel: str = "auto"
) -> DpSolution:
    """Solve the lattice problem exactly by backward DP over the active bands.

    Parameters
    ----------
    scenario : Scenario
    options : DpOptions, optional
    kernel : {"auto", "generic", "decomposed", "compiled"}
        Force a max-over-moves kernel (for testing); "auto" picks the cheapest by the cost
        model (the compiled one only when numba is importable).

    Returns
    -------
    DpSolution

    Raises
    ------
    ValidationError
        When the estimated peak memory exceeds ``options.memory_limit_bytes``.
    """
    options = DpOptions() if options is None else options
    if kernel not in ("auto", "generic", "decomposed", "compiled"):
        raise ValueError(f"unknown kernel {kernel!r}")
    started = time.perf_counter()
    problem = build_problem(scenario, options)
    _check_memory_before_planning(problem, options)
    plan = _plan(problem, kernel)
    if plan.peak_bytes > options.memory_limit_bytes:
        raise ValidationError(
            "memory_limit_bytes",
            f"is below the estimated peak memory of the DP ({_format_bytes(plan.peak_bytes)}: "
            f"{plan.cells:,} back-pointer entries over {problem.n_steps} steps, lattice box "
            f"{plan.shape[0]} x {plan.shape[1]}); raise memory_limit_bytes, use a larger "
            "grid_step or a smaller stencil",
            options.memory_limit_bytes,
        )
    st = problem.stencil
    decomposed = plan.decomposed
    setup_s = time.perf_counter() - started
    n = problem.n_steps
    ny, nx = plan.shape
    ox, oy = plan.origin
    rx, ry = st.reach_x, st.reach_y
    rate = _rate_box(problem, plan)
    rate *= problem.step_duration
    buffers = [np.full((ny + 2 * ry, nx + 2 * rx), -np.inf) for _ in range(2)]
    dirty: list[list[_Strip]] = [[], []]
    term = problem.terminal_nodes
    nxt = buffers[n % 2]
    nxt[term[:, 1] - oy + ry, term[:, 0] - ox + rx] = problem.terminal_values
    rows, cols = term[:, 1] - oy, term[:, 0] - ox
    dirty[n % 2] = [
        _Strip(int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
    ]
    back: list[list[np.ndarray]] = [[] for _ in range(n)]
    bar = None
    if _show_progress(options.progress, plan.est_seconds):
        bar = tqdm(total=n, desc=f"dp {st.label} g={problem.grid_step:g}", unit="step",
                   leave=False)
    compiled = _backward_compiled(problem, plan, rate, buffers, bar) if plan.compiled else None
    for i in range(n - 1, -1, -1) if compiled is None else ():
        src = buffers[(i + 1) % 2]
        cur = buffers[i % 2]
        for s in dirty[i % 2]:
            cur[s.row0 + ry : s.row1 + ry, s.col0 + rx : s.col1 + rx] = -np.inf
        half = problem.node_weight(i) != problem.step_duration
        for s in plan.strips[i]:
            window = src[s.row0 : s.row1 + 2 * ry, s.col0 : s.col1 + 2 * rx]
            if decomposed:
                best, arg = decomposed_max(window, st)
            else:
                best, arg = shifted_max(window, st.moves, rx, ry)
            reward = rate[s.row0 : s.row1, s.col0 : s.col1]
            out = cur[s.row0 + ry : s.row1 + ry, s.col0 + rx : s.col1 + rx]
            np.add(best, 0.5 * reward if half else reward, out=out)
            back[i].append(arg)
        dirty[i % 2] = plan.strips[i]
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    value = float(buffers[0][-oy + ry, -ox + rx])
    if not math.isfinite(value):  # pragma: no cover - N is chosen so that a path exists
        raise RuntimeError("no lattice path reaches the end; please report this scenario")

    # Follow the back-pointers from the start.
    nodes = np.zeros((n + 1, 2), dtype=np.int64)
    for i in range(n):
        x, y = nodes[i]
        r, c = y - oy, x - ox
        if compiled is not None:
            layout, pointers = compiled
            t = layout["row_ptr"][i] + r - layout["row_start"][i]
            index = pointers[layout["cell_ptr"][t] + c - layout["span_lo"][t]]
        else:
            strips = plan.strips[i]
            k = bisect.bisect_right([s.row0 for s in strips], r) - 1
            s = strips[k]
            index = back[i][k][r - s.row0, c - s.col0]
        nodes[i + 1] = nodes[i] + st.moves[int(index)]
    last = np.flatnonzero(np.all(term == nodes[-1], axis=1))[0]
    hover_at_end = bool(problem.terminal_hover_at_end[last])
    dp_s = time.perf_counter() - started  # everything: set-up, rate map, DP, back-tracking
    stats = {
        "lattice_value": value,
        "dp_time_s": dp_s,
        "setup_time_s": setup_s,
        "n_steps": int(n),
        "step_duration": problem.step_duration,
        "leg_duration": problem.leg_duration,
        "n_states": plan.union_states,
        "n_active_state_steps": plan.active_states,
        "n_cells_processed": plan.cells,
        "lattice_box": [int(plan.shape[0]), int(plan.shape[1])],
        "n_terminal_nodes": int(term.shape[0]),
        "grid_step": problem.grid_step,
        "stencil": st.label,
        "n_moves": st.n_moves,
        "kernel": "compiled" if plan.compiled else ("decomposed" if decomposed else "generic"),
        "quadrature": problem.quadrature,
        "backpointer_bytes": int(plan.cells * st.index_dtype.itemsize),
        "peak_memory_estimate_bytes": int(plan.peak_bytes),
        "estimated_time_s": float(plan.est_seconds),
    }
    return DpSolution(problem, nodes, value, hover_at_end, stats)


_DP_FILTER = problem_filter(additive=True, constraints=AIRSPACE_KINDS, method="dp")


def _dp_accepts(scenario: Scenario) -> str | None:
    """Additive objectives without further constraints; an energy budget is refused."""
    if any(c.kind == "energy_budget" for c in scenario.constraints):
        return ("dp does not honour constraint 'energy_budget': the energy of a move would "
                "need a resource dimension of the lattice or a Lagrangian price on it, "
                "neither is implemented; nlp and auto honour it")
    return _DP_FILTER(scenario)


@register(
    "dp", DpOptions,
    accepts=_dp_accepts,
    summary="dynamic programming on a lattice: the exact optimum of the lattice problem",
)
def solve_dp(scenario: Scenario, options: DpOptions) -> Result:
    """Exact DP on the lattice (see :mod:`uavap.solvers.dp`); the plan is the lattice path."""
    if has_airspace(scenario):
        return _solve_dp_airspace(scenario, options)
    solution = solve_lattice(scenario, options)
    trajectory = lattice_trajectory(solution.problem, solution.nodes, solution.hover_at_end)
    stats = dict(solution.stats)
    stats["iterations"] = int(solution.problem.n_steps)
    return make_result(
        scenario, trajectory, method="dp", status=OPTIMAL,
        message=(  # lattice steps count moves and hovers; the plan merges the hovers
            f"optimal on the lattice (grid_step {solution.problem.grid_step:g}, "
            f"stencil {solution.problem.stencil.label}): {solution.problem.n_steps} lattice "
            f"steps of {solution.problem.step_duration:.4g} and a final leg, consecutive "
            f"hovers merged into {trajectory.n_segments} segments"
        ),
        stats=stats,
    )


def _solve_dp_airspace(scenario: Scenario, options: DpOptions) -> Result:
    """The lattice problem with zones: the plain DP first, else the masked DP.

    The plain DP's path, if admissible, is the optimum of the masked problem too; else the
    masked DP (:mod:`uavap.solvers.dp.zones`) solves it.
    """
    relaxed = dataclasses.replace(scenario, constraints=tuple(
        c for c in scenario.constraints if c.kind not in AIRSPACE_KINDS))
    solution = solve_lattice(relaxed, options)
    plain = lattice_trajectory(solution.problem, solution.nodes, solution.hover_at_end)
    if plan_admissible(scenario, plain.waypoints):
        stats = {**solution.stats, "iterations": int(solution.problem.n_steps),
                 "airspace_active": False}
        return make_result(scenario, plain, method="dp", status=OPTIMAL,
                           message=(f"optimal on the lattice (grid_step "
                                    f"{solution.problem.grid_step:g}, stencil "
                                    f"{solution.problem.stencil.label}); no zone or area "
                                    "constraint is active"), stats=stats)
    started = time.perf_counter()
    problem, nodes, value, at_end = solve_zone_lattice(build_problem(scenario, options))
    trajectory = lattice_trajectory(problem, nodes, at_end)
    stats = {"lattice_value": value, "dp_time_s": time.perf_counter() - started,
             "n_steps": int(problem.n_steps), "step_duration": problem.step_duration,
             "leg_duration": problem.leg_duration, "grid_step": problem.grid_step,
             "stencil": problem.stencil.label, "n_moves": problem.stencil.n_moves,
             "kernel": "masked (airspace)", "quadrature": problem.quadrature,
             "iterations": int(problem.n_steps), "airspace_active": True,
             "n_terminal_nodes": int(problem.terminal_nodes.shape[0])}
    return make_result(
        scenario, trajectory, method="dp", status=OPTIMAL,
        message=(f"optimal on the lattice without the nodes and moves the no-fly zones and "
                 f"the area exclude (grid_step {problem.grid_step:g}, stencil "
                 f"{problem.stencil.label}): {problem.n_steps} lattice steps and a final leg"),
        stats=stats)
