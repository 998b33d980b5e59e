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
    lattices; the compiled kernel (:mod:`uavap.solvers.dp.compiled`, numba) visits exactly
    the band states, M moves each, and gives bit-for-bit the same values and back-pointers
    as :func:`shifted_max`. A cost model picks the cheapest (the compiled one for the
    paper stencil and small disks, the decomposed numpy one for large disks).
Memory.
    Back-pointers are one uint8 move index per processed (state, step); stencils with more
    than 256 moves (disk radius >= 9) need uint16, two bytes. The peak memory is estimated
    before the run; above ``memory_limit_bytes`` a ValidationError names the estimate.

Modules
-------
:mod:`~uavap.solvers.dp.stencil`
    The moves of a step (:func:`stencil_moves`), their hull and the kernel tables.
:mod:`~uavap.solvers.dp.options`
    :class:`DpOptions`.
:mod:`~uavap.solvers.dp.lattice`
    :class:`LatticeProblem`, :func:`build_problem` (delta, N, the terminal leg) and the
    bands row by row.
:mod:`~uavap.solvers.dp.bands`
    The plan of a run: bands, lattice box, strips, kernel choice, memory estimate.
:mod:`~uavap.solvers.dp.kernels`
    The numpy kernels (:func:`shifted_max`, :func:`decomposed_max`) and their cost model.
:mod:`~uavap.solvers.dp.compiled`
    The numba kernel (numba imported on first use).
:mod:`~uavap.solvers.dp.reconstruct`
    :class:`DpSolution`, :func:`path_value`, :func:`lattice_trajectory`.
:mod:`~uavap.solvers.dp.solver`
    :func:`solve_lattice` (and its parts :func:`plan_lattice`, :func:`run_lattice`).
:mod:`~uavap.solvers.dp.method`
    The registered ``method="dp"`` (:func:`solve_dp`).
:mod:`~uavap.solvers.dp.priced`
    The propulsion energy priced on the moves: an ``energy_budget`` by bisection on the
    price (a feasible plan and a dual bound), ``energy_efficiency`` by Dinkelbach.

The public names are re-exported here: ``from uavap.solvers.dp import solve_lattice``.
"""

from __future__ import annotations

from uavap.solvers.dp.kernels import decomposed_max, shifted_max
from uavap.solvers.dp.lattice import LatticeProblem, build_problem, default_grid_step
from uavap.solvers.dp.method import solve_dp
from uavap.solvers.dp.options import QUADRATURES, DpOptions
from uavap.solvers.dp.reconstruct import DpSolution, lattice_trajectory, path_value
from uavap.solvers.dp.solver import solve_lattice
from uavap.solvers.dp.stencil import MAX_DISK_RADIUS, stencil_moves

__all__ = [
    "MAX_DISK_RADIUS",
    "QUADRATURES",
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
