"""``auto``: near-global answers, robust to failing seeds."""

from __future__ import annotations

import pytest

from catalogue import case, solve_case
from uavap import solve
from uavap.errors import ValidationError
from uavap.model.evaluation import check_feasibility
from uavap.solvers import DEFAULT_METHOD, auto

# Best known values on the default scenario with N = 10 T (issue 5): tests/catalogue.py.
HORIZONS = (12, 14, 16, 20, 24)


def _reference(horizon: int) -> str:
    return f"default-T{horizon}-auto-N{10 * horizon}"


def test_auto_is_the_default_method():
    assert DEFAULT_METHOD == "auto"


@pytest.mark.parametrize("horizon", HORIZONS)
def test_auto_reaches_the_best_known_values(default_scenario, horizon):
    reference = case(_reference(horizon))
    scenario = default_scenario.with_horizon(float(horizon))
    assert reference.scenario() == scenario
    assert dict(reference.options) == {"n_intervals": 10 * horizon}
    result = solve_case(reference.name)  # solve(scenario, "auto", options), shared
    assert result.success and check_feasibility(scenario, result.trajectory).feasible
    assert result.throughput >= reference.lower
    assert result.throughput <= result.upper_bound
    straight = solve(scenario, "nlp", {"n_intervals": 10 * horizon, "init": "straight"})
    assert result.throughput >= straight.throughput * (1 - 1e-9)
    # It beats (or equals) every seed it polished.
    polished = [c["coarse_throughput"] for c in result.stats["candidates"]
                if "coarse_throughput" in c]
    assert len(polished) >= 3
    assert result.throughput >= max(polished) * (1 - 1e-6)
    assert result.stats["winner"] in {c["seed"] for c in result.stats["candidates"]}


def test_straight_start_is_stuck_where_auto_is_not(default_scenario):
    # The reason auto exists: at T = 14 the straight-start NLP stays on the poor side.
    scenario = default_scenario.with_horizon(14.0)
    straight = solve(scenario, "nlp", {"n_intervals": 140, "init": "straight"})
    best = solve(scenario, "auto", {"n_intervals": 140})
    assert best.throughput > 1.1 * straight.throughput


def test_a_failing_seed_is_skipped_not_fatal(default_scenario, monkeypatch):
    def broken(*_args, **_kwargs):
        raise RuntimeError("lattice exploded")

    monkeypatch.setattr(auto.seeds, "_dp_seed", broken)
    result = solve(default_scenario.with_horizon(16.0), "auto", {"n_intervals": 80})
    assert result.success
    failed = [c for c in result.stats["candidates"] if c["seed"] == "dp"]
    assert failed and "lattice exploded" in failed[0]["error"]


def test_random_seeds_are_reproducible(default_scenario):
    options = {"n_intervals": 60, "n_random": 3, "seed": 7, "dp": False}
    scenario = default_scenario.with_horizon(14.0)
    first, second = solve(scenario, "auto", options), solve(scenario, "auto", options)
    assert [c["seed"] for c in first.stats["candidates"]][-3:] == ["random0", "random1", "random2"]
    assert first.throughput == second.throughput


def test_one_user_auto_hovers_above_the_user(one_user):
    result = solve(one_user, "auto", {"n_intervals": 200})
    middle = result.trajectory.sample(one_user.horizon / 2)
    assert middle == pytest.approx(one_user.users[0].position, abs=1e-3)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"n_final": 0}, "n_final"),
        ({"significance": 2.0}, "significance"),
        ({"dp_radius": float("nan")}, "dp_radius"),
        ({"nlp_options": {"init": "straight"}}, "nlp_options.init"),
        ({"n_intervals": 1}, "n_intervals"),
    ],
)
def test_bad_options_name_the_field(default_scenario, options, field):
    with pytest.raises(ValidationError, match=field.replace(".", r"\.")):
        solve(default_scenario, "auto", options)


def test_screening_many_seeds_keeps_the_answer(default_scenario):
    # Forced on the default scenario (T = 24: 5 seeds in two coarse optima, 32.0087 and
    # 25.6632): every seed screened on a grid 4x coarser, two go on, the same answer.
    full = solve(default_scenario, "auto", {"workers": 1})
    screened = solve(default_scenario, "auto", {"workers": 1, "screen_size": 1,
                                                "screen_keep": 2})
    assert screened.throughput == pytest.approx(full.throughput, rel=1e-9)
    records = [c for c in screened.stats["candidates"] if not c.get("direct")]
    # Every seed, minus the direct ones ("nlp", "flyhover:exact", "straight:exact").
    assert len(records) == full.stats["n_seeds"] - 3
    assert all("screen_objective" in c or "screen_error" in c for c in records)
    polished = [c for c in records if "coarse_objective" in c]
    assert len(polished) == 2
    assert all(c["time_s"] >= c["screen_time_s"] for c in records)


def test_workers_give_the_same_answer(default_scenario):
    one = solve(default_scenario.with_horizon(16.0), "auto", {"workers": 1})
    two = solve(default_scenario.with_horizon(16.0), "auto", {"workers": 2})
    assert two.stats["workers"] == 2 and one.stats["workers"] == 1
    assert two.throughput == one.throughput
    # The bound's thread starts from the polished fly-hover seed's value either way.
    assert two.upper_bound == one.upper_bound
    assert [c["seed"] for c in two.stats["candidates"]] == [
        c["seed"] for c in one.stats["candidates"]]


def test_auto_computes_its_bound_beside_the_last_solves(default_scenario):
    # The lens bound and the relaxed lattice (pruned by the polished fly-hover seed's value)
    # are computed beside the seeds and the full-N solves; the attached bound is valid and
    # no weaker than the lens.
    from uavap.solvers.lattice import default_lattice

    result = solve(default_scenario, "auto")
    assert result.stats["bound"]["method"] == "relaxed lattice"
    assert result.throughput <= result.upper_bound <= result.stats["bound"]["lens"]
    assert "bound" not in {c["seed"] for c in result.stats["candidates"]}
    unpruned = default_lattice(default_scenario, None)
    assert result.upper_bound <= unpruned.value * (1 + 1e-12)


def test_tours_only_where_the_dp_seed_does_not_contain_them(default_scenario):
    # Weighted sum with the DP seed: the lattice optimum contains every tour, so none is
    # polished; without the DP seed, and for max-min (time sharing), tours are seeds.
    def seeds(scenario, **options):
        result = solve(scenario, "auto", {"n_intervals": 60, **options})
        return {c["seed"] for c in result.stats["candidates"]}

    tours = {"tour:max0-max1", "tour:max0-max1-max2"}
    assert "dp" in seeds(default_scenario) and not any(
        name.startswith("tour:") for name in seeds(default_scenario))
    assert tours <= seeds(default_scenario, dp=False)
    assert tours <= seeds(default_scenario.with_objective("max_min"))


def test_a_kinked_objective_is_never_below_the_straight_start(default_scenario):
    # Max-min ranks coarse optima less faithfully (case 23 of quality.py ended 7e-5 below
    # nlp from straight): auto also solves from the straight line at full N.
    scenario = default_scenario.with_objective("max_min")
    best = solve(scenario, "auto", {"n_intervals": 60})
    straight = solve(scenario, "nlp", {"n_intervals": 60, "init": "straight"})
    direct = {c["seed"] for c in best.stats["candidates"] if c.get("direct")}
    assert "straight:full" in direct
    assert best.objective >= straight.objective * (1 - 1e-12)
    plain = solve(default_scenario, "auto", {"n_intervals": 60})  # additive: not needed
    assert "straight:full" not in {c["seed"] for c in plain.stats["candidates"]}
