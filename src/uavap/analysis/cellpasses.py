"""The forward and backward passes of a relaxed-lattice level (:mod:`uavap.analysis.cellbound`).

The forward values ``F_{j+1} = spread(F_j) + r_{j+1}`` and the backward ones
``G_j = spread(G_{j+1}) + r_j`` (``spread``: the max over the stencil, from one step's window
to the next) give the value through every node, ``F_j + spread(G_{j+1})``. The backward
values need no forward ones, so with a thread pool the backward pass runs beside the
forward one; with ``compiled`` the spreads are :mod:`uavap.analysis.cellkernel`'s (no GIL
held). Either way the values are the same, bit for bit: a maximum is exact and each node
gets the same single addition.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from uavap.analysis import cellkernel
from uavap.analysis.cellgrid import _transfer, _Window
from uavap.util import Stop, default_threads

_POOL_LOCK = threading.Lock()
_POOL: list[ThreadPoolExecutor] = []


def backward_pool() -> ThreadPoolExecutor:
    """The threads the backward passes and the cell bounds' chunks run on (shared).

    As many as :func:`~uavap.util.default_threads` (at least 2) when first asked for.
    """
    with _POOL_LOCK:
        if not _POOL:
            _POOL.append(ThreadPoolExecutor(max(2, default_threads()),
                                            thread_name_prefix="uavap-lattice"))
        return _POOL[0]


class OutOfTime(Exception):
    """The passes passed their deadline; ``value``: the DP value if the forward pass ended."""

    def __init__(self, value: float | None = None) -> None:
        super().__init__()
        self.value = value


def _error_of(future: Future[Any]) -> BaseException | None:
    """Wait for a pass told to stop; its error, unless that is the stop itself."""
    try:
        future.result()
    except OutOfTime:
        return None
    except BaseException as err:  # returned: the caller decides which error is raised
        return err
    return None


def dp_passes(rewards: list[np.ndarray], windows: list[_Window],
              rows: list[tuple[int, int]], *, deadline: float, stop: Stop | None = None,
              pool: ThreadPoolExecutor | None = None, compiled: bool = False,
              forward_only: bool = False,
              timings: dict[str, float] | None = None) -> tuple[float, list[np.ndarray]]:
    """The DP's value (the best forward value at the end) and the values through the nodes.

    Parameters
    ----------
    rewards : list of ndarray
        Node rewards per step, on the cells of ``windows[j]`` (-inf outside its mask).
    windows : list of _Window
        The steps' windows.
    rows : list of (int, int)
        The stencil's disk rows (:func:`~uavap.analysis.cellgrid._stencil_widths`).
    deadline : float
        ``time.perf_counter()`` past which the passes stop.
    stop : threading.Event, optional
        Once set, the passes stop as at the deadline.
    pool : ThreadPoolExecutor, optional
        Threads for the backward pass, beside the forward one.
    compiled : bool
        The spreads are :mod:`uavap.analysis.cellkernel`'s (not where a reward is NaN:
        the kernel's comparisons would drop it where numpy's maximum spreads it).
    forward_only : bool
        The forward pass alone; its value is raised as :class:`OutOfTime` (with a pool and
        the kernel, each step's spread is split over two threads by rows).
    timings : dict, optional
        Gets ``"passes_start"`` and ``"forward_end"``: ``time.perf_counter()`` when the
        passes began and when the forward pass ended.

    Returns
    -------
    value : float
    through : list of ndarray
        Per step, the best relaxed value through each node.

    Raises
    ------
    OutOfTime
        Past the deadline or once stopped, holding the value if the forward pass had ended
        (a bound already).
    """
    n = len(windows) - 1
    pad = max(w for _, w in rows) + 2
    if compiled and any(bool(np.isnan(r).any()) for r in rewards):
        compiled = False
    widths = cellkernel.column_widths(rows) if compiled else None

    split = forward_only and pool is not None and widths is not None

    def spread_of(values: np.ndarray, src: _Window, dst: _Window) -> np.ndarray:
        if widths is None:
            return _transfer(values, src, dst, rows, pad)
        if not split or dst.shape[0] < 8:
            return cellkernel.transfer(values, src.i0, src.k0, dst.i0, dst.k0, dst.shape,
                                       widths)
        out = np.empty(dst.shape)
        half = dst.shape[0] // 2
        assert pool is not None
        lower = pool.submit(cellkernel.transfer_into, values, src.i0, src.k0, dst.i0,
                            dst.k0, out[:half], widths)
        cellkernel.transfer_into(values, src.i0, src.k0, dst.i0 + half, dst.k0, out[half:],
                                 widths)
        lower.result()
        return out

    aborted = threading.Event()  # one pass stopped: the other stops too

    def check_time(j: int) -> None:
        if aborted.is_set() or (j % 8 == 0 and (
                time.perf_counter() > deadline or (stop is not None and stop.is_set()))):
            aborted.set()
            raise OutOfTime()

    def forward_pass() -> list[np.ndarray]:
        forward = [rewards[0].copy()]  # summed into in place below
        for j in range(n):
            check_time(j)
            spread = spread_of(forward[j], windows[j], windows[j + 1])
            forward.append(spread + rewards[j + 1])
        return forward

    def backward_pass() -> list[np.ndarray]:
        # Each step's spread is kept for the through-values.
        spreads: list[np.ndarray] = [np.empty(0)] * n
        backward = rewards[-1]
        try:
            for j in range(n - 1, -1, -1):
                check_time(j)
                spreads[j] = spread_of(backward, windows[j + 1], windows[j])
                backward = spreads[j] + rewards[j]
        except BaseException:
            aborted.set()  # the forward pass stops too
            raise
        return spreads

    if timings is not None:
        timings["passes_start"] = time.perf_counter()
    check_time(0)
    if forward_only:
        forward = forward_pass()
        if timings is not None:
            timings["forward_end"] = time.perf_counter()
        raise OutOfTime(float(np.max(forward[-1])))
    if pool is None:
        forward = forward_pass()
        if timings is not None:
            timings["forward_end"] = time.perf_counter()
        value = float(np.max(forward[-1]))
        try:
            spreads = backward_pass()
        except OutOfTime:
            raise OutOfTime(value) from None
    else:
        later = pool.submit(backward_pass)
        try:
            forward = forward_pass()
        except BaseException as err:
            aborted.set()
            other = _error_of(later)
            if isinstance(err, OutOfTime) and other is not None:
                raise other from None  # the backward pass failed: that stopped this one
            raise
        if timings is not None:
            timings["forward_end"] = time.perf_counter()
        value = float(np.max(forward[-1]))
        try:
            spreads = later.result()
        except OutOfTime:
            raise OutOfTime(value) from None
        except BaseException:  # an error there, or an interrupt while waiting here
            aborted.set()
            _error_of(later)
            raise
    through = forward  # the forward values plus the spread of the backward ones, in place
    for j in range(n):
        through[j] += spreads[j]
        spreads[j] = np.empty(0)
    return value, through


__all__ = ["OutOfTime", "backward_pool", "dp_passes"]
