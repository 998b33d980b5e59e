"""Fuzzing the command line: hostile files and arguments give one line and exit 2, never a
traceback, and nothing is left half-written (issue 20).

A modest number of examples here (a few seconds); ``benchmarks/fuzz.py`` runs thousands.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from fuzzing import (
    DEFAULT_TOML,
    cli_arguments,
    result_files,
    run_cli,
    scenario_files,
    sweep_files,
    verdict,
)

FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("fuzz")
    scenario = folder / "s.toml"
    shutil.copyfile(DEFAULT_TOML, scenario)
    result = folder / "r.json"
    outcome = run_cli(["solve", str(scenario), "--method", "nlp", "--intervals", "40",
                       "--out", str(result)], folder)
    assert outcome.code == 0, outcome.err
    (folder / "file.txt").write_text("a file where a folder is expected")
    return {"folder": folder, "scenario": scenario, "result": result,
            "result_data": json.loads(result.read_text())}


def _fresh(folder: Path, name: str) -> Path:
    case = folder / name
    if case.exists():
        shutil.rmtree(case)
    case.mkdir()
    (case / "file.txt").write_text("x")
    return case


def _assert_clear(outcome) -> None:
    kind = verdict(outcome)
    assert kind in ("ok", "clear"), (kind, outcome.argv[:6], outcome.code, outcome.err[-2000:])


@FUZZ
@given(file=scenario_files())
def test_hostile_scenario_files(workspace, file):
    suffix, content = file
    case = _fresh(workspace["folder"], "scenario")
    path = case / f"hostile{suffix}"
    path.write_bytes(content)
    for argv in (["validate", str(path)],
                 ["solve", str(path), "--method", "straight", "--out", str(case / "r.json")]):
        outcome = run_cli(argv, case)
        _assert_clear(outcome)
        if outcome.code == 2:
            assert not (case / "r.json").exists()  # nothing written for a refused input


@FUZZ
@given(data=__import__("hypothesis").strategies.data())
def test_hostile_result_files(workspace, data):
    content = data.draw(result_files(workspace["result_data"]))
    case = _fresh(workspace["folder"], "result")
    path = case / "hostile.json"
    path.write_bytes(content)
    outcome = run_cli(["check", str(path), "--json"], case)
    _assert_clear(outcome)
    if outcome.code == 0 or (outcome.code == 1 and not outcome.err):
        json.loads(outcome.out)  # a report was printed for a file that loaded


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=__import__("hypothesis").strategies.data())
def test_hostile_command_lines(workspace, data):
    case = _fresh(workspace["folder"], "argv")
    argv = data.draw(cli_arguments(str(workspace["scenario"]), str(workspace["result"]),
                                   str(case)))
    outcome = run_cli(argv, case)
    _assert_clear(outcome)


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=__import__("hypothesis").strategies.data())
def test_scenarios_at_the_scale_limits_solve_or_are_refused(workspace, data):
    from fuzzing import extreme_commands, extreme_scenarios

    scenario = data.draw(extreme_scenarios())
    case = _fresh(workspace["folder"], "extreme")
    (case / "extreme.json").write_text(json.dumps(scenario))
    for argv in extreme_commands(scenario):
        argv = [a.replace("{dir}", str(case)) for a in argv]
        if argv[0] == "check" and not (case / "r.json").exists():
            continue
        outcome = run_cli(argv, case)
        _assert_clear(outcome)
        if argv[0] == "solve" and outcome.code in (0, 1):
            result = json.loads((case / "r.json").read_text())
            if result["success"]:  # no silent wrong answer: a success has finite numbers
                assert result["throughput"] is not None and result["objective"]["value"] \
                    is not None
        (case / "r.json").unlink(missing_ok=True)


@FUZZ
@given(data=__import__("hypothesis").strategies.data())
def test_hostile_sweep_files(workspace, data):
    content = data.draw(sweep_files())
    case = _fresh(workspace["folder"], "sweep")
    path = case / "hostile.json"
    path.write_bytes(content)
    outcome = run_cli(["sweep", str(path), "--status"], case)
    _assert_clear(outcome)
    assert not (case / "hostile.sqlite").exists()  # --status never creates a store
    outcome = run_cli(["solve", str(workspace["scenario"]), "--method", "nlp", "--intervals",
                       "20", "--init", str(path)], case)
    _assert_clear(outcome)
