"""Issue 20: every hostile input gives one line (exit 2) or a correct answer, never a traceback.

One test (or a parametrised group) per row of the issue's two tables; the fuzz suite
(``tests/test_fuzz.py``) generates many more inputs of the same kinds.
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

import uavap.io.scenarios as scenario_io
from uavap.cli import main
from uavap.errors import FileAccessError, FileFormatError, ValidationError
from uavap.io import load_result, load_scenario

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "examples" / "scenarios" / "default.toml"
DEFAULT_TEXT = DEFAULT.read_text()


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line_error(err: str, *expected: str) -> None:
    """``err`` is exactly one line, no traceback, containing every ``expected`` text."""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "internal error" not in err, err
    for text in expected:
        assert text in lines[0], (text, lines[0])


def scenario_file(tmp_path: Path, replace: tuple[str, str] | None = None,
                  name: str = "s.toml") -> Path:
    text = DEFAULT_TEXT if replace is None else DEFAULT_TEXT.replace(*replace)
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- bad paths


def test_symlink_loop_is_one_line(tmp_path, capsys):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.symlink_to(b)
    b.symlink_to(a)
    code, _, err = run(capsys, "validate", a)
    assert code == 2
    one_line_error(err, str(a), "cannot read", "symbolic links")


def test_unreadable_scenario_is_one_line(tmp_path, capsys, monkeypatch):
    path = scenario_file(tmp_path)

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(scenario_io, "open", denied, raising=False)
    code, _, err = run(capsys, "solve", path)
    assert code == 2
    one_line_error(err, str(path), "cannot read", "Permission denied")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files without permission")
def test_unreadable_scenario_for_real(tmp_path, capsys):
    path = scenario_file(tmp_path)
    path.chmod(0)
    code, _, err = run(capsys, "validate", path)
    assert code == 2
    one_line_error(err, str(path), "Permission denied")


def test_folder_and_fifo_are_refused(tmp_path, capsys):
    folder = tmp_path / "d.toml"
    folder.mkdir()
    code, _, err = run(capsys, "validate", folder)
    assert code == 2
    one_line_error(err, "a folder")
    fifo = tmp_path / "p.toml"
    os.mkfifo(fifo)
    code, _, err = run(capsys, "validate", fifo)  # would block for ever if it were read
    assert code == 2
    one_line_error(err, "not a regular file")


def test_reading_errors_in_the_library_are_uavap_errors(tmp_path):
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(FileAccessError) as info:
        load_scenario(folder)
    assert isinstance(info.value, OSError)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_scenario(tmp_path / "absent.toml")


# --------------------------------------------------------------------------- overflow


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("horizon = 24.0", "horizon = 1e308", "horizon"),
        ("altitude = 1.0", "altitude = 1e308", "uav.altitude"),
        ("max_speed = 1.0", "max_speed = 1e308", "uav.max_speed"),
        ("horizon = 24.0", "horizon = 1" + "0" * 400, "horizon must be a finite number"),
        ("position = [1.5, 6.5]", "position = [1e308, 6.5]", "users[0].position"),
        ("position = [1.5, 6.5]", "position = [-1e308, -1e308]", "users[0].position"),
        ("weight = 1.0", "weight = 1e308", "users[0].weight"),
        ("altitude = 1.0", "altitude = 1e-9", "horizon makes the reach"),
    ],
)
def test_overflowing_numbers_are_refused_at_validation(tmp_path, capsys, old, new, field):
    path = scenario_file(tmp_path, (old, new))
    for command in (["validate", path], ["solve", path, "--method", "flyhover"]):
        code, _, err = run(capsys, *command)
        assert code == 2
        one_line_error(err, str(path), field)


def test_huge_integer_in_json_is_one_line(tmp_path, capsys):
    data = json.loads(json.dumps(load_scenario(DEFAULT).to_dict()))
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data).replace('"horizon": 24.0', '"horizon": 1' + "0" * 5000))
    code, _, err = run(capsys, "validate", path)
    assert code == 2
    one_line_error(err, str(path))


# --------------------------------------------------------------------------- nesting, size


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_deep_nesting_is_one_line(tmp_path, capsys, suffix):
    path = tmp_path / f"deep{suffix}"
    if suffix == ".json":
        path.write_text('{"a": ' + "[" * 50_000 + "]" * 50_000 + "}")
    else:
        path.write_text("a = " + "[" * 50_000 + "]" * 50_000 + "\n")
    code, _, err = run(capsys, "validate", path)
    assert code == 2
    one_line_error(err, str(path), "nested too deeply")
    code, _, err = run(capsys, "check", path.with_suffix(".json") if suffix == ".json" else path)
    assert code == 2


def test_moderate_nesting_beyond_the_limit(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text('{"a": ' + "[" * 40 + "]" * 40 + "}")
    with pytest.raises(FileFormatError, match="nested too deeply"):
        load_scenario(path)


def test_too_large_file_is_refused_unread(tmp_path, monkeypatch):
    monkeypatch.setattr(scenario_io, "MAX_FILE_BYTES", 1000)
    path = scenario_file(tmp_path, ("name = ", "# " + "x" * 2000 + "\nname = "))
    with pytest.raises(FileFormatError, match="too large"):
        load_scenario(path)


def test_name_must_be_a_string():
    from uavap.model.scenario import Scenario

    scenario = load_scenario(DEFAULT)
    with pytest.raises(ValidationError, match="name must be a string, got None"):
        Scenario(scenario.users, scenario.channel, scenario.uav, scenario.horizon, name=None)


# --------------------------------------------------------------------------- internal errors


def test_internal_error_is_one_line_and_debug_shows_the_traceback(tmp_path, capsys,
                                                                   monkeypatch):
    import uavap.cli as cli

    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "cmd_validate", broken)
    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_handler(parser(), broken))
    code, _, err = run(capsys, "validate", DEFAULT)
    assert code == 1
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "internal error: ZeroDivisionError: a bug" in err
    assert "run with --debug for the traceback" in err
    for args in (["--debug", "validate", DEFAULT], ["validate", DEFAULT, "--debug"]):
        code, _, err = run(capsys, *args)
        assert code == 1 and "Traceback" in err


def _with_handler(parser, handler):
    for action in parser._subparsers._group_actions:
        action.choices["validate"].set_defaults(handler=handler)
    return parser


def test_ctrl_c_is_one_line(capsys, monkeypatch):
    import uavap.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_handler(parser(), interrupted))
    code, _, err = run(capsys, "validate", DEFAULT)
    assert code == 1 and err.strip() == "uavap validate: interrupted"


def test_result_load_errors_name_file_and_field(tmp_path):
    path = tmp_path / "r.json"
    scenario = {**load_scenario(DEFAULT).to_dict(), "horizon": "x"}
    path.write_text(json.dumps({"method": "x", "status": "optimal", "times": [0, 1],
                                "waypoints": [[0, 0], [0, 0]], "scenario": scenario}))
    with pytest.raises(ValidationError, match=r"r\.json: scenario\.horizon must be a number"):
        load_result(path)


# --------------------------------------------------------------------------- result files


@pytest.fixture(scope="module")
def result_data(tmp_path_factory):
    from uavap import solve
    from uavap.io import result_to_dict

    result = solve(load_scenario(DEFAULT), "nlp", {"n_intervals": 40})
    return json.loads(json.dumps(result_to_dict(result)))


def _damaged(data, path, value):
    """A deep copy of ``data`` with ``value`` at ``path`` (a tuple of keys / indices)."""
    out = json.loads(json.dumps(data))
    target = out
    for key in path[:-1]:
        target = target[key]
    if value is _DELETE:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return out


_DELETE = object()


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("throughput",), "a lot", "throughput must be a number"),
        (("throughput",), [1, 2], "throughput must be a number"),
        (("upper_bound",), "x", "upper_bound must be a number"),
        (("times", 3), "0.5", "times[3] must be a number"),
        (("times", 3), True, "times[3] must be a number"),
        (("times", 3), 1e308, "times[3] must be at most"),
        (("times", 3), 0.0, "times[3] must be > times[2]"),
        (("times", 1), 5e-324, "times[1] must be at least"),
        (("times",), "0 1 2", "times must be a list of numbers"),
        (("waypoints", 2), [1.0], "waypoints[2] must be a point"),
        (("waypoints", 2, 0), "1", "waypoints[2][0] must be a number"),
        (("waypoints", 2), [1e308, 1e308], "waypoints[2] must be within"),
        (("waypoints", 2), [1e300, -1e300], "waypoints[2] must be within"),
        (("status",), "great", "status must be one of"),
        (("status",), 1, "status must be one of"),
        (("method",), 3, "method must be a string"),
        (("stats",), [1, 2], "stats must be a table"),
        (("multipliers", "speed"), [1.0], "multipliers.speed must have one entry per segment"),
        (("multipliers", "speed", 0), "x", "multipliers.speed[0] must be a number"),
        (("multipliers",), [1.0], "multipliers must be a table"),
        (("format",), "uavap-result/9", "format must be 'uavap-result/1'"),
        (("success",), "yes", "success must be true or false"),
        (("per_user_bits",), [1.0], "per_user_bits must have one entry per user"),
        (("scenario", "horizon"), "long", "scenario.horizon must be a number"),
    ],
)
def test_damaged_result_is_refused_with_the_field(tmp_path, capsys, result_data, path, value,
                                                  field):
    file = tmp_path / "r.json"
    file.write_text(json.dumps(_damaged(result_data, path, value)))
    for command in ("check", "plot"):
        code, _, err = run(capsys, command, file)
        assert code == 2, (command, err)
        one_line_error(err, str(file), field)
    assert not (tmp_path / "r-trajectory.png").exists()


def test_undamaged_result_still_loads(tmp_path, capsys, result_data):
    file = tmp_path / "r.json"
    file.write_text(json.dumps({**result_data, "from_the_future": 1}))  # unknown: ignored
    assert load_result(file).status == result_data["status"]
    code, _, err = run(capsys, "check", file)
    assert code in (0, 1) and "error" not in err


def test_plot_to_an_unknown_format_is_one_line(tmp_path, capsys, result_data):
    file = tmp_path / "r.json"
    file.write_text(json.dumps(result_data))
    code, _, err = run(capsys, "plot", file, "--out", tmp_path / "x.xyz")
    assert code == 2
    one_line_error(err, "x.xyz", "cannot write a figure of type 'xyz'")
    code, _, err = run(capsys, "solve", DEFAULT, "--method", "straight", "--plot",
                       tmp_path / "y.xyz")
    assert code == 2
    one_line_error(err, "y.xyz")
    code, _, err = run(capsys, "animate", file, "--out", tmp_path / "m.mp4")
    assert code == 2
    one_line_error(err, "m.mp4", "cannot write an animation")
    code, _, err = run(capsys, "animate", file, "--out", tmp_path / "m.gif", "--frames",
                       "1000000000")
    assert code == 2
    one_line_error(err, "--frames")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


# --------------------------------------------------------------------------- writing


def test_out_into_a_read_only_folder_is_one_line(tmp_path, capsys, monkeypatch):
    import tempfile

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", "whatever")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    target = tmp_path / "r.json"
    code, _, err = run(capsys, "solve", DEFAULT, "--method", "straight", "--out", target)
    assert code == 2
    one_line_error(err, str(target), "cannot write", "Permission denied")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_into_a_read_only_folder_for_real(tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    code, _, err = run(capsys, "solve", DEFAULT, "--method", "straight", "--out",
                       folder / "r.json")
    assert code == 2
    one_line_error(err, "r.json", "Permission denied")


def test_out_under_a_file_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for target in (blocker / "r.json", blocker / "sub" / "r.json"):
        code, _, err = run(capsys, "solve", DEFAULT, "--method", "straight", "--out", target)
        assert code == 2
        one_line_error(err, str(target), "cannot write", "not a folder")
    code, _, err = run(capsys, "solve", DEFAULT, "--method", "straight", "--out", tmp_path)
    assert code == 2
    one_line_error(err, "cannot write")


@pytest.mark.parametrize("stage", ["write", "fsync"])
def test_full_disk_keeps_the_old_file_and_leaves_no_temporary(tmp_path, capsys, monkeypatch,
                                                                stage):
    target = tmp_path / "r.json"
    target.write_text("old")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    if stage == "write":
        monkeypatch.setattr(Path, "write_text", full)
    else:
        monkeypatch.setattr(os, "fsync", full)
    code, _, err = run(capsys, "solve", DEFAULT, "--method", "straight", "--out", target)
    assert code == 2
    one_line_error(err, str(target), "No space left on device")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_orphaned_temporaries_are_removed_by_the_next_write(tmp_path):
    import subprocess
    import sys

    from uavap.io.atomic import TEMP_MARK, atomic_write_text

    target = tmp_path / "r.json"
    # A writer killed between its last byte and the rename leaves a complete temporary.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    orphan = tmp_path / f".r.json.{dead}.abcd1234{TEMP_MARK}.json"
    orphan.write_text("{}")
    other = tmp_path / f".other.json.{dead}.abcd1234{TEMP_MARK}.json"
    other.write_text("{}")
    mine = tmp_path / f".r.json.{os.getpid()}.live0000{TEMP_MARK}.json"  # a running writer
    mine.write_text("{}")
    atomic_write_text(target, "new")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert orphan.name not in names and target.read_text() == "new"
    assert other.name in names and mine.name in names  # other targets, live writers: kept


def test_kill_9_during_writes_leaves_old_or_new_and_no_accumulating_temporaries(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from uavap.io.atomic import TEMP_MARK, atomic_write_text

    target = tmp_path / "r.json"
    atomic_write_text(target, json.dumps({"n": -1}))
    writer = ("import json, sys\nfrom uavap.io.atomic import atomic_write_text\n"
              "print('ready', flush=True)\n"
              "for i in range(10**9):\n"
              f"    atomic_write_text({str(target)!r}, "
              "json.dumps({'n': i, 'pad': 'x' * 200000}))\n")
    for delay in (0.05, 0.11, 0.17, 0.23):
        child = subprocess.Popen([sys.executable, "-c", writer], stdout=subprocess.PIPE)
        assert child.stdout.readline().strip() == b"ready"
        time.sleep(delay)
        child.send_signal(signal.SIGKILL)
        child.wait()
        json.loads(target.read_text())  # complete: the old or a new version, never half
    atomic_write_text(target, json.dumps({"n": "last"}))  # cleans what the kills left
    assert [p.name for p in tmp_path.iterdir() if TEMP_MARK in p.name] == []
    assert json.loads(target.read_text()) == {"n": "last"}


# --------------------------------------------------------------------------- no silent wrong answer


def test_a_non_finite_bound_is_never_a_success():
    import dataclasses

    from uavap import solve

    result = solve(load_scenario(DEFAULT), "straight")
    assert result.success
    assert not dataclasses.replace(result, upper_bound=float("inf")).success
    assert not dataclasses.replace(result, upper_bound=float("nan")).success


def test_huge_weight_is_refused_not_an_infinite_success(tmp_path, capsys):
    path = scenario_file(tmp_path, ("weight = 1.0", "weight = 1e308"))
    code, out, err = run(capsys, "solve", path, "--method", "flyhover", "--json")
    assert code == 2 and out == ""
    one_line_error(err, "users[0].weight must be at most 1e+100")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--intervals", "1"], "the straight line start -> end, which misses x*"),
        (["--intervals", "2"], "passes x* without hovering"),
        ([], "through x*, hovering there"),
        (["--intervals", "240"], "through x*, hovering there"),
        (["--horizon", "10000"], "through x*, hovering there 99"),
        (["--horizon", "12"], "passes the best reachable point (x* is out of reach)"),
    ],
)
def test_flyhover_message_describes_the_plan_it_returned(capsys, args, expected):
    code, out, _ = run(capsys, "solve", DEFAULT, "--method", "flyhover", "--json", *args)
    assert code == 0
    data = json.loads(out)
    assert expected in data["message"], data["message"]
    hover = data["stats"]["hover_time"]
    if "hovering there" in expected:
        assert hover > 0 and data["stats"]["reaches_static_optimum"]
    else:
        assert hover < 1e-6 and not data["stats"]["reaches_static_optimum"]


def test_horizon_1e308_flyhover_is_refused(capsys):
    code, out, err = run(capsys, "solve", DEFAULT, "--method", "flyhover", "--horizon", "1e308")
    assert code == 2 and out == ""
    one_line_error(err, "horizon must be between")


def test_far_from_the_origin_auto_solves_like_at_the_origin():
    from dataclasses import replace

    from uavap import solve
    from uavap.model.scenario import Uav, User

    base = load_scenario(DEFAULT)
    offset = 1e9
    far = replace(base, users=tuple(User((u.position[0] + offset, u.position[1] + offset))
                                    for u in base.users),
                  uav=Uav((offset, offset), (offset + 8, offset + 8)))
    result = solve(far, "auto")
    assert result.status == "optimal" and result.success, result.message
    assert result.throughput == pytest.approx(32.00946, rel=2e-6)
    assert result.feasibility.feasible
    # The tolerances grew with the coordinates, not beyond: a plan 1e-3 off is still wrong.
    from uavap.model.evaluation import check_feasibility
    from uavap.model.trajectory import Trajectory

    shifted = Trajectory(result.trajectory.times,
                         result.trajectory.waypoints + np.array([0.0, 1e-3]))
    assert not check_feasibility(far, shifted).feasible


@pytest.mark.parametrize("offset", [0.0, 1e9, 9e9])
def test_hover_scenario_far_from_the_origin_flies(offset):
    # start = end, x* out of reach: the hover point lies on the reachable disk's rim, and
    # far from the origin its tour is longer than the horizon by rounding only.
    from uavap import solve
    from uavap.model.scenario import Scenario

    scenario = Scenario.from_dict({
        "horizon": 10.0, "uav": {"start": [offset, offset], "end": [offset, offset]},
        "users": [{"position": [offset + 30.0, offset + 20.0]},
                  {"position": [offset - 25.0, offset + 3.0]}]})
    for method, options in (("flyhover", {}), ("nlp", {"n_intervals": 30})):
        result = solve(scenario, method, options)
        assert result.success and result.feasibility.feasible, (method, result.message)
    assert "without hovering" in solve(scenario, "flyhover").message


@pytest.mark.parametrize(
    ("text", "field"),
    [("[axes]\nhorizon = [1" + "0" * 400 + "]\n", "axes.horizon[0] must be a finite number"),
     ("[axes]\nusers = {count = 3, weight = 1" + "0" * 400 + "}\n", "axes.users.weight"),
     ("[axes]\nweights = [[1" + "0" * 400 + ", 1, 1, 1, 1]]\n", "axes.weights[0]"),
     ("[run]\nbatch_seconds = 1" + "0" * 400 + "\n", "run.batch_seconds"),
     ('methods = ["dp"]\n[options.dp]\ngrid_step = 1' + "0" * 400 + "\n",
      "options.dp.grid_step"),
     ('methods = ["auto"]\n[options.auto]\ndp_radius = 1' + "0" * 400 + "\n",
      "options.auto.dp_radius"),
     ('methods = ["nlp"]\n[options.nlp]\ntol = 1' + "0" * 400 + "\n", "options.nlp.tol")],
)
def test_huge_integers_in_sweep_files_are_one_line(tmp_path, capsys, text, field):
    path = tmp_path / "s.toml"
    path.write_text(f'base = "{DEFAULT.as_posix()}"\n' + text)
    code, _, err = run(capsys, "sweep", path, "--status")
    assert code == 2
    one_line_error(err, str(path), field)
