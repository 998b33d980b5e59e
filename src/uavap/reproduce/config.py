"""What a reproduction covers: the paper's horizons, the methods compared, the settings."""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Horizons of Figs. 3-4 and of the summary table.
HORIZONS: tuple[float, ...] = (12.0, 14.0, 16.0, 20.0, 24.0, 40.0)
#: Horizons of Fig. 6 (the paper's text says 20, its caption 24).
DP_HORIZONS: tuple[float, ...] = (20.0, 24.0)
#: Extra horizon of the Prop. 3 sweep (so that the horizons span a doubling above 40).
EXTRA_HORIZON = 80.0
#: Horizon of the per-user rate figure and of the animation (the paper's Fig. 6 caption).
SHOWCASE_HORIZON = 24.0
#: The baseline and solver methods compared in the summary, in table order.
BASE_METHODS: tuple[str, ...] = ("straight", "flyhover", "nlp", "dp", "auto")


@dataclass(frozen=True)
class Settings:
    """Discretisation and output settings of a reproduction.

    Attributes
    ----------
    quick : bool
        Coarse settings (tests) instead of the paper's.
    steps_per_time : float or None
        NLP/auto time steps per unit of T (N = ceil(steps_per_time T)); None: the solvers'
        default (``V T / N <= h / 10``, i.e. 10 T for the default scenario).
    dp_grid_step : float
        DP lattice step (the paper's 0.1; 0.2 in quick mode).
    dp_stencil : str
        DP action stencil (``"paper"``: hover plus the 8 neighbours).
    frames : int
        Animation frames.
    dpi : int
        Resolution of the PNG figures.
    resolution : int
        Heat-map grid points per side.
    """

    quick: bool = False
    steps_per_time: float | None = None
    dp_grid_step: float = 0.1
    dp_stencil: str = "paper"
    frames: int = 48
    dpi: int = 110
    resolution: int = 200

    @classmethod
    def make(cls, quick: bool) -> Settings:
        """The full (paper) or quick settings."""
        if quick:
            return cls(quick=True, steps_per_time=2.5, dp_grid_step=0.2, frames=12, dpi=72,
                       resolution=80)
        return cls()

    def n_intervals(self, horizon: float) -> int | None:
        """N for a horizon (None: the solver's default)."""
        if self.steps_per_time is None:
            return None
        return max(20, math.ceil(self.steps_per_time * horizon))
