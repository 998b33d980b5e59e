"""Options of ``method="dp"`` (:class:`DpOptions`), validated and normalised on creation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavap.errors import ValidationError
from uavap.solvers.dp.stencil import _parse_stencil

QUADRATURES = ("trapezoid", "left")


@dataclass(frozen=True)
class DpOptions:
    """Options of ``method="dp"``.

    Attributes
    ----------
    grid_step : float or None
        Lattice spacing; None: altitude / 10 (the paper's 0.1 for altitude 1).
    stencil : str or tuple
        ``"paper"`` (hover + 8 neighbours), ``"disk:R"`` or ``("disk", R)`` with R >= 1 in
        grid steps. Normalised to ``"paper"`` or ``("disk", R)``.
    memory_limit_bytes : int
        Refuse (ValidationError) when the estimated peak memory exceeds this; default 4 GiB.
    progress : bool or None
        Show a tqdm progress bar; None: only on a terminal and when the run is expected to
        take more than about a second.
    quadrature : str
        Reward rule: ``"trapezoid"`` (default, second-order) or ``"left"`` (the paper's
        eq. 14, delta C at the node left of each step).
    duality_gap : float
        With an energy budget: the bisection on the price stops once the relative gap
        between the best plan within the budget and the dual bound is at most this
        (default 1e-6; ``auto``'s seed takes 1e-3).
    """

    grid_step: float | None = None
    stencil: str | tuple = "paper"
    memory_limit_bytes: int = 4 * 2**30
    progress: bool | None = None
    quadrature: str = "trapezoid"
    duality_gap: float = 1e-6

    def __post_init__(self) -> None:
        step = self.grid_step
        if step is not None:
            number = (int, float, np.integer, np.floating)
            if isinstance(step, bool) or not isinstance(step, number):
                raise ValidationError("grid_step", "must be a number or None", step)
            try:
                step = float(step)
            except OverflowError:  # an integer too large for a float
                step = math.inf
            if not math.isfinite(step) or step <= 0:
                raise ValidationError("grid_step", "must be finite and > 0", step)
            object.__setattr__(self, "grid_step", step)
        kind, radius = _parse_stencil(self.stencil)
        object.__setattr__(self, "stencil", "paper" if kind == "paper" else ("disk", radius))
        limit = self.memory_limit_bytes
        if isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit <= 0:
            raise ValidationError("memory_limit_bytes", "must be a positive integer", limit)
        object.__setattr__(self, "memory_limit_bytes", int(limit))
        if self.progress is not None and not isinstance(self.progress, bool):
            raise ValidationError("progress", "must be True, False or None", self.progress)
        if self.quadrature not in QUADRATURES:
            raise ValidationError("quadrature", f"must be one of {QUADRATURES}", self.quadrature)
        gap = self.duality_gap
        if (isinstance(gap, bool) or not isinstance(gap, (int, float, np.integer, np.floating))
                or not 0 <= float(gap) < 1):
            raise ValidationError("duality_gap", "must be a number in [0, 1)", gap)
        object.__setattr__(self, "duality_gap", float(gap))
