"""Plan of a DP run: the reachable bands, the lattice box, strips, kernel choice, memory.

``_bands`` evaluates :meth:`~uavap.solvers.dp.lattice.LatticeProblem.row_spans` for every
step in chunks; ``_plan`` derives the lattice box and the number of distinct states, picks
the kernel by the cost model (numpy kernels on strips of rows, ``_group_rows``, or the
compiled kernel on the bands themselves) and estimates the peak memory (``_peak_bytes``)
that :func:`uavap.solvers.dp.solve_lattice` checks against ``memory_limit_bytes``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavap.solvers.dp import compiled as compiled_kernel
from uavap.solvers.dp.kernels import _kernel_cost
from uavap.solvers.dp.lattice import LatticeProblem

_BAND_CHUNK = 1 << 18  # (step, row) entries per row_spans call while planning
_BAND_BYTES_PER_ENTRY = 96  # its temporaries (~64 B per entry measured), for the estimate


class _Strip:
    """A rectangle of box cells: rows [row0, row1), cols [col0, col1)."""

    __slots__ = ("cells", "col0", "col1", "row0", "row1")

    def __init__(self, row0: int, row1: int, col0: int, col1: int) -> None:
        self.row0, self.row1, self.col0, self.col1 = row0, row1, col0, col1
        self.cells = (row1 - row0) * (col1 - col0)


@dataclass(eq=False)
class _Plan:
    """How a run processes the bands, and what it is expected to cost."""

    origin: tuple[int, int]  # lattice (ix, iy) of box cell (0, 0)
    shape: tuple[int, int]  # (rows, cols) of the box
    strips: list[list[_Strip]]  # per step 0 .. N-1
    active_states: int  # exact count of band states over all steps
    union_states: int
    cells: int  # strip cells over all steps (back-pointer entries)
    max_strip_cells: int
    decomposed: bool
    est_seconds: float
    peak_bytes: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    compiled: bool = False  # the numba kernel over the exact bands (strips unused)
    bands: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    band_rows: int = 0  # band rows over all steps
    planning_bytes: int = 0  # transient memory of the planning itself


def _group_rows(
    lo: np.ndarray, hi: np.ndarray, cell_s: float, call_s: float, halo: int
) -> list[tuple[int, int, int, int]]:
    """Group consecutive band rows into rectangles ``(row0, row1, col0, col1)`` (half-open).

    ``lo``/``hi`` are the inclusive spans of rows 0 .. len - 1. Rows are taken in blocks
    (at most 8 per step), and a block is merged into the previous rectangle while the
    extra cells cost less than the kernel call it saves (cost model ``cell_s`` per cell,
    halo rows included, plus ``call_s`` per strip).
    """
    n = len(lo)
    block = max(4, -(-n // 8))
    starts = np.arange(0, n, block)
    blo = np.minimum.reduceat(lo, starts).tolist()
    bhi = (np.maximum.reduceat(hi, starts) + 1).tolist()
    ends = [*starts[1:].tolist(), n]
    out: list[tuple[int, int, int, int]] = []
    for r0, r1, c0, c1 in zip(starts.tolist(), ends, blo, bhi, strict=True):
        if out:
            p0, _, q0, q1 = out[-1]
            apart = (r0 - p0 + halo) * (q1 - q0) + (r1 - r0 + halo) * (c1 - c0)
            m0, m1 = min(q0, c0), max(q1, c1)
            if (r1 - p0 + halo) * (m1 - m0) * cell_s <= apart * cell_s + call_s:
                out[-1] = (p0, r1, m0, m1)
                continue
        out.append((r0, r1, c0, c1))
    return out


@dataclass(eq=False)
class _Bands:
    """The bands of steps 0 .. N and what the plan needs of them."""

    steps: list[tuple[int, np.ndarray, np.ndarray]]  # per step: (first row, lo, hi)
    entries: np.ndarray  # (R, 3) int64: (row, lo, hi) of every band row of every step
    active: int  # sum of the band sizes
    chunk_entries: int  # (step, row) entries of the largest row_spans call


def _bands(problem: LatticeProblem) -> _Bands:
    """Per step 0 .. N: (first row, lo, hi) of the band (rows are contiguous: it is convex)."""
    n = problem.n_steps
    ry = problem.stencil.reach_y
    rho = problem.scenario.uav.max_speed * problem.leg_duration / problem.grid_step
    ey = problem.end_index[1]
    low = max(-n * ry, math.floor(ey - n * ry - rho) - 1)
    high = min(n * ry, math.ceil(ey + n * ry + rho) + 1)
    rows = np.arange(low, high + 1)
    chunk = max(1, _BAND_CHUNK // rows.size)
    out: list[tuple[int, np.ndarray, np.ndarray]] = []
    entries = []
    for i0 in range(0, n + 1, chunk):
        steps = np.arange(i0, min(n + 1, i0 + chunk))
        lo, hi = problem.row_spans(steps, rows)
        nonempty = lo <= hi
        step_idx, row_idx = np.nonzero(nonempty)
        entries.append(np.stack([rows[row_idx], lo[step_idx, row_idx], hi[step_idx, row_idx]],
                                axis=1))
        first = nonempty.argmax(axis=1)
        stop = rows.size - nonempty[:, ::-1].argmax(axis=1)
        for j, (a, b) in enumerate(zip(first.tolist(), stop.tolist(), strict=True)):
            if nonempty[j, a]:
                # Copies: views would keep every chunk's (steps x rows) arrays alive.
                out.append((int(rows[a]), lo[j, a:b].copy(), hi[j, a:b].copy()))
            else:  # pragma: no cover - every step has the optimal path's node
                out.append((0, np.zeros(0, np.int64), np.zeros(0, np.int64)))
    flat = np.concatenate(entries)
    return _Bands(out, flat, int((flat[:, 2] - flat[:, 1] + 1).sum()),
                  min(n + 1, chunk) * rows.size)


#: Runs a priced plan is costed for (kernel ``"priced"``: the bisection on an energy price
#: solves the same lattice about this many times; the compiled kernel's load is paid once).
PRICED_RUNS = 10


def _plan(problem: LatticeProblem, kernel: str = "auto") -> _Plan:
    """Bands, lattice box, strips, kernel choice, cost and peak-memory estimate of the run.

    ``kernel``: ``"auto"`` (the cheapest, the compiled kernel's load included until it is
    loaded), ``"compiled"``, ``"generic"``, ``"decomposed"``, or ``"priced"``: the compiled
    or the generic kernel (both take move costs), whichever is cheaper over
    :data:`PRICED_RUNS` runs.
    """
    st = problem.stencil
    n = problem.n_steps
    band_info = _bands(problem)
    bands = band_info.steps
    entries = band_info.entries
    ymin, ymax = int(entries[:, 0].min()), int(entries[:, 0].max())
    xmin, xmax = int(entries[:, 1].min()), int(entries[:, 2].max())
    origin = (int(xmin), int(ymin))
    shape = (int(ymax - ymin + 1), int(xmax - xmin + 1))
    active = band_info.active
    # Distinct states: difference array over the union of all bands.
    width = shape[1] + 1
    base = (entries[:, 0] - origin[1]) * width - origin[0]
    size = shape[0] * width
    diff = np.bincount(base + entries[:, 1], minlength=size).astype(np.int32)
    diff -= np.bincount(base + entries[:, 2] + 1, minlength=size).astype(np.int32)
    union = int((np.cumsum(diff.reshape(shape[0], width), axis=1)[:, :-1] > 0).sum())
    del diff

    # Pick the kernel (numpy ones costed on a sample of steps), then group every step for
    # a numpy kernel; the compiled one works on the bands themselves.
    if kernel == "compiled" and not compiled_kernel.available():
        raise ValueError("kernel 'compiled' needs numba, which is not installed or does not "
                         "import")
    options = [False, True] if kernel == "auto" else [kernel == "decomposed"]
    runs = PRICED_RUNS if kernel == "priced" else 1
    sample = sorted(set(np.linspace(0, n - 1, 9).astype(int).tolist())) if n else []
    costs = []
    for decomposed in options:
        cell_s, call_s, halo = _kernel_cost(st, decomposed)
        total = 0.0
        for i in sample:
            _, lo, hi = bands[i]
            for g in _group_rows(lo, hi, cell_s, call_s, halo):
                total += (g[1] - g[0] + halo) * (g[3] - g[2]) * cell_s + call_s
        costs.append(total)
    decomposed = options[int(np.argmin(costs))] if costs else False
    band_rows = entries.shape[0]
    # row_spans' temporaries, the (R, 3) entries and the union's difference array
    planning = (band_info.chunk_entries * _BAND_BYTES_PER_ENTRY + entries.nbytes
                + 2 * size * 8)
    compiled_s = (active * st.n_moves * compiled_kernel.NS_PER_STATE_MOVE
                  + band_rows * compiled_kernel.ROW_OVERHEAD_S)
    numpy_s = min(costs) * n / len(sample) if sample else 0.0
    loading_s = 0.0 if compiled_kernel.loaded() else compiled_kernel.LOAD_S
    if kernel == "compiled" or (kernel in ("auto", "priced")
                                and runs * compiled_s + loading_s < runs * numpy_s
                                and compiled_kernel.available()):
        _, last_lo, last_hi = bands[n]
        plan = _Plan(  # cells: back-pointers, one per band state of steps 0 .. N-1
            origin=origin, shape=shape, strips=[], active_states=active, union_states=union,
            cells=active - int((last_hi - last_lo + 1).sum()), max_strip_cells=0,
            decomposed=False,
            est_seconds=compiled_s, compiled=True, bands=bands, band_rows=band_rows,
            planning_bytes=planning,
        )
        plan.peak_bytes = _peak_bytes(problem, plan)
        return plan
    cell_s, call_s, halo = _kernel_cost(st, decomposed)
    strips: list[list[_Strip]] = []
    cells = 0
    work = 0.0
    biggest = 0
    ox, oy = origin
    for i in range(n):
        r0, lo, hi = bands[i]
        row = r0 - oy
        step = [
            _Strip(g[0] + row, g[1] + row, g[2] - ox, g[3] - ox)
            for g in _group_rows(lo, hi, cell_s, call_s, halo)
        ]
        strips.append(step)
        for s in step:
            cells += s.cells
            padded = (s.row1 - s.row0 + halo) * (s.col1 - s.col0)
            biggest = max(biggest, padded)
            work += padded * cell_s + call_s
    best_plan = _Plan(
        origin=origin,
        shape=shape,
        strips=strips,
        active_states=active,
        union_states=union,
        cells=cells,
        max_strip_cells=biggest,
        decomposed=decomposed,
        est_seconds=work,
        band_rows=band_rows,
        planning_bytes=planning,
    )
    best_plan.peak_bytes = _peak_bytes(problem, best_plan)
    return best_plan


def _peak_bytes(problem: LatticeProblem, plan: _Plan) -> int:
    """Estimated peak memory of the run, bytes (back-pointers dominate on big lattices)."""
    st = problem.stencil
    ny, nx = plan.shape
    padded = (ny + 2 * st.reach_y) * (nx + 2 * st.reach_x)
    back = plan.cells * st.index_dtype.itemsize
    boxes = 2 * padded * 8 + ny * nx * (8 + 1)  # two value buffers, C, union mask
    rates = ny * nx * 8  # sum_rate_grid's per-user term
    bands = plan.band_rows * 2 * 8  # lo, hi of every band row, kept for the whole run
    # The planning transient is freed before the run; counting both keeps this an upper bound.
    fixed = back + boxes + rates + bands + plan.planning_bytes + (1 << 20)
    if plan.compiled:  # band layout (four int64 per band row) and two scratch rows
        return int(fixed + plan.band_rows * 4 * 8 + nx * 16)
    n_saved = len(set(int(v) for v in st.widths)) + 1
    scratch = plan.max_strip_cells * ((8 + 2) * n_saved + 8 * 4 + 2 + 1)
    return int(fixed + scratch)


def _format_bytes(n: float) -> str:
    """``n`` bytes in binary units, for messages (``"1.5 GiB"``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"  # pragma: no cover


def _distinct_sorted(values: np.ndarray) -> np.ndarray:
    """The distinct entries of a sorted array (np.unique without its sort and numpy.ma)."""
    if values.size == 0:
        return values
    return values[np.concatenate(([True], values[1:] != values[:-1]))]


#: Steps and rows sampled by :func:`_estimate_peak_bytes` (its cost is their product).
_ESTIMATE_STEPS = 65
_ESTIMATE_ROWS = 4096


@dataclass(eq=False)
class _Estimate:
    """The size of a run estimated from samples of its bands, before any band is planned."""

    peak_bytes: float
    states: float  # band states over all steps (~ back-pointers)
    band_rows: float
    box: tuple[float, float]  # rows, cols of the lattice box


def _estimate_peak_bytes(problem: LatticeProblem) -> _Estimate:
    """Estimate the peak memory of planning and running the DP from samples of the bands.

    The bands of ``_ESTIMATE_STEPS`` steps are measured exactly on at most
    ``_ESTIMATE_ROWS`` rows each (evenly spaced) and integrated over steps and rows; the
    bands are convex and change smoothly with the step, so this is within a few per cent
    of what :func:`_plan` would find, at a cost that does not grow with the lattice. Used
    to refuse a run before its planning allocates (the planning alone holds ~40 bytes per
    band row of every step).
    """
    st = problem.stencil
    n = problem.n_steps
    ry = st.reach_y
    rho = problem.scenario.uav.max_speed * problem.leg_duration / problem.grid_step
    ey = float(problem.end_index[1])
    steps = _distinct_sorted(np.linspace(0, n, min(n + 1, _ESTIMATE_STEPS)).round()
                             .astype(np.int64))
    states, rows_total = [], []
    y_lo, y_hi, x_lo, x_hi = math.inf, -math.inf, math.inf, -math.inf
    for i in steps.tolist():
        low = max(-i * ry, math.floor(ey - (n - i) * ry - rho) - 1)
        high = min(i * ry, math.ceil(ey + (n - i) * ry + rho) + 1)
        if high < low:
            states.append(0.0)
            rows_total.append(0.0)
            continue
        count = high - low + 1
        rows = (np.arange(low, high + 1) if count <= _ESTIMATE_ROWS
                else _distinct_sorted(np.linspace(low, high, _ESTIMATE_ROWS).round()
                                      .astype(np.int64)))
        spacing = count / rows.size
        lo, hi = problem.row_spans(i, rows)
        width = np.maximum(hi - lo + 1, 0).astype(float)
        full = width > 0
        states.append(float(width.sum()) * spacing)
        rows_total.append(float(full.sum()) * spacing)
        if full.any():
            y_lo, y_hi = min(y_lo, float(rows[full].min())), max(y_hi, float(rows[full].max()))
            x_lo, x_hi = min(x_lo, float(lo[full].min())), max(x_hi, float(hi[full].max()))
    # Integrate the samples over all steps 0 .. N (trapezoid in the step index).
    if steps.size > 1:
        gaps = np.diff(steps).astype(float)
        weights = np.zeros(steps.size)
        weights[:-1] += gaps / 2
        weights[1:] += gaps / 2
        weights[0] += 0.5
        weights[-1] += 0.5
    else:
        weights = np.ones(1)
    total_states = float(np.dot(weights, states))
    total_rows = float(np.dot(weights, rows_total))
    box_rows = max(1.0, y_hi - y_lo + 1) if math.isfinite(y_lo) else 1.0
    box_cols = max(1.0, x_hi - x_lo + 1) if math.isfinite(x_lo) else 1.0
    padded = (box_rows + 2 * st.reach_y) * (box_cols + 2 * st.reach_x)
    row_count = (min(n * ry, math.ceil(ey + n * ry + rho) + 1)
                 - max(-n * ry, math.floor(ey - n * ry - rho) - 1) + 1)
    chunk = max(1, _BAND_CHUNK // max(row_count, 1)) * row_count
    peak = (total_states * st.index_dtype.itemsize  # back-pointers
            + total_rows * (24 + 16 + 16)  # planning entries, band copies, lo/hi kept
            + min(chunk, (n + 1) * row_count) * _BAND_BYTES_PER_ENTRY
            + 2 * padded * 8 + 3 * box_rows * box_cols * 9  # value buffers, C, union mask
            + (1 << 20))
    return _Estimate(peak, total_states, total_rows, (box_rows, box_cols))
