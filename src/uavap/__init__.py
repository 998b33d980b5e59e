"""uavap: throughput-optimal trajectories for a UAV-mounted wireless access point.

``import uavap`` is cheap: the model and the front door load on first use of a name
(PEP 562), and no solver library (CasADi, CVXPY, numba), Dask, SciPy or matplotlib is
imported until a method, a figure or a sweep needs it.
"""

from __future__ import annotations

import importlib
from typing import Any

from uavap._version import __version__
from uavap.errors import (
    FileFormatError,
    SweepError,
    UavapError,
    UnsupportedProblemError,
    ValidationError,
)

#: Public name -> the module that defines it (imported when the name is first used).
_LAZY = {
    "Channel": "uavap.model",
    "Scenario": "uavap.model",
    "Trajectory": "uavap.model",
    "Uav": "uavap.model",
    "User": "uavap.model",
    "check_feasibility": "uavap.model",
    "evaluate": "uavap.model",
    "sum_rate": "uavap.model",
    "throughput": "uavap.model",
    "Objective": "uavap.model",
    "WeightedSumRate": "uavap.model",
    "Constraint": "uavap.model",
    "StaticOptimum": "uavap.analysis.static",
    "static_optimum": "uavap.analysis.static",
    "Result": "uavap.result",
    "methods": "uavap.solvers",
    "solve": "uavap.solvers",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'uavap' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "FileFormatError",
    "SweepError",
    "UavapError",
    "UnsupportedProblemError",
    "ValidationError",
    "__version__",
    *_LAZY,
]
