"""Compiled backward pass of the lattice DP (numba), over the exact bands.

The numpy kernels of :mod:`uavap.solvers.dp.kernels` pay ~1.5 us per array operation, so
on small lattices (thousands of states per step, few moves) the operation count dominates,
and they work on rectangles that cover the bands (up to 3x the states on diagonal flights).
This kernel visits exactly the band cells of every step, one row at a time: for each move a
contiguous run of the source row is compared with the running best (the loop the compiler
vectorises), strict ``>`` in move order, so ties go to the lower move index exactly as in
:func:`uavap.solvers.dp.kernels.shifted_max`, and the values are bit-for-bit those of the
numpy kernels (the same max, the same single addition per state).

Band layout (all int64, box coordinates, steps ``0 .. N-1``):
``row_ptr[i] .. row_ptr[i+1]`` are the band rows of step i, the first at box row
``row_start[i]``; band row ``t`` spans columns ``span_lo[t] .. span_hi[t]`` (inclusive) and
its back-pointers are ``back[cell_ptr[t] : cell_ptr[t] + width]``.

:func:`available` is False when numba is not installed or does not import; the planner
(:mod:`uavap.solvers.dp.bands`) then uses the numpy kernels. The rest of the DP imports this
module but not numba: numba is imported by :func:`available` and the kernel compiled (and
cached on disk, in the ``__pycache__`` next to this file) on the first
:func:`backward_steps` call.
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np

from uavap.util import numba_imports

#: Whether numba is installed (set False to force the numpy kernels). numba is imported
#: (0.2 s) by :func:`available` and the kernel compiled (1 s, then cached on disk) on the
#: first :func:`backward_steps` call.
AVAILABLE = importlib.util.find_spec("numba") is not None
_compiled: Any = None


def available() -> bool:
    """Whether the compiled kernel can run: numba installed and importable (tried once).

    An installed numba that does not import (numba pins the numpy versions it supports)
    makes this False, so that the DP falls back to its numpy kernels
    (:func:`uavap.util.numba_imports`).
    """
    return AVAILABLE and numba_imports()

#: What a process pays before the first compiled step: importing numba (~0.5 s) and
#: loading the cached kernel (0.1-0.3 s; a first compilation takes ~1 s more). Charged by
#: the planner until the kernel is loaded, so a fresh process picks the numpy kernels for a
#: lattice they solve in less (the paper's lattice at T = 24: 0.14 s against 1.5 s).
LOAD_S = 1.0


def loaded() -> bool:
    """Whether this process has already loaded the compiled kernel."""
    return _compiled is not None


#: Rough cost of one (state, move) pair, for the kernel choice (measured on a 2-core
#: machine: 0.7-1.4 ns from disk:10 to disk:1) and of one band row.
NS_PER_STATE_MOVE = 1.2e-9
ROW_OVERHEAD_S = 2.0e-8


def _backward_steps(
    buffers_even: np.ndarray,
    buffers_odd: np.ndarray,
    rate: np.ndarray,
    factors: np.ndarray,
    row_start: np.ndarray,
    row_ptr: np.ndarray,
    span_lo: np.ndarray,
    span_hi: np.ndarray,
    cell_ptr: np.ndarray,
    moves: np.ndarray,
    costs: np.ndarray,
    reach_x: int,
    reach_y: int,
    term_rows: np.ndarray,
    term_cols: np.ndarray,
    first: int,
    stop: int,
    best: np.ndarray,
    arg: np.ndarray,
    codes: np.ndarray,
    back: np.ndarray,
) -> None:  # pragma: no cover - compiled; tested against the numpy kernels
    """Bellman steps ``i = stop - 1, ..., first`` (values of step i in buffer ``i % 2``).

    ``best`` (float64) and ``arg`` are scratch rows as wide as the box; ``codes`` is
    ``arange(M)`` in the back-pointer dtype (uint8, or uint16 beyond 256 moves).
    ``costs`` (M,) are subtracted from the values of the moves (zeros: the plain DP, the
    same bits; the priced DP of :mod:`uavap.solvers.dp.priced` otherwise).
    Buffer ``i % 2`` holds step i + 2 (or, for i = N - 2, the terminal values) on entry; its
    band is cleared to -inf before step i is written, so every cell outside the current
    band reads -inf.
    """
    n = factors.shape[0]
    rx, ry = reach_x, reach_y
    m = moves.shape[0]
    for i in range(stop - 1, first - 1, -1):
        src = buffers_even if (i + 1) % 2 == 0 else buffers_odd
        cur = buffers_even if i % 2 == 0 else buffers_odd
        if i + 2 == n:
            for q in range(term_rows.shape[0]):
                cur[term_rows[q] + ry, term_cols[q] + rx] = -np.inf
        elif i + 2 < n:
            j = i + 2
            for t in range(row_ptr[j], row_ptr[j + 1]):
                r = row_start[j] + t - row_ptr[j] + ry
                cur[r, span_lo[t] + rx : span_hi[t] + rx + 1] = -np.inf
        f = factors[i]
        for t in range(row_ptr[i], row_ptr[i + 1]):
            r = row_start[i] + t - row_ptr[i]
            c0 = span_lo[t]
            w = span_hi[t] - c0 + 1
            row = src[r + ry + moves[0, 1]]
            off = c0 + rx + moves[0, 0]
            cost = costs[0]
            for c in range(w):
                best[c] = row[off + c] - cost
                arg[c] = 0
            for k in range(1, m):
                row = src[r + ry + moves[k, 1]]
                off = c0 + rx + moves[k, 0]
                code = codes[k]
                cost = costs[k]
                for c in range(w):
                    # Branch-free, so that the compiler vectorises the row.
                    v = row[off + c] - cost
                    g = v > best[c]
                    best[c] = v if g else best[c]
                    arg[c] = code if g else arg[c]
            p = cell_ptr[t]
            out = cur[r + ry]
            reward = rate[r]
            for c in range(w):
                out[c0 + rx + c] = best[c] + f * reward[c0 + c]
                back[p + c] = arg[c]


def backward_steps(*args: Any) -> None:
    """The compiled :func:`_backward_steps` (same arguments)."""
    global _compiled
    if _compiled is None:
        from numba import njit

        _compiled = njit(cache=True, nogil=True)(_backward_steps)
    _compiled(*args)
