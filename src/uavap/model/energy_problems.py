"""Energy in the problem: the ``energy_budget`` constraint and the energy objectives.

With a propulsion model (``[uav.propulsion]``, :mod:`uavap.model.energy`) every plan has an
exact energy ``E = sum_i P(v_i) dt_i``. This module registers

- the constraint ``[[constraints]] kind = "energy_budget", joules = E_max``: ``E <= E_max``
  (margin ``1 - E / E_max``, exact for the piecewise-linear plan);
- the objective ``energy_efficiency``: maximise ``sum_k w_k b_k / E`` (bit/Hz per joule;
  with a bandwidth B, B times that many bits per joule), solved directly as a ratio;
- the objective ``min_energy``: minimise ``E`` subject to ``b_k >= D_k`` for every user with
  ``w_k > 0`` at the scenario's horizon (the data-collection problem of Zeng, Xu and Zhang
  2019 with the mission time fixed).

Bounds. Every admissible plan spends at least the energy of the cheapest flight of the
horizon (:func:`uavap.model.energy.cheapest_flight`, rigorous), so ``min_energy`` has that
lower bound and ``energy_efficiency`` the upper bound ``sum_k w_k B_k / E_min`` from upper
bounds ``B_k`` of the users' bits. Both are cheap; neither is tight in general (the first
ignores the demands, the second pairs the most bits with the least energy).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from uavap.errors import MISSING, ValidationError
from uavap.model.constraints import Constraint, register_constraint
from uavap.model.energy import CheapestFlight, cheapest_flight, trajectory_energy
from uavap.model.objective import (
    Objective,
    SmoothForm,
    _require_demands,
    _served,
    register_objective,
)


def _require_propulsion(scenario: Any, what: str) -> None:
    if scenario.propulsion is None:
        raise ValidationError("uav.propulsion", f"is required by {what} (a [uav.propulsion] "
                              "table, e.g. model = \"rotary_wing\")", MISSING)


def scenario_cheapest_flight(scenario: Any) -> CheapestFlight:
    """The cheapest admissible flight of the scenario's horizon (needs a propulsion model)."""
    return cheapest_flight(scenario.propulsion, scenario.uav.travel_distance,
                           scenario.horizon, scenario.uav.max_speed)


def peak_rates(scenario: Any) -> np.ndarray:
    """``log2(1 + g_k h^-alpha)``: every user's rate straight above it, (K,)."""
    h = scenario.uav.altitude
    return np.log1p(scenario.snr_gains * h ** (-scenario.channel.path_loss_exponent)) \
        / math.log(2.0)


@register_constraint
@dataclass(frozen=True)
class EnergyBudget(Constraint):
    """``E <= joules``: the plan's exact propulsion energy within the battery's budget.

    Parameters
    ----------
    joules : float
        The budget E_max > 0 in J.
    """

    joules: float
    kind: ClassVar[str] = "energy_budget"
    tolerance: ClassVar[float] = 1e-9

    def __post_init__(self) -> None:
        value = self.joules
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                             np.floating)):
            raise ValidationError("joules", "must be a number", value)
        try:
            out = float(value)
        except OverflowError:
            raise ValidationError("joules", "must be a finite number", value) from None
        if not (math.isfinite(out) and out > 0):
            raise ValidationError("joules", "must be a finite number > 0", out)
        object.__setattr__(self, "joules", out)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str) -> EnergyBudget:
        """Build from ``{kind = "energy_budget", joules = E}``."""
        for key in data:
            if key not in ("kind", "joules"):
                raise ValidationError(f"{where}.{key}", "is not a field of energy_budget "
                                      "(it takes joules)", data[key])
        if "joules" not in data:
            raise ValidationError(f"{where}.joules", "is required (the budget in J)", MISSING)
        try:
            return cls(joules=data["joules"])
        except ValidationError as err:
            raise ValidationError(f"{where}.{err.field}", err.rule, err.value) from None

    def validate(self, scenario: Any) -> None:
        """A propulsion model, and a budget that some admissible plan fits (the horizon check).

        Like the horizon itself (``T >= |end - start| / V``): a budget below the least
        energy of any admissible flight of the horizon (:func:`cheapest_flight`) is refused
        with that minimum and how it is flown.
        """
        _require_propulsion(scenario, "constraint 'energy_budget'")
        cheapest = scenario_cheapest_flight(scenario)
        if self.joules < cheapest.lower_bound:
            speeds = " and ".join(f"{v:.4g} m/s" for v in cheapest.speeds)
            index = next(i for i, c in enumerate(scenario.constraints) if c is self)
            raise ValidationError(
                f"constraints[{index}].joules",
                f"must be >= {cheapest.energy:.6g} J, the least energy of any "
                f"admissible flight of T = {scenario.horizon:.6g} s (a path of "
                f"{cheapest.path_length:.6g} m at {speeds}): no plan fits the budget",
                self.joules)

    def margins(self, scenario: Any, trajectory: Any) -> np.ndarray:
        """``[1 - E / joules]`` with E the plan's exact energy."""
        energy = trajectory_energy(scenario.propulsion, trajectory)
        return np.array([1.0 - energy / self.joules])

    @property
    def name(self) -> str:
        """``energy_budget``."""
        return self.kind

    def describe(self) -> str:
        """One line for humans."""
        return f"propulsion energy at most {self.joules:.6g} J"

    def to_dict(self) -> dict[str, Any]:
        """The ``[[constraints]]`` table."""
        return {"kind": self.kind, "joules": self.joules}


def energy_budgets(scenario: Any) -> list[EnergyBudget]:
    """The scenario's energy budgets (the smallest decides)."""
    return [c for c in scenario.constraints if isinstance(c, EnergyBudget)]


@dataclass(frozen=True)
class EnergyEfficiency(Objective):
    """Bits per joule: ``sum_k w_k b_k / E`` (bit/Hz per J), E the exact propulsion energy."""

    kind: ClassVar[str] = "energy_efficiency"
    monotone: ClassVar[bool] = False
    uses_energy: ClassVar[bool] = True
    unit: ClassVar[str] = "bit/Hz/J"

    def validate(self, scenario: Any) -> None:
        """The scenario needs a propulsion model."""
        _require_propulsion(scenario, "objective 'energy_efficiency'")

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """Not defined by the bits alone: use :meth:`plan_value`."""
        raise ValueError("energy_efficiency needs the plan's energy: use plan_value")

    def plan_value(self, scenario: Any, bits: np.ndarray, energy: float | None) -> float:
        """``w . bits / energy``."""
        if energy is None or not energy > 0:
            return math.nan
        return float(np.asarray(bits, dtype=float) @ scenario.weights) / float(energy)

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """Maximise ``t / e`` with ``t <= sum_k w_k b_k`` and ``e >= E`` (lifted).

        The ratio of the two sums themselves would couple every waypoint with every other
        in the Hessian (dense); lifted into two auxiliary variables the ratio acts on them
        alone and the rows stay sparse. The energy row is in bit/Hz (times
        ``C_ref / P(0)``); one step's share of the objective is ``delta C_ref / E``.
        """
        weights = [float(w) for w in scenario.weights]
        reference = float(scenario.weights @ peak_rates(scenario))
        factor = reference / float(scenario.propulsion.power(0.0))

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any, energy: Any) -> Any:
            return aux[0] / aux[1]

        def constraints(bits: Sequence[Any], aux: Sequence[Any], ops: Any,
                        energy: Any) -> list[Any]:
            total = sum(w * b for w, b in zip(weights, bits, strict=True) if w != 0.0)
            return [total - aux[0], (aux[1] - energy) * factor]

        def aux_start(bits: np.ndarray, energy: float) -> np.ndarray:
            total = float(np.asarray(bits, dtype=float) @ scenario.weights)
            return np.array([total * (1 - 1e-6), energy * (1 + 1e-6)])

        def scale(bits: np.ndarray, energy: float, delta: float) -> float:
            return delta * reference / energy

        return SmoothForm(2, objective, constraints, aux_start, aux_lower=0.0,
                          uses_energy=True, scale=scale)

    def bound(self, scenario: Any, bits_bound: np.ndarray) -> float | None:
        """``w . B / E_min``: the most bits over the least energy of any admissible plan."""
        least = scenario_cheapest_flight(scenario).lower_bound
        if not least > 0:
            return None
        return float(np.asarray(bits_bound, dtype=float) @ scenario.weights) / least

    def bits_gradient(self, scenario: Any, bits: np.ndarray) -> np.ndarray | None:
        """None: the gradient needs the energy (``w / E``)."""
        return None

    def describe(self) -> str:
        """One line for humans."""
        return "energy efficiency: the weighted sum of the users' bits per joule"


@dataclass(frozen=True)
class MinEnergy(Objective):
    """Minimum energy: the least propulsion energy that collects every demand, ``b_k >= D_k``.

    The horizon is the scenario's (fixed); the value of a plan is its exact energy when every
    served user's demand is met (to a relative 1e-9), else infinity.
    """

    kind: ClassVar[str] = "min_energy"
    sense: ClassVar[str] = "min"
    monotone: ClassVar[bool] = False
    uses_energy: ClassVar[bool] = True
    unit: ClassVar[str] = "J"

    def validate(self, scenario: Any) -> None:
        """A propulsion model and a demand for every served user."""
        _require_propulsion(scenario, "objective 'min_energy'")
        _require_demands(scenario, self.kind, _served(scenario))

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """Not defined by the bits alone: use :meth:`plan_value`."""
        raise ValueError("min_energy needs the plan's energy: use plan_value")

    def plan_value(self, scenario: Any, bits: np.ndarray, energy: float | None) -> float:
        """The energy when every demand is met, else infinity."""
        served = _served(scenario)
        met = np.all(np.asarray(bits, dtype=float)[served]
                     >= scenario.demands[served] * (1 - 1e-9))
        if energy is None:
            return math.nan
        return float(energy) if met else math.inf

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """Maximise ``-E`` subject to ``(b_k - D_k) P_hover / R_k >= 0`` (rows in joules)."""
        served = [int(k) for k in _served(scenario)]
        demands = {k: float(scenario.demands[k]) for k in served}
        hover = float(scenario.propulsion.power(0.0))
        peaks = peak_rates(scenario)
        factor = {k: hover / float(peaks[k]) for k in served}

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any, energy: Any) -> Any:
            return -energy

        def constraints(bits: Sequence[Any], aux: Sequence[Any], ops: Any,
                        energy: Any) -> list[Any]:
            return [(bits[k] - demands[k]) * factor[k] for k in served]

        def scale(bits: np.ndarray, energy: float, delta: float) -> float:
            return delta * hover

        return SmoothForm(0, objective, constraints, lambda bits, energy: np.zeros(0),
                          uses_energy=True, scale=scale)

    def bound(self, scenario: Any, bits_bound: np.ndarray) -> float | None:
        """The energy of the cheapest admissible flight (a lower bound; demands ignored)."""
        return scenario_cheapest_flight(scenario).lower_bound

    def bits_gradient(self, scenario: Any, bits: np.ndarray) -> np.ndarray | None:
        """None (the objective is the energy)."""
        return None

    def gap(self, scenario: Any, value: float, bound: float) -> float | None:
        """``(value - bound) / value``: the bound is a proven lower bound of the energy."""
        return None if value == 0 else (value - bound) / abs(value)

    def describe(self) -> str:
        """One line for humans."""
        return "minimum propulsion energy that collects every user's demand"


for _cls in (EnergyEfficiency, MinEnergy):
    register_objective(_cls)


def plan_energy(scenario: Any, trajectory: Any) -> float | None:
    """The exact propulsion energy of a plan in J, or None without a propulsion model."""
    if scenario.propulsion is None:
        return None
    return trajectory_energy(scenario.propulsion, trajectory)


def objective_value(scenario: Any, bits: np.ndarray, trajectory: Any) -> float:
    """The scenario's objective for a plan: :meth:`Objective.plan_value` with its energy."""
    objective = scenario.objective
    if not objective.uses_energy:
        return float(objective.value(scenario, bits))
    return float(objective.plan_value(scenario, bits, plan_energy(scenario, trajectory)))


__all__ = [
    "EnergyBudget",
    "EnergyEfficiency",
    "MinEnergy",
    "energy_budgets",
    "objective_value",
    "peak_rates",
    "plan_energy",
    "scenario_cheapest_flight",
]
