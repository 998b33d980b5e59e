"""uavap: throughput-optimal trajectories for a UAV-mounted wireless access point."""

from importlib.metadata import PackageNotFoundError, version

from uavap.analysis.static import StaticOptimum, static_optimum
from uavap.errors import FileFormatError, ValidationError
from uavap.model import (
    Channel,
    Scenario,
    Trajectory,
    Uav,
    User,
    check_feasibility,
    evaluate,
    sum_rate,
    throughput,
)
from uavap.solvers import Result, methods, solve

try:
    __version__ = version("uavap")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0+unknown"

__all__ = [
    "Channel",
    "FileFormatError",
    "Result",
    "Scenario",
    "StaticOptimum",
    "Trajectory",
    "Uav",
    "User",
    "ValidationError",
    "__version__",
    "check_feasibility",
    "evaluate",
    "methods",
    "solve",
    "static_optimum",
    "sum_rate",
    "throughput",
]
