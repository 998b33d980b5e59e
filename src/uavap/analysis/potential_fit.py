"""Choosing the potential of :mod:`uavap.analysis.potential` by linear programming.

The bound of a quadratic potential with piecewise-linear coefficients a is

    B(a) = phi(start, 0) - phi(end, T) + sum_k (t_b - t_a)_k max_{x, t} r(x, t; a),

the max over the sub-interval's swept lens and t in {t_a, t_b} (where the rigorous bound
takes it). ``phi_t`` and ``grad phi`` are linear in a, so ``r`` is convex in a and B is
convex: over a finite set of sample points it is a linear program in epigraph form,
``z_k >= C(x) + phi_t(x) + V u . grad phi(x, t)`` for unit vectors u (``|g| = max_u u . g``).
Kelley's cutting planes add, per sub-interval, the sample points where the residual most
exceeds ``z_k``, each with u along its gradient, until none does (HiGHS through highspy
keeps the model between LPs; scipy's linprog is the fallback). The samples are a grid over
the reachable ellipse, points on each sub-interval's lens boundary and any given points
(the boxes that set the rigorous bound's values). The LP only chooses phi: the bound is
whatever :func:`uavap.analysis.potential.potential_bound` proves for it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from uavap.analysis.potential import (
    MAX_ACROSS,
    N_BASIS,
    PotentialBound,
    QuadraticPotential,
    frame,
    lens_boundary_points,
    potential_bound,
    sub_intervals,
)
from uavap.analysis.potential_boxes import _pairs, _time_ranges
from uavap.model.channel import sum_rate
from uavap.model.scenario import Scenario
from uavap.util import Stop

#: A cut slack by more than its LP's drop_slack in this many solves in a row is dropped.
DROP_AFTER = 3
#: Cuts added per sub-interval and window end in each round (its worst samples).
CUTS_PER_ROUND = 1


@dataclass(frozen=True)
class PotentialFit:
    """The LP's answer.

    Attributes
    ----------
    potential : QuadraticPotential
    lp_value : float
        The LP's optimum (over the cuts it holds: at most the sampled bound).
    sampled_value : float
        B(a) over all the samples (not rigorous: points between samples are not seen).
    iterations : int
    cuts : int
        Rows ever added (slack ones are dropped from the LP as it goes).
    time_s : float
    """

    potential: QuadraticPotential
    lp_value: float
    sampled_value: float
    iterations: int
    cuts: int
    time_s: float


def _grid(scenario: Scenario, n_points: int) -> np.ndarray:
    """About ``n_points`` grid points in the reachable ellipse."""
    start, end = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
    reach = scenario.uav.max_speed * scenario.horizon
    semi = reach / 2.0
    minor = math.sqrt(max(semi**2 - (np.linalg.norm(end - start) / 2) ** 2, 1e-12))
    step = max(math.sqrt(math.pi * semi * minor / max(n_points, 1)), 2 * semi / MAX_ACROSS)
    centre = (start + end) / 2.0
    offs = np.arange(-semi, semi + step, step)
    xs, ys = np.meshgrid(centre[0] + offs, centre[1] + offs, indexing="ij")
    pts = np.stack([xs.ravel(), ys.ravel()], 1)
    inside = (np.linalg.norm(pts - start, axis=1) + np.linalg.norm(pts - end, axis=1)
              <= reach)
    return pts[inside]


class _Samples:
    """Sample points with their sub-intervals, C, basis values and basis gradients."""

    def __init__(self, scenario: Scenario, potential: QuadraticPotential, points: np.ndarray,
                 owner: np.ndarray | None, t_a: np.ndarray, t_b: np.ndarray,
                 nodes: np.ndarray, piece: np.ndarray) -> None:
        speed, horizon = scenario.uav.max_speed, scenario.horizon
        self.points = points
        self.c = sum_rate(scenario, points)
        self.f = potential.basis(points)
        self.g = potential.basis_gradient(points)
        t_in = np.linalg.norm(points - np.asarray(scenario.start, float), axis=1) / speed
        t_out = horizon - np.linalg.norm(points - np.asarray(scenario.end, float),
                                         axis=1) / speed
        if owner is None:  # every sub-interval whose swept lens holds the point
            self.point, self.k = _pairs(*_time_ranges(t_in, t_out, t_a, t_b))
        else:
            self.point, self.k = np.arange(points.shape[0]), owner
        # The window of each pair: the times in its sub-interval the point can be held at
        # (r is convex in t there, so its ends are where to sample it).
        lo = np.maximum(t_a[self.k], t_in[self.point])
        hi = np.minimum(t_b[self.k], t_out[self.point])
        ok = lo <= hi
        self.point, self.k, lo, hi = self.point[ok], self.k[ok], lo[ok], hi[ok]
        m = piece[self.k]
        width = nodes[m + 1] - nodes[m]
        self.lam = {"a": (lo - nodes[m]) / width, "b": (hi - nodes[m]) / width}


def fit_potential(scenario: Scenario, *, n_intervals: int = 24, per_interval: int = 4,
                  grid_points: int = 2500, per_arc: int = 12,
                  extra_points: list[tuple[np.ndarray, np.ndarray]] | None = None,
                  max_iterations: int = 60, tol: float = 1e-5,
                  deadline: float | None = None, stop: Stop | None = None) -> PotentialFit:
    """Kelley's cutting planes for the LP of the module docstring.

    Parameters
    ----------
    scenario : Scenario
    n_intervals : int
        Coefficient intervals (equal) of [0, T].
    per_interval : int
        Sub-intervals per coefficient interval (as :func:`potential_bound` will use).
    grid_points : int
        About how many grid points sample the reachable ellipse.
    per_arc : int
        Points on each of a sub-interval's two lens arcs.
    extra_points : list of (points, sub-interval) pairs, optional
        More samples, each tied to given sub-intervals (-1: every one whose lens holds it).
    max_iterations : int
    tol : float
        Stop once no sample's residual exceeds its sub-interval's z by more than
        ``tol * max C`` (the LP and sampled values then agree to about T times that).
    deadline : float, optional
        ``time.perf_counter()`` after which no further LP is solved.
    stop : threading.Event, optional
        Once set, no further LP is solved (another bound has settled the question).

    Returns
    -------
    PotentialFit
    """
    started = time.perf_counter()
    centre, scale = frame(scenario)
    nodes = np.linspace(0.0, scenario.horizon, n_intervals + 1)
    t_a, t_b, piece = sub_intervals(nodes, per_interval)
    n_sub, speed = t_a.size, scenario.uav.max_speed
    shape = QuadraticPotential(nodes, np.zeros((nodes.size, N_BASIS)), centre, scale)
    sets = [_Samples(scenario, shape, _grid(scenario, grid_points), None, t_a, t_b, nodes, piece)]
    boundary, owner = lens_boundary_points(scenario, speed * t_b,
                                           speed * (scenario.horizon - t_a), per_arc)
    sets.append(_Samples(scenario, shape, boundary, owner, t_a, t_b, nodes, piece))
    for points, ks in extra_points or []:
        points = np.asarray(points, float).reshape(-1, 2)
        ks = np.asarray(ks).reshape(-1)
        keep = np.all(np.isfinite(points), axis=1)
        free = ks < 0
        if np.any(keep & free):
            sets.append(_Samples(scenario, shape, points[keep & free], None, t_a, t_b, nodes,
                                 piece))
        if np.any(keep & ~free):
            sets.append(_Samples(scenario, shape, points[keep & ~free], ks[keep & ~free],
                                 t_a, t_b, nodes, piece))
    c_max = max(float(s.c.max()) for s in sets if s.c.size)
    n_coef = nodes.size * N_BASIS
    n_var = n_coef + n_sub
    width = np.diff(nodes)
    # Objective: phi(start, 0) - phi(end, T) + sum_k len_k z_k.
    cost = np.zeros(n_var)
    cost[:N_BASIS] = shape.basis(np.asarray(scenario.start, float)[None])[0]
    cost[n_coef - N_BASIS:n_coef] -= shape.basis(np.asarray(scenario.end, float)[None])[0]
    cost[n_coef:] = t_b - t_a
    bound = 50.0 * max(c_max, 1e-12) * scenario.horizon
    lp = _CutLP(cost, np.r_[np.full(n_coef, -bound), np.full(n_sub, -np.inf)],
                np.r_[np.full(n_coef, bound), np.full(n_sub, np.inf)],
                drop_slack=0.01 * c_max)

    def add_cuts(s: _Samples, sel: np.ndarray, end_key: str, u: np.ndarray) -> None:
        i, k = s.point[sel], s.k[sel]
        m = piece[k]
        lk = s.lam[end_key][sel]
        gu = np.einsum("nji,ni->nj", s.g[i], u)  # (n, 5)
        lo_coef = -s.f[i] / width[m][:, None] + speed * (1 - lk)[:, None] * gu
        hi_coef = s.f[i] / width[m][:, None] + speed * lk[:, None] * gu
        j = np.arange(N_BASIS)
        # Row r: the coefficients of interval m, those of m + 1, then z_k.
        cols = np.concatenate([m[:, None] * N_BASIS + j, (m + 1)[:, None] * N_BASIS + j,
                               (n_coef + k)[:, None]], axis=1)
        vals = np.concatenate([lo_coef, hi_coef, -np.ones((i.size, 1))], axis=1)
        lp.add(cols, vals, -s.c[i])

    # Start: each sub-interval's best-C samples, gradients in eight directions.
    angles = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
    for s in sets:
        if not s.k.size:
            continue
        order = np.lexsort((-s.c[s.point], s.k))
        first = np.searchsorted(s.k[order], np.arange(n_sub), side="left")
        present = (first < order.size) & (s.k[order[np.minimum(first, order.size - 1)]]
                                          == np.arange(n_sub))
        sel = order[first[present]]
        for a in angles:
            u = np.tile([math.cos(a), math.sin(a)], (sel.size, 1))
            for key in ("a", "b"):
                add_cuts(s, sel, key, u)
    coefficients = np.zeros((nodes.size, N_BASIS))
    z = np.full(n_sub, -np.inf)
    lp_value, sampled = -math.inf, math.inf
    iterations = 0
    last_iteration, iteration_started = 0.0, time.perf_counter()
    while iterations < max_iterations:
        solution = lp.solve()
        iterations += 1
        if solution is None:
            break
        x, lp_value = solution
        coefficients = x[:n_coef].reshape(nodes.size, N_BASIS)
        z = x[n_coef:]
        potential = QuadraticPotential(nodes, coefficients, centre, scale)
        worst = np.full(n_sub, -np.inf)
        added = 0
        for s in sets:
            for key in ("a", "b"):
                r, u = _residuals(potential, s, piece, s.lam[key], speed)
                np.maximum.at(worst, s.k, r)
                excess = r - z[s.k]
                hit = excess > tol * c_max
                if not hit.any():
                    continue
                # The worst few per sub-interval.
                idx = np.nonzero(hit)[0]
                order = idx[np.lexsort((-excess[idx], s.k[idx]))]
                ks = s.k[order]
                rank = np.arange(order.size) - np.searchsorted(ks, ks, side="left")
                pick = order[rank < CUTS_PER_ROUND]
                add_cuts(s, pick, key, u[pick])
                added += pick.size
        sampled = float(cost[:n_coef] @ x[:n_coef] + (t_b - t_a) @ worst)
        now = time.perf_counter()
        last_iteration, iteration_started = now - iteration_started, now
        if (not added or (deadline is not None and now + last_iteration > deadline)
                or (stop is not None and stop.is_set())):
            break
    return PotentialFit(QuadraticPotential(nodes, coefficients, centre, scale), lp_value,
                        sampled, iterations, lp.n_rows, time.perf_counter() - started)


class _CutLP:
    """``min cost . x`` s.t. ``A x <= b``, bounds, for rows that arrive in batches.

    With HiGHS's own interface (highspy) the LP is held as its dual,
    ``min b . w + u . p - l . q`` s.t. ``A^T w + p - q = -cost``, ``w, p, q >= 0`` (one
    column per cut, per finite bound): a cut arrives as a column, the basis stays primal
    feasible, and the primal simplex goes on from it; its basis has one row per variable of
    x (hundreds) instead of one per cut (thousands). x is the dual of the equality rows. On
    the fit of T = 12, M = 64 the LPs took 3.4 s this way and 6.8 s as the primal with
    dual simplex. Without highspy, scipy's ``linprog(method="highs")`` solves every LP from
    scratch.
    """

    def __init__(self, cost: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 drop_slack: float = math.inf) -> None:
        self.cost, self.lower, self.upper = cost, lower, upper
        self.drop_slack = drop_slack
        self.n_rows = 0
        self._batches: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._sent = 0
        try:
            import highspy
        except ImportError:  # pragma: no cover - highspy is a dependency
            self._highs = None
            return
        self._inf = highspy.kHighsInf
        self._highs = highspy.Highs()
        self._highs.setOptionValue("output_flag", False)
        self._highs.setOptionValue("presolve", "off")  # keep the basis between solves
        self._highs.setOptionValue("simplex_strategy", 4)  # primal: new columns keep it
        # No scaling: the rows are of similar size, and rescaling at every solve took a
        # third of the fits' time (T = 12, M = 64, as the primal LP: 9.3 -> 6.2 s).
        self._highs.setOptionValue("simplex_scale_strategy", 0)
        n = cost.size
        self._highs.addRows(n, -cost, -cost, 0, np.zeros(n, dtype=np.int32),
                            np.zeros(0, dtype=np.int32), np.zeros(0))
        # The bounds' columns: +1 (x_j <= u_j, cost u_j) and -1 (x_j >= l_j, cost -l_j).
        upper_rows = np.nonzero(np.isfinite(upper))[0]
        lower_rows = np.nonzero(np.isfinite(lower))[0]
        rows = np.r_[upper_rows, lower_rows].astype(np.int32)
        n_bounds = rows.size
        self._highs.addCols(n_bounds, np.r_[upper[upper_rows], -lower[lower_rows]],
                            np.zeros(n_bounds), np.full(n_bounds, self._inf), n_bounds,
                            np.arange(n_bounds, dtype=np.int32), rows,
                            np.r_[np.ones(upper_rows.size), -np.ones(lower_rows.size)])
        self._n_bounds = n_bounds
        self._optimal = highspy.HighsModelStatus.kOptimal
        self._cols = np.zeros((0, 0), dtype=np.int64)  # the held cuts, zero-padded
        self._vals = np.zeros((0, 0))
        self._rhs = np.zeros(0)
        self._age = np.zeros(0, dtype=int)

    def add(self, cols: np.ndarray, vals: np.ndarray, rhs: np.ndarray) -> None:
        """Rows ``sum_j vals[r, j] x[cols[r, j]] <= rhs[r]`` (equal-length rows)."""
        self._batches.append((cols, vals, rhs))
        self.n_rows += rhs.size

    def _hold(self, cols: np.ndarray, vals: np.ndarray, rhs: np.ndarray) -> None:
        # The cuts' rows as HiGHS holds them (zero-padded to one width), for their slacks.
        width = max(self._cols.shape[1], cols.shape[1])

        def pad(a: np.ndarray) -> np.ndarray:
            return np.pad(a, ((0, 0), (0, width - a.shape[1])))

        self._cols = np.concatenate([pad(self._cols), pad(cols)])
        self._vals = np.concatenate([pad(self._vals), pad(vals)])
        self._rhs = np.concatenate([self._rhs, rhs])
        self._age = np.concatenate([self._age, np.zeros(rhs.size, dtype=int)])

    def solve(self) -> tuple[np.ndarray, float] | None:
        """The optimum ``(x, value)`` over all rows added so far (None: no optimum)."""
        if self._highs is None:
            return self._solve_scipy()
        for cols, vals, rhs in self._batches[self._sent:]:
            n, width = cols.shape
            self._highs.addCols(n, rhs, np.zeros(n), np.full(n, self._inf), n * width,
                                (np.arange(n) * width).astype(np.int32),
                                cols.ravel().astype(np.int32), vals.ravel())
            self._hold(cols, vals, rhs)
        self._sent = len(self._batches)
        self._highs.run()
        if self._highs.getModelStatus() != self._optimal:
            return None
        # HiGHS's duals: reduced cost = cost - A^T y; a cut's column has b_i - a_i . y >= 0,
        # i.e. y is x (feasible for every held cut).
        x = np.asarray(self._highs.getSolution().row_dual, dtype=float)
        # Cuts slack for DROP_AFTER solves in a row leave the model (Kelley's method keeps
        # every cut; the simplex's pricing costs in proportion to the cuts it holds).
        slack = self._rhs - np.einsum("rw,rw->r", x[self._cols], self._vals)
        self._age = np.where(slack > self.drop_slack, self._age + 1, 0)
        old = np.nonzero(self._age >= DROP_AFTER)[0]
        if old.size:
            self._highs.deleteCols(old.size, (self._n_bounds + old).astype(np.int32))
            keep = self._age < DROP_AFTER
            self._cols, self._vals = self._cols[keep], self._vals[keep]
            self._rhs, self._age = self._rhs[keep], self._age[keep]
        return x, float(self.cost @ x)

    def _solve_scipy(self) -> tuple[np.ndarray, float] | None:  # pragma: no cover
        from scipy.optimize import linprog
        from scipy.sparse import csr_matrix

        cols = np.concatenate([c.ravel() for c, _, _ in self._batches])
        vals = np.concatenate([v.ravel() for _, v, _ in self._batches])
        widths = np.concatenate([np.full(c.shape[0], c.shape[1]) for c, _, _ in self._batches])
        starts = np.r_[0, np.cumsum(widths)]
        matrix = csr_matrix((vals, cols, starts), shape=(self.n_rows, self.cost.size))
        bounds = [(None if not np.isfinite(lo) else lo, None if not np.isfinite(hi) else hi)
                  for lo, hi in zip(self.lower, self.upper, strict=True)]
        res = linprog(self.cost, A_ub=matrix,
                      b_ub=np.concatenate([b for _, _, b in self._batches]), bounds=bounds,
                      method="highs")
        if res.status != 0 or res.x is None:
            return None
        return res.x, float(res.fun)


def _residuals(potential: QuadraticPotential, s: _Samples, piece: np.ndarray,
               lam: np.ndarray, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """The residual at each sample pair at one end of its window, and grad phi's direction."""
    coef = potential.coefficients
    m = piece[s.k]
    width = potential.nodes[m + 1] - potential.nodes[m]
    rate = (coef[m + 1] - coef[m]) / width[:, None]
    lk = lam[:, None]
    at = (1 - lk) * coef[m] + lk * coef[m + 1]
    grad = np.einsum("nj,nji->ni", at, s.g[s.point])
    norm = np.hypot(grad[:, 0], grad[:, 1])
    r = s.c[s.point] + np.einsum("nj,nj->n", rate, s.f[s.point]) + speed * norm
    u = np.where(norm[:, None] > 0, grad / np.maximum(norm, 1e-300)[:, None], [1.0, 0.0])
    return r, u




@dataclass(frozen=True)
class PotentialRun:
    """The best bound of :func:`potential_upper_bound` and how it was found.

    Attributes
    ----------
    bound : PotentialBound or None
        The tightest rigorous bound (None: no time for one).
    fits : tuple of PotentialFit
        Every LP solved, in order.
    values : tuple of float
        The rigorous bound after each fit.
    time_s : float
    """

    bound: PotentialBound | None
    fits: tuple[PotentialFit, ...]
    values: tuple[float, ...]
    time_s: float

    @property
    def value(self) -> float:
        """The bound's value (inf: none)."""
        return math.inf if self.bound is None else self.bound.value


def potential_upper_bound(scenario: Scenario, *, time_limit: float = 10.0,
                          n_intervals: int = 64, per_interval: int = 2,
                          bound_per_interval: int = 8, slots: int = 2,
                          grid_points: int = 10_000, per_arc: int = 32, refits: int = 3,
                          refine_rounds: int = 12, max_boxes: int = 400_000,
                          weights: np.ndarray | None = None,
                          ceiling: float | Callable[[], float | None] | None = None,
                          workers: int | None = None, stop: Stop | None = None,
                          enough: Callable[[float], bool] | None = None,
                          give_up: Callable[[float], bool] | None = None) -> PotentialRun:
    """Fit a potential, bound it rigorously, and refit with the points that set the bound.

    Each refit adds, per time slot, the centre of the box that set the slot's value and the
    best witness point as samples (where the last potential was weakest), so the next LP
    sees them. Stops after ``refits`` refits or when the next would not end in time (as
    long as the last took); the LP and the refine rounds stop where the next would end
    past the limit.

    Parameters
    ----------
    scenario : Scenario
    time_limit : float
        Seconds.
    n_intervals, per_interval : int
        Coefficient intervals and the LP's sub-intervals in each.
    bound_per_interval, slots : int
        The rigorous bound's sub-intervals in each coefficient interval (a box is bounded
        once per sub-interval: finer than the LP's, since the bound's slack in time is
        the LP's only through the sub-interval ends), and time slots in each.
    grid_points : int
        The LP's grid samples.
    per_arc : int
        The LP's samples on each lens arc of each sub-interval.
    refits : int
    refine_rounds, max_boxes : int
        At most this many refine rounds of each rigorous bound, and no round that could
        bring its live boxes above ``max_boxes``.
    weights : ndarray, optional
        Non-negative rate weights (default the scenario's).
    ceiling : float or callable, optional
        A bound already known (or a function giving the best one so far, asked after each
        fit and each refine round): a fit whose sampled value (at most its rigorous bound)
        is above it is not bounded rigorously, or no longer, and no refit follows (the same
        samples give the same fit; a fit cut short by the time can be poor).
    workers : int, optional
        Threads of the rigorous bound (:func:`~uavap.analysis.potential.potential_bound`).
    stop : threading.Event, optional
        Once set, no further LP, refine round or refit is started (the best bound so far
        is returned).
    enough : callable, optional
        ``enough(value)`` true: a bound this low is good enough (it meets a tolerance);
        no further refine round or refit is started once it is reached.
    give_up : callable, optional
        ``give_up(value)`` true for a finished bound (all its refine rounds): not worth a
        refit (say, far above a bound found otherwise).

    Returns
    -------
    PotentialRun
    """
    started = time.perf_counter()
    deadline = started + time_limit
    if weights is not None:
        scenario = scenario.with_weights([float(w) for w in weights])
    fits: list[PotentialFit] = []
    values: list[float] = []
    best: PotentialBound | None = None
    extra: list[tuple[np.ndarray, np.ndarray]] = []
    last_pass = 0.0
    lp_ends = sub_intervals(np.linspace(0.0, scenario.horizon, n_intervals + 1),
                            per_interval)[1]
    n_lp = lp_ends.size
    for _ in range(refits + 1):
        pass_started = time.perf_counter()
        if pass_started + 1.5 * last_pass >= deadline:  # a refit that would not end in time
            break
        if stop is not None and stop.is_set():
            break
        fit = fit_potential(scenario, n_intervals=n_intervals, per_interval=per_interval,
                            grid_points=grid_points, per_arc=per_arc, extra_points=extra,
                            tol=1e-4, deadline=pass_started + 0.6 * (deadline - pass_started),
                            stop=stop)
        fits.append(fit)
        if stop is not None and stop.is_set():  # a fit cut short: not worth its bound
            break

        def beaten(sampled: float = fit.sampled_value) -> bool:
            # No bound of this fit falls below its sampled value: above a bound known (or
            # found otherwise since), its rounds and refits would be for nothing.
            known = ceiling() if callable(ceiling) else ceiling
            return known is not None and sampled > known

        def settled(value: float) -> bool:
            return (enough is not None and enough(value)) or beaten()

        if beaten():
            values.append(math.inf)
            break

        bound = potential_bound(scenario, fit.potential, per_interval=bound_per_interval,
                                slots=slots, deadline=deadline, workers=workers, stop=stop,
                                enough=settled, refine_rounds=refine_rounds,
                                max_boxes=max_boxes)
        values.append(bound.value)
        if best is None or bound.value < best.value:
            best = bound
        # Each slot's points go to the LP's sub-interval holding the slot.
        ks = np.minimum(np.searchsorted(lp_ends, (bound.t_a + bound.t_b) / 2.0), n_lp - 1)
        extra += [(bound.setters, ks), (bound.witness, ks)]
        last_pass = time.perf_counter() - pass_started
        if enough is not None and math.isfinite(best.value) and enough(best.value):
            break
        if (give_up is not None and give_up(bound.value)) or beaten():
            break
    return PotentialRun(best, tuple(fits), tuple(values), time.perf_counter() - started)


def stretch(scenario: Scenario) -> float:
    """T over the direct flight's time (inf when the start is the end): 1 is the thinnest lens."""
    direct = float(np.linalg.norm(np.asarray(scenario.end) - np.asarray(scenario.start)))
    return math.inf if direct <= 0 else scenario.horizon * scenario.uav.max_speed / direct


#: The default solve's potential (fixed work, one thread, no time limit: deterministic):
#: on the thin lenses where it runs, about 1 s on one core. Measured with these options
#: (default solve's gap -> with the potential): the default scenario at T = 12 3.13 ->
#: 0.98 %, quality.py's case 8 (1.11 T_min, 33 users) 11.67 -> 2.00 %, case 13 0.54 ->
#: 0.19 %, case 24 (1.26 T_min) 8.13 -> 3.47 %; M = 16 with 2,500 grid points took half the
#: time for 1.48, 2.47, 0.31, 4.24 %.
QUICK_BOX_USERS = 2_000_000
QUICK_OPTIONS: dict[str, int] = {"n_intervals": 24, "per_interval": 2, "grid_points": 4000,
                                 "per_arc": 16, "bound_per_interval": 4, "slots": 2,
                                 "refits": 0, "refine_rounds": 3}


def quick_potential_bound(scenario: Scenario, weights: np.ndarray | None = None
                          ) -> PotentialRun:
    """:func:`potential_upper_bound` with :data:`QUICK_OPTIONS`: fixed work, one thread.

    The boxes are capped at :data:`QUICK_BOX_USERS` over the users (at least 10,000): the
    work per box grows with them (200 users at T = 1.0001 T_min took 16 s and 1.5 GB
    without a cap).
    """
    cap = max(10_000, QUICK_BOX_USERS // max(scenario.n_users, 1))
    return potential_upper_bound(scenario, time_limit=math.inf, weights=weights, workers=1,
                                 max_boxes=cap, **QUICK_OPTIONS)


__all__ = ["QUICK_OPTIONS", "PotentialFit", "PotentialRun", "fit_potential",
           "potential_upper_bound", "quick_potential_bound", "stretch"]
