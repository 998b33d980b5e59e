"""Compiled parts of the relaxed lattice (numba): the max over the stencil, curvature sums.

:func:`uavap.analysis.cellgrid._transfer` spreads a step's values over the stencil (the
3x3 box plus an integer disk) with about ``5 V delta / g`` numpy operations over the padded
window, each a pass through memory with a temporary. This kernel computes the same maxima
one output row at a time: the column maxima over ``|di| <= W`` for ``W = 0, 1, ...`` (two
comparisons per width, in a buffer that stays in the cache), then for each column offset
``c`` the maximum of the column maxima of its width ``W(c)``. The set of offsets is the
numpy filter's, and a maximum is exact, so the values are bit for bit those of
:func:`~uavap.analysis.cellgrid._transfer` (tested). It holds no GIL (``nogil``): the
backward pass on a thread of its own runs beside the forward one at full speed.

A second kernel sums the cell bounds' curvature terms (:func:`curvature_sums`, the one part
of a cell bound without powers or logarithms, which numpy computes faster with SIMD).

:func:`available` is False when numba is not installed or does not import; the lattice
then uses the numpy filter and sums. numba is imported by :func:`available` (~0.5 s) and
the kernels compiled (~1 s each, then cached on disk in the ``__pycache__`` next to this
file) on the first call; :func:`wanted` says whether a lattice should pay that, and
:func:`warm_up` pays it on a thread of its own (certify: its first lattices use numpy
meanwhile).
"""

from __future__ import annotations

import importlib.util
import threading
from typing import Any

import numpy as np

from uavap.analysis.taylor import _MARGIN, _POLY_ROUNDING, _SAFETY
from uavap.model.scenario import Scenario
from uavap.util import numba_imports

#: Whether numba is installed (set False to force the numpy filter).
AVAILABLE = importlib.util.find_spec("numba") is not None
_KERNELS = ("transfer", "curvature")
_compiled: dict[str, Any] = {}
_broken = False  # the kernel did not compile: numpy from then on
_LOCK = threading.Lock()
_WARMING = threading.Event()


def available() -> bool:
    """Whether the compiled kernel can run: numba installed and importable (tried once).

    False too once the kernel failed to compile (:func:`warm_up`).
    """
    return AVAILABLE and not _broken and numba_imports()


def wanted(expected_s: float | None) -> bool:
    """Whether a lattice expected to run ``expected_s`` seconds should use the kernel.

    Always once the kernel is loaded in this process; otherwise only for lattices of a few
    seconds or more (None: unknown, no), which pay its load (~0.5 s, and ~1 s for a first
    compilation) back: the default solve's lattice (a fraction of a second) does not.
    """
    if not AVAILABLE:
        return False
    if ready():
        return True
    return expected_s is not None and expected_s >= LOAD_WORTH_S and available()


#: A lattice expected to run at least this many seconds loads numba for the kernel.
LOAD_WORTH_S = 3.0


def column_widths(rows: list[tuple[int, int]]) -> np.ndarray:
    """``W(c)`` for the column offsets ``c = -D .. D`` of the stencil (``D`` = top + 1).

    The numpy filter takes the 3x3 box, then the disk rows ``(dk, w)``: the offsets
    ``(a + e, dk + f)`` with ``|a| <= w(dk)``, ``|e|, |f| <= 1``. At column offset ``c`` the
    row offsets reach ``1 + max w(dk)`` over the rows with ``|c - dk| <= 1``.
    """
    widths = dict(rows)
    top = max(abs(dk) for dk in widths)
    reach = top + 1
    out = np.empty(2 * reach + 1, dtype=np.int64)
    for c in range(-reach, reach + 1):
        near = [widths[dk] for dk in (c - 1, c, c + 1) if dk in widths]
        out[c + reach] = 1 + max(near)
    return out


def _transfer_rows(values: np.ndarray, src_i0: int, src_k0: int, dst_i0: int, dst_k0: int,
                   out: np.ndarray, widths: np.ndarray,
                   buffer: np.ndarray) -> None:  # pragma: no cover - compiled; tested
    """``out[r, q]`` = max over the stencil of ``values`` (outside it: -inf).

    ``values`` lies at global cells ``(src_i0 + i, src_k0 + k)``, ``out`` at
    ``(dst_i0 + r, dst_k0 + q)``; ``widths``: :func:`column_widths`; ``buffer``: scratch
    of shape ``(max(widths) + 1, values.shape[1])``.
    """
    ni, nk = values.shape
    n_rows, n_cols = out.shape
    reach = (widths.shape[0] - 1) // 2
    widest = 0
    for c in range(widths.shape[0]):
        widest = max(widest, widths[c])
    for r in range(n_rows):
        centre = dst_i0 + r - src_i0  # the source row level with this output row
        row_out = out[r]
        for q in range(n_cols):
            row_out[q] = -np.inf
        if centre + widest < 0 or centre - widest >= ni:
            continue
        # Column maxima over |di| <= W, W = 0 .. widest.
        first = buffer[0]
        if 0 <= centre < ni:
            for k in range(nk):
                first[k] = values[centre, k]
        else:
            for k in range(nk):
                first[k] = -np.inf
        for w in range(1, widest + 1):
            prev = buffer[w - 1]
            cur = buffer[w]
            below, above = centre - w, centre + w
            if 0 <= below < ni and 0 <= above < ni:  # one pass over both rows
                low, high = values[below], values[above]
                for k in range(nk):
                    v = prev[k]
                    a = low[k]
                    b = high[k]
                    v = a if a > v else v
                    cur[k] = b if b > v else v
            elif 0 <= below < ni or 0 <= above < ni:
                row = values[below] if 0 <= below < ni else values[above]
                for k in range(nk):
                    v = row[k]
                    cur[k] = v if v > prev[k] else prev[k]
            else:
                for k in range(nk):
                    cur[k] = prev[k]
        # Column offset c: out[q] = cm_W(c)[k] with global column dst_k0 + q = src_k0 + k + c.
        for c in range(-reach, reach + 1):
            cm = buffer[widths[c + reach]]
            shift = dst_k0 - src_k0 - c  # k = q + shift
            lo = max(0, -shift)
            hi = min(n_cols, nk - shift)
            for q in range(lo, hi):
                v = cm[q + shift]
                row_out[q] = v if v > row_out[q] else row_out[q]


def _curvature_rows(to_centre: np.ndarray, z: np.ndarray, zb: np.ndarray,
                    gamma: np.ndarray, weights: np.ndarray, h2: float, b: float,
                    polynomial: bool, floor: float, rhos: np.ndarray,
                    out: np.ndarray) -> None:  # pragma: no cover - compiled; tested
    """``out[p, i]``: :func:`uavap.analysis.taylor.curvature_sum` at cell p, radius i.

    The same bound term by term (``hessian_bounds`` with the powers bounded from the
    centre's by ``power_bounds``, rounded alike), summed in one pass with no temporaries:
    about twice numpy's chunked sums (case 18 of quality.py). The sums differ from numpy's
    in the last bits, which the margin ``_MARGIN * sum_k |w_k H_k|`` covers.
    """
    n_cells, n_users = to_centre.shape
    n_radii = rhos.shape[0]
    c0 = b / np.log(2.0)
    half_b = b * (b - 1.0) / 2.0
    total = np.empty(n_radii)
    size = np.empty(n_radii)
    for p in range(n_cells):
        total[:] = 0.0
        size[:] = 0.0
        for k in range(n_users):
            d = to_centre[p, k]
            inv_z = 1.0 / z[p, k]
            zb_centre = zb[p, k]
            g = gamma[k]
            for i in range(n_radii):
                rho = rhos[i]
                r_min = max(d * (1 - _SAFETY) - rho, 0.0)
                r_max = (d + rho) * (1 + _SAFETY)
                z_min = h2 + r_min * r_min
                z_max = h2 + r_max * r_max
                if polynomial:
                    u = z_max * inv_z - 1.0  # >= 0
                    zb_max = zb_centre * (1.0 + u * (b + half_b * u) + _POLY_ROUNDING * (
                        1.0 + u * (b + half_b * u)))
                    u = z_min * inv_z - 1.0  # <= 0
                    zb_min = max(zb_centre * (1.0 + u * (b + half_b * u) - _POLY_ROUNDING * (
                        1.0 - u * (b - half_b * u))), floor)
                else:
                    zb_max = z_max**b
                    zb_min = z_min**b
                near = z_min * (zb_min + g)
                # 4 r^2 phi''_max + 2 phi'(z_max), each part divided as in numpy's (over one
                # fraction, near^2 far overflowed at scales check_scale allows).
                second = c0 * g * (((b + 1.0) * zb_max + g) / near) / near
                slope = -c0 * g / (z_max * (zb_max + g))
                term = 4.0 * r_max * r_max * second + 2.0 * slope
                total[i] += term * weights[k]
                size[i] += abs(term) * weights[k]
        for i in range(n_radii):
            out[p, i] = total[i] + size[i] * _MARGIN


def _compile(name: str) -> Any:
    """One kernel, compiled (or loaded from the disk cache) and run once on tiny input."""
    from numba import njit

    if name == "transfer":
        kernel = njit(cache=True, nogil=True)(_transfer_rows)
        # numba compiles at the first call: do it here, on a tiny array.
        tiny = np.zeros((1, 1))
        kernel(tiny, 0, 0, 0, 0, np.empty((1, 1)), np.ones(3, dtype=np.int64),
               np.empty((2, 1)))
        return kernel
    # error_model="numpy": a division by an underflowed zero gives inf, as in numpy, not a
    # ZeroDivisionError out of certify.
    kernel = njit(cache=True, nogil=True, error_model="numpy")(_curvature_rows)
    one = np.ones((1, 1))
    kernel(one, 2.0 * one, 2.0 * one, np.ones(1), np.ones(1), 1.0, 1.0, True, 1.0,
           np.ones(1), np.empty((1, 1)))
    return kernel


def _kernel(name: str = "transfer") -> Any:
    """The compiled kernel ``name`` (``"transfer"`` or ``"curvature"``), loaded once."""
    if name not in _compiled:
        with _LOCK:  # one compilation, whichever thread asks first
            if name not in _compiled:
                _compiled[name] = _compile(name)
    return _compiled[name]


def ready() -> bool:
    """Whether the kernels are loaded in this process (no wait for them)."""
    return len(_compiled) == len(_KERNELS)


def warm_up() -> None:
    """Load the kernel now (certify: on a thread of its own while the solve runs).

    A kernel that does not compile leaves the lattices on the numpy filter.
    """
    global _broken
    _WARMING.set()
    if not available():
        return
    try:
        for name in _KERNELS:
            _kernel(name)
    except Exception:  # pragma: no cover - depends on the installed numba
        _broken = True


def warming() -> bool:
    """Whether :func:`warm_up` has been called in this process (it may still run)."""
    return _WARMING.is_set()


def transfer(values: np.ndarray, src_i0: int, src_k0: int, dst_i0: int, dst_k0: int,
             dst_shape: tuple[int, int], widths: np.ndarray) -> np.ndarray:
    """The compiled :func:`_transfer_rows` into a new array of ``dst_shape``."""
    out = np.empty(dst_shape)
    transfer_into(values, src_i0, src_k0, dst_i0, dst_k0, out, widths)
    return out


def transfer_into(values: np.ndarray, src_i0: int, src_k0: int, dst_i0: int, dst_k0: int,
                  out: np.ndarray, widths: np.ndarray) -> None:
    """:func:`transfer` into ``out`` (C-contiguous rows: a band of a larger output)."""
    kernel = _kernel()
    buffer = np.empty((int(widths.max()) + 1, values.shape[1]))
    kernel(np.ascontiguousarray(values, dtype=np.float64), int(src_i0), int(src_k0),
           int(dst_i0), int(dst_k0), out, widths, buffer)


def curvature_sums(scenario: Scenario, to_centre: np.ndarray, z: np.ndarray, zb: np.ndarray,
                   rhos: np.ndarray) -> np.ndarray:
    """The compiled :func:`uavap.analysis.taylor.curvature_sum` for every radius: (P, m)."""
    b = scenario.channel.path_loss_exponent / 2.0
    h2 = scenario.uav.altitude**2
    out = np.empty((to_centre.shape[0], rhos.size))
    gamma = np.broadcast_to(np.asarray(scenario.snr_gains, dtype=float), (scenario.n_users,))
    _kernel("curvature")(
        np.ascontiguousarray(to_centre), np.ascontiguousarray(z), np.ascontiguousarray(zb),
        np.ascontiguousarray(gamma), np.ascontiguousarray(scenario.weights, dtype=float),
        float(h2), float(b), bool(1.0 <= b <= 2.0), float(h2**b * (1 - _SAFETY)),
        np.ascontiguousarray(rhos, dtype=float), out)
    return out


__all__ = ["AVAILABLE", "LOAD_WORTH_S", "available", "column_widths", "curvature_sums", "ready",
           "transfer", "transfer_into", "wanted", "warm_up", "warming"]
