"""The numpy kernels of the DP step: max and argmax of the next-step values over the moves.

:func:`shifted_max` takes every move in turn (the plain reference); :func:`decomposed_max`
gives the same values for row-convex stencils in ``2 max w + 2 R`` passes instead of M - 1;
:func:`_kernel_cost` is the cost model the planner uses to choose between them. The compiled
kernel (:mod:`uavap.solvers.dp.compiled`) is tested bit for bit against :func:`shifted_max`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uavap.solvers.dp.stencil import _Stencil

_NS_PER_CELL_PASS = 0.35e-9  # rough numpy cost of one pass over one cell (planning)
_CALL_OVERHEAD_S = 1.5e-6  # rough cost of one numpy call


def shifted_max(
    source: np.ndarray, moves: np.ndarray, reach_x: int, reach_y: int,
    costs: np.ndarray | None = None,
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
    costs : ndarray, shape (M,), optional
        A cost per move, subtracted from its shifted values (the priced DP's energy).

    Returns
    -------
    best : ndarray, shape (h, w)
        ``max_k source[y + reach_y + dy_k, x + reach_x + dx_k] - costs[k]``.
    arg : ndarray, shape (h, w)
        The smallest k attaining it (uint8, or uint16 beyond 256 moves).
    """
    h = source.shape[0] - 2 * reach_y
    w = source.shape[1] - 2 * reach_x
    dtype = np.uint8 if len(moves) <= 256 else np.uint16

    def view(k: int) -> np.ndarray:
        dx, dy = moves[k]
        out = source[reach_y + dy : reach_y + dy + h, reach_x + dx : reach_x + dx + w]
        return out if costs is None or costs[k] == 0 else out - costs[k]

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
