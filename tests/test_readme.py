"""The README's first steps work literally as written (issue 19): every `uavap` line of its
"First steps" block, run as is in a fresh directory, exits 0 and writes what it says."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def first_steps() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## First steps\n\n```sh\n(.*?)```", text, re.S)
    assert block, "README.md has no '## First steps' sh block"
    lines = [line.split("#", 1)[0].strip() for line in block.group(1).splitlines()]
    return [line for line in lines if line]


def test_the_first_steps_are_new_validate_solve_check_plot():
    commands = [shlex.split(line)[:2] for line in first_steps()]
    assert commands[0][0] == "pip"  # the install (done for this test environment)
    assert [c[1] for c in commands[1:]] == ["new", "validate", "solve", "check", "plot"]


@pytest.fixture(scope="module")
def uavap_command() -> list[str]:
    script = Path(sys.executable).parent / "uavap"
    return [str(script)] if script.exists() else [sys.executable, "-m", "uavap.cli"]


def test_the_readme_path_runs_as_written(tmp_path, uavap_command):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for line in first_steps():
        argv = shlex.split(line)
        if argv[0] != "uavap":
            continue
        proc = subprocess.run([*uavap_command, *argv[1:]], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300, check=False)
        assert proc.returncode == 0, f"{line!r} exited {proc.returncode}:\n{proc.stdout}\n" \
                                     f"{proc.stderr}"
        assert "Traceback" not in proc.stderr
        if argv[1] == "solve":
            assert "verdict     locally optimal, certified within" in proc.stdout
    for name in ("my-scenario.toml", "uavap-out/r.json", "uavap-out/r.png",
                 "uavap-out/r-rates.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    written = {p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file()}
    assert written == {"my-scenario.toml", "uavap-out/r.json", "uavap-out/r.png",
                       "uavap-out/r-rates.png"}


def test_gitignore_covers_what_the_readme_and_the_tools_write():
    ignored = subprocess.run(
        ["git", "check-ignore", "--no-index", "my-scenario.toml", "uavap-out/r.json",
         "horizon-drops.sqlite", "horizon-drops.sqlite-wal", "horizon-drops.sqlite-shm",
         "horizon-drops.sqlite.lock"],
        cwd=ROOT, capture_output=True, text=True, check=False)
    if ignored.returncode == 128:
        pytest.skip("not a git checkout")
    assert len(ignored.stdout.split()) == 6, ignored.stdout
