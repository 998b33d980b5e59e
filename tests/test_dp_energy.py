"""The lattice DP with the energy priced: budgets by bisection, bits per joule by Dinkelbach."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavap import solve
from uavap.errors import ValidationError
from uavap.io import load_scenario
from uavap.model.channel import sum_rate
from uavap.model.energy_problems import EnergyBudget
from uavap.model.scenario import Scenario
from uavap.solvers import get_method
from uavap.solvers.dp import DpOptions, build_problem, compiled, path_value
from uavap.solvers.dp.priced import leg_energies, move_energies, path_energy
from uavap.solvers.dp.solver import plan_lattice, run_lattice

ROOT = Path(__file__).resolve().parents[1]
TINY = {"grid_step": 100.0, "stencil": "paper"}  # 6 lattice steps of 4.71 s: 9^6 paths


@pytest.fixture(scope="module")
def tiny() -> Scenario:
    """300 m in 30 s at V = 30 m/s over two users, the Table I rotary wing."""
    return Scenario.from_dict({
        "units": "si", "name": "tiny-energy", "horizon": 30.0,
        "uav": {"start": [0.0, 0.0], "end": [300.0, 0.0], "altitude": 100.0,
                "max_speed": 30.0, "propulsion": {"model": "rotary_wing"}},
        "channel": {"noise_dbm": -110.0, "reference_gain_db": -60.0,
                    "path_loss_exponent": 2.0},
        "users": [{"position": [100.0, 200.0], "power_dbm": 20.0},
                  {"position": [250.0, -150.0], "power_dbm": 20.0}],
    })


@pytest.fixture(scope="module")
def brute(tiny: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(lattice value, energy) of every move sequence that ends at a terminal node."""
    problem = build_problem(tiny, DpOptions(**TINY))
    n = problem.n_steps
    assert n == 6
    moves = problem.stencil.moves
    seqs = np.array(list(itertools.product(range(len(moves)), repeat=n)))
    nodes = np.concatenate([np.zeros((len(seqs), 1, 2), dtype=np.int64),
                            np.cumsum(moves[seqs], axis=1)], axis=1)
    term = problem.terminal_nodes
    match = np.all(nodes[:, -1, None, :] == term[None], axis=2)
    ok = match.any(axis=1)
    nodes, seqs, last = nodes[ok], seqs[ok], match[ok].argmax(axis=1)
    weights = np.array([problem.node_weight(i) for i in range(n)])
    rates = sum_rate(tiny, problem.points(nodes[:, :-1]))
    values = rates @ weights + problem.terminal_values[last]
    energies = move_energies(problem)[seqs].sum(axis=1) + leg_energies(problem)[last]
    # the brute force scores paths as path_value and path_energy do
    for j in (0, len(values) // 2):
        assert values[j] == pytest.approx(path_value(problem, nodes[j]), rel=1e-12)
        assert energies[j] == pytest.approx(path_energy(problem, nodes[j]), rel=1e-12)
    return values, energies


def budgeted(sc: Scenario, joules: float) -> Scenario:
    return replace(sc, constraints=(EnergyBudget(joules),))


def test_priced_dp_between_the_brute_force_optimum_and_its_dual_bound(
        tiny: Scenario, brute: tuple[np.ndarray, np.ndarray]) -> None:
    values, energies = brute
    plain = solve(tiny, "dp", TINY)
    low, high = energies.min(), plain.energy_j
    answers = []
    for share in (0.95, 0.8, 0.6, 0.4, 0.2, 0.05):
        joules = low + share * (high - low)
        result = solve(budgeted(tiny, joules), "dp", TINY)
        assert result.success and result.feasibility.feasible
        assert result.energy_j <= joules  # exact, by the evaluator
        assert result.energy_j == pytest.approx(result.stats["lattice_energy_j"], rel=1e-9)
        optimum = values[energies <= joules].max()
        value = result.stats["lattice_value"]
        assert value <= optimum * (1 + 1e-12)
        assert optimum <= result.stats["dual_bound"] * (1 + 1e-12)
        assert result.stats["duality_gap"] == pytest.approx(
            (result.stats["dual_bound"] - value) / result.stats["dual_bound"])
        answers.append(value)
    assert all(b <= a * (1 + 1e-12) for a, b in itertools.pairwise(answers))
    assert answers[0] > answers[-1]


def test_a_generous_budget_is_the_plain_dp(tiny: Scenario) -> None:
    plain = solve(tiny, "dp", TINY)
    result = solve(budgeted(tiny, plain.energy_j * 1.01), "dp", TINY)
    assert np.array_equal(result.trajectory.waypoints, plain.trajectory.waypoints)
    assert result.objective == plain.objective
    assert result.stats["duality_gap"] == 0.0 and result.stats["energy_price"] == 0.0


def test_a_budget_below_every_lattice_plan_is_reported(tiny: Scenario,
                                                       brute: tuple[np.ndarray, np.ndarray]
                                                       ) -> None:
    _, energies = brute
    result = solve(budgeted(tiny, 0.999 * energies.min()), "dp", TINY)
    assert result.status == "infeasible" and not result.feasibility.feasible
    assert "no lattice plan" in result.message
    assert result.energy_j == pytest.approx(energies.min(), rel=1e-9)


def test_energy_efficiency_by_dinkelbach_is_the_best_ratio(
        tiny: Scenario, brute: tuple[np.ndarray, np.ndarray]) -> None:
    values, energies = brute
    result = solve(tiny.with_objective("energy_efficiency"), "dp", TINY)
    assert result.status == "optimal"
    ratio = result.stats["lattice_value"] / result.stats["lattice_energy_j"]
    assert ratio == pytest.approx((values / energies).max(), rel=1e-12)
    assert result.stats["dual_bound"] >= ratio
    assert result.objective == pytest.approx(
        float(result.per_user_bits @ tiny.weights) / result.energy_j)


def test_budgets_on_the_example_and_refusals() -> None:
    sc = load_scenario(ROOT / "examples" / "scenarios" / "energy-1km.toml")
    options = {"grid_step": 2 * 1414.2 / 60, "stencil": ("disk", 2)}
    free = solve(sc, "dp", options)
    loose, tight = (solve(budgeted(sc, j), "dp", options) for j in (38000.0, 30000.0))
    # on the lattice's own quadrature (the exact values of lattice paths need not order)
    lattice = [r.stats["lattice_value"] for r in (free, loose, tight)]
    assert lattice[0] > lattice[1] > lattice[2]
    for r, joules in ((loose, 38000.0), (tight, 30000.0)):
        assert r.feasibility.feasible and r.energy_j <= joules
        assert r.stats["duality_gap"] < 0.01
    zone = {"kind": "no_fly_zone", "circle": {"center": [800.0, 300.0], "radius": 50.0}}
    zones = Scenario.from_dict({**sc.to_dict(), "constraints": [zone]}).constraints
    zoned = replace(sc, constraints=(EnergyBudget(30000.0), *zones))
    assert "no-fly" in get_method("dp").accepts(zoned)
    both = budgeted(sc, 30000.0).with_objective("energy_efficiency")
    assert "Dinkelbach" in get_method("dp").accepts(both)


def test_priced_kernels_agree(tiny: Scenario) -> None:
    """The compiled kernel's move costs against the plain numpy kernel's."""
    if not compiled.available():
        pytest.skip("numba is not available")
    options = DpOptions(grid_step=25.0, stencil=("disk", 2))
    costs = None
    out = []
    for kernel in ("compiled", "generic"):
        problem, plan = plan_lattice(tiny, options, kernel)
        costs = 0.02 * move_energies(problem)
        priced = replace(problem, terminal_values=problem.terminal_values
                         - 0.02 * leg_energies(problem))
        out.append(run_lattice(priced, plan, options, move_costs=costs))
    assert out[0].value == out[1].value
    assert np.array_equal(out[0].nodes, out[1].nodes)


def test_auto_seeds_budgets_with_the_priced_dp(tiny: Scenario) -> None:
    plain = solve(tiny, "dp", TINY)
    sc = budgeted(tiny, 0.9 * plain.energy_j)
    result = solve(sc, "auto")
    assert "dp" in {c["seed"] for c in result.stats["candidates"]}
    assert result.feasibility.feasible and result.energy_j <= 0.9 * plain.energy_j


def test_a_looser_duality_gap_stops_the_bisection_sooner(tiny: Scenario) -> None:
    # auto's seed takes duality_gap = 1e-3: fewer priced runs, still within the budget
    # and with its gap reported; a gap outside [0, 1) is refused by name.
    plain = solve(tiny, "dp", TINY)
    joules = 0.8 * plain.energy_j
    strict = solve(budgeted(tiny, joules), "dp", TINY)
    loose = solve(budgeted(tiny, joules), "dp", {**TINY, "duality_gap": 0.2})
    assert loose.energy_j <= joules and loose.stats["duality_gap"] <= 0.2
    assert loose.stats["n_priced_runs"] < strict.stats["n_priced_runs"]
    assert loose.stats["lattice_value"] <= strict.stats["dual_bound"] * (1 + 1e-12)
    with pytest.raises(ValidationError, match="duality_gap"):
        DpOptions(duality_gap=1.5)
