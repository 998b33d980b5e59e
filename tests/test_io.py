"""Scenario and result files: round trips, clear errors, atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from uavap import solve
from uavap.errors import FileFormatError, ValidationError
from uavap.io import atomic_path, load_result, load_scenario, scenario_to_json, write_result
from uavap.model.evaluation import throughput

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "examples" / "scenarios" / "default.toml"

VALID = """
name = "t"
horizon = 10.0
[uav]
start = [0.0, 0.0]
end = [4.0, 0.0]
[[users]]
position = [2.0, 1.0]
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_default_scenario_is_the_papers_setting():
    s = load_scenario(DEFAULT)
    assert s.uav.start == (0.0, 0.0) and s.uav.end == (8.0, 8.0)
    assert s.uav.altitude == 1.0 and s.uav.max_speed == 1.0 and s.horizon == 24.0
    assert s.channel.noise_power == 1.0 and s.channel.path_loss_exponent == 2.0
    assert [u.position for u in s.users] == [
        (1.5, 6.5), (2.0, 5.0), (3.0, 7.0), (6.5, 2.0), (5.0, 3.5)
    ]
    assert all(u.weight == 1.0 and u.power == 1.0 for u in s.users)


def test_toml_and_json_give_the_same_scenario(tmp_path):
    toml_scenario = load_scenario(DEFAULT)
    path = write(tmp_path, scenario_to_json(toml_scenario), "s.json")
    assert load_scenario(path) == toml_scenario


def test_defaults_fill_optional_fields(tmp_path):
    s = load_scenario(write(tmp_path, VALID))
    assert s.channel.noise_power == 1.0 and s.channel.path_loss_exponent == 2.0
    assert s.users[0].weight == 1.0 and s.uav.altitude == 1.0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("horizon = [\n", "invalid TOML"),
        (VALID.replace("horizon = 10.0", "horizon = 'ten'"), "horizon must be a number, got 'ten'"),
        (VALID.replace("horizon = 10.0", "horizon = nan"), "horizon must be finite, got nan"),
        (VALID.replace("horizon = 10.0", ""), "horizon is required but missing"),
        (VALID + "colour = 1\n", "colour is not a known field"),
        (VALID.replace("[uav]", "[uav]\nmax_sped = 2"), "did you mean 'max_speed'"),
        (VALID.replace("position = [2.0, 1.0]", "position = [2.0]"), "users[0].position"),
        (VALID.replace("position = [2.0, 1.0]", "position = [2.0, 1.0]\nweight = -1"),
         "users[0].weight must be >= 0, got -1.0"),
        (VALID.replace("horizon = 10.0", "horizon = 1.0"), "shortest feasible horizon"),
    ],
)
def test_bad_files_name_file_field_rule_value(tmp_path, text, expected):
    path = write(tmp_path, text)
    with pytest.raises((ValidationError, FileFormatError)) as info:
        load_scenario(path)
    assert expected in str(info.value)
    assert str(path) in str(info.value)


def test_unsupported_suffix_and_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="unsupported file type"):
        load_scenario(write(tmp_path, VALID, "s.yaml"))
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_scenario(tmp_path / "absent.toml")


def test_result_json_round_trip(tmp_path):
    scenario = load_scenario(DEFAULT)
    result = solve(scenario, "flyhover", {"n_intervals": 60})
    path = write_result(tmp_path / "out" / "r.json", result)
    data = json.loads(path.read_text())
    for key in ("method", "status", "message", "throughput", "times", "waypoints",
                "per_user_bits", "stats", "scenario", "upper_bound", "gap"):
        assert key in data
    trajectory_throughput = throughput(scenario, load_result(path).trajectory)
    assert data["throughput"] == pytest.approx(trajectory_throughput, rel=1e-14)
    back = load_result(path)
    assert back.scenario == scenario and back.method == "flyhover"
    np.testing.assert_array_equal(back.trajectory.waypoints, result.trajectory.waypoints)


def test_atomic_path_leaves_nothing_half_written(tmp_path):
    target = tmp_path / "r.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("crash while writing")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_load_result_rejects_non_results(tmp_path):
    path = write(tmp_path, json.dumps({"method": "x"}), "r.json")
    with pytest.raises(FileFormatError, match="not a uavap result"):
        load_result(path)


def test_atomic_files_get_ordinary_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        with atomic_path(tmp_path / "r.json") as tmp:
            tmp.write_text("{}")
    finally:
        os.umask(umask)
    assert (tmp_path / "r.json").stat().st_mode & 0o777 == 0o644
