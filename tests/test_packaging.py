"""Packaging: the default scenario is package data, and an installed wheel works anywhere."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib.metadata import version
from pathlib import Path

import pytest

from catalogue import case
from uavap.errors import FileFormatError
from uavap.io import default_scenario, default_scenario_file, load_scenario

ROOT = Path(__file__).resolve().parents[1]
PACKAGED = ROOT / "src" / "uavap" / "data" / "default.toml"
EXAMPLE = ROOT / "examples" / "scenarios" / "default.toml"
TIMEOUT_S = 120


def test_packaged_default_scenario_is_the_example_file():
    # One scenario, two files: the README's commands use the example, installations the
    # package data (docs/scenario-format.md). Change both together.
    assert PACKAGED.read_bytes() == EXAMPLE.read_bytes()


def test_default_scenario_is_loaded_from_the_package():
    resource = default_scenario_file()
    assert resource.name == "default.toml"
    assert resource.read_bytes() == PACKAGED.read_bytes()
    scenario = default_scenario()
    assert scenario == load_scenario(EXAMPLE)
    assert scenario.name == "default" and scenario.horizon == 24.0 and scenario.n_users == 5


def test_pyproject_ships_the_data_files():
    with (ROOT / "pyproject.toml").open("rb") as handle:
        package_data = tomllib.load(handle)["tool"]["setuptools"]["package-data"]["uavap"]
    assert any(PACKAGED.relative_to(ROOT / "src" / "uavap").match(p) for p in package_data)


def test_load_scenario_reads_a_resource_that_is_not_a_file(tmp_path):
    # A Traversable that is no filesystem path (a zipped package): same parser, same errors.
    archive = tmp_path / "bundle.zip"
    with zipfile.ZipFile(archive, "w") as bundle:
        bundle.writestr("pkg/default.toml", EXAMPLE.read_bytes())
        bundle.writestr("pkg/broken.toml", "horizon = [")
        bundle.writestr("pkg/notes.txt", "")
    pkg = zipfile.Path(archive) / "pkg"
    assert load_scenario(pkg / "default.toml") == load_scenario(EXAMPLE)
    with pytest.raises(FileFormatError, match=r"broken\.toml: invalid TOML"):
        load_scenario(pkg / "broken.toml")
    with pytest.raises(FileFormatError, match=r"unsupported file type '\.txt'"):
        load_scenario(pkg / "notes.txt")
    with pytest.raises(FileNotFoundError, match=r"missing\.toml"):
        load_scenario(pkg / "missing.toml")


# ------------------------------------------------------------------ the installed wheel


def _run(args, *, cwd, env) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT_S, check=False)
    assert proc.returncode == 0, f"{args} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


def _dependency_paths() -> list[str]:
    """The site-packages of this interpreter (numpy, casadi, ...), but not uavap's source."""
    src = ROOT / "src"
    paths = [p for p in sys.path if Path(p).name in {"site-packages", "dist-packages"}
             and Path(p).is_dir()]
    assert paths and not any(Path(p).resolve().is_relative_to(src) for p in paths)
    return paths


@pytest.mark.slow
def test_installed_wheel_solves_the_packaged_scenario_from_anywhere(tmp_path):
    # Build offline with the installed backend (the test extra brings setuptools and wheel).
    with (ROOT / "pyproject.toml").open("rb") as handle:
        requires = tomllib.load(handle)["build-system"]["requires"]
    have = int(version("setuptools").split(".")[0])
    assert requires[0] == "setuptools>=77" and have >= 77, (
        f"setuptools {version('setuptools')} cannot build {requires}: "
        "pip install -e '.[test]'")
    env = {k: v for k, v in os.environ.items()
           if k not in {"PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP"}}
    env.update(MPLBACKEND="Agg", PYTHONNOUSERSITE="1")

    # A copy of the project (top-level files and src/), so that the build leaves no build/
    # or egg-info behind in the checkout.
    source = tmp_path / "source"
    source.mkdir()
    for item in ROOT.iterdir():
        if item.is_file():
            shutil.copy2(item, source / item.name)
    shutil.copytree(ROOT / "src", source / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", source, "--no-deps", "--no-build-isolation",
          "--no-index", "-q", "-w", dist], cwd=tmp_path, env=env)
    (wheel,) = dist.glob("uavap-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        assert archive.read("uavap/data/default.toml") == EXAMPLE.read_bytes()

    # A fresh venv that sees this interpreter's dependencies through a .pth file (plain
    # paths: the .pth files in them, such as the editable install's, are not processed),
    # and gets the wheel and its `uavap` script.
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=tmp_path, env=env)
    bin_dir = venv / ("Scripts" if os.name == "nt" else "bin")
    python = bin_dir / "python"
    purelib = _run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                   cwd=tmp_path, env=env).stdout.strip()
    (Path(purelib) / "uavap_test_dependencies.pth").write_text(
        "\n".join(_dependency_paths()) + "\n")
    _run([python, "-m", "pip", "install", "--no-deps", "--no-index", "--ignore-installed",
          "-q", wheel], cwd=tmp_path, env=env)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = _run([python, "-c",
                  "import uavap, uavap.io as io; s = io.default_scenario(); "
                  "print(uavap.__file__); print(io.default_scenario_file()); "
                  "print(uavap.__version__, s.name, s.n_users, s.horizon)"],
                 cwd=elsewhere, env=env).stdout.splitlines()
    module, data, summary = probe
    # The installed wheel, not this checkout's src/.
    assert Path(module).resolve().is_relative_to(venv.resolve()), module
    assert Path(data).resolve().is_relative_to(venv.resolve()), data
    assert summary == f"{version('uavap')} default 5 24.0"

    solved = _run([bin_dir / "uavap", "solve", data, "--method", "flyhover"],
                  cwd=elsewhere, env=env)
    found = re.search(r"^throughput\s+(\S+) bit/Hz$", solved.stdout, re.MULTILINE)
    assert found, solved.stdout
    # The CLI prints 6 decimals of the catalogue's value (the exact plan through x*).
    assert float(found.group(1)) == pytest.approx(case("default-T24-flyhover").value, abs=5e-7)
    assert "status      heuristic" in solved.stdout
