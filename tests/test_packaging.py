"""Packaging: the default scenario is package data."""

from __future__ import annotations

import tomllib
import zipfile
from pathlib import Path

import pytest

from uavap.errors import FileFormatError
from uavap.io import default_scenario, default_scenario_file, load_scenario

ROOT = Path(__file__).resolve().parents[1]
PACKAGED = ROOT / "src" / "uavap" / "data" / "default.toml"
EXAMPLE = ROOT / "examples" / "scenarios" / "default.toml"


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
