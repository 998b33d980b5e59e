"""The problem model: scenario, channel, trajectory and evaluation (numpy only, no solver)."""

from uavap.model.channel import (
    rates,
    snr,
    sum_rate,
    sum_rate_gradient,
    sum_rate_grid,
    sum_rate_hessian,
)
from uavap.model.evaluation import (
    Evaluation,
    FeasibilityReport,
    check_feasibility,
    evaluate,
    per_user_bits,
    throughput,
)
from uavap.model.scenario import Channel, Scenario, Uav, User
from uavap.model.trajectory import Trajectory

__all__ = [
    "Channel",
    "Evaluation",
    "FeasibilityReport",
    "Scenario",
    "Trajectory",
    "Uav",
    "User",
    "check_feasibility",
    "evaluate",
    "per_user_bits",
    "rates",
    "snr",
    "sum_rate",
    "sum_rate_gradient",
    "sum_rate_grid",
    "sum_rate_hessian",
    "throughput",
]
