"""Scenario files: TOML (``.toml``) or the same structure in JSON (``.json``).

The structure is documented in ``docs/scenario-format.md``; parsing and validation errors
name the file, the field, the rule and the value.
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Any

from uavap.errors import FileFormatError, ValidationError
from uavap.model.scenario import Scenario


def read_structured(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a TOML or JSON file into plain data, by its suffix.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FileFormatError
        On a syntax error or an unsupported suffix; the message names the file.
    """
    file = Path(path)
    suffix = file.suffix.lower()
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


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Load and validate a scenario file (TOML or JSON).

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


def scenario_to_json(scenario: Scenario) -> str:
    """The scenario as JSON text in the scenario-file structure."""
    return json.dumps(scenario.to_dict(), indent=2) + "\n"
