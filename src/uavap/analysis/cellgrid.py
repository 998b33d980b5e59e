"""Geometry of the relaxed lattice (:mod:`uavap.analysis.cellbound`): cells, stencil, windows.

Cell (i, k) of a grid is ``origin + g [i, i+1] x [k, k+1]``; a level keeps, per time step, a
window (a rectangle of cells) and a boolean mask of the cells still in play. The stencil of
one step is the set of index offsets with ``hypot(max(|di|-1, 0), max(|dk|-1, 0)) <= V delta
/ g`` (the distance between the two squares at most ``V delta``): the Minkowski sum of the
3x3 box and an integer disk, so its max-filter is a box filter and one row filter per disk
row. Every mask errs on the large side (a shade of slack against rounding). With no-fly
zones or an area, the cells no admissible plan enters are masked out
(:mod:`uavap.analysis.zonecells`); the stencil is not changed: a plan that goes around a
zone still moves between kept cells within ``V delta`` per step.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from uavap.analysis.zonecells import blocked_cells
from uavap.model.scenario import Scenario

_SAFETY = 1e-12


def _stencil_widths(ratio: float) -> list[tuple[int, int]]:
    """Rows ``(dk, w)`` of the integer disk ``hypot(di, dk) <= ratio`` (w: half-width in di)."""
    radius = ratio * (1 + 1e-9)
    top = math.floor(radius)
    return [(dk, math.floor(math.sqrt(max(radius * radius - dk * dk, 0.0))))
            for dk in range(-top, top + 1)]


def _max_filter(x: np.ndarray, rows: list[tuple[int, int]]) -> np.ndarray:
    """Max over the stencil (3x3 box plus the integer disk) of a -inf padded array.

    A boolean array (False padded) gives the dilation of the set by the stencil.
    """
    # Each shifted maximum writes into a fresh array (no copy first: two passes, not three).
    if x.size == 0:
        return x.copy()
    y = np.empty_like(x)
    np.maximum(x[1:], x[:-1], out=y[1:])
    y[0] = x[0]
    np.maximum(y[:-1], x[1:], out=y[:-1])
    z = np.empty_like(x)
    np.maximum(y[:, 1:], y[:, :-1], out=z[:, 1:])
    z[:, 0] = y[:, 0]
    np.maximum(z[:, :-1], y[:, 1:], out=z[:, :-1])
    widest = max(w for _, w in rows)
    by_width = [z]
    current = z
    for w in range(1, widest + 1):
        nxt = np.empty_like(x)
        if w < x.shape[0]:
            np.maximum(current[w:], z[:-w], out=nxt[w:])
            nxt[:w] = current[:w]
            np.maximum(nxt[:-w], z[w:], out=nxt[:-w])
        else:  # the shift leaves the array: nothing is added
            nxt[:] = current
        by_width.append(nxt)
        current = nxt
    centre = [w for dk, w in rows if dk == 0]
    out = by_width[centre[0]].copy() if centre else (
        np.zeros_like(x) if x.dtype == bool else np.full_like(x, -np.inf))
    for dk, w in rows:
        src = by_width[w]
        if dk == 0:
            continue  # the copy above
        if dk > 0:
            np.maximum(out[:, dk:], src[:, :-dk], out=out[:, dk:])
        else:
            np.maximum(out[:, :dk], src[:, -dk:], out=out[:, :dk])
    return out


@dataclass
class _Window:
    """A rectangle of cells ``[i0, i0 + ni) x [k0, k0 + nk)`` and a boolean mask over it."""

    i0: int
    k0: int
    mask: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.mask.shape


def _transfer(values: np.ndarray, src: _Window, dst: _Window, rows: list[tuple[int, int]],
              pad: int) -> np.ndarray:
    """Max over the stencil of ``values`` (on ``src``) evaluated on the cells of ``dst``."""
    ni, nk = values.shape
    padded = np.full((ni + 2 * pad, nk + 2 * pad), -np.inf)
    padded[pad : pad + ni, pad : pad + nk] = values
    spread = _max_filter(padded, rows)
    out = np.full(dst.shape, -np.inf)
    # Padded array origin in global indices: (src.i0 - pad, src.k0 - pad).
    gi0, gk0 = src.i0 - pad, src.k0 - pad
    lo_i, hi_i = max(gi0, dst.i0), min(gi0 + spread.shape[0], dst.i0 + dst.shape[0])
    lo_k, hi_k = max(gk0, dst.k0), min(gk0 + spread.shape[1], dst.k0 + dst.shape[1])
    if lo_i < hi_i and lo_k < hi_k:
        out[lo_i - dst.i0 : hi_i - dst.i0, lo_k - dst.k0 : hi_k - dst.k0] = spread[
            lo_i - gi0 : hi_i - gi0, lo_k - gk0 : hi_k - gk0]
    return out


class _Grid:
    """Cells of side g with a fixed origin; cell (i, k) is ``origin + g [i, i+1] x [k, k+1]``."""

    def __init__(self, origin: np.ndarray, side: float) -> None:
        self.origin = origin
        self.side = side

    def window_around(self, low: np.ndarray, high: np.ndarray) -> _Window:
        """The window of cells meeting the box ``[low, high]``."""
        lo = np.floor((low - self.origin) / self.side).astype(int) - 1
        hi = np.floor((high - self.origin) / self.side).astype(int) + 1
        return _Window(int(lo[0]), int(lo[1]),
                       np.ones((int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)), dtype=bool))


def _lens_mask(scenario: Scenario, grid: _Grid, win: _Window, t: float) -> np.ndarray:
    """Cells of the window that meet the lens at time t (outward: a shade larger)."""
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    slack = _SAFETY * (scenario.uav.altitude + speed * horizon)
    x = grid.origin[0] + grid.side * (win.i0 + np.arange(win.shape[0]) + 0.5)
    y = grid.origin[1] + grid.side * (win.k0 + np.arange(win.shape[1]) + 0.5)
    out = np.ones(win.shape, dtype=bool)
    for point, radius in ((scenario.start, speed * t), (scenario.end, speed * (horizon - t))):
        limit = (radius * (1 + 1e-9) + slack) / (1 - _SAFETY)
        gx = np.maximum(np.abs(x - point[0]) - grid.side / 2.0, 0.0)
        gy = np.maximum(np.abs(y - point[1]) - grid.side / 2.0, 0.0)
        # Per row, the largest gy^2 allowed (one comparison over the window, no sums).
        out &= gy[None, :] ** 2 <= (limit * limit * (1 + 1e-12) - gx**2)[:, None]
    # No admissible plan enters a cell that lies entirely inside a no-fly zone or outside
    # the area (uavap.analysis.zonecells); the stencil stays the unconstrained one.
    blocked = blocked_cells(scenario, grid.origin, grid.side, win.i0, win.k0, win.shape)
    if blocked is not None:
        out &= ~blocked
    return out


def _shrink(win: _Window) -> _Window | None:
    """The window cropped to the bounding box of its mask (None when empty)."""
    rows = np.flatnonzero(win.mask.any(axis=1))
    cols = np.flatnonzero(win.mask.any(axis=0))
    if rows.size == 0:
        return None
    return _Window(win.i0 + int(rows[0]), win.k0 + int(cols[0]),
                   win.mask[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1].copy())


@dataclass
class _LevelState:
    grid: _Grid
    n_steps: int
    windows: list[_Window]
    through: list[np.ndarray] | None = None
    dp_value: float = -np.inf


def _first_windows(scenario: Scenario, grid: _Grid, n_steps: int) -> list[_Window] | None:
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    start, end = scenario.start, scenario.end
    out = []
    for j in range(n_steps + 1):
        t = horizon * j / n_steps
        ra, rb = speed * t, speed * (horizon - t)
        low = np.maximum(start - ra, end - rb)
        high = np.minimum(start + ra, end + rb)
        win = grid.window_around(np.minimum(low, high), np.maximum(low, high))
        win.mask = _lens_mask(scenario, grid, win, t)
        shrunk = _shrink(win)
        if shrunk is None:
            return None
        out.append(shrunk)
    return out


def _children(win: _Window) -> _Window:
    mask = np.repeat(np.repeat(win.mask, 2, axis=0), 2, axis=1)
    return _Window(2 * win.i0, 2 * win.k0, mask)


def _refined_windows(scenario: Scenario, coarse: _LevelState,
                     kept: list[np.ndarray], halve_time: bool = True,
                     pool: ThreadPoolExecutor | None = None) -> list[_Window] | None:
    """Windows of the next level: children of kept nodes, and the cells between them.

    With ``halve_time`` False only the cells are halved (same times, ratio doubled).
    ``pool``: threads for the windows' dilations (the same windows).
    """
    grid = _Grid(coarse.grid.origin, coarse.grid.side / 2.0)
    if not halve_time:
        out = []
        for j, (win, keep) in enumerate(zip(coarse.windows, kept, strict=True)):
            child = _children(_Window(win.i0, win.k0, keep))
            child.mask &= _lens_mask(scenario, grid, child,
                                     scenario.horizon * j / coarse.n_steps)
            shrunk = _shrink(child)
            if shrunk is None:
                return None
            out.append(shrunk)
        return out
    n_fine = 2 * coarse.n_steps
    rows = _stencil_widths(scenario.uav.max_speed * scenario.horizon / n_fine / grid.side)
    pad = max(w for _, w in rows) + 2
    even: list[_Window | None] = []
    for win, keep in zip(coarse.windows, kept, strict=True):
        child = _children(_Window(win.i0, win.k0, keep))
        t = scenario.horizon * len(even) * 2 / n_fine
        child.mask &= _lens_mask(scenario, grid, child, t)
        even.append(_shrink(child))
    if any(w is None for w in even):
        return None
    # Each even window dilated once by the stencil (boolean), over its bbox + pad.
    def dilate(win: _Window) -> tuple[int, int, np.ndarray]:
        padded = np.zeros((win.shape[0] + 2 * pad, win.shape[1] + 2 * pad), dtype=bool)
        padded[pad:-pad, pad:-pad] = win.mask
        return win.i0 - pad, win.k0 - pad, _max_filter(padded, rows)

    windows = [w for w in even if w is not None]
    dilated = list(pool.map(dilate, windows)) if pool is not None else [
        dilate(w) for w in windows]
    out: list[_Window] = []
    for j in range(coarse.n_steps):
        out.append(even[j])
        # The cells within V delta of kept cells at both neighbouring even steps.
        (ai, ak, da), (bi, bk, db) = dilated[j], dilated[j + 1]
        lo_i, lo_k = max(ai, bi), max(ak, bk)
        hi_i = min(ai + da.shape[0], bi + db.shape[0])
        hi_k = min(ak + da.shape[1], bk + db.shape[1])
        if lo_i >= hi_i or lo_k >= hi_k:
            return None
        box = _Window(lo_i, lo_k, da[lo_i - ai : hi_i - ai, lo_k - ak : hi_k - ak]
                      & db[lo_i - bi : hi_i - bi, lo_k - bk : hi_k - bk])
        t = scenario.horizon * (2 * j + 1) / n_fine
        box.mask &= _lens_mask(scenario, grid, box, t)
        mid = _shrink(box)
        if mid is None:
            return None
        out.append(mid)
    out.append(even[-1])
    return out
