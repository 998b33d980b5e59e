"""The relaxed-lattice upper bound: a DP over space-time cells that no feasible plan can beat.

Cover the plane with square cells of side g (a nested family: cells of level L + 1 halve
those of level L) and split [0, T] into n steps of length delta = T / n. For a feasible
plan p, let c_j be a cell holding p(t_j). Then

* ``c_0`` holds the start, ``c_n`` the end, and every ``c_j`` meets the lens
  ``D(start, V t_j) ∩ D(end, V (T - t_j))``;
* consecutive cells are within ``V delta`` of each other (the distance between the two
  squares): a fixed stencil of index offsets (``g hypot(max(|di|-1, 0), max(|dk|-1, 0))
  <= V delta``);
* for ``t`` in ``[t_j, t_j + tau]`` (and in ``[t_j - tau, t_j]``), ``p(t)`` lies in the cell
  ``c_j`` dilated by ``V tau``; over such a set ``C`` is at most ``B(c, V tau)``, the
  smaller of the separable bound ``sum_k w_k f_k(dist(u_k, set))`` and the second-order
  Taylor bound ``C(centre) + |grad C(centre)| rho + M+ rho^2 / 2`` (``rho`` the radius of the
  set around the cell's centre, ``M`` a bound of the Hessian's largest eigenvalue over it).

So the throughput of p is at most the sum over the nodes of the node rewards
``r(c) = (delta / m) sum_{i=1..m} B(c, V i delta / (2 m))`` (half of it at the end nodes,
computed at the start and end points themselves), and the best sum over all cell
sequences obeying the three rules, a max-plus DP, bounds every plan. As g, delta -> 0 with
``V delta / g`` fixed it converges to the optimum, first order in g where the plan flies and
second order where it hovers (docs/theory.md, "The relaxed-lattice bound").

Refinement (branch and bound on nodes): with a forward pass F and a backward pass G, the
best relaxed value through node (j, c) is ``F + G - r``. For any threshold theta (the
incumbent's value), a plan worth at least theta visits only nodes whose value through them is
at least theta, so the DP restricted to those nodes, and on the next level to their
children (and to the cells between them at the new half-steps), still bounds every plan
worth at least theta: ``max(restricted DP, theta)`` bounds every plan. Each level halves g
and delta; the surviving tube narrows as the gap closes.

Rounding: distances shrink by a relative 1e-12, values and rewards grow by relative
margins of 1e-10; the DP's sums of positive numbers lose at most n ulps, covered by a final
relative margin of 1e-9.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from uavap.analysis.bounds import lens_interval_bounds, max_over_ellipse
from uavap.model.channel import _CHUNK_ENTRIES, user_rate_profile
from uavap.model.limits import check_memory
from uavap.model.scenario import Scenario

_SAFETY = 1e-12
_MARGIN = 1e-10
_FINAL = 1e-9
#: Default ratio ``V delta / g`` (stencil radius in cells).
DEFAULT_RATIO = 2.0
#: Default sub-steps per half step in the node reward.
DEFAULT_SUBSTEPS = 4
#: Cells across the reachable region at the coarsest level.
DEFAULT_CELLS = 48
#: Most nodes a level may hold (memory: ~40 bytes each).
MAX_NODES = 30_000_000


@dataclass(frozen=True)
class LatticeLevel:
    """One level of the relaxed lattice.

    Attributes
    ----------
    grid_step : float
        Cell side g.
    n_steps : int
        Time steps n (delta = T / n).
    value : float
        The rigorous bound of this level: ``max(restricted DP, threshold)``.
    dp_value : float
        The DP's own value (``-inf`` when every node was pruned).
    nodes : int
        Space-time nodes the DP visited.
    kept : int
        Nodes whose value through them reaches the threshold (they seed the next level).
    time_s : float
        Wall time of the level.
    """

    grid_step: float
    n_steps: int
    value: float
    dp_value: float
    nodes: int
    kept: int
    time_s: float


@dataclass(frozen=True)
class LatticeBound:
    """The relaxed-lattice bound and how it was reached.

    Attributes
    ----------
    value : float
        Rigorous upper bound of ``sum_k w_k b_k`` over every feasible plan (the smallest
        over the levels).
    threshold : float
        The pruning threshold (``-inf``: none, every node kept).
    levels : tuple of LatticeLevel
        Coarse to fine.
    path : ndarray, shape (n + 1, 2)
        Cell centres of a best relaxed path of the finest level (where the bound "flies").
    path_times : ndarray, shape (n + 1,)
        Its times.
    """

    value: float
    threshold: float
    levels: tuple[LatticeLevel, ...]
    path: np.ndarray = field(repr=False)
    path_times: np.ndarray = field(repr=False)

    @property
    def grid_step(self) -> float:
        """Cell side of the finest level."""
        return self.levels[-1].grid_step

    @property
    def n_steps(self) -> int:
        """Time steps of the finest level."""
        return self.levels[-1].n_steps

    @property
    def resolution(self) -> str:
        """``"g=0.0117 n=1024 (5 levels)"``."""
        return f"g={self.grid_step:.3g} n={self.n_steps} ({len(self.levels)} levels)"


# ------------------------------------------------------------------ cell value bounds


#: Sub-squares per side for the node bounds (the max over them bounds the cell).
_SPLIT = 1
#: Splits of the hybrid bound: users within ``kappa rho`` of the centre get the separable
#: bound, the others the Taylor bound (0: all Taylor, inf: all separable). Intermediate
#: splits (1, 2, 4) were measured: 0.002 % tighter on the default scenario at 3x the cost.
_SPLITS = (0.0, np.inf)


def _cell_bounds(scenario: Scenario, centres: np.ndarray, half: float,
                 radii: np.ndarray) -> np.ndarray:
    """Upper bounds of C over each square (centre, half-side) dilated by each radius: (P, m).

    The set lies in the disk of radius ``rho = half sqrt 2 + r`` around the centre c. The
    users split into near ones (within ``kappa rho`` of c), which contribute their separable
    bound ``w_k f_k(dist(u_k, set))``, and far ones, whose sum ``C_F`` gets Taylor's bound
    ``C_F(c) + |grad C_F(c)| rho + max(M_F, 0) rho^2 / 2`` with ``M_F = sum_F w_k M_k`` and
    ``M_k = 4 r_max^2 phi''_max + 2 phi'(z_max)`` bounding the largest eigenvalue of user k's
    Hessian over the disk. Each split is a bound; the smallest over :data:`_SPLITS` is
    returned, rounded outward.
    """
    users = scenario.user_positions
    weights = scenario.weights
    gamma = scenario.snr_gains
    h2 = scenario.uav.altitude**2
    b = scenario.channel.path_loss_exponent / 2.0
    ln2 = math.log(2.0)
    n_cells, m = centres.shape[0], radii.size
    out = np.empty((n_cells, m))
    step = max(1, _CHUNK_ENTRIES // (4 * max(scenario.n_users, 1)))
    rho_all = (half * math.sqrt(2.0) + radii) * (1 + _SAFETY)
    for lo in range(0, n_cells, step):
        block = centres[lo : lo + step]
        diff = block[:, None, :] - users[None]
        offset = np.abs(diff)
        gap = np.maximum(offset - half, 0.0)
        to_cell = np.hypot(gap[..., 0], gap[..., 1])
        to_centre = np.hypot(offset[..., 0], offset[..., 1])
        z = h2 + to_centre**2
        zb = z**b
        value_k = np.log1p(gamma / zb) / ln2 * weights  # w_k R_k(c)
        slope_k = -(b / ln2) * gamma / (z * (zb + gamma))  # phi'(z)
        grad_k = (2.0 * slope_k * weights)[..., None] * diff  # w_k grad R_k(c)
        for i, radius in enumerate(radii):
            rho = rho_all[i]
            dist = np.maximum(to_cell * (1 - _SAFETY) - radius * (1 + _SAFETY)
                              - _SAFETY * scenario.uav.altitude, 0.0)
            separable_k = user_rate_profile(scenario, dist) * weights * (1 + _MARGIN)
            r_min = np.maximum(to_centre * (1 - _SAFETY) - rho, 0.0)
            r_max = (to_centre + rho) * (1 + _SAFETY)
            z_min, z_max = h2 + r_min**2, h2 + r_max**2
            zb_max, zb_min = z_max**b, z_min**b
            second_max = (b / ln2) * gamma * ((b + 1.0) * zb_max + gamma) / (
                z_min * (zb_min + gamma)) ** 2
            slope_max = -(b / ln2) * gamma / (z_max * (zb_max + gamma))
            curvature_k = (4.0 * r_max**2 * second_max + 2.0 * slope_max) * weights
            curvature_k = curvature_k + np.abs(curvature_k) * _MARGIN
            best = np.full(block.shape[0], np.inf)
            for kappa in _SPLITS:
                near = (np.ones(to_centre.shape, dtype=bool) if kappa == np.inf
                        else to_centre <= kappa * rho)
                far = ~near
                part_sep = np.where(near, separable_k, 0.0).sum(axis=1)
                if not far.any():
                    best = np.minimum(best, part_sep)
                    continue
                value_f = np.where(far, value_k, 0.0).sum(axis=1)
                grad_f = np.where(far[..., None], grad_k, 0.0).sum(axis=1)
                curv_f = np.where(far, curvature_k, 0.0).sum(axis=1)
                taylor = (value_f * (1 + _MARGIN) + np.hypot(grad_f[:, 0], grad_f[:, 1])
                          * (1 + _MARGIN) * rho + np.maximum(curv_f, 0.0) * rho**2 / 2.0)
                best = np.minimum(best, part_sep + taylor * (1 + _MARGIN)
                                  + 1e-12 * (np.abs(value_f) + part_sep))
            out[lo : lo + step, i] = best
    return out


# ------------------------------------------------------------------ lattice geometry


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
    y = x.copy()
    np.maximum(y[1:], x[:-1], out=y[1:])
    np.maximum(y[:-1], x[1:], out=y[:-1])
    z = y.copy()
    np.maximum(z[:, 1:], y[:, :-1], out=z[:, 1:])
    np.maximum(z[:, :-1], y[:, 1:], out=z[:, :-1])
    widest = max(w for _, w in rows)
    by_width = [z]
    current = z
    for w in range(1, widest + 1):
        nxt = current.copy()
        np.maximum(nxt[w:], z[:-w], out=nxt[w:])
        np.maximum(nxt[:-w], z[w:], out=nxt[:-w])
        by_width.append(nxt)
        current = nxt
    out = np.zeros_like(x) if x.dtype == bool else np.full_like(x, -np.inf)
    for dk, w in rows:
        src = by_width[w]
        if dk > 0:
            np.maximum(out[:, dk:], src[:, :-dk], out=out[:, dk:])
        elif dk < 0:
            np.maximum(out[:, :dk], src[:, -dk:], out=out[:, :dk])
        else:
            np.maximum(out, src, out=out)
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

    def centres(self, win: _Window) -> np.ndarray:
        i = win.i0 + np.arange(win.shape[0]) + 0.5
        k = win.k0 + np.arange(win.shape[1]) + 0.5
        x = self.origin[0] + self.side * i
        y = self.origin[1] + self.side * k
        return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)

    def distance(self, win: _Window, point: np.ndarray) -> np.ndarray:
        """Distance from ``point`` to every cell of the window (shrunk for rounding)."""
        x = self.origin[0] + self.side * (win.i0 + np.arange(win.shape[0]) + 0.5)
        y = self.origin[1] + self.side * (win.k0 + np.arange(win.shape[1]) + 0.5)
        gx = np.maximum(np.abs(x - point[0]) - self.side / 2.0, 0.0)
        gy = np.maximum(np.abs(y - point[1]) - self.side / 2.0, 0.0)
        return np.sqrt(gx[:, None] ** 2 + gy[None, :] ** 2) * (1 - _SAFETY)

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
        out &= (gx[:, None] ** 2 + gy[None, :] ** 2) <= limit * limit * (1 + 1e-12)
    return out


def _shrink(win: _Window) -> _Window | None:
    """The window cropped to the bounding box of its mask (None when empty)."""
    rows = np.flatnonzero(win.mask.any(axis=1))
    cols = np.flatnonzero(win.mask.any(axis=0))
    if rows.size == 0:
        return None
    return _Window(win.i0 + int(rows[0]), win.k0 + int(cols[0]),
                   win.mask[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1].copy())


# ------------------------------------------------------------------ one level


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
                     kept: list[np.ndarray], halve_time: bool = True) -> list[_Window] | None:
    """Windows of the next level: children of kept nodes, and the cells between them.

    With ``halve_time`` False only the cells are halved (same times, ratio doubled).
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
    dilated = []
    for win in even:
        padded = np.zeros((win.shape[0] + 2 * pad, win.shape[1] + 2 * pad), dtype=bool)
        padded[pad:-pad, pad:-pad] = win.mask
        dilated.append((win.i0 - pad, win.k0 - pad, _max_filter(padded, rows)))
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


def _split_bounds(scenario: Scenario, centres: np.ndarray, half: float, radii: np.ndarray,
                  split: int) -> np.ndarray:
    """:func:`_cell_bounds` as the max over ``split x split`` sub-squares (tighter)."""
    if split <= 1:
        return _cell_bounds(scenario, centres, half, radii)
    sub = half / split
    offsets = (np.arange(split) * 2 + 1 - split) * sub
    ox, oy = np.meshgrid(offsets, offsets, indexing="ij")
    shift = np.column_stack([ox.ravel(), oy.ravel()])
    pts = (centres[:, None, :] + shift[None]).reshape(-1, 2)
    # The sub-squares cover the square; a shade larger against rounding.
    values = _cell_bounds(scenario, pts, sub * (1 + 1e-12), radii)
    return values.reshape(centres.shape[0], shift.shape[0], radii.size).max(axis=1)


def _solve_level(scenario: Scenario, state: _LevelState, substeps: int, threshold: float,
                 cap: float, lens_caps: bool = True, lens_boxes: tuple[int, int] = (20_000, 8),
                 ) -> tuple[float, list[np.ndarray], int, np.ndarray]:
    """Forward and backward DP over the windows: (value, kept masks, nodes, best path)."""
    grid, n = state.grid, state.n_steps
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    delta = horizon / n
    rows = _stencil_widths(speed * delta / grid.side)
    pad = max(w for _, w in rows) + 2
    windows = state.windows
    # Rewards: the tilt-free ingredients once per distinct cell, then per node.
    keys, counts = [], []
    for win in windows:
        ii, kk = np.nonzero(win.mask)
        keys.append(np.column_stack([ii + win.i0, kk + win.k0]))
        counts.append(ii.size)
    flat = np.vstack(keys)
    low = flat.min(axis=0)
    span = int(flat[:, 1].max() - low[1]) + 1
    linear = (flat[:, 0] - low[0]).astype(np.int64) * span + (flat[:, 1] - low[1])
    unique_linear, inverse = np.unique(linear, return_inverse=True)
    inverse = inverse.reshape(-1)
    unique = np.column_stack([unique_linear // span + low[0], unique_linear % span + low[1]])
    centres = grid.origin + grid.side * (unique + 0.5)
    radii = speed * delta * np.arange(1, substeps + 1) / (2 * substeps)
    piece = delta / (2 * substeps)
    cell_bounds = np.minimum(_split_bounds(scenario, centres, grid.side / 2.0, radii, _SPLIT),
                             cap)
    # Every piece [p h, (p + 1) h] of time is also capped by the lens bound of that piece.
    edges = np.linspace(0.0, horizon, 2 * substeps * n + 1)
    lens = (lens_interval_bounds(scenario, edges[:-1], edges[1:], target_boxes=lens_boxes[0],
                                 refine_rounds=lens_boxes[1]) if lens_caps else None)
    offsets = np.arange(1, substeps + 1)
    rewards: list[np.ndarray] = []
    offset = 0
    for j, win in enumerate(windows):
        b = cell_bounds[inverse[offset : offset + counts[j]]]
        offset += counts[j]
        total = np.zeros(b.shape[0])
        for side in ((2 * substeps * j + offsets - 1) if j < n else None,
                     (2 * substeps * j - offsets) if j > 0 else None):
            if side is None:
                continue
            total += (np.minimum(b, lens[side]) if lens is not None else b).sum(axis=1)
        r = np.full(win.shape, -np.inf)
        r[win.mask] = piece * total
        rewards.append(r)
    for j, point in ((0, scenario.start), (n, scenario.end)):
        b = np.minimum(_cell_bounds(scenario, point[None, :], 0.0, radii), cap)[0]
        side = 2 * substeps * j + offsets - 1 if j == 0 else 2 * substeps * j - offsets
        value = piece * float((np.minimum(b, lens[side]) if lens is not None else b).sum())
        rewards[j] = np.where(windows[j].mask, value, -np.inf)

    forward = [rewards[0]]
    for j in range(n):
        spread = _transfer(forward[j], windows[j], windows[j + 1], rows, pad)
        forward.append(spread + rewards[j + 1])
    value = float(np.max(forward[-1]))
    backward = rewards[-1]
    through: list[np.ndarray] = [np.empty(0)] * (n + 1)
    through[n] = forward[n]
    for j in range(n - 1, -1, -1):
        spread = _transfer(backward, windows[j + 1], windows[j], rows, pad)
        backward = spread + rewards[j]
        through[j] = forward[j] + spread
    forward.clear()
    kept, path = [], np.empty((n + 1, 2))
    for j, win in enumerate(windows):
        tj = through[j]
        kept.append(win.mask & (tj * (1 + _FINAL) >= threshold) & np.isfinite(tj))
        flat_index = int(np.argmax(tj))
        i, k = np.unravel_index(flat_index, tj.shape)
        path[j] = grid.origin + grid.side * (np.array([i + win.i0, k + win.k0]) + 0.5)
    path[0], path[-1] = scenario.start, scenario.end
    return value * (1 + _FINAL), kept, int(flat.shape[0]), path


def relaxed_lattice_bound(
    scenario: Scenario,
    *,
    threshold: float | None = None,
    rtol: float | None = None,
    time_limit: float | None = None,
    max_levels: int = 6,
    cells: int = DEFAULT_CELLS,
    ratio: float = DEFAULT_RATIO,
    substeps: int = DEFAULT_SUBSTEPS,
    max_nodes: int = MAX_NODES,
    total_nodes: int | None = None,
    refine_time_every: int = 1,
    lens_caps: bool = True,
    lens_boxes: tuple[int, int] = (20_000, 8),
    weights: np.ndarray | None = None,
) -> LatticeBound:
    """A rigorous upper bound of ``sum_k w_k b_k`` from the relaxed lattice (module docstring).

    Level 0 has about ``cells`` cells across the reachable region (side g0 = V T / cells)
    and ``n0 = ceil(V T / (ratio g0))`` steps; every further level halves both, keeping only
    the nodes through which a relaxed plan can still reach ``threshold``.

    Parameters
    ----------
    scenario : Scenario
    threshold : float, optional
        The value of a known plan (or any number): nodes that cannot reach it are pruned
        and the bound of a level is ``max(DP value, threshold)``. Without it nothing is
        pruned and every level covers the whole reachable region.
    rtol : float, optional
        Stop once ``(bound - threshold) / bound <= rtol``.
    time_limit : float, optional
        Start no new level after this many seconds (a level is predicted from the last one:
        one that would end past the limit is not started).
    max_levels : int
        At most this many levels.
    cells : int
        Cells across the reachable region at level 0.
    ratio : float
        ``V delta / g``: the stencil's radius in cells (>= 1).
    substeps : int
        Sub-steps per half step in the node reward (more: tighter, slower).
    max_nodes : int
        A level that would hold more space-time nodes is not run.
    total_nodes : int, optional
        A deterministic work budget: no level is started that would bring the nodes of all
        levels above it (the first level always runs).
    refine_time_every : int
        Halve delta at every level (1: ``V delta / g`` stays ``ratio``) or only at every
        k-th (the ratio doubles at the others: it grows without bound, which convergence to
        the optimum needs, docs/theory.md).
    lens_caps : bool
        Cap every time piece of the node rewards by the lens bound of that piece
        (:func:`uavap.analysis.bounds.lens_interval_bounds`; much tighter, about 0.1-0.3 s
        per level).
    lens_boxes : (int, int)
        Boxes and refine rounds of those lens bounds.
    weights : ndarray, optional
        Non-negative rate weights (default the scenario's).

    Returns
    -------
    LatticeBound
    """
    started = time.perf_counter()
    if weights is not None:
        scenario = scenario.with_weights([float(w) for w in weights])
    served = scenario.weights > 0
    horizon, speed = scenario.horizon, scenario.uav.max_speed
    reach = speed * horizon
    theta = -np.inf if threshold is None else float(threshold)
    if not served.any():
        zero = np.array([scenario.start, scenario.end])
        return LatticeBound(max(0.0, theta), theta, (), zero, np.array([0.0, horizon]))
    if not served.all():  # zero-weight users add nothing
        scenario = replace(scenario, users=tuple(u for u, s in zip(scenario.users, served,
                                                                      strict=True) if s))
    # A rigorous bound of max C over the reachable ellipse caps every node (branch and
    # bound on cells with outward rounding): the hover at a maximum loses nothing then.
    cap = max_over_ellipse(scenario, rtol=1e-9) * (1 + _MARGIN)
    side = reach / cells
    n_steps = max(1, math.ceil(reach / (ratio * side)))
    origin = (scenario.start + scenario.end) / 2.0 - reach / 2.0 - side / 3.0
    grid = _Grid(origin, side)
    check_memory(40.0 * (cells + 4) ** 2 * (n_steps + 1), "cells", cells,
                 f"the relaxed lattice ({cells} cells across, {n_steps} steps)",
                 "use fewer cells")
    windows = _first_windows(scenario, grid, n_steps)
    levels: list[LatticeLevel] = []
    best, path, times = math.inf, np.array([scenario.start, scenario.end]), np.array(
        [0.0, horizon])
    state = None if windows is None else _LevelState(grid, n_steps, windows)
    last_time = 0.0
    while state is not None and len(levels) < max_levels:
        nodes = sum(int(w.mask.sum()) for w in state.windows)
        if nodes > max_nodes:
            break
        if levels and total_nodes is not None and (
                sum(level.nodes for level in levels) + nodes > total_nodes):
            break
        if levels and time_limit is not None:
            # Cost grows with the nodes; predict from the last level (x1.5: it grows faster
            # than linearly once the windows no longer fit the cache).
            predicted = 1.5 * last_time * nodes / max(levels[-1].nodes, 1)
            if time.perf_counter() - started + predicted > time_limit:
                break
        level_start = time.perf_counter()
        dp_value, kept, nodes, level_path = _solve_level(scenario, state, substeps, theta, cap,
                                                              lens_caps, lens_boxes)
        value = max(dp_value, theta)
        n_kept = int(sum(int(k.sum()) for k in kept))
        last_time = time.perf_counter() - level_start
        levels.append(LatticeLevel(state.grid.side, state.n_steps, value, dp_value, nodes,
                                   n_kept, last_time))
        if value < best:
            best = value
            path = level_path
            times = np.linspace(0.0, horizon, state.n_steps + 1)
        if rtol is not None and math.isfinite(theta) and best - theta <= rtol * abs(best):
            break
        if n_kept == 0:
            break
        if time_limit is not None and time.perf_counter() - started > time_limit:
            break
        halve_time = refine_time_every <= 1 or len(levels) % refine_time_every != 0
        windows = _refined_windows(scenario, state, kept, halve_time)
        if windows is None:  # some step keeps no cell: no relaxed plan reaches theta
            best = min(best, theta)
        state = None if windows is None else _LevelState(
            _Grid(state.grid.origin, state.grid.side / 2.0),
            2 * state.n_steps if halve_time else state.n_steps, windows)
    if not levels:  # nothing ran: no lattice bound
        best = math.inf
    return LatticeBound(best, theta, tuple(levels), path, times)


def lattice_applies(scenario: Scenario) -> bool:
    """True when the scenario's objective is additive with non-negative rate weights."""
    objective = scenario.objective
    if not objective.additive or objective.horizon_free or objective.sense != "max":
        return False
    weights = objective.rate_weights(scenario)
    return weights is not None and bool(np.all(np.asarray(weights) >= 0))


def objective_lattice_bound(scenario: Scenario, threshold: float | None = None,
                            **options: object) -> LatticeBound | None:
    """:func:`relaxed_lattice_bound` of an additive objective ``sum_k c_k b_k`` (c >= 0).

    The objective's rate weights replace the user weights; None for an objective that is
    not additive (or has a negative rate weight). ``threshold`` is in the objective's
    units (the value of a known plan).
    """
    if not lattice_applies(scenario):
        return None
    weights = scenario.objective.rate_weights(scenario)
    return relaxed_lattice_bound(scenario, threshold=threshold, weights=np.asarray(weights),
                                 **options)  # type: ignore[arg-type]


__all__ = ["LatticeBound", "LatticeLevel", "lattice_applies", "objective_lattice_bound",
           "relaxed_lattice_bound"]

