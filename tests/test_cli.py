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


# --------------------------------------------------------------------------- issue 19


def test_solve_summary_says_what_is_known(capsys):
    assert main(["solve", DEFAULT, "--method", "straight"]) == 0
    out = capsys.readouterr().out
    assert "verdict     heuristic, within " in out
    assert "1 straight segment," in out  # not "1 segments"


def test_solve_help_gives_defaults_methods_and_exit_codes(capsys):
    import dataclasses

    from uavap.commands.solve import _FLAG_HELP, _OPTION_FLAGS
    from uavap.solvers import methods, options_type

    assert main(["solve", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "exit codes: 0 success" in text and "2 bad input" in text
    for flag in ("--method", "--horizon", "--out", "--plot"):
        assert f"{flag} " in text
    assert "(default auto)" in text
    for flag, (_, per_method) in _FLAG_HELP.items():
        named = {m.strip() for group in per_method for m in group.split(",")}
        field = _OPTION_FLAGS[flag]
        taking = {m for m in methods()
                  if field in {f.name for f in dataclasses.fields(options_type(m))}}
        assert named == taking, f"--{flag}: help names {named}, options have it: {taking}"
    # the stated defaults are the dataclasses'
    assert options_type("nlp")().init == options_type("sca")().init == "flyhover"
    assert options_type("dp")().stencil == "paper"


def test_docs_cli_covers_every_subcommand():
    from uavap.cli import build_parser

    doc = (ROOT / "docs" / "cli.md").read_text()
    synopsis = doc.split("```")[1]
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for name in commands:
        assert f"uavap {name} " in synopsis, f"docs/cli.md synopsis lacks 'uavap {name}'"


def test_unknown_field_error_puts_the_value_before_the_hint(tmp_path, capsys):
    bad = tmp_path / "typo.toml"
    bad.write_text("horizon = 24\n[uav]\nstart = [0, 0]\nend = [8, 8]\n[[users]]\n"
                   "position = [1, 2]\nwieght = 2.0\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "users[0].wieght is not a known field, got 2.0; did you mean 'weight'?" in err


@pytest.mark.parametrize(("users", "method"), [(5, "auto"), (1, "auto"), (12, "flyhover")])
def test_new_template_validates_and_solves(tmp_path, capsys, users, method):
    path = tmp_path / "my-scenario.toml"
    assert main(["new", str(path), "--users", str(users)]) == 0
    assert main(["validate", str(path)]) == 0
    assert f"valid: {users} user" in capsys.readouterr().out
    assert main(["solve", str(path), "--method", method]) == 0
    scenario = load_scenario(path)
    assert scenario.name == "my-scenario" and scenario.n_users == users
    if users == 5:  # the paper's setting: the default scenario itself
        default = load_scenario(DEFAULT).to_dict()
        assert {**scenario.to_dict(), "name": "default"} == default


def test_new_template_documents_every_field_with_its_default(tmp_path):
    import dataclasses
    import re

    from uavap.model.scenario import Channel, Uav, User

    path = tmp_path / "s.toml"
    assert main(["new", str(path), "--users", "2"]) == 0
    text = path.read_text()
    documented = {}
    for line in text.splitlines():
        m = re.match(r"^#? ?(\w+) = .*# (.*)$", line)
        if m:
            documented.setdefault(m.group(1), m.group(2))
    for cls in (User, Uav, Channel):
        for f in dataclasses.fields(cls):
            assert f.name in documented, f"template lacks {cls.__name__}.{f.name}"
            comment = documented[f.name]
            if f.default is dataclasses.MISSING:
                assert "(required)" in comment, f.name
            else:
                stated = re.search(r"\(default ([^)]*)\)", comment).group(1)
                expected = "none" if f.default is None else repr(f.default)
                assert stated == expected, f"{f.name}: comment says {stated}, code {expected}"
    for key in ("name", "horizon", "[objective]", "[[constraints]]", "[channel]"):
        assert key in text


def test_new_refuses_to_overwrite(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text("keep me")
    assert main(["new", str(path)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert path.read_text() == "keep me"
    assert main(["new", str(path), "--force"]) == 0 and "[[users]]" in path.read_text()
    assert main(["new", str(tmp_path / "z.toml"), "--users", "0"]) == 2
    assert main(["new", str(tmp_path / "z.json")]) == 2


def test_check_says_what_a_dp_plan_is_next_to_its_failed_checks(tmp_path, capsys):
    out = tmp_path / "dp.json"
    assert main(["solve", DEFAULT, "--method", "dp", "--grid-step", "0.2", "--out",
                 str(out)]) == 0
    summary = capsys.readouterr().out
    assert "verdict     lattice-optimal, within " in summary
    assert "lattice steps of" in summary and "merged into" in summary
    assert json.loads(out.read_text())["verdict"].startswith("lattice-optimal")
    assert main(["check", str(out)]) == 1  # the lattice plan fails the continuous checks
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("method dp (lattice-optimal, within ") and "(optimal)" not in first
    assert main(["check", str(out), "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["verdict"].startswith("lattice-optimal")


def test_new_si_template_is_a_valid_physical_scenario(tmp_path, capsys):
    from uavap.io import load_scenario

    path = tmp_path / "si.toml"
    assert main(["new", str(path), "--units", "si", "--users", "6"]) == 0
    scenario = load_scenario(path)
    assert scenario.units == "si" and scenario.n_users == 6
    assert scenario.channel.bandwidth_hz == 1e6 and scenario.uav.altitude == 100.0
    # P beta0 / sigma^2 = 0.1 W * 1e-6 / 1e-14 W = 1e7
    assert scenario.snr_gains[0] == pytest.approx(1e7, rel=1e-12)
    assert main(["validate", str(path)]) == 0
    assert main(["solve", str(path), "--method", "flyhover"]) == 0
    assert "Gbit" in capsys.readouterr().out


def test_launcher_answers_version_without_the_cli_and_runs_commands(capsys):
    import subprocess
    import sys

    from uavap import __version__, _launch

    assert _launch.main(["--version"]) == 0
    assert capsys.readouterr().out == f"uavap {__version__}\n"
    assert _launch.main(["validate", "examples/scenarios/default.toml"]) == 0
    out = subprocess.run([sys.executable, "-c", "import sys; from uavap import _launch; "
                          "_launch.main(['--version']); print('uavap.cli' in sys.modules)"],
                         capture_output=True, text=True, check=True).stdout
    assert out.splitlines()[-1] == "False"


def test_ctrl_c_while_the_library_loads_is_one_line(monkeypatch, capsys):
    import importlib

    from uavap import _launch

    def interrupted(*args):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(importlib, "import_module", interrupted)
        assert _launch.main(["--debug", "solve", "x.toml"]) == 1
        assert capsys.readouterr().err == "uavap solve: interrupted\n"
        assert _launch.main([]) == 1
        assert capsys.readouterr().err == "uavap: interrupted\n"
    # While the parser is built, after the import: the same line.
    import uavap.cli

    monkeypatch.setattr(uavap.cli, "build_parser", interrupted)
    assert _launch.main(["validate", "x.toml"]) == 1
    assert capsys.readouterr().err == "uavap validate: interrupted\n"


def test_console_script_exits_with_the_code_after_flushing_and_exit_handlers(tmp_path):
    # run() skips the interpreter's teardown: the output must still be complete, the exit
    # handlers must still run and the code must be main()'s.
    import os
    import subprocess
    import sys

    marker = tmp_path / "atexit.txt"
    program = ("import atexit, sys; from uavap import _launch; "
               f"atexit.register(lambda: open({str(marker)!r}, 'w').write('ran')); "
               "atexit.register(lambda: print('printed at exit')); "
               "sys.argv = ['uavap'] + sys.argv[1:]; _launch.run()")
    # Buffered stdout (a pipe, no PYTHONUNBUFFERED): what is not flushed would be lost.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    good = subprocess.run([sys.executable, "-c", program, "validate",
                           "examples/scenarios/default.toml"], capture_output=True, text=True,
                          env=env)
    assert good.returncode == 0 and "valid: 5 users" in good.stdout
    assert good.stdout.rstrip().endswith("printed at exit")
    assert marker.read_text() == "ran"
    bad = subprocess.run([sys.executable, "-c", program, "validate", str(tmp_path / "no.toml")],
                         capture_output=True, text=True, env=env)
    assert bad.returncode == 2 and "no.toml" in bad.stderr
