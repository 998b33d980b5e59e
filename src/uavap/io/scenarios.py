"""Scenario files: TOML (``.toml``) or the same structure in JSON (``.json``).

The structure is documented in ``docs/scenario-format.md``; parsing and validation errors
name the file, the field, the rule and the value. The default scenario (the paper's setting)
ships with the package as ``uavap/data/default.toml``: :func:`default_scenario`.
"""

from __future__ import annotations

import json
import os
import stat
import tomllib
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path, PurePosixPath
from typing import Any

from uavap.errors import FileAccessError, FileFormatError, ValidationError
from uavap.model.scenario import Scenario

#: A scenario file: a path, or a resource of an installed package (importlib.resources).
ScenarioSource = str | os.PathLike[str] | Traversable


#: Largest scenario, sweep or result file read (bytes); larger files are refused unread.
MAX_FILE_BYTES = 64 * 2**20
#: Deepest nesting of tables and lists in a file (a scenario file needs 4).
MAX_NESTING = 32


def _nesting_depth(data: Any) -> int:
    """How deeply tables and lists nest in ``data`` (iterative: no recursion limit)."""
    deepest = 0
    stack = [(data, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth)
        if deepest > MAX_NESTING:
            break
        stack.extend((child, depth + 1) for child in children)
    return deepest


def _read_bytes(file: Any) -> bytes:
    """The bytes of ``file`` (a path or a resource), refusing what is not a small file."""
    if not isinstance(file, Path):
        return file.read_bytes()  # a package resource
    try:
        info = file.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise FileAccessError(file, "read", kind)
        if info.st_size > MAX_FILE_BYTES:
            raise FileFormatError(f"{file}: too large ({info.st_size:,} bytes; the limit is "
                                  f"{MAX_FILE_BYTES:,})")
        with open(file, "rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise FileNotFoundError(f"{file}: no such file") from None
    except FileAccessError:
        raise
    except OSError as err:
        raise FileAccessError.from_os_error(file, "read", err) from None
    if len(raw) > MAX_FILE_BYTES:
        raise FileFormatError(f"{file}: too large (more than {MAX_FILE_BYTES:,} bytes)")
    return raw


def read_structured(path: ScenarioSource) -> dict[str, Any]:
    """Parse a TOML or JSON file (a path or a package resource) into plain data, by its suffix.

    Files larger than :data:`MAX_FILE_BYTES` or nested deeper than :data:`MAX_NESTING` are
    refused.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FileAccessError
        If it cannot be read (a folder, no permission, a symlink loop, not a regular file).
    FileFormatError
        On a syntax error, an unsupported suffix, too large a file or too deep a nesting;
        the message names the file.
    """
    file = Path(path) if isinstance(path, str | os.PathLike) else path
    suffix = PurePosixPath(file.name).suffix.lower()
    if suffix not in {".toml", ".json"}:
        raise FileFormatError(f"{file}: unsupported file type {suffix!r}; use .toml or .json")
    raw = _read_bytes(file)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise FileFormatError(f"{file}: not UTF-8 text ({err})") from None
    try:
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise FileFormatError(f"{file}: invalid TOML: {err}") from None
    except json.JSONDecodeError as err:
        raise FileFormatError(f"{file}: invalid JSON: {err}") from None
    except RecursionError:
        raise FileFormatError(f"{file}: nested too deeply (the limit is {MAX_NESTING} levels "
                              "of tables and lists)") from None
    except ValueError as err:  # e.g. an integer literal of more than 4300 digits
        raise FileFormatError(f"{file}: invalid {suffix[1:].upper()}: {err}") from None
    if not isinstance(data, dict):
        raise FileFormatError(f"{file}: the top level must be a table/object")
    if _nesting_depth(data) > MAX_NESTING:
        raise FileFormatError(f"{file}: nested too deeply (the limit is {MAX_NESTING} levels "
                              "of tables and lists)")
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
