"""Dynamic programming on a square lattice (the paper's Sec. V-B, eqs. 12-17, Figs. 5-6).

The lattice problem
-------------------
Lattice.
    Nodes ``start + grid_step * (i, j)`` for integers i, j: the start is node (0, 0), the end
    in general is not a node. Only nodes that some admissible plan can visit are ever stored
    (see *Bands* below); their bounding box is the "lattice box", a subset of the bounding
    box of the reachable ellipse ``|p - start| + |p - end| <= V T``.
Actions (``stencil``).
    ``"paper"``: hover or move to one of the 8 neighbours (our reading of the paper's
    Fig. 5, which is not in the text we have: a 3 x 3 block of actions around the current
    node, with the same step duration for all of them, so axis moves fly at V / sqrt(2)).
    ``("disk", r)`` or ``"disk:r"``: every lattice displacement of length <= r * grid_step,
    including hover. :func:`stencil_moves` lists them.
Time.
    Every lattice step lasts ``delta = (longest move length) / V`` so every move respects
    the speed limit. After ``N`` lattice steps (nodes n_0 = start, ..., n_N) a final *leg*
    of duration ``tau = T - N delta`` takes the UAV from n_N to the end: it hovers for the
    spare time ``tau - |n_N - end| / V`` and flies to the end at full speed. The spare time
    is hovered at n_N or at the end, whichever has the larger C (the better of two feasible
    choices; the leg's flight is integrated with the evaluator's own Gauss-Legendre rule).
    The terminal constraint of eq. 15 becomes "n_N within reach of the end":
    ``|n_N - end| <= V tau``. ``N`` is the largest integer ``<= T / delta`` for which some
    node within reach of the end is reachable from the start in N lattice steps (N = 0,
    the straight flight, is always admissible, so this always succeeds).
Reward (``quadrature``).
    ``"trapezoid"`` (default): step i earns ``delta (C(n_i) + C(n_{i+1})) / 2``, the
    trapezoidal rule along the straight move, i.e. node weights delta / 2, delta, ...,
    delta, delta / 2; its error against the evaluator is at most
    ``T (V delta)^2 / 12 * max |d^2 C / ds^2|`` (second-order). ``"left"``: eq. 14's
    ``delta C(n_i)`` for i = 0 .. N-1 (first-order). Both plus the exact leg value.
    The DP returns the exact optimum of this finite problem (Bellman's eq. 17 backwards,
    argmax ties broken towards shorter moves).
Bands.
    At step i only nodes x with ``x - start in i P`` (forward, P = conv(moves): every lattice
    polygon has the integer decomposition property, so this is exactly the set reachable in
    i steps) and ``end - x in (N - i) P + disk(V tau)`` (backward, a superset of "can still
    reach a terminal node") are active. They are processed as a few horizontal strips per
    step, each the bounding rectangle of its rows of the band; everything else stays -inf.
Kernel.
    The max over moves is a shifted-array max in numpy. For the stencils here (for each
    row offset dy the allowed dx form an interval ``|dx| <= w(dy)``) it is decomposed into a
    running row max over dx followed by a max over dy (``2 max w + 2 R`` shifts instead of
    M - 1), with the argmax carried along; :func:`shifted_max` (all moves, one by one) is
    the plain reference it is tested against, and is used when it is cheaper. Both work
    on rectangles around the bands and pay ~1.5 us per numpy call, which dominates small
    lattices; the compiled kernel (:mod:`uavap.solvers._dp_kernel`, numba) visits exactly
    the band states, M moves each, and gives bit-for-bit the same values and back-pointers
    as :func:`shifted_max`. A cost model picks the cheapest (the compiled one for the
    paper stencil and small disks, the decomposed numpy one for large disks).
Memory.
    Back-pointers are one uint8 move index per processed (state, step); stencils with more
    than 256 moves (disk radius >= 9) need uint16, two bytes. The peak memory is estimated
    before the run; above ``memory_limit_bytes`` a ValidationError names the estimate.
"""

from __future__ import annotations

import bisect
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from uavap.errors import ValidationError
from uavap.model.channel import sum_rate, sum_rate_grid
from uavap.model.evaluation import GAUSS_ORDER, PIECES_PER_ALTITUDE
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.solvers import _dp_kernel
from uavap.solvers.base import OPTIMAL, Result, make_result, register
from uavap.util import gauss_legendre

QUADRATURES = ("trapezoid", "left")
MAX_DISK_RADIUS = 100
_SLACK = 1e-9  # lattice units: geometric tests are supersets by this much
_REACH_RTOL = 1e-12  # relative slack on "within reach of the end"
_NS_PER_CELL_PASS = 0.35e-9  # rough numpy cost of one pass over one cell (planning)
_CALL_OVERHEAD_S = 1.5e-6  # rough cost of one numpy call
_BAND_CHUNK = 1 << 18  # (step, row) entries per row_spans call while planning
_BAND_BYTES_PER_ENTRY = 96  # its temporaries (~64 B per entry measured), for the estimate


# ----------------------------------------------------------------------------- stencils


def _parse_stencil(stencil: Any) -> tuple[str, float]:
    """Canonical ``("paper", 1.0)`` or ``("disk", r)``; raises ValidationError(stencil)."""
    raw = stencil
    if isinstance(stencil, str):
        text = stencil.strip().lower()
        if text == "paper":
            return ("paper", 1.0)
        if text.startswith("disk:"):
            try:
                stencil = ("disk", float(text[5:]))
            except ValueError:
                raise ValidationError(
                    "stencil", "must be 'paper', 'disk:R' or ('disk', R) with a number R", raw
                ) from None
        else:
            raise ValidationError(
                "stencil", "must be 'paper', 'disk:R' or ('disk', R) (unknown stencil)", raw
            )
    if isinstance(stencil, (tuple, list)) and len(stencil) == 2 and stencil[0] == "disk":
        r = stencil[1]
        if isinstance(r, bool) or not isinstance(r, (int, float, np.integer, np.floating)):
            raise ValidationError("stencil", "disk radius must be a number", raw)
        r = float(r)
        if not math.isfinite(r) or r < 1.0:
            raise ValidationError(
                "stencil", "disk radius must be >= 1 (in grid steps; < 1 leaves only hover)", raw
            )
        if r > MAX_DISK_RADIUS:
            raise ValidationError("stencil", f"disk radius must be <= {MAX_DISK_RADIUS}", raw)
        return ("disk", r)
    raise ValidationError("stencil", "must be 'paper', 'disk:R' or ('disk', R)", raw)


def _stencil_label(kind: str, radius: float) -> str:
    return "paper" if kind == "paper" else f"disk:{radius:g}"


def stencil_moves(stencil: str | tuple = "paper") -> np.ndarray:
    """Integer lattice displacements allowed in one DP step.

    Parameters
    ----------
    stencil : str or tuple
        ``"paper"`` (hover plus the 8 neighbours, our reading of the paper's Fig. 5),
        ``("disk", r)`` or ``"disk:r"`` (every displacement of length <= r grid steps).

    Returns
    -------
    ndarray, shape (M, 2), int64
        Displacements (dx, dy) in grid steps; row 0 is hover (0, 0), then by length and
        angle. Row k is the move with back-pointer index k.
    """
    kind, radius = _parse_stencil(stencil)
    if kind == "paper":
        grid = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    else:
        reach = math.floor(radius + 1e-9)
        limit = radius * radius * (1 + 1e-12)
        grid = [
            (dx, dy)
            for dy in range(-reach, reach + 1)
            for dx in range(-reach, reach + 1)
            if dx * dx + dy * dy <= limit
        ]
    grid.sort(key=lambda m: (m[0] ** 2 + m[1] ** 2, math.atan2(m[1], m[0]) % (2 * math.pi)))
    return np.array(grid, dtype=np.int64).reshape(-1, 2)


def _hull_facets(moves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Facets of conv(moves) as integer half-planes ``normals @ x <= offsets``."""
    pts = sorted({(int(x), int(y)) for x, y in moves})

    def cross(o: tuple[int, int], a: tuple[int, int], b: tuple[int, int]) -> int:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[int, int]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[int, int]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]  # counter-clockwise
    normals, offsets = [], []
    for a, b in zip(hull, hull[1:] + hull[:1], strict=True):
        n = (b[1] - a[1], a[0] - b[0])  # outward for a CCW polygon
        g = math.gcd(*n)
        n = (n[0] // g, n[1] // g)
        normals.append(n)
        offsets.append(n[0] * a[0] + n[1] * a[1])
    return np.array(normals, dtype=np.int64), np.array(offsets, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class _Stencil:
    label: str
    moves: np.ndarray  # (M, 2) int64
    reach_x: int  # max |dx|
    reach_y: int  # max |dy|
    widths: np.ndarray  # widths[dy + reach_y] = max |dx| allowed at that dy
    table: np.ndarray  # (2 Ry + 1, 2 Rx + 1) -> move index
    normals: np.ndarray  # (F, 2)
    offsets: np.ndarray  # (F,)
    longest: float  # longest move, grid steps

    @classmethod
    def build(cls, stencil: Any) -> _Stencil:
        kind, radius = _parse_stencil(stencil)
        moves = stencil_moves((kind, radius) if kind == "disk" else "paper")
        rx, ry = int(np.abs(moves[:, 0]).max()), int(np.abs(moves[:, 1]).max())
        table = np.full((2 * ry + 1, 2 * rx + 1), -1, dtype=np.int64)
        table[moves[:, 1] + ry, moves[:, 0] + rx] = np.arange(len(moves))
        widths = np.array(
            [int(np.abs(moves[moves[:, 1] == dy, 0]).max()) for dy in range(-ry, ry + 1)]
        )
        # Row-convexity (|dx| <= w(dy) exactly the moves) is what the decomposed kernel needs.
        for dy in range(-ry, ry + 1):
            row = table[dy + ry]
            w = widths[dy + ry]
            if not (np.all(row[rx - w : rx + w + 1] >= 0) and np.sum(row >= 0) == 2 * w + 1):
                raise AssertionError("stencil is not row-convex")  # pragma: no cover
        normals, offsets = _hull_facets(moves)
        longest = float(np.sqrt((moves**2).sum(axis=1)).max())
        return cls(
            _stencil_label(kind, radius), moves, rx, ry, widths, table, normals, offsets, longest
        )

    @property
    def n_moves(self) -> int:
        return int(self.moves.shape[0])

    @property
    def index_dtype(self) -> np.dtype:
        return np.dtype(np.uint8) if self.n_moves <= 256 else np.dtype(np.uint16)


# ----------------------------------------------------------------------------- options


@dataclass(frozen=True)
class DpOptions:
    """Options of ``method="dp"``.

    Attributes
    ----------
    grid_step : float or None
        Lattice spacing; None: altitude / 10 (the paper's 0.1 for altitude 1).
    stencil : str or tuple
        ``"paper"`` (hover + 8 neighbours), ``"disk:R"`` or ``("disk", R)`` with R >= 1 in
        grid steps. Normalised to ``"paper"`` or ``("disk", R)``.
    memory_limit_bytes : int
        Refuse (ValidationError) when the estimated peak memory exceeds this; default 4 GiB.
    progress : bool or None
        Show a tqdm progress bar; None: only on a terminal and when the run is expected to
        take more than about a second.
    quadrature : str
        Reward rule: ``"trapezoid"`` (default, second-order) or ``"left"`` (the paper's
        eq. 14, delta C at the node left of each step).
    """

    grid_step: float | None = None
    stencil: str | tuple = "paper"
    memory_limit_bytes: int = 4 * 2**30
    progress: bool | None = None
    quadrature: str = "trapezoid"

    def __post_init__(self) -> None:
        step = self.grid_step
        if step is not None:
            number = (int, float, np.integer, np.floating)
            if isinstance(step, bool) or not isinstance(step, number):
                raise ValidationError("grid_step", "must be a number or None", step)
            step = float(step)
            if not math.isfinite(step) or step <= 0:
                raise ValidationError("grid_step", "must be finite and > 0", step)
            object.__setattr__(self, "grid_step", step)
        kind, radius = _parse_stencil(self.stencil)
        object.__setattr__(self, "stencil", "paper" if kind == "paper" else ("disk", radius))
        limit = self.memory_limit_bytes
        if isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit <= 0:
            raise ValidationError("memory_limit_bytes", "must be a positive integer", limit)
        object.__setattr__(self, "memory_limit_bytes", int(limit))
        if self.progress is not None and not isinstance(self.progress, bool):
            raise ValidationError("progress", "must be True, False or None", self.progress)
        if self.quadrature not in QUADRATURES:
            raise ValidationError("quadrature", f"must be one of {QUADRATURES}", self.quadrature)


# ----------------------------------------------------------------------------- lattice problem


@dataclass(frozen=True, eq=False)
class LatticeProblem:
    """The finite problem the DP solves exactly (see the module docstring).

    Attributes
    ----------
    scenario : Scenario
    grid_step, step_duration, leg_duration : float
        Lattice spacing g, lattice step duration delta and final-leg duration tau.
    n_steps : int
        Number of lattice steps N (``N delta + tau = T``).
    stencil : _Stencil
        Moves, their convex hull and the kernel tables.
    quadrature : str
        ``"trapezoid"`` or ``"left"``.
    end_index : ndarray, shape (2,)
        The end in lattice coordinates (real numbers).
    terminal_nodes : ndarray, shape (Q, 2), int64
        Nodes within reach of the end, reachable from the start in N steps.
    terminal_values : ndarray, shape (Q,)
        Their terminal reward (node weight of n_N plus the exact leg value).
    terminal_hover_at_end : ndarray of bool, shape (Q,)
        Whether the leg hovers its spare time at the end (else at n_N).
    """

    scenario: Scenario
    grid_step: float
    step_duration: float
    leg_duration: float
    n_steps: int
    stencil: _Stencil
    quadrature: str
    end_index: np.ndarray
    terminal_nodes: np.ndarray
    terminal_values: np.ndarray
    terminal_hover_at_end: np.ndarray

    def points(self, nodes: np.ndarray) -> np.ndarray:
        """Ground positions of integer lattice nodes (..., 2)."""
        return self.scenario.start + self.grid_step * np.asarray(nodes, dtype=float)

    def node_weight(self, i: int) -> float:
        """Weight of C at the node of step ``i`` (0 <= i < N) in the reward rule."""
        if self.quadrature == "trapezoid" and i == 0:
            return 0.5 * self.step_duration
        return self.step_duration

    def row_spans(self, i: int | np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inclusive column bounds ``lo <= ix <= hi`` of the band of step ``i`` on ``rows``.

        Rows outside the band get ``lo > hi``. The band is a superset of the states that
        are reachable from the start in i steps and can reach a terminal node in N - i.
        ``i`` may be an array of steps: the result then has shape ``(len(i), len(rows))``.
        """
        rows = np.asarray(rows, dtype=np.int64)
        steps = np.asarray(i, dtype=float)[..., None]
        shape = np.broadcast_shapes(steps.shape, rows.shape)
        if np.ndim(i) == 0:
            shape = rows.shape
            steps = steps[0]
        lo = np.full(shape, -np.inf)
        hi = np.full(shape, np.inf)
        ok = np.ones(shape, dtype=bool)
        st = self.stencil
        rho = self.scenario.uav.max_speed * self.leg_duration / self.grid_step
        norms = np.hypot(st.normals[:, 0], st.normals[:, 1])
        left = self.n_steps - steps
        # forward: n . x <= i b ; backward: -n . x <= (N - i) b + |n| rho - n . e
        shift = norms * rho - st.normals @ self.end_index + _SLACK
        for j, (a, b) in enumerate(st.normals):
            forward = steps * st.offsets[j] + _SLACK
            for sign, c in ((1, forward), (-1, left * st.offsets[j] + shift[j])):
                rhs = c - sign * b * rows
                aa = sign * a
                if aa > 0:
                    np.minimum(hi, np.floor(rhs / aa), out=hi)
                elif aa < 0:
                    np.maximum(lo, np.ceil(rhs / aa), out=lo)
                else:
                    ok &= rhs >= 0
        ok &= lo <= hi
        lo = np.where(ok, lo, 1.0)
        hi = np.where(ok, hi, 0.0)
        return lo.astype(np.int64), hi.astype(np.int64)


def default_grid_step(scenario: Scenario) -> float:
    """Altitude / 10: the paper's 0.1 for altitude 1."""
    return scenario.uav.altitude / 10.0


def _leg_values(
    scenario: Scenario, points: np.ndarray, duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact value of the final leg from each of ``points`` and whether it hovers at the end.

    The leg hovers its spare time where C is larger (at the point or at the end) and flies
    the rest at full speed; the flight is integrated with the evaluator's rule (pieces of
    altitude / 4, Gauss-Legendre of order GAUSS_ORDER).
    """
    end = scenario.end
    speed = scenario.uav.max_speed
    dist = np.hypot(*(end - points).T)
    fly = dist / speed
    spare = np.maximum(duration - fly, 0.0)
    c_here = sum_rate(scenario, points)
    c_end = float(sum_rate(scenario, end))
    hover_at_end = c_end > c_here
    value = spare * np.maximum(c_here, c_end)
    if dist.size and dist.max() > 0:
        pieces = max(1, math.ceil(dist.max() / (scenario.uav.altitude / PIECES_PER_ALTITUDE)))
        nodes, weights = gauss_legendre(GAUSS_ORDER)
        frac = ((np.arange(pieces)[:, None] + (nodes[None, :] + 1) / 2) / pieces).ravel()
        wts = np.tile(weights / 2 / pieces, pieces)
        along = points[:, None, :] + frac[None, :, None] * (end - points)[:, None, :]
        value = value + fly * (sum_rate(scenario, along) @ wts)
    return value, hover_at_end


def build_problem(scenario: Scenario, options: DpOptions | None = None) -> LatticeProblem:
    """Set up the lattice problem: delta, N, the terminal nodes and their values.

    Parameters
    ----------
    scenario : Scenario
    options : DpOptions, optional

    Returns
    -------
    LatticeProblem
    """
    options = DpOptions() if options is None else options
    g = options.grid_step if options.grid_step is not None else default_grid_step(scenario)
    st = _Stencil.build(options.stencil)
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    delta = st.longest * g / speed
    end_index = (scenario.end - scenario.start) / g
    n = math.floor(horizon / delta * (1 + 1e-12))
    while True:
        tau = max(horizon - n * delta, 0.0)
        radius = speed * tau / g * (1 + _REACH_RTOL) + _SLACK
        lo = np.floor(end_index - radius).astype(np.int64)
        hi = np.ceil(end_index + radius).astype(np.int64)
        gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        cand = np.stack([gx.ravel(), gy.ravel()], axis=1)
        near = np.hypot(*(cand - end_index).T) <= radius
        reach = np.all(cand @ st.normals.T <= n * st.offsets, axis=1)
        nodes = cand[near & reach]
        if nodes.size or n == 0:
            break
        n -= 1
    if not nodes.size:  # pragma: no cover - N = 0 keeps the start, valid for any Scenario
        nodes = np.zeros((1, 2), dtype=np.int64)
    pts = scenario.start + g * nodes.astype(float)
    values, at_end = _leg_values(scenario, pts, tau)
    if n > 0 and options.quadrature == "trapezoid":
        values = values + 0.5 * delta * sum_rate(scenario, pts)
    return LatticeProblem(
        scenario=scenario,
        grid_step=float(g),
        step_duration=float(delta),
        leg_duration=float(tau),
        n_steps=n,
        stencil=st,
        quadrature=options.quadrature,
        end_index=end_index,
        terminal_nodes=nodes,
        terminal_values=values,
        terminal_hover_at_end=at_end,
    )


# ----------------------------------------------------------------------------- kernels


def shifted_max(
    source: np.ndarray, moves: np.ndarray, reach_x: int, reach_y: int
) -> tuple[np.ndarray, np.ndarray]:
    """Plain reference kernel: max and argmax over all moves, one shifted view at a time.

    Parameters
    ----------
    source : ndarray, shape (h + 2 reach_y, w + 2 reach_x)
        Next-step values with a halo of ``reach`` cells on every side.
    moves : ndarray, shape (M, 2)
        Displacements (dx, dy), |dx| <= reach_x, |dy| <= reach_y.
    reach_x, reach_y : int
        Halo widths.

    Returns
    -------
    best : ndarray, shape (h, w)
        ``max_k source[y + reach_y + dy_k, x + reach_x + dx_k]``.
    arg : ndarray, shape (h, w)
        The smallest k attaining it (uint8, or uint16 beyond 256 moves).
    """
    h = source.shape[0] - 2 * reach_y
    w = source.shape[1] - 2 * reach_x
    dtype = np.uint8 if len(moves) <= 256 else np.uint16

    def view(k: int) -> np.ndarray:
        dx, dy = moves[k]
        return source[reach_y + dy : reach_y + dy + h, reach_x + dx : reach_x + dx + w]

    best = view(0).copy()
    arg = np.zeros((h, w), dtype=dtype)
    mask = np.empty((h, w), dtype=bool)
    tmp = np.empty((h, w), dtype=dtype)
    for k in range(1, len(moves)):
        cand = view(k)
        np.greater(cand, best, out=mask)
        np.maximum(best, cand, out=best)
        _assign(arg, k, mask, tmp)
    return best, arg


def _assign(target: np.ndarray, value: Any, mask: np.ndarray, tmp: np.ndarray) -> None:
    """``target[mask] = value`` for unsigned integer arrays, without a masked write.

    ``target += mask * (value - target)`` in modular (wrap-around) arithmetic: several times
    faster than ``np.copyto(..., where=mask)`` on the irregular masks of the DP.
    """
    np.subtract(value, target, out=tmp, dtype=tmp.dtype, casting="unsafe")
    np.multiply(tmp, mask, out=tmp)
    np.add(target, tmp, out=target)


def decomposed_max(source: np.ndarray, stencil: _Stencil) -> tuple[np.ndarray, np.ndarray]:
    """Same result as :func:`shifted_max` for a row-convex stencil, in fewer passes.

    A running max over ``|dx| <= w`` along rows (argmax dx carried as a small unsigned
    code), then a max over the row offsets dy using the width w(dy) of each; the move index
    comes from ``stencil.table[dy, dx]``. Ties go to the smaller |dx|, then the smaller
    |dy|; the value is identical to :func:`shifted_max`, and so is the index whenever the
    maximum is attained by a single move.
    """
    rx, ry = stencil.reach_x, stencil.reach_y
    hh = source.shape[0]
    h = hh - 2 * ry
    w = source.shape[1] - 2 * rx
    span = 2 * rx + 1
    cdt = np.uint8 if span <= 256 else np.uint16
    needed = set(int(v) for v in stencil.widths)
    run = source[:, rx : rx + w].copy()
    run_dx = np.full((hh, w), rx, dtype=cdt)  # dx + rx
    mask = np.empty((hh, w), dtype=bool)
    tmp = np.empty((hh, w), dtype=cdt)
    saved: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    top = max(needed)
    for width in range(top + 1):
        if width:
            for s in (-width, width):
                view = source[:, rx + s : rx + s + w]
                np.greater(view, run, out=mask)
                np.maximum(run, view, out=run)
                _assign(run_dx, s + rx, mask, tmp)
        if width in needed:
            last = width == top
            saved[width] = (run, run_dx) if last else (run.copy(), run_dx.copy())
    order = sorted(range(-ry, ry + 1), key=abs)  # dy = 0, -1, 1, -2, 2, ...
    codes = (2 * ry + 1) * span
    kdt = np.uint8 if codes <= 256 else (np.uint16 if codes <= 65536 else np.uint32)
    m0, d0 = saved[int(stencil.widths[ry])]
    best = m0[ry : ry + h].copy()
    code = d0[ry : ry + h].astype(kdt)
    code += ry * span
    mask = mask[:h]
    tmp = np.empty((h, w), dtype=kdt)
    for dy in order[1:]:
        vals, dxs = saved[int(stencil.widths[dy + ry])]
        view = vals[ry + dy : ry + dy + h]
        np.greater(view, best, out=mask)
        np.maximum(best, view, out=best)
        # code <- (dy + ry) * span + dx where mask
        np.subtract(dxs[ry + dy : ry + dy + h], code, out=tmp, dtype=kdt, casting="unsafe")
        tmp += kdt((dy + ry) * span)
        np.multiply(tmp, mask, out=tmp)
        code += tmp
    arg = stencil.table.ravel().astype(stencil.index_dtype).take(code)
    return best, arg


def _kernel_cost(stencil: _Stencil, decomposed: bool) -> tuple[float, float, int]:
    """(seconds per output cell, seconds per call of the kernel on a strip, halo rows)."""
    if not decomposed:
        passes = 1.0 + 5.0 * (stencil.n_moves - 1)
        calls = 4.0 + 5.0 * (stencil.n_moves - 1)
        return passes * _NS_PER_CELL_PASS, calls * _CALL_OVERHEAD_S, 0
    top = int(stencil.widths.max())
    n_saved = len(set(int(v) for v in stencil.widths))
    row = 2.0 + 10.0 * top + 2.0 * (n_saved - 1)
    col = 3.0 + 6.0 * 2 * stencil.reach_y + 2.0
    calls = 6.0 + 10.0 * top + 2.0 * (n_saved - 1) + 6.0 * 2 * stencil.reach_y + 6.0
    # Row-stage work is spread over the halo rows too: charged per output cell with the
    # halo added by the caller.
    return (row + col) * _NS_PER_CELL_PASS, calls * _CALL_OVERHEAD_S, 2 * stencil.reach_y


# ----------------------------------------------------------------------------- plan of the run


class _Strip:
    """A rectangle of box cells: rows [row0, row1), cols [col0, col1)."""

    __slots__ = ("cells", "col0", "col1", "row0", "row1")

    def __init__(self, row0: int, row1: int, col0: int, col1: int) -> None:
        self.row0, self.row1, self.col0, self.col1 = row0, row1, col0, col1
        self.cells = (row1 - row0) * (col1 - col0)


@dataclass(eq=False)
class _Plan:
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


def _plan(problem: LatticeProblem, kernel: str = "auto") -> _Plan:
    """Bands, lattice box, strips, kernel choice, cost and peak-memory estimate of the run."""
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
    if kernel == "compiled" and not _dp_kernel.available():
        raise ValueError("kernel 'compiled' needs numba, which is not installed or does not "
                         "import")
    options = [False, True] if kernel == "auto" else [kernel == "decomposed"]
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
    compiled_s = (active * st.n_moves * _dp_kernel.NS_PER_STATE_MOVE
                  + band_rows * _dp_kernel.ROW_OVERHEAD_S)
    numpy_s = min(costs) * n / len(sample) if sample else 0.0
    if kernel == "compiled" or (kernel == "auto" and compiled_s < numpy_s
                                and _dp_kernel.available()):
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
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"  # pragma: no cover


# ----------------------------------------------------------------------------- the DP


@dataclass(frozen=True, eq=False)
class DpSolution:
    """Raw output of :func:`solve_lattice`.

    Attributes
    ----------
    problem : LatticeProblem
    nodes : ndarray, shape (N + 1, 2), int64
        Optimal lattice path n_0 = (0, 0) .. n_N (lattice coordinates).
    value : float
        The optimal lattice value J_0(start).
    hover_at_end : bool
        Whether the final leg hovers its spare time at the end.
    stats : dict
        Plain-type statistics.
    """

    problem: LatticeProblem
    nodes: np.ndarray
    value: float
    hover_at_end: bool
    stats: dict[str, Any]


def _rate_box(problem: LatticeProblem, plan: _Plan) -> np.ndarray:
    ny, nx = plan.shape
    g = problem.grid_step
    xs = problem.scenario.start[0] + g * (np.arange(nx) + plan.origin[0]).astype(float)
    ys = problem.scenario.start[1] + g * (np.arange(ny) + plan.origin[1]).astype(float)
    return sum_rate_grid(problem.scenario, xs, ys)


def _show_progress(option: bool | None, est_seconds: float) -> bool:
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
    chunk = max(1, n if bar is None else int(n * 0.2 / max(plan.est_seconds, 1e-9)))
    for stop in range(n, 0, -chunk):
        first = max(0, stop - chunk)
        _dp_kernel.backward_steps(
            buffers[0], buffers[1], rate, factors, layout["row_start"], layout["row_ptr"],
            layout["span_lo"], layout["span_hi"], layout["cell_ptr"], moves, st.reach_x,
            st.reach_y, term_rows, term_cols, first, stop, *scratch, back,
        )
        if bar is not None:
            bar.update(stop - first)
    return layout, back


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


def path_value(problem: LatticeProblem, nodes: np.ndarray) -> float:
    """Value of a lattice path under the lattice problem's reward rule (for checking).

    Parameters
    ----------
    problem : LatticeProblem
    nodes : ndarray, shape (N + 1, 2)
        Lattice path from (0, 0) to a terminal node.
    """
    nodes = np.asarray(nodes, dtype=np.int64)
    c = sum_rate(problem.scenario, problem.points(nodes[:-1])) if len(nodes) > 1 else []
    weights = [problem.node_weight(i) for i in range(len(nodes) - 1)]
    last = np.flatnonzero(np.all(problem.terminal_nodes == nodes[-1], axis=1))
    if not last.size:
        return -math.inf
    return float(np.dot(weights, c) + problem.terminal_values[last[0]])


def lattice_trajectory(
    problem: LatticeProblem, nodes: np.ndarray, hover_at_end: bool
) -> Trajectory:
    """The plan of a lattice path: the lattice steps, then the final leg to the end.

    Consecutive hovers are merged. Every segment respects the speed limit: lattice moves
    take delta = longest move / V, the leg flies ``|n_N - end|`` at speed V after or
    before hovering the spare time.
    """
    scenario = problem.scenario
    horizon, end = scenario.horizon, scenario.end
    delta, n = problem.step_duration, problem.n_steps
    pts = problem.points(nodes)
    times = list(np.arange(n + 1) * delta)
    points = list(pts)
    fly = float(np.hypot(*(end - pts[-1]))) / scenario.uav.max_speed
    t_n = times[-1]
    if hover_at_end:
        times += [t_n + fly, horizon]
        points += [end, end]
    else:
        times += [horizon - fly, horizon]
        points += [pts[-1], end]
    # Drop zero-length time intervals (keep the later point: they coincide within tolerance).
    tol = 1e-12 * max(1.0, horizon)
    keep_t, keep_p = [times[0]], [points[0]]
    for t, p in zip(times[1:], points[1:], strict=True):
        if t - keep_t[-1] > tol:
            keep_t.append(t)
            keep_p.append(p)
        else:
            keep_p[-1] = p if len(keep_t) > 1 else keep_p[-1]
    if len(keep_t) == 1:  # pragma: no cover - horizon > 0
        keep_t.append(horizon)
        keep_p.append(end)
    keep_t[-1], keep_p[-1] = horizon, end
    # Merge runs of identical waypoints (hovers) into one segment.
    out_t, out_p = [keep_t[0]], [keep_p[0]]
    for j in range(1, len(keep_t)):
        same = np.array_equal(keep_p[j], out_p[-1])
        if same and len(out_p) >= 2 and np.array_equal(out_p[-1], out_p[-2]):
            out_t[-1] = keep_t[j]
            continue
        out_t.append(keep_t[j])
        out_p.append(keep_p[j])
    return Trajectory(np.array(out_t), np.array(out_p))


@register("dp", DpOptions)
def solve_dp(scenario: Scenario, options: DpOptions) -> Result:
    """Exact DP on the lattice (see the module docstring); the plan is the lattice path."""
    solution = solve_lattice(scenario, options)
    trajectory = lattice_trajectory(solution.problem, solution.nodes, solution.hover_at_end)
    stats = dict(solution.stats)
    stats["iterations"] = int(solution.problem.n_steps)
    return make_result(
        scenario, trajectory, method="dp", status=OPTIMAL,
        message=(
            f"optimal on the lattice (grid_step {solution.problem.grid_step:g}, "
            f"stencil {solution.problem.stencil.label}, {solution.problem.n_steps} steps)"
        ),
        stats=stats,
    )


__all__ = [
    "DpOptions",
    "DpSolution",
    "LatticeProblem",
    "build_problem",
    "decomposed_max",
    "default_grid_step",
    "lattice_trajectory",
    "path_value",
    "shifted_max",
    "solve_dp",
    "solve_lattice",
    "stencil_moves",
]
