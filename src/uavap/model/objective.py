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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from uavap.errors import ValidationError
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
        ``(bits: ndarray) -> ndarray (n_aux,)``: feasible auxiliary values for given bits.
    """

    n_aux: int
    objective: Callable[[Sequence[Any], Sequence[Any], Any], Any]
    constraints: Callable[[Sequence[Any], Sequence[Any], Any], list[Any]]
    aux_start: Callable[[np.ndarray], np.ndarray]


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

    def smooth_form(self, scenario: Any) -> SmoothForm:
        """The smooth transcription (see :class:`SmoothForm`)."""
        raise NotImplementedError(f"objective {self.kind!r} has no smooth form")

    def bound(self, scenario: Any, bits_bound: np.ndarray) -> float | None:
        """An upper bound of the value from upper bounds of every user's bits, or None."""
        if not self.monotone:
            return None
        return self.value(scenario, np.asarray(bits_bound, dtype=float))

    def describe(self) -> str:
        """One line for humans."""
        return self.kind

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, the ``[objective]`` table of a scenario file."""
        return {"kind": self.kind}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "objective") -> Objective:
        """Build from the ``[objective]`` table; the base class takes no parameters."""
        extra = [key for key in data if key != "kind"]
        if extra:
            raise ValidationError(f"{where}.{extra[0]}",
                                  f"is not a parameter of objective {cls.kind!r}",
                                  data[extra[0]])
        return cls()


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


__all__ = [
    "NUMPY_OPS",
    "Objective",
    "SmoothForm",
    "WeightedSumRate",
    "objective_from_dict",
    "objective_kinds",
    "register_objective",
]
