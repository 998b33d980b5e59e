"""The problem model: scenario, channel, trajectory and evaluation (numpy only, no solver)."""

from uavap.model.channel import (
    rates,
    snr,
    sum_rate,
    sum_rate_gradient,
    sum_rate_grid,
    sum_rate_hessian,
)
from uavap.model.constraints import (
    Constraint,
    ConstraintCheck,
    FixedEndpoints,
    SpeedLimit,
    constraint_kinds,
    register_constraint,
)
from uavap.model.evaluation import (
    Evaluation,
    FeasibilityReport,
    check_feasibility,
    evaluate,
    per_user_bits,
    throughput,
)
from uavap.model.objective import (
    Objective,
    SmoothForm,
    WeightedSumRate,
    objective_kinds,
    register_objective,
)
from uavap.model.scenario import Channel, Scenario, Uav, User
from uavap.model.trajectory import Trajectory

__all__ = [
    "Channel",
    "Constraint",
    "ConstraintCheck",
    "Evaluation",
    "FeasibilityReport",
    "FixedEndpoints",
    "Objective",
    "Scenario",
    "SmoothForm",
    "SpeedLimit",
    "Trajectory",
    "Uav",
    "User",
    "WeightedSumRate",
    "check_feasibility",
    "constraint_kinds",
    "evaluate",
    "objective_kinds",
    "per_user_bits",
    "rates",
    "register_constraint",
    "register_objective",
    "snr",
    "sum_rate",
    "sum_rate_gradient",
    "sum_rate_grid",
    "sum_rate_hessian",
    "throughput",
]
