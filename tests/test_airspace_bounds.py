"""The rigorous bounds with no-fly zones: cells and boxes no admissible plan enters are dropped."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from uavap import solve
from uavap.analysis.bounds import upper_bound
from uavap.analysis.cellbound import relaxed_lattice_bound
from uavap.analysis.zonecells import blocked_cells, boxes_blocked
from uavap.errors import ValidationError
from uavap.model.airspace import points_free
from uavap.model.scenario import Scenario


def _random_scenario(seed: int) -> Scenario:
    rng = np.random.default_rng([seed, 14])
    while True:
        users = rng.uniform(0.0, 8.0, (int(rng.integers(2, 6)), 2))
        constraints: list[dict] = []
        for _ in range(int(rng.integers(1, 4))):
            centre = (users[rng.integers(users.shape[0])] if rng.uniform() < 0.5
                      else rng.uniform(1.0, 7.0, 2))
            radius = float(rng.uniform(0.4, 1.5))
            if rng.uniform() < 0.5:
                constraints.append({"kind": "no_fly_zone", "circle": {
                    "center": centre.tolist(), "radius": radius}})
            else:
                angles = np.sort(rng.uniform(0.0, 2 * np.pi, 5))
                ring = centre + radius * rng.uniform(0.5, 1.0, (5, 1)) * np.column_stack(
                    [np.cos(angles), np.sin(angles)])
                constraints.append({"kind": "no_fly_zone", "polygon": ring.tolist()})
        if rng.uniform() < 0.5:
            constraints.append({"kind": "area", "box": [[-0.5, -0.5], [8.5, 8.5]]})
        try:
            sc = Scenario.from_dict({
                "horizon": float(rng.uniform(14.0, 22.0)),
                "uav": {"start": [0.0, 0.0], "end": [8.0, 8.0]},
                "users": [{"position": u.tolist()} for u in users],
                "constraints": constraints,
            })
        except ValidationError:
            continue
        return sc


def test_a_dropped_box_holds_no_free_point() -> None:
    # Against the evaluator's own point test, on boxes of every size around the zones.
    rng = np.random.default_rng(5)
    for seed in range(6):
        sc = _random_scenario(seed)
        centres = rng.uniform(-1.0, 9.0, (4000, 2))
        sides = rng.uniform(0.01, 1.5, (4000, 1))
        low, high = centres - sides / 2, centres + sides / 2
        blocked = boxes_blocked(sc, low, high)
        assert blocked.any()
        for i in np.flatnonzero(blocked)[:200]:
            samples = low[i] + rng.uniform(0.0, 1.0, (64, 2)) * (high[i] - low[i])
            corners = np.array([low[i], high[i], [low[i][0], high[i][1]],
                                [high[i][0], low[i][1]]])
            assert not points_free(sc, np.vstack([samples, corners])).any()


def test_blocked_cells_of_a_finer_grid_cover_the_coarser_ones() -> None:
    sc = _random_scenario(1)
    origin = np.array([-3.0, -3.0])
    coarse = blocked_cells(sc, origin, 0.5, 0, 0, (30, 30))
    fine = blocked_cells(sc, origin, 0.25, 0, 0, (60, 60))
    assert coarse is not None and fine is not None and coarse.any()
    assert np.all(fine[np.repeat(np.repeat(coarse, 2, axis=0), 2, axis=1)])
    assert fine.sum() >= 4 * coarse.sum()
    assert blocked_cells(replace(sc, constraints=()), origin, 0.5, 0, 0, (30, 30)) is None


@pytest.mark.parametrize("seed", range(4))
def test_the_bounds_with_zones_bound_every_method_and_are_tighter(seed: int) -> None:
    sc = _random_scenario(seed)
    free = replace(sc, constraints=())
    answers = []
    for method, options in (("straight", {}), ("flyhover", {}), ("nlp", {"n_intervals": 60}),
                            ("dp", {"grid_step": 0.2})):
        result = solve(sc, method, options)
        if result.success:
            assert result.feasibility.feasible
            answers.append(result.objective)
    best = max(answers)
    lens = upper_bound(sc).value
    lens_free = upper_bound(free).value
    lattice = relaxed_lattice_bound(sc, threshold=0.99 * best, max_levels=3).value
    lattice_free = relaxed_lattice_bound(free, threshold=0.99 * best, max_levels=3).value
    assert lens >= best and lattice >= best
    assert lens <= lens_free * (1 + 1e-12)
    assert lattice <= lattice_free * (1 + 1e-12)


def test_a_zone_over_x_star_tightens_the_lattice() -> None:
    sc = Scenario.from_dict({
        "horizon": 20.0, "uav": {"start": [0.0, 0.0], "end": [8.0, 8.0]},
        "users": [{"position": [3.0, 5.0]}, {"position": [5.0, 3.0]}],
        "constraints": [{"kind": "no_fly_zone", "circle": {"center": [4.0, 4.0],
                                                           "radius": 1.5}}],
    })
    zoned = relaxed_lattice_bound(sc, max_levels=2).value
    plain = relaxed_lattice_bound(replace(sc, constraints=()), max_levels=2).value
    nlp = solve(sc, "nlp", {"n_intervals": 80})
    assert nlp.success and nlp.objective <= zoned
    assert zoned < plain * (1 - 1e-3)
