"""Scenario files: TOML (``.toml``) or the same structure in JSON (``.json``).

The structure is documented in ``docs/scenario-format.md``; parsing and validation errors
name the file, the field, the rule and the value. The default scenario (the paper's setting)
ships with the package as ``uavap/data/default.toml``: :func:`default_scenario`.
"""

from __future__ import annotations

import json
import os
import tomllib
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path, PurePosixPath
from typing import Any

from uavap.errors import FileFormatError, ValidationError
from uavap.model.scenario import Scenario

#: A scenario file: a path, or a resource of an installed package (importlib.resources).
ScenarioSource = str | os.PathLike[str] | Traversable


def read_structured(path: ScenarioSource) -> dict[str, Any]:
    """Parse a TOML or JSON file (a path or a package resource) into plain data, by its suffix.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FileFormatError
        On a syntax error or an unsupported suffix; the message names the file.
    """
    file = Path(path) if isinstance(path, str | os.PathLike) else path
    suffix = PurePosixPath(file.name).suffix.lower()
    if suffix not in {".toml", ".json"}:
        raise FileFormatError(f"{file}: unsupported file type {suffix!r}; use .toml or .json")
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{file}: no such file") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise FileFormatError(f"{file}: not UTF-8 text ({err})") from None
    try:
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise FileFormatError(f"{file}: invalid TOML: {err}") from None
    except json.JSONDecodeError as err:
        raise FileFormatError(f"{file}: invalid JSON: {err}") from None
    if not isinstance(data, dict):
        raise FileFormatError(f"{file}: the top level must be a table/object")
    return data


def load_scenario(path: ScenarioSource) -> Scenario:
    """Load and validate a scenario file (TOML or JSON; a path or a package resource).

    Raises
    ------
    FileNotFoundError, FileFormatError
        When the file is missing or cannot be parsed.
    ValidationError
        When a field is missing, unknown or invalid; the message starts with the file name.
    """
    data = read_structured(path)
    try:
        return Scenario.from_dict(data)
    except ValidationError as err:
        raise err.with_source(str(path)) from None


def default_scenario_file() -> Traversable:
    """The packaged default scenario file, ``uavap/data/default.toml``, as a resource.

    A file of the installed package (found with :mod:`importlib.resources`, so it does not
    need a source tree); ``examples/scenarios/default.toml`` is a byte-identical copy.
    """
    return files("uavap") / "data" / "default.toml"


def default_scenario() -> Scenario:
    """The default scenario: the paper's Section VI setting with uavap's own user coordinates.

    Start (0, 0), end (8, 8), V = h = 1, P = sigma^2 = 1, alpha = 2, five users of weight 1,
    T = 24 (``docs/scenario-format.md``). Loaded from :func:`default_scenario_file`.
    """
    return load_scenario(default_scenario_file())


def scenario_to_json(scenario: Scenario) -> str:
    """The scenario as JSON text in the scenario-file structure."""
    return json.dumps(scenario.to_dict(), indent=2) + "\n"
