"""The CLI, driven through ``main([...])``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from uavap import __version__
from uavap.cli import main
from uavap.io import load_scenario
from uavap.model import Trajectory, throughput

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = str(ROOT / "examples" / "scenarios" / "default.toml")


def test_version(capsys):
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out


def test_solve_json_throughput_matches_evaluator(capsys):
    # The "done when" command.
    code = main(["solve", DEFAULT, "--method", "flyhover", "--intervals", "240", "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    scenario = load_scenario(DEFAULT)
    trajectory = Trajectory(np.array(data["times"]), np.array(data["waypoints"]))
    assert len(data["times"]) == 241
    assert data["throughput"] == pytest.approx(throughput(scenario, trajectory), rel=1e-14)


def test_solve_writes_result_and_png(tmp_path, capsys):
    out, fig = tmp_path / "r.json", tmp_path / "t.png"
    assert main(["solve", DEFAULT, "--out", str(out), "--plot", str(fig)]) == 0
    summary = capsys.readouterr().out
    assert "throughput" in summary and str(out) in summary
    assert json.loads(out.read_text())["scenario"]["name"] == "default"
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 20_000


def test_horizon_override(capsys):
    assert main(["solve", DEFAULT, "--method", "straight", "--horizon", "12", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["times"][-1] == 12.0


def test_optimum(capsys):
    assert main(["optimum", DEFAULT]) == 0
    out = capsys.readouterr().out
    assert "x*  = (1.83" in out and "local maxima" in out
    assert main(["optimum", DEFAULT, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["value"] == pytest.approx(1.897048, abs=1e-6)


def test_validate(capsys):
    assert main(["validate", DEFAULT]) == 0
    assert "valid: 5 users" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["solve", "missing.toml"], "no such file"),
        (["solve", DEFAULT, "--horizon", "5"], "horizon must be >= "),
        (["solve", DEFAULT, "--horizon", "nan"], "horizon must be finite"),
        (["solve", DEFAULT, "--method", "straight", "--intervals", "0"],
         "n_intervals must be >= 1"),
        (["solve", DEFAULT, "--method", "straight", "--grid-step", "0.1"], "does not apply"),
        (["solve", DEFAULT, "--method", "nope"], "invalid choice"),
        (["solve"], "required"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(capsys, args, expected):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert expected in err
    assert "Traceback" not in err


def test_malformed_scenario_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("horizon = 10\n[uav]\nstart = [0, 0]\nend = [1, 1]\n[[users]]\nposition = 'x'\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "users[0].position" in err
