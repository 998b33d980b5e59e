"""File formats: scenario files (TOML/JSON) and result JSON. The only package that parses files."""

from uavap.io.atomic import atomic_path, atomic_write_text
from uavap.io.results import load_result, result_to_dict, write_result
from uavap.io.scenarios import (
    default_scenario,
    default_scenario_file,
    load_scenario,
    scenario_to_json,
)
from uavap.io.template import scenario_template, write_template

__all__ = [
    "atomic_path",
    "atomic_write_text",
    "default_scenario",
    "default_scenario_file",
    "load_result",
    "load_scenario",
    "result_to_dict",
    "scenario_template",
    "scenario_to_json",
    "write_result",
    "write_template",
]
