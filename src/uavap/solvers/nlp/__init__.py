"""The direct method (paper Sec. V-A, eq. 11): the discretised trajectory as one NLP for IPOPT.

Discretisation
--------------
``[0, T]`` is split into ``N`` intervals of length ``delta = T / N``. The waypoints
``p_0 = start`` and ``p_N = end`` are fixed; ``p_1 .. p_{N-1}`` are the ``2 (N - 1)``
decision variables. Between waypoints the UAV flies straight at constant speed, exactly the
plan :class:`~uavap.model.trajectory.Trajectory` describes, and the speed limit becomes the
``N`` convex constraints, written in the squared, unscaled form

    |p_{i+1} - p_i|^2 <= (V delta)^2,        i = 0, ..., N - 1.

(The scaled form ``|d|^2 / (V delta)^2 <= 1`` was seen to make IPOPT fail at large N.)

Quadrature
----------
The objective is the **composite Simpson rule along each straight segment**: with the
midpoint ``m_i = (p_i + p_{i+1}) / 2``,

    J = sum_i delta / 6 * (C(p_i) + 4 C(m_i) + C(p_{i+1})),

which integrates C along the piecewise-linear path with error O(delta^4) (the paper's
eq. 11a is the left rectangle rule, O(delta)). So the NLP maximises, up to O(delta^4), the
very quantity the evaluator reports, and the evaluator's throughput of the optimum converges
to the continuous optimum at the rate of the path discretisation alone.

Scaling
-------
IPOPT minimises ``f = -J / (delta * C_ref)`` where ``C_ref = sum_k w_k log2(1 + g_k h^-alpha)``
bounds C from above, or, when the rates along the initial guess are below 1 % of that bound,
their mean (:func:`objective_scale`). Each waypoint's share of ``f`` is then O(1) whatever
the horizon, N, the powers or the weights, so IPOPT's absolute tolerances mean the same in
every scenario. ``delta`` does not appear in ``f``, only in the constraint bound
``(V delta)^2``, which is a solve-time input of ``nlpsol``.

Derivatives are exact (CasADi algorithmic differentiation, exact Hessian of the Lagrangian,
block-tridiagonal); the linear solver is IPOPT's bundled MUMPS.

Build once, solve many
----------------------
:class:`DirectSolver` builds the NLP once for the *structure*: user positions and powers,
the number of users, altitude, path-loss exponent, noise, start, end and N. Without a
rebuild one may change the **horizon**, the **maximum speed** (both enter only through the
bound ``(V T / N)^2``) and the **initial guess**; new **user weights** build a new NLP (the
weights are constants of the rate function, see below), kept for the next solve.

How the graph is built
----------------------
The rate of one point is a CasADi SX function with the weights as constants, mapped
(``map(n, "serial")``, or ``"thread"`` on the cores available, :class:`NlpOptions`) over
the interior waypoints and the midpoints, and the NLP is not
expanded: the build costs ~0.02 s at N = 240 and grows slowly with N and K. (Weights as a
parameter vector inside the mapped function made the build ~6x and every IPOPT iteration
~2x slower at K = 50, N = 240; expanding the graph to scalar expressions saved ~35 % per
iteration but cost 0.8 s to build at K = 5, N = 240, paid back only after ~300
iterations.) Built solvers are kept in a small per-process cache keyed by the structure,
the weights, N and the IPOPT options (:func:`clear_solver_cache`), so repeated solves of
one structure (``auto``'s seeds, horizon sweeps, bisections) build once.

Multilevel solves
-----------------
From N = 480 on, a solve runs on grids 4x coarser first (:func:`multilevel_sizes`:
2000 -> 125, 500, 2000): the initial guess goes to the coarsest grid, and each finer grid
starts from the coarser solution resampled in time together with its speed multipliers
(the costate ``2 mu_i (p_{i+1} - p_i)`` does not depend on N, so it is interpolated and
turned back into multipliers, :func:`interpolate_multipliers`), warm-started with a
barrier parameter of 1e-9. Cold starts took 15 IPOPT iterations at N = 240 from the
fly-hover plan and 46 at N = 2000 (the waypoints near the hover arc must slide by ~50
steps, which an interior point method does in many short steps); the warm-started finest
grid takes ~6. Switch it off with ``multilevel=False``.

Feasibility
-----------
IPOPT's default ``bound_relax_factor = 1e-8`` lets ``|d|^2`` exceed ``(V delta)^2`` by
~1e-8 absolute, i.e. a relative speed excess far above the evaluator's 1e-9 at large N;
we set it to 0 (``honor_original_bounds`` only concerns variable bounds, of which there are
none, and is set for safety). IPOPT then ends strictly inside (max speed ratio ~1 - 1e-8 at
N = 2000, a throughput loss ~ T * mu * C_ref ~ 1e-7). Any residual excess (from the slack
equations, or from a non-converged iterate) is removed by a final projection
(:func:`project_to_feasible`): the plan is blended with the straight line at constant speed
by the smallest factor that brings every step within the limit (a factor of ~1e-10 moves
waypoints by ~1e-9); ``stats["projection_blend"]`` records it. The returned plan, success or
not, is therefore always feasible, and it is re-checked by the evaluator (``make_result``).

Failures
--------
A failed solve never raises: the status word says what happened (IPOPT return_status ->
optimal / optimal_inaccurate / max_iterations / infeasible / error) and the trajectory is
IPOPT's last iterate, projected. Should ``nlpsol`` itself raise, or return a non-finite
iterate, the (projected) initial guess is returned with status ``error``.

Multipliers
-----------
``Result.multipliers.speed`` holds the N multipliers ``lambda_i >= 0`` of the constraints
``|p_{i+1} - p_i|^2 <= (V delta)^2`` for *maximising J itself* (unscaled, in bits per
squared length): ``grad J = sum_i lambda_i grad |p_{i+1} - p_i|^2`` at a KKT point.

Other objectives
----------------
An objective that is not additive over time is transcribed through its smooth form
(:class:`~uavap.model.objective.SmoothForm`): every user's Simpson bits (a K-vector of
expressions in the waypoints), the objective's auxiliary (epigraph) variables appended to
the decision vector, its constraints appended to ``g`` (``>= 0``). The objective is divided
by its magnitude at the initial guess, and ``Result.multipliers.objective`` holds the
multipliers of its constraints (for max-min, the weights at which the plan is a
weighted-sum KKT point). The multilevel machinery carries the auxiliary variables and
their multipliers from grid to grid.

Energy
------
With a propulsion model and an ``energy_budget`` or an energy objective
(:mod:`uavap.model.energy_problems`) the general path above carries the energy
``E = delta sum_i P_env(|p_{i+1} - p_i|^2 / delta^2)``: a function of the squared step
(no square root of a zero speed), the lower convex envelope of P (constant below v_mp)
with the parasite term smoothed to ``c u sqrt(u + eps^2)`` (an upper bound, error at most
``c eps^2 V T / 2``, ``stats["energy_smoothing_error_bound_j"]``). A budget is the row
``(E_max - E) / E_max >= 0``; its multiplier unscaled, dJ/dE_max (the price of the energy
Hamiltonian, :mod:`uavap.checks.energy_costate`), is ``stats["energy_budget_prices"]``.
Segments slower than v_mp are flown as detours at v_mp when that is better
(:func:`uavap.solvers.energy_plans.energy_plan_choice`; the grid's multipliers are then
dropped), the default start is the best energy-aware plan, and a budget below the
cheapest admissible flight returns ``infeasible`` at once. See
docs/theory.md, "Energy".
"""

from uavap.solvers.nlp.levels import interpolate_multipliers, multilevel_sizes, structure_key
from uavap.solvers.nlp.method import solve_nlp
from uavap.solvers.nlp.options import (
    IPOPT_STATUS,
    MULTILEVEL_FACTOR,
    MULTILEVEL_MIN,
    WARM_START_OPTIONS,
    NlpOptions,
)
from uavap.solvers.nlp.solver import DirectSolver, clear_solver_cache

__all__ = [
    "IPOPT_STATUS",
    "MULTILEVEL_FACTOR",
    "MULTILEVEL_MIN",
    "WARM_START_OPTIONS",
    "DirectSolver",
    "NlpOptions",
    "clear_solver_cache",
    "interpolate_multipliers",
    "multilevel_sizes",
    "solve_nlp",
    "structure_key",
]
