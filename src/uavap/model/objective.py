"""Objectives: what a plan maximises, as a function of the per-user bits.

The evaluator integrates every user's rate over the flight once (the per-user bits
``b_k``); an :class:`Objective` turns those bits into the number that is maximised. Every
consumer reads the objective through this one interface:

* :meth:`Objective.value` — the evaluator, ``Result``, the checks and the sweeps;
* :attr:`Objective.additive` and :meth:`Objective.rate_weights` — an objective linear in the
  bits, ``sum_k c_k b_k``, is the time integral of the point function ``sum_k c_k R_k(s)``:
  the DP's rewards, the lens bound and the static optimum need exactly that form;
* :meth:`Objective.smooth_form` — a smooth transcription for gradient methods (the NLP):
  an objective of the bits and of auxiliary (epigraph) variables, with smooth constraints
  ``>= 0``; written with Python operators and the functions of an ``ops`` namespace, so the
  same code builds CasADi expressions and evaluates numpy floats;
* :meth:`Objective.bound` — a rigorous upper bound from upper bounds of every user's bits
  (valid whenever the objective is non-decreasing in each ``b_k``).

A new objective is one subclass registered with :func:`register_objective`; the methods
that can solve it say so through their ``accepts`` (see docs/develop.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from uavap.errors import MISSING, ValidationError
from uavap.util import suggestion


@dataclass(frozen=True)
class SmoothForm:
    """A smooth transcription of an objective for gradient-based methods.

    Maximise ``objective(bits, aux, ops)`` over the plan and ``n_aux`` auxiliary variables
    subject to ``constraints(bits, aux, ops) >= 0`` (elementwise). ``bits`` and ``aux`` are
    sequences of scalars (CasADi symbols in the NLP, floats in numpy); ``ops`` offers
    ``log``, ``sqrt`` and ``exp`` for the matching backend.

    Attributes
    ----------
    n_aux : int
        Number of auxiliary variables (0 for a plain function of the bits).
    objective : callable
        ``(bits, aux, ops) -> scalar`` to maximise.
    constraints : callable
        ``(bits, aux, ops) -> list of scalars``, each ``>= 0`` at a feasible point.
    aux_start : callable
        ``(bits: ndarray) -> ndarray (n_aux,)``: feasible auxiliary values for given bits
        (``(bits, energy)`` when ``uses_energy``).
    aux_lower : float
        A lower bound of every auxiliary variable (``0.0`` keeps a logarithm's argument
        positive in every trial step of an interior point method); default none.
    uses_energy : bool
        The objective and constraints read the plan's propulsion energy: they are called
        ``(bits, aux, ops, energy)`` with ``energy`` in J (an expression in the NLP).
    scale : callable or None
        ``(bits, energy, delta) -> float``: the size of one time step's share of the
        objective, by which a gradient method divides the objective and these constraints;
        None: the method's default (from :meth:`Objective.bits_gradient`).
    """

    n_aux: int
    objective: Callable[..., Any]
    constraints: Callable[..., list[Any]]
    aux_start: Callable[..., np.ndarray]
    aux_lower: float = -math.inf
    uses_energy: bool = False
    scale: Callable[[np.ndarray, float, float], float] | None = None


#: The numpy backend of :class:`SmoothForm` (the NLP passes CasADi's functions instead).
NUMPY_OPS = type("NumpyOps", (), {"log": staticmethod(np.log), "sqrt": staticmethod(np.sqrt),
                                  "exp": staticmethod(np.exp)})()


class Objective:
    """Base class of the objectives (subclasses are frozen dataclasses).

    Attributes
    ----------
    kind : str
        The name in scenario files (``[objective] kind = "..."``).
    additive : bool
        The value is ``sum_k c_k b_k`` with ``c = rate_weights(scenario)``: the time integral
        of a function of the position. Required by the DP and the lens bound.
    monotone : bool
        Non-decreasing in every user's bits, so :meth:`bound` of upper bounds of the bits
        is an upper bound of the value.
    """

    kind: ClassVar[str] = ""
    additive: ClassVar[bool] = False
    monotone: ClassVar[bool] = True
    #: ``"max"``: the value is maximised (every objective but ``min_time``, minimised).
    sense: ClassVar[str] = "max"
    #: The horizon is the answer (``min_time``): solved through :meth:`surrogate` by a
    #: bisection on T (:mod:`uavap.solvers.mission`).
    horizon_free: ClassVar[bool] = False
    #: Unit of the value, for reports ("bit/Hz" for sums of bits, "" for logs, "s" for time).
    unit: ClassVar[str] = "bit/Hz"
    #: The value depends on the plan's propulsion energy too (:meth:`plan_value`).
    uses_energy: ClassVar[bool] = False

    def plan_value(self, scenario: Any, bits: np.ndarray, energy: float | None) -> float:
        """The value of a plan with per-user ``bits`` and propulsion ``energy`` (J or None).

        :meth:`value` for objectives of the bits alone; the energy objectives
        (:mod:`uavap.model.energy_problems`) override it.
        """
        return self.value(scenario, bits)

    def surrogate(self, scenario: Any) -> Objective:
        """The fixed-horizon objective a horizon-free objective is solved through."""
        return self

    def validate(self, scenario: Any) -> None:
        """Check the objective against a scenario (e.g. that users carry what it needs).

        Raises
        ------
        ValidationError
            Naming the field and the rule.
        """

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """The objective's value for per-user bits ``bits`` (K,)."""
        form = self.smooth_form(scenario)
        aux = form.aux_start(np.asarray(bits, dtype=float))
        return float(form.objective(list(bits), list(aux), NUMPY_OPS))

    def rate_weights(self, scenario: Any) -> np.ndarray | None:
        """``c`` with value ``= c . bits`` for an additive objective, else None."""
        return None

    def bits_gradient(self, scenario: Any, bits: np.ndarray) -> np.ndarray | None:
        """The gradient of the value in the bits at ``bits`` (K,), or None where it has none.

        A plan that is optimal for the objective is a KKT point of the weighted sum with
        these weights (the checks use them); objectives with kinks (max-min) have none and
        take the weights from the NLP's epigraph multipliers instead.
        """
        return self.rate_weights(scenario)

    def linear_majorant(self, scenario: Any, bits: np.ndarray,
                        multipliers: np.ndarray | None = None,
                        ) -> tuple[float, np.ndarray] | None:
        """``(a, c)`` with ``value(b) <= a + c . b`` for every ``b >= 0``, ``c >= 0``, or None.

        Chosen to touch the value at ``bits`` where it can (a supporting hyperplane of a
        concave objective; ``multipliers``: the NLP's of :meth:`smooth_form`'s rows, which
        pick the plane at a kink). Any such pair turns a bound of the weighted sum
        ``max c . b`` (the relaxed lattice) into a bound of this objective.
        """
        weights = self.rate_weights(scenario) if self.additive else None
        return None if weights is None else (0.0, np.asarray(weights, dtype=float))

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """The smooth transcription (see :class:`SmoothForm`)."""
        raise NotImplementedError(f"objective {self.kind!r} has no smooth form")

    def bound(self, scenario: Any, bits_bound: np.ndarray) -> float | None:
        """An upper bound of the value from upper bounds of every user's bits, or None."""
        if not self.monotone:
            return None
        return self.value(scenario, np.asarray(bits_bound, dtype=float))

    def gap(self, scenario: Any, value: float, bound: float) -> float | None:
        """The relative gap between a plan's ``value`` and the proven ``bound``, or None.

        ``(bound - value) / |bound|`` (maximised); objectives where a relative difference
        of values means nothing (sums of logarithms) or that are minimised override it.
        """
        return None if bound == 0 else (bound - value) / abs(bound)

    def describe(self) -> str:
        """One line for humans."""
        return self.kind

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, the ``[objective]`` table of a scenario file."""
        return {"kind": self.kind}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "objective") -> Objective:
        """Build from the ``[objective]`` table: ``kind`` and the dataclass's fields."""
        names = [f.name for f in dataclasses.fields(cls)] if dataclasses.is_dataclass(cls) else []
        for key in data:
            if key != "kind" and key not in names:
                tail = suggestion(key, names) if names else "; it takes none"
                raise ValidationError(f"{where}.{key}",
                                      f"is not a parameter of objective {cls.kind!r}{tail}",
                                      data[key])
        try:
            return cls(**{k: v for k, v in data.items() if k != "kind"})
        except ValidationError as err:
            raise ValidationError(f"{where}.{err.field}", err.rule, err.value) from None


def _served(scenario: Any) -> np.ndarray:
    """Indices of the users with a positive weight (share)."""
    return np.flatnonzero(scenario.weights > 0)


def _require_demands(scenario: Any, kind: str, users: Sequence[int] | None = None) -> None:
    for index in range(scenario.n_users) if users is None else users:
        if scenario.users[index].demand is None:
            raise ValidationError(f"users[{index}].demand",
                                  f"is required by objective {kind!r} (a number > 0)",
                                  MISSING)


@dataclass(frozen=True)
class WeightedSumRate(Objective):
    """The paper's objective: ``sum_k w_k b_k``, the integral of C(s(t)) = sum_k w_k R_k."""

    kind: ClassVar[str] = "weighted_sum"
    additive: ClassVar[bool] = True

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """``w . bits``."""
        return float(np.asarray(bits, dtype=float) @ scenario.weights)

    def rate_weights(self, scenario: Any) -> np.ndarray:
        """The user weights w."""
        return scenario.weights

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """``sum_k w_k b_k`` with no auxiliary variable."""
        weights = [float(w) for w in scenario.weights]

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> Any:
            return sum(w * b for w, b in zip(weights, bits, strict=True) if w != 0.0)

        return SmoothForm(0, objective, lambda bits, aux, ops: [],
                          lambda bits: np.zeros(0))

    def describe(self) -> str:
        """One line for humans."""
        return "weighted sum of the users' bits (the paper's throughput)"


_OBJECTIVES: dict[str, type[Objective]] = {}


def register_objective(cls: type[Objective]) -> type[Objective]:
    """Make ``cls`` known under ``cls.kind`` to scenario files (usable as a decorator)."""
    if not cls.kind:
        raise ValueError(f"{cls.__name__} needs a non-empty class attribute 'kind'")
    _OBJECTIVES[cls.kind] = cls
    return cls


def objective_kinds() -> list[str]:
    """Names of the registered objective kinds."""
    return sorted(_OBJECTIVES)


def objective_from_dict(data: Any, where: str = "objective") -> Objective:
    """Build an objective from an ``[objective]`` table (``kind`` plus its parameters)."""
    if isinstance(data, str):
        data = {"kind": data}
    if not isinstance(data, Mapping):
        raise ValidationError(where, "must be a table with a 'kind'", data)
    kind = data.get("kind", WeightedSumRate.kind)
    if kind not in _OBJECTIVES:
        raise ValidationError(f"{where}.kind",
                              "is not a known objective" + suggestion(kind, objective_kinds()),
                              kind)
    return _OBJECTIVES[kind].from_dict(data, where)


register_objective(WeightedSumRate)


@dataclass(frozen=True)
class MaxMin(Objective):
    """Max-min fairness: ``min over users with w_k > 0 of b_k / w_k`` (w_k is k's share).

    Parameters
    ----------
    shares : {"weight", "demand"}
        What divides each user's bits: the weights (default; equal weights give plain
        max-min) or the demands ``D_k`` (then a value >= 1 means every demand is met).
    """

    shares: str = "weight"
    kind: ClassVar[str] = "max_min"

    def __post_init__(self) -> None:
        if self.shares not in ("weight", "demand"):
            raise ValidationError("shares", "must be 'weight' or 'demand'", self.shares)

    def share_vector(self, scenario: Any) -> np.ndarray:
        """The shares of the served users (K,), NaN for users not counted."""
        base = scenario.weights if self.shares == "weight" else scenario.demands
        out = np.where(scenario.weights > 0, base, np.nan)
        return out

    def validate(self, scenario: Any) -> None:
        """Demands are required when they are the shares."""
        if self.shares == "demand":
            _require_demands(scenario, self.kind, _served(scenario))

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """``min_k b_k / s_k`` over the served users."""
        served = _served(scenario)
        shares = self.share_vector(scenario)[served]
        return float(np.min(np.asarray(bits, dtype=float)[served] / shares))

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """Epigraph: maximise z subject to ``b_k / s_k - z >= 0`` for every served user."""
        served = [int(k) for k in _served(scenario)]
        shares = self.share_vector(scenario)
        inverse = {k: 1.0 / float(shares[k]) for k in served}

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> Any:
            return aux[0]

        def constraints(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> list[Any]:
            return [bits[k] * inverse[k] - aux[0] for k in served]

        def aux_start(bits: np.ndarray) -> np.ndarray:
            low = min(float(bits[k]) * inverse[k] for k in served)
            return np.array([low - 1e-6 * abs(low)])

        return SmoothForm(1, objective, constraints, aux_start)

    def linear_majorant(self, scenario: Any, bits: np.ndarray,
                        multipliers: np.ndarray | None = None,
                        ) -> tuple[float, np.ndarray] | None:
        """``min_k b_k / s_k <= sum_k lambda_k b_k / s_k`` for any lambda in the simplex.

        lambda: the epigraph multipliers (they sum to 1 at a KKT point), else equal weights
        on the users within 0.1 % of the smallest ``b_k / s_k`` of ``bits``.
        """
        served = _served(scenario)
        if served.size == 0:
            return None
        shares = self.share_vector(scenario)[served]
        lam = None
        if multipliers is not None and np.asarray(multipliers).size == served.size:
            lam = np.maximum(np.asarray(multipliers, dtype=float), 0.0)
        if lam is None or not np.isfinite(lam).all() or lam.sum() <= 0:
            ratio = np.asarray(bits, dtype=float)[served] / shares
            lam = (ratio <= ratio.min() + 1e-3 * abs(ratio.min())).astype(float)
        weights = np.zeros(scenario.n_users)
        weights[served] = lam / lam.sum() / shares
        return 0.0, weights

    def describe(self) -> str:
        """One line for humans."""
        share = "w_k" if self.shares == "weight" else "D_k"
        return f"max-min fairness: the smallest b_k / {share} over the users with w_k > 0"

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form."""
        out: dict[str, Any] = {"kind": self.kind}
        if self.shares != "weight":
            out["shares"] = self.shares
        return out


@dataclass(frozen=True)
class ProportionalFair(Objective):
    """Proportional fairness: ``sum over users with w_k > 0 of w_k log(b_k)``."""

    kind: ClassVar[str] = "proportional_fair"
    unit: ClassVar[str] = "log(bit/Hz)"

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """``sum_k w_k log(b_k)`` (minus infinity when a served user gets no bits)."""
        served = _served(scenario)
        b = np.asarray(bits, dtype=float)[served]
        if np.any(b <= 0):
            return -math.inf
        return float(scenario.weights[served] @ np.log(b))

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """``sum_k w_k log(z_k)`` with ``z_k <= b_k``: the bits lifted into variables.

        ``log`` of the bits themselves would couple every waypoint with every other in the
        Hessian (a dense rank-one term per user: 23 s to build at N = 240); lifted, the
        logs act on the auxiliary variables alone and the Hessian stays banded.
        """
        served = [int(k) for k in _served(scenario)]
        weights = [float(scenario.weights[k]) for k in served]

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> Any:
            return sum(w * ops.log(z) for w, z in zip(weights, aux, strict=True))

        def constraints(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> list[Any]:
            return [bits[k] - z for k, z in zip(served, aux, strict=True)]

        def aux_start(bits: np.ndarray) -> np.ndarray:
            return np.asarray(bits, dtype=float)[served] * (1 - 1e-6)

        return SmoothForm(len(served), objective, constraints, aux_start, aux_lower=0.0)

    def bits_gradient(self, scenario: Any, bits: np.ndarray) -> np.ndarray:
        """``w_k / b_k`` for the served users, 0 for the others."""
        b = np.asarray(bits, dtype=float)
        return np.where(scenario.weights > 0, scenario.weights / np.where(b > 0, b, np.inf),
                        0.0)

    def linear_majorant(self, scenario: Any, bits: np.ndarray,
                        multipliers: np.ndarray | None = None,
                        ) -> tuple[float, np.ndarray] | None:
        """The tangent plane at ``bits``: ``log b <= log b0 + (b - b0) / b0`` (concavity).

        None when a served user has no bits there (no tangent plane).
        """
        served = _served(scenario)
        b = np.asarray(bits, dtype=float)
        if served.size == 0 or np.any(b[served] <= 0) or not np.isfinite(b[served]).all():
            return None
        weights = self.bits_gradient(scenario, b)
        constant = self.value(scenario, b) - float(scenario.weights[served].sum())
        return constant, weights

    def gap(self, scenario: Any, value: float, bound: float) -> float:
        """``exp((bound - value) / sum w) - 1``, the room of the bits' geometric mean.

        How much the weighted geometric mean of the bits could still grow: a relative
        difference of sums of logarithms would depend on the unit of the bits.
        """
        total = float(scenario.weights[_served(scenario)].sum())
        return math.expm1((bound - value) / total)

    def describe(self) -> str:
        """One line for humans."""
        return "proportional fairness: sum of w_k log(b_k)"


@dataclass(frozen=True)
class CappedSum(Objective):
    """Data collection: ``sum_k w_k min(b_k, D_k)``, bits beyond a user's demand not counted."""

    kind: ClassVar[str] = "capped_sum"

    def validate(self, scenario: Any) -> None:
        """Every served user needs a demand."""
        _require_demands(scenario, self.kind, _served(scenario))

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """``sum_k w_k min(b_k, D_k)`` over the served users."""
        served = _served(scenario)
        b = np.asarray(bits, dtype=float)[served]
        return float(scenario.weights[served] @ np.minimum(b, scenario.demands[served]))

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """Epigraph per served user: ``z_k <= b_k``, ``z_k <= D_k``, maximise ``sum w_k z_k``."""
        served = [int(k) for k in _served(scenario)]
        weights = [float(scenario.weights[k]) for k in served]
        demands = [float(scenario.demands[k]) for k in served]

        def objective(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> Any:
            return sum(w * z for w, z in zip(weights, aux, strict=True))

        def constraints(bits: Sequence[Any], aux: Sequence[Any], ops: Any) -> list[Any]:
            return ([bits[k] - z for k, z in zip(served, aux, strict=True)]
                    + [d - z for d, z in zip(demands, aux, strict=True)])

        def aux_start(bits: np.ndarray) -> np.ndarray:
            low = np.minimum(np.asarray(bits, dtype=float)[served], demands)
            return low - 1e-6 * np.abs(low)

        return SmoothForm(len(served), objective, constraints, aux_start)

    def bits_gradient(self, scenario: Any, bits: np.ndarray) -> np.ndarray:
        """``w_k`` where user k is short of its demand, 0 where it has more (ties: w_k / 2)."""
        b = np.asarray(bits, dtype=float)
        d = scenario.demands
        share = np.where(b < d * (1 - 1e-9), 1.0, np.where(b > d * (1 + 1e-9), 0.0, 0.5))
        return np.where(scenario.weights > 0, scenario.weights * share, 0.0)

    def linear_majorant(self, scenario: Any, bits: np.ndarray,
                        multipliers: np.ndarray | None = None,
                        ) -> tuple[float, np.ndarray] | None:
        """``min(b, D) <= theta b + (1 - theta) D`` for any theta in [0, 1], per user.

        theta_k: the share of the bits row in user k's multipliers (``z_k <= b_k`` against
        ``z_k <= D_k``) when given, else 1 below the demand, 0 above, 1/2 at it.
        """
        served = _served(scenario)
        if served.size == 0:
            return None
        theta = self.bits_gradient(scenario, bits)[served] / scenario.weights[served]
        extra = None if multipliers is None else np.asarray(multipliers, dtype=float)
        if extra is not None and extra.size == 2 * served.size and np.isfinite(extra).all():
            to_bits, to_cap = np.maximum(extra[:served.size], 0.0), np.maximum(
                extra[served.size:], 0.0)
            total = to_bits + to_cap
            theta = np.where(total > 0, to_bits / np.where(total > 0, total, 1.0), theta)
        theta = np.clip(theta, 0.0, 1.0)
        w, d = scenario.weights[served], scenario.demands[served]
        weights = np.zeros(scenario.n_users)
        weights[served] = w * theta
        return float(w @ ((1.0 - theta) * d)), weights

    def describe(self) -> str:
        """One line for humans."""
        return "data collection: sum of w_k min(b_k, D_k)"


@dataclass(frozen=True)
class MinTime(Objective):
    """Minimum mission time: the smallest T with ``b_k >= D_k`` for every user with w_k > 0.

    The scenario's horizon is the upper limit of the search; the value of a plan is its
    horizon when it meets every demand, else infinity. Solved as a bisection on T over the
    max-min problem with the demands as shares (:mod:`uavap.solvers.mission`): a plan for T
    extends to any longer horizon by hovering, so "every demand met" is monotone in T.
    """

    kind: ClassVar[str] = "min_time"
    sense: ClassVar[str] = "min"
    horizon_free: ClassVar[bool] = True
    monotone: ClassVar[bool] = False
    unit: ClassVar[str] = "s"

    def surrogate(self, scenario: Any) -> Objective:
        """Max-min with the demands as shares: a value >= 1 meets every demand."""
        return MaxMin(shares="demand")

    def validate(self, scenario: Any) -> None:
        """Every served user needs a demand."""
        _require_demands(scenario, self.kind, _served(scenario))

    def value(self, scenario: Any, bits: np.ndarray) -> float:
        """The horizon when every demand is met (to a relative 1e-9), else infinity."""
        served = _served(scenario)
        met = np.all(np.asarray(bits, dtype=float)[served]
                     >= scenario.demands[served] * (1 - 1e-9))
        return float(scenario.horizon) if met else math.inf

    def bound(self, scenario: Any, bits_bound: np.ndarray) -> float | None:
        """Not derived from bits bounds (see :mod:`uavap.solvers.mission`)."""
        return None

    def gap(self, scenario: Any, value: float, bound: float) -> float | None:
        """``(value - bound) / value``: the bound is a proven lower bound of the time."""
        return None if value == 0 else (value - bound) / abs(value)

    def describe(self) -> str:
        """One line for humans."""
        return "minimum mission time that collects every user's demand"


for _cls in (MaxMin, ProportionalFair, CappedSum, MinTime):
    register_objective(_cls)


__all__ = [
    "NUMPY_OPS",
    "CappedSum",
    "MaxMin",
    "MinTime",
    "Objective",
    "ProportionalFair",
    "SmoothForm",
    "WeightedSumRate",
    "objective_from_dict",
    "objective_kinds",
    "register_objective",
]
