"""Result JSON: written atomically; readable back into a :class:`~uavap.solvers.Result`.

Keys: ``format, method, status, message, success, guarantee, verdict, throughput,
objective ({kind, value}), upper_bound, gap, times, waypoints, per_user_bits, feasibility,
stats, multipliers, scenario`` (the scenario in the same structure as a scenario file), and
where the scenario's channel has a bandwidth ``throughput_bits, per_user_throughput_bits,
average_rate_bit_s`` (:func:`bits_fields`), and where it has a propulsion model
``energy_j, average_power_w`` (and ``bits_per_joule`` with a bandwidth, :func:`energy_fields`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from uavap.errors import FileFormatError, ValidationError
from uavap.io.atomic import atomic_write_text
from uavap.io.scenarios import read_structured
from uavap.model.limits import COORDINATE_RANGE, MAGNITUDE_MAX
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import STATUSES, Multipliers, Result, make_result
from uavap.util import jsonable

FORMAT = "uavap-result/1"


def result_to_dict(result: Result) -> dict[str, Any]:
    """Plain-data form of a Result."""
    return jsonable(
        {
            "format": FORMAT,
            "method": result.method,
            "status": result.status,
            "message": result.message,
            "success": result.success,
            "guarantee": result.guarantee,
            "verdict": result.verdict,
            "throughput": result.throughput,
            "objective": {"kind": result.scenario.objective.kind, "value": result.objective},
            "upper_bound": result.upper_bound,
            "gap": result.gap,
            "times": result.trajectory.times,
            "waypoints": result.trajectory.waypoints,
            "per_user_bits": result.per_user_bits,
            "feasibility": result.feasibility,
            "stats": result.stats,
            "multipliers": None if result.multipliers is None else result.multipliers.to_dict(),
            "scenario": result.scenario.to_dict(),
            **bits_fields(result),
            **energy_fields(result),
        }
    )


def energy_fields(result: Result) -> dict[str, Any]:
    """``energy_j`` (exact propulsion energy, J) and ``average_power_w``, with a propulsion model.

    With a bandwidth also ``bits_per_joule`` (the weighted sum's bits per joule).
    """
    if result.energy_j is None:
        return {}
    out: dict[str, Any] = {"energy_j": result.energy_j,
                           "average_power_w": result.energy_j / result.trajectory.horizon}
    if result.throughput_bits is not None and result.energy_j > 0:
        out["bits_per_joule"] = result.throughput_bits / result.energy_j
    return out


def bits_fields(result: Result) -> dict[str, Any]:
    """The result JSON's amounts in bits, where the scenario has a bandwidth (else none).

    ``throughput_bits`` (the weighted sum), ``per_user_throughput_bits`` and
    ``average_rate_bit_s`` (``throughput_bits / T``).
    """
    if result.throughput_bits is None:
        return {}
    return {"throughput_bits": result.throughput_bits,
            "per_user_throughput_bits": result.per_user_throughput_bits,
            "average_rate_bit_s": result.throughput_bits / result.trajectory.horizon}


def result_to_json(result: Result) -> str:
    """The result JSON text."""
    return json.dumps(result_to_dict(result), indent=2) + "\n"


def write_result(path: str | os.PathLike[str], result: Result) -> Path:
    """Write the result JSON atomically (temporary file + rename); return the path."""
    atomic_write_text(path, result_to_json(result))
    return Path(path)


def _finite_number(value: Any, name: str) -> float:
    """A finite JSON number (not a boolean, not a string), else a ValidationError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValidationError(name, "must be a number", value)
    try:
        out = float(value)
    except OverflowError:
        raise ValidationError(name, "must be a finite number", value) from None
    if not math.isfinite(out):
        raise ValidationError(name, "must be finite", value)
    return out


def _number_list(value: Any, name: str, *, limit: float) -> np.ndarray:
    """A list of finite numbers of magnitude at most ``limit``, as float64."""
    if not isinstance(value, list):
        raise ValidationError(name, "must be a list of numbers", value)
    out = np.empty(len(value))
    for index, item in enumerate(value):
        out[index] = _finite_number(item, f"{name}[{index}]")
        if abs(out[index]) > limit:
            raise ValidationError(f"{name}[{index}]", f"must be at most {limit:g} in magnitude",
                                  item)
    return out


def _optional_number(data: Mapping[str, Any], key: str) -> float | None:
    value = data.get(key)
    return None if value is None else _finite_number(value, key)


def _check_result_data(data: Mapping[str, Any], scenario: Scenario) -> tuple[Trajectory, Any]:
    """Validate the fields of a result file; return its trajectory and multipliers."""
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise ValidationError("format", f"must be {FORMAT!r}", fmt)
    for key in ("method", "message"):
        if key in data and not isinstance(data[key], str):
            raise ValidationError(key, "must be a string", data[key])
    if not data["method"]:
        raise ValidationError("method", "must be a non-empty string", data["method"])
    status = data["status"]
    if not isinstance(status, str) or status not in STATUSES:
        raise ValidationError("status", "must be one of " + ", ".join(sorted(STATUSES)), status)
    if "success" in data and data["success"] is not None and not isinstance(data["success"],
                                                                          bool):
        raise ValidationError("success", "must be true or false", data["success"])
    for key in ("throughput", "upper_bound", "gap"):
        _optional_number(data, key)
    objective = data.get("objective")
    if objective is not None:
        if not isinstance(objective, Mapping):
            raise ValidationError("objective", "must be a table {kind, value}", objective)
        if "value" in objective and objective["value"] is not None:
            _finite_number(objective["value"], "objective.value")
        if "kind" in objective and objective["kind"] != scenario.objective.kind:
            raise ValidationError("objective.kind", "must be the scenario's objective kind "
                                  f"{scenario.objective.kind!r}", objective["kind"])
    for key in ("feasibility",):
        if data.get(key) is not None and not isinstance(data[key], Mapping):
            raise ValidationError(key, "must be a table", data[key])
    if data.get("per_user_bits") is not None:
        bits = _number_list(data["per_user_bits"], "per_user_bits", limit=math.inf)
        if bits.size != scenario.n_users:
            raise ValidationError("per_user_bits", f"must have one entry per user "
                                  f"({scenario.n_users})", bits.size)
    # The plan: times strictly increasing from 0, waypoints [x, y] within the scenario's scale.
    times = _number_list(data["times"], "times", limit=MAGNITUDE_MAX)
    raw_points = data["waypoints"]
    if not isinstance(raw_points, list):
        raise ValidationError("waypoints", "must be a list of points [x, y]", raw_points)
    if len(raw_points) != times.size:
        raise ValidationError("waypoints", f"must have one point per time ({times.size})",
                              len(raw_points))
    far = COORDINATE_RANGE * scenario.uav.altitude
    points = np.empty((len(raw_points), 2))
    for index, point in enumerate(raw_points):
        if not isinstance(point, list) or len(point) != 2:
            raise ValidationError(f"waypoints[{index}]", "must be a point [x, y]", point)
        for j in range(2):
            points[index, j] = _finite_number(point[j], f"waypoints[{index}][{j}]")
        if np.abs(points[index]).max() > far:
            raise ValidationError(f"waypoints[{index}]", f"must be within {COORDINATE_RANGE:g} "
                                  f"altitudes ({far:.6g}) of the origin", point)
    trajectory = Trajectory(times, points)
    # A step shorter than the float spacing of the horizon cannot come from a plan (and its
    # speed would overflow).
    shortest = 1e-16 * trajectory.horizon
    steps = np.diff(times)
    if np.any(steps < shortest):
        bad = int(np.argmax(steps < shortest)) + 1
        raise ValidationError(f"times[{bad}]", f"must be at least {shortest:.3g} (1e-16 of the "
                              f"horizon) after times[{bad - 1}] = {float(times[bad - 1])!r}",
                              float(times[bad]))
    # Multipliers (files of uavap before the protocol kept them in stats).
    stats = data.get("stats")
    if stats is not None and not isinstance(stats, Mapping):
        raise ValidationError("stats", "must be a table", stats)
    raw = data.get("multipliers")
    if raw is None and stats and "speed_multipliers" in stats:
        raw = {"speed": stats["speed_multipliers"]}
    if raw is None:
        return trajectory, None
    if not isinstance(raw, Mapping) or "speed" not in raw:
        raise ValidationError("multipliers", "must be a table {speed, objective} or null", raw)
    speed = _number_list(raw["speed"], "multipliers.speed", limit=MAGNITUDE_MAX)
    if speed.size != trajectory.n_segments:
        raise ValidationError("multipliers.speed", f"must have one entry per segment "
                              f"({trajectory.n_segments})", speed.size)
    extra = raw.get("objective")
    if extra is not None:
        extra = _number_list(extra, "multipliers.objective", limit=MAGNITUDE_MAX)
    return trajectory, Multipliers(speed, extra)


def load_result(path: str | os.PathLike[str]) -> Result:
    """Read a result JSON back; the throughput is re-evaluated from its trajectory.

    The file is validated as strictly as a scenario file: the known fields must have their
    types (numbers finite, never booleans or strings; ``status`` a known status word;
    ``times`` strictly increasing from 0; one waypoint per time within the scenario's
    coordinate limits; ``stats`` a table; multipliers one per segment). Unknown fields
    are ignored (a newer uavap may write more).

    Raises
    ------
    FileNotFoundError, FileAccessError, FileFormatError
        When the file is missing, unreadable or not JSON/TOML.
    ValidationError
        Naming the file and the field that is wrong (``times[3]``, ``scenario.horizon``).
    """
    data = read_structured(path)
    missing = [k for k in ("method", "status", "times", "waypoints", "scenario") if k not in data]
    if missing:
        raise FileFormatError(f"{path}: not a uavap result (missing {', '.join(missing)})")
    try:
        scenario = Scenario.from_dict(data["scenario"])
    except ValidationError as err:
        raise ValidationError(f"scenario.{err.field}", err.rule, err.value,
                              str(path)) from None
    try:
        trajectory, multipliers = _check_result_data(data, scenario)
        stats = dict(data.get("stats") or {})
        stats.pop("speed_multipliers", None)
        result = make_result(
            scenario,
            trajectory,
            method=data["method"],
            status=data["status"],
            message=data.get("message", ""),
            stats=stats,
            multipliers=multipliers,
        )
    except ValidationError as err:
        raise err.with_source(str(path)) from None
    if data.get("upper_bound") is not None:
        result = dataclasses.replace(result, upper_bound=float(data["upper_bound"]))
    return result
