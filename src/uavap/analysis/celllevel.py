"""One level of the relaxed lattice (:mod:`uavap.analysis.cellbound`): rewards and passes.

A level's distinct cells are bounded once (:func:`~uavap.analysis.cellvalues._cell_bounds`,
dilated by the time to each reward piece and capped by C-bar), each piece of time also by
its lens cap (:func:`~uavap.analysis.lens.lens_interval_bounds_from`, on the tiling the
previous level refined); the node rewards are their sums, and the forward and backward
passes (:mod:`uavap.analysis.cellpasses`) give the level's value, the nodes kept for the
next level and a best relaxed path. Rounding: the DP's sums of positive numbers lose at most
n ulps, covered by a relative margin of 1e-9 (:data:`_FINAL`) on the value and the kept
nodes' test.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from uavap.analysis.cellgrid import _LevelState, _stencil_widths
from uavap.analysis.cellpasses import OutOfTime, dp_passes
from uavap.analysis.cellvalues import _cell_bounds
from uavap.analysis.lens import LensBoxes, lens_interval_bounds_from
from uavap.model.scenario import Scenario
from uavap.util import Stop

_FINAL = 1e-9


def _distinct(linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(linear, return_inverse=True)`` of non-negative cell indices.

    By a mark array over the index range when that is not much larger than the input
    (the windows' cells at consecutive times overlap, so it usually is not): linear time
    instead of a sort, the same arrays.
    """
    size = int(linear.max()) + 1 if linear.size else 0
    if size > 4 * linear.size + 1_000_000:
        unique_linear, inverse = np.unique(linear, return_inverse=True)
        return unique_linear, inverse.reshape(-1)
    mark = np.zeros(size, dtype=bool)
    mark[linear] = True
    unique_linear = np.flatnonzero(mark)
    lookup = np.empty(size, dtype=np.int64)
    lookup[unique_linear] = np.arange(unique_linear.size)
    return unique_linear, lookup[linear]


def _check_time(deadline: float, stop: Stop | None) -> None:
    """Raise :class:`OutOfTime` (no value) past ``deadline`` or once ``stop`` is set."""
    if time.perf_counter() > deadline or (stop is not None and stop.is_set()):
        raise OutOfTime(None)


def _solve_level(scenario: Scenario, state: _LevelState, substeps: int,
                 threshold: float | Callable[[], float],
                 cap: float, lens_caps: bool = True, lens_boxes: tuple[int, int] = (20_000, 8),
                 tiling: list[LensBoxes] | None = None, deadline: float = math.inf,
                 lens_second_order: bool = True, stop: Stop | None = None,
                 pool: ThreadPoolExecutor | None = None, compiled: bool = False,
                 forward_only: bool = False, timings: dict[str, float] | None = None,
                 ) -> tuple[float, list[np.ndarray], int, np.ndarray, float, float]:
    """Forward and backward DP: value, kept masks, nodes, best path, its value, lens time.

    The path's value is without the rewards' time dilation (:func:`_dilation_decides`);
    the lens time is what the lens caps took.

    ``tiling``: the lens caps' box tiling of the previous level (refined further here and
    left in its place for the next level); empty or None: start uniform. Past
    ``deadline`` (``time.perf_counter()``) the level stops with :class:`OutOfTime`: in its
    passes, or between the parts of its preparation (cell bounds, lens rounds, rewards).
    ``threshold`` may be a function: it is called only for the kept masks, after the passes.
    ``stop`` set stops the passes like the deadline. ``pool``: a thread for the backward
    pass, beside the forward one (the same values: each max is exact). ``compiled``: the
    steps' max filter and the cells' curvature sums are :mod:`uavap.analysis.cellkernel`'s
    (the same values; the sums up to their last bits).
    ``forward_only``: the forward pass alone, its value raised as :class:`OutOfTime`
    (a level run for its bound, with no next level). ``timings`` gets ``"forward_end"``,
    ``time.perf_counter()`` when the forward pass ended.
    """
    grid, n = state.grid, state.n_steps
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    delta = horizon / n
    rows = _stencil_widths(speed * delta / grid.side)
    windows = state.windows
    # Rewards: the tilt-free ingredients once per distinct cell, then per node.
    # Cells as linear indices over the windows' bounding box (row-major, as the masks).
    low = np.array([min(win.i0 for win in windows), min(win.k0 for win in windows)])
    span = max(win.k0 + win.shape[1] for win in windows) - int(low[1])
    keys, counts = [], []
    for win in windows:
        ii, kk = np.nonzero(win.mask)
        keys.append((ii + (win.i0 - low[0])).astype(np.int64) * span + (kk + (win.k0 - low[1])))
        counts.append(ii.size)
    linear = np.concatenate(keys)
    unique_linear, inverse = _distinct(linear)
    unique = np.column_stack([unique_linear // span + low[0], unique_linear % span + low[1]])
    centres = grid.origin + grid.side * (unique + 0.5)
    radii = speed * delta * np.arange(1, substeps + 1) / (2 * substeps)
    piece = delta / (2 * substeps)
    cell_bounds = np.minimum(_cell_bounds(scenario, centres, grid.side / 2.0, radii, pool,
                                          compiled, deadline, stop), cap)
    _check_time(deadline, stop)
    # Every piece [p h, (p + 1) h] of time is also capped by the lens bound of that piece.
    edges = np.linspace(0.0, horizon, 2 * substeps * n + 1)
    lens, lens_started = None, time.perf_counter()
    if lens_caps:
        lens, refined = lens_interval_bounds_from(
            scenario, edges[:-1], edges[1:], target_boxes=lens_boxes[0],
            refine_rounds=lens_boxes[1] if not tiling else (lens_boxes[1] + 1) // 2,
            boxes=tiling[0] if tiling else None, second_order=lens_second_order,
            deadline=deadline)
        _check_time(deadline, stop)  # before the tiling moves on: a resumed level redoes it
        if tiling is not None:
            tiling[:] = [refined]
    lens_time = time.perf_counter() - lens_started if lens_caps else 0.0
    offsets = np.arange(1, substeps + 1)
    ones = np.ones(substeps)  # sums over the pieces as a matrix-vector product (fast)
    starts = np.concatenate([[0], np.cumsum(counts)])

    def reward(j: int) -> np.ndarray:
        _check_time(deadline, stop)
        b = cell_bounds[inverse[starts[j] : starts[j + 1]]]
        total = np.zeros(b.shape[0])
        for side in ((2 * substeps * j + offsets - 1) if j < n else None,
                     (2 * substeps * j - offsets) if j > 0 else None):
            if side is None:
                continue
            total += (np.minimum(b, lens[side]) if lens is not None else b) @ ones
        r = np.full(windows[j].shape, -np.inf)
        r[windows[j].mask] = piece * total
        return r

    # Each step's rewards on their own: on threads with a pool (the same values).
    steps = range(len(windows))
    rewards = list(pool.map(reward, steps)) if pool is not None else [reward(j) for j in steps]
    for j, point in ((0, scenario.start), (n, scenario.end)):
        b = np.minimum(_cell_bounds(scenario, point[None, :], 0.0, radii), cap)[0]
        side = 2 * substeps * j + offsets - 1 if j == 0 else 2 * substeps * j - offsets
        value = piece * float((np.minimum(b, lens[side]) if lens is not None else b).sum())
        rewards[j] = np.where(windows[j].mask, value, -np.inf)

    try:
        value, through = dp_passes(rewards, windows, rows, deadline=deadline, stop=stop,
                                   pool=pool, compiled=compiled, forward_only=forward_only,
                                   timings=timings)
    except OutOfTime as out:
        raise OutOfTime(None if out.value is None else out.value * (1 + _FINAL)) from None
    if callable(threshold):
        threshold = threshold()
    kept, path = [], np.empty((n + 1, 2))
    for j, win in enumerate(windows):
        tj = through[j]
        kept.append(win.mask & (tj * (1 + _FINAL) >= threshold) & np.isfinite(tj))
        flat_index = int(np.argmax(tj))
        i, k = np.unravel_index(flat_index, tj.shape)
        path[j] = grid.origin + grid.side * (np.array([i + win.i0, k + win.k0]) + 0.5)
    path[0], path[-1] = scenario.start, scenario.end
    # The path's rewards without their time dilation (C over its cells only, capped alike):
    # what :func:`_dilation_decides` weighs the level's value against.
    undilated = np.minimum(_cell_bounds(scenario, path, grid.side / 2.0, np.zeros(1))[:, 0],
                           cap)
    in_cells = 0.0
    for j in range(n + 1):
        for side in ((2 * substeps * j + offsets - 1) if j < n else None,
                     (2 * substeps * j - offsets) if j > 0 else None):
            if side is not None:
                in_cells += piece * float(np.minimum(undilated[j], lens[side]).sum()
                                          if lens is not None else undilated[j] * side.size)
    return value * (1 + _FINAL), kept, int(linear.size), path, in_cells, lens_time


__all__: list[str] = []
