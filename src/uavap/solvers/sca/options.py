"""The options of ``method="sca"`` and the conic solvers it can use."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from uavap.errors import ValidationError
from uavap.model.trajectory import Trajectory
from uavap.result import Result
from uavap.solvers._checks import check_bool, check_int, check_passthrough, check_positive
from uavap.solvers.transcription import check_init

#: Keywords of ``Problem.solve`` that uavap sets itself.
_RESERVED_SOLVE = frozenset({"solver", "verbose", "ignore_dpp", "enforce_dpp", "warm_start"})


def conic_solvers() -> list[str]:
    """Installed CVXPY solvers that handle second-order cones (valid ``solver`` values)."""
    import cvxpy as cp  # heavy: loaded only when sca is used
    from cvxpy.constraints import SOC
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC

    installed = set(cp.installed_solvers())
    return sorted(
        name for name, solver in SOLVER_MAP_CONIC.items()
        if name in installed and SOC in solver.SUPPORTED_CONSTRAINTS
    )


@dataclass(frozen=True)
class ScaOptions:
    """Options of ``method="sca"``.

    Attributes
    ----------
    n_intervals : int or None
        Number N >= 2 of uniform time intervals; default ``default_n_intervals(scenario)``.
    init : {"straight", "flyhover"} or Trajectory or Result
        Initial guess, handled exactly as by ``nlp`` (rescaled to the horizon, resampled on
        the N-grid, pinned and projected to feasibility).
    max_iter : int
        Maximum number of convex sub-problems (>= 0; 0 returns the projected guess). Most
        cases converge in 3-30; crossing a flat stretch of C can take a few hundred.
    tol : float
        Stop when the relative improvement of the discretised objective J is below this
        (> 0; for proportional fairness the improvement divided by ``sum_k w_k``).
    solver : str
        A CVXPY solver that handles second-order cones (:func:`conic_solvers`); default
        ``"CLARABEL"``.
    verbose : bool
        Print the conic solver's log of every sub-problem.
    solver_options : mapping or None
        Extra keyword arguments of ``cvxpy.Problem.solve`` for the solver (e.g.
        ``{"tol_gap_rel": 1e-10}`` for Clarabel); ``solver``, ``verbose`` and the DPP and
        warm-start switches are set by uavap.
    """

    n_intervals: int | None = None
    init: str | Trajectory | Result = "flyhover"
    max_iter: int = 1000
    tol: float = 1e-9
    solver: str = "CLARABEL"
    verbose: bool = False
    solver_options: Mapping[str, Any] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        n = check_int(self.n_intervals, "n_intervals", 2, allow_none=True)
        object.__setattr__(self, "n_intervals", n)
        check_init(self.init, "init")
        object.__setattr__(self, "max_iter", check_int(self.max_iter, "max_iter", 0))
        object.__setattr__(self, "tol", check_positive(self.tol, "tol"))
        if not isinstance(self.solver, str):
            raise ValidationError("solver", "must be a string", self.solver)
        name = self.solver.upper()
        valid = conic_solvers()
        if name not in valid:
            raise ValidationError(
                "solver", f"must be an installed CVXPY conic solver ({', '.join(valid)})",
                self.solver,
            )
        object.__setattr__(self, "solver", name)
        object.__setattr__(self, "verbose", check_bool(self.verbose, "verbose"))
        extra = check_passthrough(self.solver_options, "solver_options", _RESERVED_SOLVE)
        object.__setattr__(self, "solver_options", extra)


__all__ = ["ScaOptions", "conic_solvers"]
