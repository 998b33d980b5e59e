"""The potential bound: rigorous for any potential, and tighter than the lens where it fits."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from catalogue import default_t
from uavap import Channel, Scenario, Uav, User, solve
from uavap.analysis import potential
from uavap.analysis.lens import upper_bound
from uavap.analysis.potential import (
    N_BASIS,
    QuadraticPotential,
    frame,
    potential_bound,
    residual,
    sub_intervals,
)
from uavap.analysis.potential_fit import fit_potential, potential_upper_bound
from uavap.analysis.zonecells import boxes_blocked
from uavap.errors import ValidationError
from uavap.model.scenario import Scenario as ScenarioType


def _random_potential(scenario: ScenarioType, rng: np.random.Generator, n: int, size: float
                      ) -> QuadraticPotential:
    centre, scale = frame(scenario)
    nodes = np.linspace(0.0, scenario.horizon, n + 1)
    return QuadraticPotential(nodes, rng.normal(0.0, size, (n + 1, N_BASIS)), centre, scale)


@st.composite
def scenarios(draw):
    k = draw(st.integers(1, 4))
    width = draw(st.floats(2.0, 8.0))
    users = [User((draw(st.floats(0, width)), draw(st.floats(0, width))),
                  weight=draw(st.floats(0.1, 2.0)), power=draw(st.floats(0.2, 5.0)))
             for _ in range(k)]
    start = (draw(st.floats(0, width)), draw(st.floats(0, width)))
    end = (draw(st.floats(0, width)), draw(st.floats(0, width)))
    speed = draw(st.floats(0.5, 2.0))
    distance = float(np.hypot(end[0] - start[0], end[1] - start[1]))
    horizon = max(distance / speed, 0.5) * draw(st.floats(1.02, 2.0))
    return Scenario(users, Channel(1.0, draw(st.floats(2.0, 4.0))),
                    Uav(start, end, draw(st.floats(0.5, 2.0)), speed), horizon)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), st.integers(0, 2**32 - 1), st.sampled_from([0.0, 0.3, 3.0]))
def test_any_potential_bounds_the_best_plan(scenario, seed, size) -> None:
    # Rigorous for every phi: random coefficients (small, large) never go below the
    # answer of a careful solve, nor does the fitted one.
    best = solve(scenario, method="nlp", options={"n_intervals": 60}).throughput
    rng = np.random.default_rng(seed)
    pot = _random_potential(scenario, rng, 4, size * max(best, 1e-3))
    bound = potential_bound(scenario, pot, per_interval=2, slots=4, refine_rounds=3,
                            target_boxes=800)
    assert bound.value >= best * (1 - 1e-9)
    assert bound.lower <= bound.value
    fitted = fit_potential(scenario, n_intervals=6, per_interval=2, grid_points=300,
                           max_iterations=15).potential
    assert potential_bound(scenario, fitted, per_interval=2, slots=4, refine_rounds=4,
                           target_boxes=800).value >= best * (1 - 1e-9)


def test_zero_potential_is_a_lens_bound() -> None:
    # phi = 0: the residual is C, the bound a lens bound: above the exact lens integral
    # (8.849 at T = 12, sampled densely) and close to the lens module's own bound.
    sc = default_t(12.0)
    zero = potential_bound(sc, QuadraticPotential.zero(sc, 16), per_interval=4, slots=8)
    assert zero.boundary == 0.0
    assert 8.849 <= zero.value <= upper_bound(sc).value * 1.01
    assert zero.lower <= zero.value


def test_the_residual_is_the_identity_along_a_plan() -> None:
    # d/dt phi(s(t), t) = phi_t + grad phi . s' <= phi_t + V |grad phi| at speed <= V:
    # integrating C + phi_t + V |grad phi| along any feasible plan, plus phi(s0,0) -
    # phi(sT,T), gives at least the plan's throughput.
    sc = default_t(12.0)
    plan = solve(sc, method="nlp", options={"n_intervals": 120})
    rng = np.random.default_rng(3)
    pot = _random_potential(sc, rng, 8, 2.0)
    times = np.linspace(0.0, sc.horizon, 24001)
    mid = (times[1:] + times[:-1]) / 2
    points = plan.trajectory.sample(mid)
    piece = np.minimum(np.searchsorted(pot.nodes, mid, side="right") - 1, pot.nodes.size - 2)
    r = residual(sc, pot, points, mid, piece)
    boundary = float(pot.value(sc.start[None], 0.0)[0] - pot.value(sc.end[None], sc.horizon)[0])
    assert boundary <= pot.boundary_term(sc) <= boundary + 1e-7  # rounded up
    along = boundary + float(np.sum(r) * (times[1] - times[0]))
    assert along >= plan.throughput - 1e-3
    assert potential_bound(sc, pot, per_interval=2, slots=4, refine_rounds=4).value >= along - 1e-3


def test_the_fitted_potential_beats_the_lens_on_a_thin_lens() -> None:
    # T = 12 on the default scenario (1.06 times the direct flight): the lens bound is
    # 2.6 % above the answer (8.620); a fitted potential's rigorous bound is well below it
    # (fixed work, no time limit: 8.689 when measured, the LP's own value 8.670).
    sc = default_t(12.0)
    fit = fit_potential(sc, n_intervals=16, per_interval=4)
    assert 8.620 <= fit.sampled_value <= 8.69
    assert fit.lp_value <= fit.sampled_value + 1e-6
    bound = potential_bound(sc, fit.potential, per_interval=4, slots=8, refine_rounds=6)
    assert 8.620 <= bound.lower <= bound.value < 8.72

def test_the_bound_does_not_depend_on_the_threads(monkeypatch) -> None:
    # Many chunks (small ones), bounded on three threads or one: the same bound, bit for
    # bit, with 12 users (BLAS's blocking shows from 8 users on).
    rng = np.random.default_rng(12)
    users = [User(tuple(rng.uniform(0.0, 10.0, 2)), weight=float(rng.uniform(0.2, 1.0)))
             for _ in range(12)]
    sc = Scenario(users, Channel(1.0, 2.5), Uav((0.0, 1.0), (10.0, 8.0), 1.0, 1.0), 18.0)
    monkeypatch.setattr(potential, "CHUNK_PAIRS", 3000)
    pot = _random_potential(sc, np.random.default_rng(5), 4, 3.0)
    chunked = potential_bound(sc, pot, per_interval=4, slots=2, refine_rounds=4, workers=3)
    alone = potential_bound(sc, pot, per_interval=4, slots=2, refine_rounds=4, workers=1)
    assert chunked.boxes > 5000  # tens of chunks in the last round
    for name in ("value", "lower", "boxes", "rounds"):
        assert getattr(chunked, name) == getattr(alone, name)
    for name in ("per_interval", "witness", "setters"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(alone, name))


def _lens_samples(scenario: ScenarioType, t: float, n_grid: int = 50,
                  n_arc: int = 160) -> np.ndarray:
    """A grid over L(t) (minus zones), both of its arcs, the start and the end."""
    speed, horizon = scenario.uav.max_speed, scenario.horizon
    s, e = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
    ra, rb = speed * t, speed * (horizon - t)
    lo, hi = np.maximum(s - ra, e - rb), np.minimum(s + ra, e + rb)
    if np.any(lo > hi):
        return np.zeros((0, 2))
    grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], n_grid),
                                np.linspace(lo[1], hi[1], n_grid), indexing="ij"), -1)
    angles = np.linspace(0, 2 * np.pi, n_arc, endpoint=False)
    unit = np.stack([np.cos(angles), np.sin(angles)], 1)
    points = np.concatenate([grid.reshape(-1, 2), s + ra * (1 - 1e-12) * unit,
                             e + rb * (1 - 1e-12) * unit, s[None], e[None]])
    inside = (np.linalg.norm(points - s, axis=1) <= ra) & (
        np.linalg.norm(points - e, axis=1) <= rb)
    points = points[inside]
    return points[~boxes_blocked(scenario, points, points)] if points.size else points


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), st.integers(0, 2**32 - 1), st.sampled_from([0.3, 3.0, 30.0]),
       st.booleans())
def test_every_slot_bounds_the_residual_it_covers(scenario, seed, size, zoned) -> None:
    # The relaxation itself, not just one plan: each time slot's value is >= r at every
    # sampled feasible (x, t) of the slot (a grid over the lens, its arcs, start, end),
    # for random potentials, with and without a no-fly zone.
    if zoned:
        s, e = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
        centre = (s + e) / 2 + 0.3
        radius = 0.4 * float(min(np.linalg.norm(centre - s), np.linalg.norm(centre - e)))
        try:
            scenario = ScenarioType.from_dict({**scenario.to_dict(), "constraints": [
                {"kind": "no_fly_zone", "circle": {"center": centre.tolist(),
                                                   "radius": radius}}]})
        except ValidationError:
            return
    pot = _random_potential(scenario, np.random.default_rng(seed), 3, size)
    slots = 3
    bound = potential_bound(scenario, pot, per_interval=2, slots=slots, refine_rounds=4,
                            target_boxes=400)
    for i in range(bound.t_a.size):
        for t in np.linspace(bound.t_a[i], bound.t_b[i], 5):
            points = _lens_samples(scenario, t)
            if not points.size:
                continue
            r = residual(scenario, pot, points, np.full(len(points), t),
                         np.full(len(points), i // (2 * slots)))
            assert r.max() <= bound.per_interval[i] + 1e-9 * max(1.0, abs(r.max()))


def test_potential_nodes_must_span_the_horizon() -> None:
    # A potential on [0, 6] of a 12-long horizon would integrate half of it (a value
    # below the plan's): refused.
    sc = default_t(12.0)
    centre, scale = frame(sc)
    for nodes in (np.linspace(0, 6, 5), np.linspace(3, 12, 5)):
        pot = QuadraticPotential(nodes, np.zeros((5, N_BASIS)), centre, scale)
        with pytest.raises(ValueError, match="nodes"):
            potential_bound(sc, pot)


def test_a_lens_of_no_width_is_bounded_without_blowing_up() -> None:
    # T = T_min: the ellipse is a segment; the box tiling and the LP's grid stay small.
    sc = default_t(12.0)
    sc = sc.with_horizon(sc.min_horizon * (1 + 1e-9))
    best = solve(sc, method="straight").throughput
    run = potential_upper_bound(sc, time_limit=3.0, n_intervals=8, per_interval=2, slots=4)
    assert run.value >= best * (1 - 1e-9)
    result = solve(sc, certify=0.002, time_limit=6.0)
    assert result.upper_bound >= result.throughput


def test_a_segment_lens_without_witnesses_has_an_infinite_lower_sum() -> None:
    # T exactly T_min (found by hypothesis): no box centre or arc point lies on the segment
    # at some slots, so they have no witness; their lower sum is -inf (it was nan).
    sc = Scenario([User((0.0, 0.0))], Channel(1.0, 2.0), Uav((0.0, 0.0), (1.0, 2.5), 1.0, 1.0),
                  math.hypot(1.0, 2.5))
    bound = potential_bound(sc, QuadraticPotential.zero(sc, 4), per_interval=2, slots=4,
                            refine_rounds=3, target_boxes=800)
    assert not math.isnan(bound.lower) and bound.lower <= bound.value
    assert bound.value >= solve(sc, method="straight").throughput * (1 - 1e-9)


def test_a_zone_only_removes_boxes() -> None:
    # The same potential bounds the zoned scenario no higher than the open one.
    sc = default_t(12.0)
    zoned = ScenarioType.from_dict({
        **sc.to_dict(),
        "constraints": [{"kind": "no_fly_zone", "circle": {"center": [2.0, 3.5], "radius": 0.8}}]})
    pot = fit_potential(sc, n_intervals=8, per_interval=2, grid_points=400).potential
    open_bound = potential_bound(sc, pot, per_interval=2, slots=4, refine_rounds=5)
    zoned_bound = potential_bound(zoned, pot, per_interval=2, slots=4, refine_rounds=5)
    assert zoned_bound.value <= open_bound.value + 1e-9
    best = solve(zoned, method="nlp", options={"n_intervals": 120}).throughput
    assert zoned_bound.value >= best


def test_sub_intervals_share_their_edges() -> None:
    nodes = np.array([0.0, 0.7, 2.0, 3.1])
    t_a, t_b, piece = sub_intervals(nodes, 3)
    assert t_a[0] == 0.0 and t_b[-1] == 3.1
    assert np.array_equal(t_a[1:], t_b[:-1])
    assert np.array_equal(piece, np.repeat([0, 1, 2], 3))
    assert set(nodes[:-1]) <= set(t_a)


@pytest.mark.parametrize("bad", [
    {"nodes": [0.0]}, {"nodes": [0.0, 0.0]}, {"coefficients": np.zeros((2, 4))},
    {"coefficients": np.full((2, 5), math.nan)}, {"scale": 0.0}])
def test_bad_potentials_are_refused(bad) -> None:
    args = {"nodes": [0.0, 1.0], "coefficients": np.zeros((2, 5)), "centre": [0.0, 0.0],
            "scale": 1.0, **bad}
    with pytest.raises(ValueError):
        QuadraticPotential(**args)


def test_certify_uses_the_potential_on_a_short_horizon() -> None:
    sc = default_t(12.0)
    result = solve(sc, certify=0.002, time_limit=10.0)
    record = result.stats["certify"]
    assert "potential" in record
    assert record["potential"]["value"] >= result.throughput
    assert result.upper_bound <= record["potential"]["value"] + 1e-12
    assert result.upper_bound >= result.throughput
    assert record["time_s"] <= 10.0 * 1.15  # the limit holds (up to one NLP re-start)


def test_the_default_solve_fits_a_potential_on_a_thin_lens() -> None:
    from uavap.solvers.lattice import default_potential

    result = solve(default_t(12.0))  # 1.06 T_min
    bound = result.stats["bound"]
    assert bound["method"] == "potential" and result.upper_bound == bound["potential"]
    assert result.throughput <= result.upper_bound < bound["lens"]
    assert result.gap < 0.0125  # 0.98 % when measured; the lattice's was 2.73 %
    # Its gap (below ADAPTIVE_GAP) spares the adaptive lattice.
    assert "adaptive" not in bound
    # Fixed work, no clock: the same bound again.
    assert default_potential(result.scenario).value == result.upper_bound
    assert "potential" not in solve(default_t(24.0)).stats["bound"]  # 2.1 T_min


def test_a_zone_away_from_the_plan_keeps_the_default_potential() -> None:
    # With zones auto solves without them first; the front door's bound then removes the
    # zone's boxes: a zone the plan never comes near leaves the bound as it was.
    sc = default_t(12.0)
    zoned = ScenarioType.from_dict({**sc.to_dict(), "constraints": [
        {"kind": "no_fly_zone", "circle": {"center": [4.0, 4.0], "radius": 0.3}}]})
    plain, with_zone = solve(sc), solve(zoned)
    assert with_zone.stats["bound"]["method"] == "potential"
    assert with_zone.upper_bound == plain.upper_bound
    assert with_zone.throughput <= with_zone.upper_bound


def test_without_a_coarse_plan_the_default_solve_still_has_its_lattice(monkeypatch) -> None:
    # No seed: auto computes no lattice of its own; the front door's lattice is still
    # there beside the potential, and the smaller bound is attached.
    import uavap.solvers.auto.solver as auto

    monkeypatch.setattr(auto, "_seeds", lambda *args, **kwargs: [])
    result = solve(default_t(12.0))
    bound = result.stats["bound"]
    assert "lattice" in bound and "potential" in bound
    assert result.upper_bound == bound["value"] == min(bound["lattice"], bound["potential"],
                                                       bound["lens"])
    assert result.upper_bound >= result.throughput


def test_certify_runs_the_potential_beside_the_lattice(monkeypatch) -> None:
    # T = 1.5 T_min: the potential on a thread of its own while the lattice runs; both
    # bounds are recorded and the tighter one is attached (in 8 s, not the 15 s certify
    # asks before it tries: fixed work is not the point here).
    from uavap.solvers import certify

    monkeypatch.setattr(certify, "POTENTIAL_BESIDE_MIN_TIME", 4.0)
    base = default_t(12.0)
    direct = float(np.linalg.norm(np.subtract(base.end, base.start))) / base.uav.max_speed
    sc = default_t(1.5 * direct)
    result = solve(sc, certify=1e-4, time_limit=8.0)  # not met: both run to the end
    record = result.stats["certify"]
    assert "potential" in record and record.get("schedules")
    assert result.upper_bound >= result.throughput
    assert result.upper_bound <= record["potential"]["value"] + 1e-12
    assert all(s["value"] >= result.upper_bound - 1e-12 for s in record["schedules"])
    assert record["time_s"] <= 8.0 * 1.15


def test_the_potential_thread_ends_when_certify_fails(monkeypatch) -> None:
    import threading

    from uavap.solvers import certify

    def broken(*args, **kwargs):
        raise RuntimeError("lattice failed")

    monkeypatch.setattr(certify, "POTENTIAL_BESIDE_MIN_TIME", 4.0)
    monkeypatch.setattr(certify, "objective_lattice_bound", broken)
    base = default_t(12.0)
    direct = float(np.linalg.norm(np.subtract(base.end, base.start))) / base.uav.max_speed
    with pytest.raises(RuntimeError, match="lattice failed"):
        solve(default_t(1.5 * direct), certify=1e-4, time_limit=8.0)
    assert not any(t.name == "uavap-certify-potential" for t in threading.enumerate())


def test_a_set_stop_ends_the_bounds_at_once() -> None:
    import threading

    from uavap.analysis.cellbound import relaxed_lattice_bound

    stop = threading.Event()
    stop.set()
    sc = default_t(12.0)
    run = potential_upper_bound(sc, time_limit=30.0, stop=stop)
    assert run.fits == () and run.value == math.inf
    lattice = relaxed_lattice_bound(sc, threshold=8.6, stop=stop)
    assert not lattice.levels and lattice.value == math.inf
    # A bound that is good enough ends the refinement after the first round.
    enough = potential_bound(sc, QuadraticPotential.zero(sc), per_interval=2, slots=2,
                             refine_rounds=6, enough=lambda value: True)
    assert enough.rounds == 0 and math.isfinite(enough.value)
    # Unset, the same calls do their work.
    lattice = relaxed_lattice_bound(sc, threshold=8.6, max_levels=2)
    assert lattice.levels and 8.6 <= lattice.value < math.inf


def test_the_cut_lp_agrees_with_linprog(monkeypatch) -> None:
    # The incremental HiGHS model and scipy's linprog (the fallback) reach the same optimum
    # after every batch of rows.
    from uavap.analysis import potential_fit

    rng = np.random.default_rng(7)
    n = 6
    cost = rng.normal(size=n)
    lower, upper = np.full(n, -5.0), np.full(n, 5.0)
    batches = [(np.tile(np.arange(n), (4, 1)), rng.normal(size=(4, n)),
                rng.uniform(0.5, 2.0, 4)) for _ in range(8)]
    fast = potential_fit._CutLP(cost, lower, upper, drop_slack=0.05)
    with monkeypatch.context() as patch:
        patch.setitem(sys.modules, "highspy", None)  # the import fails
        slow = potential_fit._CutLP(cost, lower, upper)
    assert slow._highs is None and fast._highs is not None
    for cols, vals, rhs in batches:
        fast.add(cols, vals, rhs)
        slow.add(cols, vals, rhs)
        (x_fast, v_fast), (_, v_slow) = fast.solve(), slow.solve()
        # Dropping slack rows may only lower the value (Kelley's LP is a relaxation); the
        # rows HiGHS still holds are the ones the class thinks it holds.
        assert v_fast <= v_slow + 1e-7
        held = np.asarray(fast._highs.getLp().col_cost_)[fast._n_bounds:]
        assert np.array_equal(held, fast._rhs)
        assert np.all(vals @ x_fast <= rhs + 1e-7)
    assert fast._rhs.size < fast.n_rows  # some rows were dropped


def test_a_potential_that_gives_up_frees_its_core_for_the_lattice(monkeypatch) -> None:
    # T = 1.5 T_min: the potential runs beside the lattice. A stand-in that ends after
    # 1.5 s (as one that gives up would) must be handed the rules (a live ceiling: the
    # lattice's bound so far, and give_up), and the lattice's later levels ask for, and
    # get, every core.
    import time

    from uavap.analysis.potential_fit import PotentialRun
    from uavap.solvers import certify
    from uavap.util import default_threads

    monkeypatch.setattr(certify, "POTENTIAL_BESIDE_MIN_TIME", 4.0)
    handed = {}

    def stand_in(scenario, *, ceiling, give_up, **kwargs):
        time.sleep(1.5)
        handed.update(ceiling=ceiling(), far=give_up(1e9), near=give_up(-1e9))
        return PotentialRun(None, (), (math.inf,), 1.5)

    asked: list[int] = []
    original = certify.objective_lattice_bound

    def spy(*args, workers, **kwargs):
        def recorded() -> int:
            asked.append(workers())
            return asked[-1]
        return original(*args, workers=recorded, **kwargs)

    monkeypatch.setattr(certify, "potential_upper_bound", stand_in)
    monkeypatch.setattr(certify, "objective_lattice_bound", spy)
    base = default_t(12.0)
    direct = float(np.linalg.norm(np.subtract(base.end, base.start))) / base.uav.max_speed
    result = solve(default_t(1.5 * direct), certify=1e-4, time_limit=8.0)
    lattice_value = min(s["value"] for s in result.stats["certify"]["schedules"])
    assert handed["ceiling"] >= lattice_value  # the best bound when it was asked
    assert handed["far"] and not handed["near"]  # far behind the lattice: give up
    assert asked and asked[0] == 1  # beside the potential: one thread
    if default_threads() > 1:
        assert asked[-1] == default_threads()
    assert result.upper_bound >= result.throughput


def test_the_potential_stops_when_beaten_or_giving_up() -> None:
    """A fit above the ceiling (a live one too) gets no bound and no refit; a bound the
    caller gives up on gets no refit; a ceiling of None changes nothing."""
    sc = default_t(12.0)
    options = {"time_limit": 6.0, "n_intervals": 8, "per_interval": 2, "slots": 4,
               "refits": 2}
    beaten = potential_upper_bound(sc, ceiling=lambda: 0.0, **options)
    assert beaten.values == (math.inf,) and len(beaten.fits) == 1 and beaten.bound is None
    given_up = potential_upper_bound(sc, give_up=lambda value: True, **options)
    assert len(given_up.values) == 1 and math.isfinite(given_up.values[0])
    assert len(given_up.fits) == 1
    free = potential_upper_bound(sc, ceiling=lambda: None, **options)
    assert free.bound is not None and math.isfinite(free.values[0])
    assert free.value >= solve(sc).throughput
