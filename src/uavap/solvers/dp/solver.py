"""The backward DP over the planned bands (:func:`solve_lattice`) and ``method="dp"``."""

from __future__ import annotations

import bisect
import math
import sys
import time
from typing import Any

import numpy as np

from uavap.errors import ValidationError
from uavap.model.channel import sum_rate_grid
from uavap.model.limits import check_memory
from uavap.model.scenario import Scenario
from uavap.solvers.dp import compiled as compiled_kernel
from uavap.solvers.dp.bands import _estimate_peak_bytes, _format_bytes, _Plan, _plan, _Strip
from uavap.solvers.dp.kernels import decomposed_max, shifted_max
from uavap.solvers.dp.lattice import LatticeProblem, build_problem
from uavap.solvers.dp.options import DpOptions
from uavap.solvers.dp.reconstruct import DpSolution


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
    bar: Any, move_costs: np.ndarray | None = None,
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
    costs = (np.zeros(st.n_moves) if move_costs is None
             else np.ascontiguousarray(move_costs, dtype=np.float64))
    term_rows = (term[:, 1] - plan.origin[1]).astype(np.int64)
    term_cols = (term[:, 0] - plan.origin[0]).astype(np.int64)
    # Chunks of ~0.2 s: the bar moves, and Ctrl-C is seen between chunks (numba cannot).
    chunk = max(1, int(n * 0.2 / max(plan.est_seconds, 1e-9)))
    for stop in range(n, 0, -chunk):
        first = max(0, stop - chunk)
        compiled_kernel.backward_steps(
            buffers[0], buffers[1], rate, factors, layout["row_start"], layout["row_ptr"],
            layout["span_lo"], layout["span_hi"], layout["cell_ptr"], moves, costs, st.reach_x,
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
    problem, plan = plan_lattice(scenario, options, kernel)
    return run_lattice(problem, plan, options, started=started)


def plan_lattice(scenario: Scenario, options: DpOptions,
                 kernel: str = "auto") -> tuple[LatticeProblem, _Plan]:
    """The lattice problem and the plan of its run (bands, kernel), memory checked."""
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
    return problem, plan


def run_lattice(problem: LatticeProblem, plan: _Plan, options: DpOptions, *,
                move_costs: np.ndarray | None = None,
                started: float | None = None) -> DpSolution:
    """The backward DP of a planned lattice problem and its path.

    ``move_costs`` (one per stencil move, subtracted from the value of taking it: a price on
    the moves' energy) needs the compiled or the plain numpy kernel (a plan made with
    ``kernel = "compiled"`` or ``"generic"``); the terminal values are the problem's own.
    """
    started = time.perf_counter() if started is None else started
    if move_costs is not None and plan.decomposed:
        raise ValueError("move costs need the compiled or the generic kernel")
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
        from tqdm import tqdm  # ~0.1 s to import: only for a bar

        bar = tqdm(total=n, desc=f"dp {st.label} g={problem.grid_step:g}", unit="step",
                   leave=False)
    compiled = (_backward_compiled(problem, plan, rate, buffers, bar, move_costs)
                if plan.compiled else None)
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
                best, arg = shifted_max(window, st.moves, rx, ry, move_costs)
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
