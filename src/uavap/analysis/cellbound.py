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
  Taylor bound ``C(centre) + h + M+ rho^2 / 2`` (``h`` the set's support function in the
  direction of ``grad C(centre)``, at most ``|grad C(centre)| rho``; ``rho`` the radius of
  the set around the cell's centre, ``M`` a bound of the Hessian's largest eigenvalue over
  it),
  and never more than ``C-bar`` (a rigorous maximum of C over the reachable ellipse) nor
  than the lens bound of that piece of time.

So the throughput of p is at most the sum over the nodes of the node rewards
``r(c) = h sum over the 2m pieces of length h = delta / (2m) around t_j of those bounds``
(m pieces at the end nodes, around the start and end points themselves), and the best sum
over all cell sequences obeying the three rules, a max-plus DP, bounds every plan. First
order in g and delta where the plan flies, nothing lost where it hovers at a maximum; with
``V delta / g`` fixed the levels converge to a problem with a relaxed speed (docs/theory.md,
"The relaxed-lattice bound", also for what did not help).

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
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from uavap.analysis import cellkernel
from uavap.analysis.bounds import max_over_ellipse
from uavap.analysis.cellgrid import (
    _first_windows,
    _Grid,
    _LevelState,
    _refined_windows,
)
from uavap.analysis.celllevel import _solve_level
from uavap.analysis.cellpasses import OutOfTime, backward_pool
from uavap.analysis.lens import LensBoxes
from uavap.model.limits import check_memory, memory_budget
from uavap.model.scenario import Scenario
from uavap.util import Stop

_MARGIN = 1e-10
#: Default ratio ``V delta / g`` (stencil radius in cells).
DEFAULT_RATIO = 2.0
#: Default sub-steps per half step in the node reward.
DEFAULT_SUBSTEPS = 4
#: Cells across the reachable region at the coarsest level.
DEFAULT_CELLS = 48
#: Most nodes a level may hold, whatever the memory.
MAX_NODES = 200_000_000
#: Peak bytes per node of a level (measured: 89-90 on quality.py's cases 16 and 19 at 12.7
#: and 19.7 million nodes: windows, rewards, forward values, spreads, masks), and the share
#: of the available memory (:func:`~uavap.model.limits.memory_budget`) a level may take:
#: the default cap on a level's nodes. Once the compiled filter made levels fast, a fixed
#: 30 million was what stopped certify's lattice on cases 16 and 19 with a third of its
#: time left (now the time does: their next level is predicted at about 19 s).
BYTES_PER_NODE = 100
MEMORY_SHARE = 0.5
#: A level whose whole run would not end within the time limit runs its forward pass alone
#: where that is predicted to end within it (from the last level's shares of time before
#: its passes and up to its forward pass's end, the pass's halved when it is split over two
#: threads): its DP value bounds every plan, and it is the last level.
FORWARD_ONLY = True
#: ``refine_time_every=ADAPTIVE``: every level halves the cells, and halves the time step
#: only where the level's relaxed path says its rewards' time dilation is looser than its
#: cells (:func:`_dilation_decides`), or once ``V delta / g`` reaches
#: :data:`ADAPTIVE_MAX_RATIO` (each doubling of the ratio doubles the max filter's work).
ADAPTIVE = 0
ADAPTIVE_MAX_RATIO = 16.0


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
    lens_time_s : float
        The part of it spent on the lens caps (their cost follows the time pieces, the
        rest the nodes).
    forward_share : float
        The share of ``time_s`` up to the end of its forward pass (what a level run for its
        value alone takes: :data:`FORWARD_ONLY`).
    prep_share : float
        The share of ``time_s`` before its passes (lens caps, rewards).
    """

    grid_step: float
    n_steps: int
    value: float
    dp_value: float
    nodes: int
    kept: int
    time_s: float
    lens_time_s: float = 0.0
    forward_share: float = 1.0
    prep_share: float = 1.0


@dataclass
class _Resume:
    """Where a lattice stopped: its levels, best so far, lens tiling and next level."""

    options: tuple[Any, ...]
    levels: list[LatticeLevel]
    best: float
    path: np.ndarray
    times: np.ndarray
    tiling: list[LensBoxes]
    state: _LevelState | None
    #: The last level's state, kept masks and time halving, when its refinement is due.
    pending: tuple[_LevelState, list[np.ndarray], bool] | None = None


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
    state : object, optional
        With ``keep_state=True``: what a later call needs to go on from here
        (``relaxed_lattice_bound(..., resume=this)``).
    """

    value: float
    threshold: float
    levels: tuple[LatticeLevel, ...]
    path: np.ndarray = field(repr=False)
    path_times: np.ndarray = field(repr=False)
    state: _Resume | None = field(default=None, repr=False, compare=False)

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


def _dilation_decides(value: float, path_in_cells: float, theta: float) -> bool:
    """Whether halving the time step (not only the cells) is the better next refinement.

    ``path_in_cells`` values the level's best relaxed path with the rewards' time dilation
    left out: C bounded over its cells only, capped by the same lens bounds. What the
    level's ``value`` adds to that is the dilation (the plan moves during a step), which
    halving delta halves; what it exceeds the threshold by is the cells' share (their size
    and the relaxed speed, ``V delta + g`` per step), which halving g alone shrinks as well,
    at half the nodes. With no threshold that share counts as 0 (delta is halved). Measured
    on quality.py's cases: near T_min the relaxed path's excess is mostly speed (its length
    11-12 % above V T on cases 8 and 24).
    """
    cells = path_in_cells - theta if math.isfinite(theta) else 0.0
    return value - path_in_cells >= cells


def _predicted_time(levels: list[LatticeLevel], n_steps: int, nodes: int) -> float:
    """The time a level of ``n_steps`` steps and ``nodes`` nodes will take, with a margin.

    A level costs per step (the lens caps, the windows' Python work) and per node. Where
    the last level timed its lens caps, they scale with the steps and the rest with the
    nodes (at T = 20 on the default scenario with second-order caps, the fit below had
    ``b < 0`` and its fallback, time per node, said 6.1 s for a level of 2.9 s). Otherwise,
    with two levels run, ``a n_steps + b nodes`` fitted through them (at T = 24 it predicted
    2.46 s for a level that took 2.52 s, where time per node alone said 4.3 s); with one,
    the time per node. The margin is 15 %; a level still running at the limit is stopped
    anyway.
    """
    last = levels[-1]
    if last.lens_time_s > 0.0:
        rest = max(last.time_s - last.lens_time_s, 0.0)
        return 1.15 * (last.lens_time_s * n_steps / max(last.n_steps, 1)
                       + rest * nodes / max(last.nodes, 1))
    per_node = 1.15 * last.time_s * nodes / max(last.nodes, 1)
    if len(levels) < 2:
        return per_node
    first = levels[-2]
    det = first.n_steps * last.nodes - last.n_steps * first.nodes
    if det == 0:
        return per_node
    a = (first.time_s * last.nodes - last.time_s * first.nodes) / det
    b = (first.n_steps * last.time_s - last.n_steps * first.time_s) / det
    if a < 0 or b < 0:
        return per_node
    return 1.15 * (a * n_steps + b * nodes)


def relaxed_lattice_bound(
    scenario: Scenario,
    *,
    threshold: float | Callable[[], float | None] | None = None,
    rtol: float | None = None,
    time_limit: float | None = None,
    max_levels: int = 6,
    cells: int = DEFAULT_CELLS,
    ratio: float = DEFAULT_RATIO,
    substeps: int = DEFAULT_SUBSTEPS,
    max_nodes: int | None = None,
    total_nodes: int | None = None,
    refine_time_every: int = 1,
    max_ratio: float = ADAPTIVE_MAX_RATIO,
    lens_caps: bool = True,
    lens_boxes: tuple[int, int] = (20_000, 8),
    lens_second_order: bool = True,
    weights: np.ndarray | None = None,
    stop: Stop | None = None,
    workers: int | Callable[[], int] = 1,
    compiled: bool | None = None,
    keep_state: bool = False,
    resume: LatticeBound | None = None,
) -> LatticeBound:
    """A rigorous upper bound of ``sum_k w_k b_k`` from the relaxed lattice (module docstring).

    Level 0 has about ``cells`` cells across the reachable region (side g0 = V T / cells)
    and ``n0 = ceil(V T / (ratio g0))`` steps; every further level halves both, keeping only
    the nodes through which a relaxed plan can still reach ``threshold``.

    Parameters
    ----------
    scenario : Scenario
    threshold : float or callable, optional
        The value of a known plan (or any number): nodes that cannot reach it are pruned
        and the bound of a level is ``max(DP value, threshold)``. Without it nothing is
        pruned and every level covers the whole reachable region. A function returning it
        is called once, when the first level's passes are done (the bound is the same as
        with its value; the work before does not depend on it).
    rtol : float, optional
        Stop once ``(bound - threshold) / bound <= rtol``.
    time_limit : float, optional
        Start no new level after this many seconds (a level is predicted from the last two:
        one that would end past the limit is not started), and stop a level still running
        then (its DP value counts when its forward pass had ended; its path does not).
    max_levels : int
        At most this many levels.
    cells : int
        Cells across the reachable region at level 0.
    ratio : float
        ``V delta / g``: the stencil's radius in cells (>= 1).
    substeps : int
        Sub-steps per half step in the node reward (more: tighter, slower).
    max_nodes : int, optional
        A level that would hold more space-time nodes is not run (default: what
        :data:`MEMORY_SHARE` of the available memory holds at :data:`BYTES_PER_NODE`, at
        most :data:`MAX_NODES`).
    total_nodes : int, optional
        A deterministic work budget: no level is started that would bring the nodes of all
        levels above it (the first level always runs).
    refine_time_every : int
        Halve delta at every level (1: ``V delta / g`` stays ``ratio``) or only at every
        k-th (the ratio doubles at the others: it grows without bound, which convergence to
        the optimum needs, docs/theory.md), or (0, :data:`ADAPTIVE`) where the level's
        relaxed path says so (:func:`_dilation_decides`) and whenever the ratio has reached
        ``max_ratio``.
    max_ratio : float
        The largest ``V delta / g`` that ``refine_time_every=0`` refines to (a level that
        starts above it keeps its ratio).
    lens_caps : bool
        Cap every time piece of the node rewards by the lens bound of that piece
        (:func:`uavap.analysis.lens.lens_interval_bounds`; much tighter, about 0.1-0.3 s
        per level).
    lens_boxes : (int, int)
        Boxes and refine rounds of those lens bounds.
    lens_second_order : bool
        Bound C over their boxes by the smaller of the separable and the second-order
        bound (:mod:`uavap.analysis.taylor`): tighter caps for the same rounds.
    weights : ndarray, optional
        Non-negative rate weights (default the scenario's).
    stop : threading.Event, optional
        Once set, the lattice ends as at the time limit (another bound settled the gap).
    workers : int or callable
        Threads: with 2 or more, each level's backward pass runs beside its forward pass
        (the same bound, bit for bit; numpy releases the GIL inside its loops). A function
        is asked at the start of each level (a core another bound has freed is used).
    compiled : bool, optional
        The steps' max filter and the cells' curvature sums compiled
        (:mod:`uavap.analysis.cellkernel`, numba: the same filter bit for bit, the sums up
        to their last bits, which their margin covers). Default: where
        :func:`~uavap.analysis.cellkernel.wanted` says so for ``time_limit`` (numba loaded
        already, or a lattice of a few seconds).
    keep_state : bool
        Keep in the result what ``resume`` needs (the next level's windows: memory).
    resume : LatticeBound, optional
        A result of this function for the same scenario, weights and refinement options,
        with ``keep_state``: go on from where it stopped (its levels count as this call's;
        its kept nodes were pruned with its own threshold, at most this one's, so they hold
        every plan this threshold keeps). certify's final runs go on from their probes.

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
    pending = threshold if callable(threshold) else None
    theta = -np.inf if threshold is None or pending is not None else float(threshold)

    def resolved() -> float:
        # A threshold given as a function is asked for only once the first level's passes
        # are done (nothing before depends on it): auto starts the lattice before it knows it.
        nonlocal theta, pending
        if pending is not None:
            value, pending = pending(), None
            theta = -np.inf if value is None else float(value)
        return theta

    if not served.any():
        zero = np.array([scenario.start, scenario.end])
        return LatticeBound(max(0.0, resolved()), theta, (), zero, np.array([0.0, horizon]))
    if not served.all():  # zero-weight users add nothing
        scenario = replace(scenario, users=tuple(u for u, s in zip(scenario.users, served,
                                                                      strict=True) if s))
    # A rigorous bound of max C over the reachable ellipse caps every node (branch and
    # bound on cells with outward rounding): the hover at a maximum loses nothing then.
    # To 1e-6: a looser cap costs the bound at most that, relative, where the plan hovers;
    # 1e-9 had taken 1.8-4.9 s on wide maps whose ellipse holds no user (cases 1 and 8 of
    # benchmarks/quality.py) against 0.2-0.8 s.
    cap = max_over_ellipse(scenario, rtol=1e-6) * (1 + _MARGIN)
    side = reach / cells
    n_steps = max(1, math.ceil(reach / (ratio * side)))
    origin = (scenario.start + scenario.end) / 2.0 - reach / 2.0 - side / 3.0
    grid = _Grid(origin, side)
    check_memory(40.0 * (cells + 4) ** 2 * (n_steps + 1), "cells", cells,
                 f"the relaxed lattice ({cells} cells across, {n_steps} steps)",
                 "use fewer cells")
    options = (cells, ratio, substeps, refine_time_every, max_ratio, lens_caps,
               tuple(lens_boxes), lens_second_order, tuple(scenario.weights.tolist()))
    to_refine = None
    if resume is not None and resume.state is not None:
        if resume.state.options != options:
            raise ValueError("resume: a lattice of other options or weights")
        earlier = resume.state
        levels = list(earlier.levels)
        best, path, times = earlier.best, earlier.path, earlier.times
        tiling = list(earlier.tiling)
        state, to_refine = earlier.state, earlier.pending
    else:
        windows = _first_windows(scenario, grid, n_steps)
        levels = []
        best, path, times = math.inf, np.array([scenario.start, scenario.end]), np.array(
            [0.0, horizon])
        state = None if windows is None else _LevelState(grid, n_steps, windows)
        tiling = []  # the lens caps' boxes, refined level after level
    node_cap = max_nodes if max_nodes is not None else min(
        MAX_NODES, int(memory_budget() * MEMORY_SHARE / BYTES_PER_NODE))
    use_kernel = cellkernel.wanted(time_limit) if compiled is None else (
        bool(compiled) and cellkernel.available())
    if use_kernel and not cellkernel.ready():
        cellkernel.warm_up()  # here, not inside a level; one that fails leaves numpy
        use_kernel = cellkernel.ready()

    def threads_now() -> int:
        return workers() if callable(workers) else workers

    def worth_refining(state: _LevelState, kept: list[np.ndarray], halve_time: bool,
                       threads: int) -> bool:
        # Whether the next level could run (memory, time) before building it: 170 million
        # nodes took 3.2 s on quality.py's case 5 for a level that did not fit. Its nodes,
        # about: 4 children per kept node, twice the steps when the time is halved (case
        # 18: 3.99 and 8.67 times the kept nodes).
        estimate = sum(int(k.sum()) for k in kept) * (8 if halve_time else 4)
        if estimate > 2 * node_cap:
            return False
        if time_limit is None:
            return True
        left = time_limit - (time.perf_counter() - started)
        return left > 0 and _what_fits(
            levels, state.n_steps * (2 if halve_time else 1), estimate, left,
            split=threads > 1 and use_kernel) is not None

    if to_refine is not None:  # the refinement an earlier call left: build it if it can run
        if worth_refining(*to_refine, threads_now()):
            state = _next_state(scenario, *to_refine)
            to_refine = None
            if state is None:
                best = min(best, resolved())
        else:
            state = None  # still pending
    while state is not None and len(levels) < max_levels:
        nodes = sum(int(w.mask.sum()) for w in state.windows)
        if nodes > node_cap:
            break
        if levels and total_nodes is not None and (
                sum(level.nodes for level in levels) + nodes > total_nodes):
            break
        if levels and stop is not None and stop.is_set():
            break
        threads = threads_now()
        forward_only = False
        if levels and time_limit is not None:
            run = _what_fits(levels, state.n_steps, nodes,
                             time_limit - (time.perf_counter() - started),
                             split=threads > 1 and use_kernel)
            if run is None:
                break
            forward_only = run == "forward"
        level_start = time.perf_counter()
        timings: dict[str, float] = {}
        try:
            dp_value, kept, nodes, level_path, path_in_cells, lens_time = _solve_level(
                scenario, state, substeps, resolved, cap, lens_caps, lens_boxes, tiling,
                deadline=math.inf if time_limit is None else started + time_limit,
                lens_second_order=lens_second_order, stop=stop,
                pool=backward_pool() if threads > 1 else None, compiled=use_kernel,
                forward_only=forward_only, timings=timings)
        except OutOfTime as out:  # the limit is firm: the level stops here
            theta = resolved()
            if out.value is not None and max(out.value, theta) < best:
                best = max(out.value, theta)  # its forward pass ended: a bound already
                levels.append(LatticeLevel(state.grid.side, state.n_steps, best, out.value,
                                           nodes, 0, time.perf_counter() - level_start))
            break
        theta = resolved()
        value = max(dp_value, theta)
        n_kept = int(sum(int(k.sum()) for k in kept))
        level_time = time.perf_counter() - level_start
        shares = [min((timings.get(key, level_start + level_time) - level_start)
                      / max(level_time, 1e-9), 1.0) for key in ("forward_end", "passes_start")]
        levels.append(LatticeLevel(state.grid.side, state.n_steps, value, dp_value, nodes,
                                   n_kept, level_time, lens_time, *shares))
        if value < best:
            best = value
            path = level_path
            times = np.linspace(0.0, horizon, state.n_steps + 1)
        if rtol is not None and math.isfinite(theta) and best - theta <= rtol * abs(best):
            state = None  # done: nothing to go on with
            break
        if n_kept == 0:
            state = None
            break
        if refine_time_every == 0:
            # Cells alone double the ratio: not past max_ratio.
            level_ratio = speed * horizon / state.n_steps / state.grid.side
            halve_time = (2.0 * level_ratio > max_ratio * (1 + 1e-9)
                          or _dilation_decides(value, path_in_cells, theta))
        else:
            halve_time = refine_time_every <= 1 or len(levels) % refine_time_every != 0
        if not worth_refining(state, kept, halve_time, threads):
            to_refine = (state, kept, halve_time)  # a later call (resume) may refine
            state = None
            break
        state = _next_state(scenario, state, kept, halve_time,
                            backward_pool() if threads > 1 else None)
        if state is None:  # some step keeps no cell: no relaxed plan reaches theta
            best = min(best, theta)
    if not levels:  # nothing ran: no lattice bound
        best = math.inf
    theta = resolved()
    saved = None
    if keep_state and levels:
        saved = _Resume(options, levels, best, path, times, tiling, state, to_refine)
    return LatticeBound(best, theta, tuple(levels), path, times, saved)


def _what_fits(levels: list[LatticeLevel], n_steps: int, nodes: int, left: float,
               split: bool) -> str | None:
    """``"level"``, ``"forward"`` (its forward pass alone: :data:`FORWARD_ONLY`) or None.

    The whole level is predicted by :func:`_predicted_time`; its forward pass alone by the
    last level's shares of time before its passes and up to its forward pass's end (the
    pass's share halved when it is ``split`` over two threads).
    """
    predicted = _predicted_time(levels, n_steps, nodes)
    if predicted <= left:
        return "level"
    last = levels[-1]
    share = last.prep_share + (last.forward_share - last.prep_share) / (2.0 if split else 1.0)
    return "forward" if FORWARD_ONLY and predicted * share <= left else None


def _next_state(scenario: Scenario, state: _LevelState, kept: list[np.ndarray],
                halve_time: bool, pool: ThreadPoolExecutor | None = None,
                ) -> _LevelState | None:
    """The next level: the children of the kept nodes (None: some step keeps none)."""
    windows = _refined_windows(scenario, state, kept, halve_time, pool)
    if windows is None:
        return None
    return _LevelState(_Grid(state.grid.origin, state.grid.side / 2.0),
                       2 * state.n_steps if halve_time else state.n_steps, windows)


def lattice_applies(scenario: Scenario) -> bool:
    """True when the scenario's objective is additive with non-negative rate weights."""
    objective = scenario.objective
    if not objective.additive or objective.horizon_free or objective.sense != "max":
        return False
    weights = objective.rate_weights(scenario)
    return weights is not None and bool(np.all(np.asarray(weights) >= 0))


def objective_lattice_bound(scenario: Scenario,
                            threshold: float | Callable[[], float | None] | None = None,
                            **options: object) -> LatticeBound | None:
    """:func:`relaxed_lattice_bound` of an additive objective ``sum_k c_k b_k`` (c >= 0).

    The objective's rate weights replace the user weights; None for an objective that is
    not additive (or has a negative rate weight). ``threshold`` is in the objective's
    units (the value of a known plan, or a function returning it).
    """
    if not lattice_applies(scenario):
        return None
    weights = scenario.objective.rate_weights(scenario)
    return relaxed_lattice_bound(scenario, threshold=threshold, weights=np.asarray(weights),
                                 **options)  # type: ignore[arg-type]


__all__ = ["LatticeBound", "LatticeLevel", "lattice_applies", "objective_lattice_bound",
           "relaxed_lattice_bound"]

