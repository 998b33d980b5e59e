"""Result JSON: written atomically; readable back into a :class:`~uavap.solvers.Result`.

Keys: ``format, method, status, message, success, guarantee, verdict, throughput,
objective ({kind, value}), upper_bound, gap, times, waypoints, per_user_bits, feasibility,
stats, multipliers, scenario`` (the scenario in the same structure as a scenario file), and
where the scenario's channel has a bandwidth ``throughput_bits, per_user_throughput_bits,
average_rate_bit_s`` (:func:`bits_fields`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from uavap.errors import FileFormatError, ValidationError
from uavap.io.atomic import atomic_write_text
from uavap.io.scenarios import read_structured
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Multipliers, Result, make_result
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
        }
    )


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


def load_result(path: str | os.PathLike[str]) -> Result:
    """Read a result JSON back; the throughput is re-evaluated from its trajectory."""
    data = read_structured(path)
    missing = [k for k in ("method", "status", "times", "waypoints", "scenario") if k not in data]
    if missing:
        raise FileFormatError(f"{path}: not a uavap result (missing {', '.join(missing)})")
    try:
        scenario = Scenario.from_dict(data["scenario"])
        trajectory = Trajectory(np.asarray(data["times"]), np.asarray(data["waypoints"]))
    except ValidationError as err:
        raise err.with_source(str(path)) from None
    except (TypeError, ValueError) as err:
        raise FileFormatError(f"{path}: malformed times/waypoints ({err})") from None
    stats = dict(data.get("stats") or {})
    raw = data.get("multipliers")
    if raw is None and "speed_multipliers" in stats:  # files of uavap before the protocol
        raw = {"speed": stats.pop("speed_multipliers")}
    try:
        multipliers = None if raw is None else Multipliers(
            np.asarray(raw["speed"], dtype=float), raw.get("objective"))
    except (TypeError, ValueError, KeyError, AttributeError) as err:
        raise FileFormatError(f"{path}: malformed multipliers ({err})") from None
    result = make_result(
        scenario,
        trajectory,
        method=str(data["method"]),
        status=str(data["status"]),
        message=str(data.get("message", "")),
        stats=stats,
        multipliers=multipliers,
    )
    if data.get("upper_bound") is not None:
        result = dataclasses.replace(result, upper_bound=float(data["upper_bound"]))
    return result
