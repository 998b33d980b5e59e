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
from uavap.util import Stop

_POOL_LOCK = threading.Lock()
_POOL: list[ThreadPoolExecutor] = []


def backward_pool() -> ThreadPoolExecutor:
    """The threads the backward passes and the cell bounds' chunks run on (shared)."""
    with _POOL_LOCK:
        if not _POOL:
            _POOL.append(ThreadPoolExecutor(4, thread_name_prefix="uavap-lattice"))
        return _POOL[0]


class OutOfTime(Exception):
    """The passes passed their deadline; ``value``: the DP value if the forward pass ended."""

    def __init__(self, value: float | None = None) -> None:
        super().__init__()
        self.value = value


def _wait_quietly(future: Future[Any]) -> None:
    """Wait for a pass told to stop (the other pass's error is the one raised)."""
    try:
        future.result()
    except BaseException:
        pass


def dp_passes(rewards: list[np.ndarray], windows: list[_Window],
              rows: list[tuple[int, int]], *, deadline: float, stop: Stop | None = None,
              pool: ThreadPoolExecutor | None = None,
              compiled: bool = False) -> tuple[float, list[np.ndarray]]:
    """The DP's value (the best forward value at the end) and the values through the nodes.

    Past ``deadline`` (``time.perf_counter()``), or once ``stop`` is set, the passes stop
    with :class:`OutOfTime` (holding the value if the forward pass had ended: it is a bound
    already). ``rewards[j]`` is -inf outside the cells of ``windows[j]``.
    """
    n = len(windows) - 1
    pad = max(w for _, w in rows) + 2
    widths = cellkernel.column_widths(rows) if compiled else None

    def spread_of(values: np.ndarray, src: _Window, dst: _Window) -> np.ndarray:
        if widths is None:
            return _transfer(values, src, dst, rows, pad)
        return cellkernel.transfer(values, src.i0, src.k0, dst.i0, dst.k0, dst.shape, widths)

    aborted = threading.Event()  # one pass stopped: the other stops too

    def check_time(j: int) -> None:
        if j % 8 == 0 and (time.perf_counter() > deadline or aborted.is_set()
                           or (stop is not None and stop.is_set())):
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
        for j in range(n - 1, -1, -1):
            check_time(j)
            spreads[j] = spread_of(backward, windows[j + 1], windows[j])
            backward = spreads[j] + rewards[j]
        return spreads

    check_time(0)
    if pool is None:
        forward = forward_pass()
        value = float(np.max(forward[-1]))
        try:
            spreads = backward_pass()
        except OutOfTime:
            raise OutOfTime(value) from None
    else:
        later = pool.submit(backward_pass)
        try:
            forward = forward_pass()
        except BaseException:
            aborted.set()
            _wait_quietly(later)
            raise
        value = float(np.max(forward[-1]))
        try:
            spreads = later.result()
        except OutOfTime:
            raise OutOfTime(value) from None
    through = forward  # the forward values plus the spread of the backward ones, in place
    for j in range(n):
        through[j] += spreads[j]
        spreads[j] = np.empty(0)
    return value, through


__all__ = ["OutOfTime", "backward_pool", "dp_passes"]
