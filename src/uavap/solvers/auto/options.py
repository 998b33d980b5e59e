"""Options of ``method="auto"`` and their checks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavap.errors import ValidationError
from uavap.solvers.base import get_method
from uavap.solvers.baselines import check_intervals


@dataclass(frozen=True)
class AutoOptions:
    """Options of ``auto``.

    Attributes
    ----------
    n_intervals : int or None
        N of the final NLP; default ``default_n_intervals(scenario)``.
    coarse_intervals : int or None
        N of the polishing NLP; default ``max(20, ceil(N / 4), ceil(V T / (2 h)))`` (steps
        no longer than two altitudes), never above N.
    n_final : int
        How many of the best distinct coarse optima are re-solved at full N.
    significance : float
        A local maximum of C seeds a fly-hover-fly plan when its value is at least this
        fraction of C*.
    max_hover_seeds : int
        At most this many of the best such maxima seed fly-hover-fly plans (many-user maps
        can have hundreds of local maxima; each seed costs one coarse NLP solve).
    max_tour_stops : int
        Tours visit 2..max_tour_stops of the best local maxima (0 or 1: no tours). An
        additive objective without zones or budgets skips them when the DP seed is
        included: the lattice optimum already contains every tour.
    tour_candidates : int
        How many of the best local maxima tours are drawn from.
    dp : bool
        Include the coarse-lattice DP seed.
    dp_cells : int
        Lattice cells across the reachable region for the DP seed.
    dp_radius : float
        Disk-stencil radius of the DP seed, in lattice steps (>= 1).
    n_random : int
        Extra random fly-hover-fly seeds through random reachable points.
    direct : bool
        Also solve at full N from the NLP's default start (and, for max-min, from the
        time-sharing tour): ``auto`` is then never worse than those (costs one or two
        full-N solves).
    seed : int
        Seed of the random generator for ``n_random``.
    nlp_options : dict
        Extra options for the NLPs (``max_iter``, ``tol``, ...).
    screen_size : int
        When ``K * coarse_intervals`` exceeds this (many users), every seed is first
        polished on a grid 4x coarser and only the best seed of each of the
        ``screen_keep`` best distinct optima there goes on to the coarse grid; 0: never.
    screen_keep : int
        How many distinct screened optima go on to the coarse grid.
    workers : int or None
        Threads that polish seeds and run the full-N solves side by side (CasADi releases
        the GIL while IPOPT runs; each NLP then evaluates on one thread). Default: the
        environment variable ``UAVAP_THREADS``, else the cores this process may use (at
        most 4). The answer does not depend on it.
    """

    n_intervals: int | None = None
    coarse_intervals: int | None = None
    n_final: int = 2
    significance: float = 0.5
    max_hover_seeds: int = 8
    max_tour_stops: int = 3
    tour_candidates: int = 3
    dp: bool = True
    dp_cells: int = 150
    dp_radius: float = 3.0
    n_random: int = 0
    seed: int = 0
    direct: bool = True
    nlp_options: dict[str, Any] = field(default_factory=dict, compare=False)
    screen_size: int = 20_000
    screen_keep: int = 4
    workers: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_intervals", check_intervals(self.n_intervals))
        object.__setattr__(self, "coarse_intervals", check_intervals(self.coarse_intervals))
        if self.n_intervals is not None and self.n_intervals < 2:
            raise ValidationError("n_intervals", "must be >= 2", self.n_intervals)
        for name, low in (("n_final", 1), ("max_hover_seeds", 1), ("max_tour_stops", 0),
                          ("tour_candidates", 1),
                          ("dp_cells", 10), ("n_random", 0), ("seed", 0),
                          ("screen_size", 0), ("screen_keep", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValidationError(name, f"must be an integer >= {low}", value)
        if self.workers is not None and (
                isinstance(self.workers, bool) or not isinstance(self.workers, (int, np.integer))
                or not 1 <= self.workers <= 64):
            raise ValidationError("workers", "must be an integer in [1, 64]", self.workers)
        if not isinstance(self.direct, bool):
            raise ValidationError("direct", "must be true or false", self.direct)
        _check_seed_counts(self)
        if isinstance(self.significance, bool) or not (
                isinstance(self.significance, (int, float)) and 0 <= self.significance <= 1):
            raise ValidationError("significance", "must be a number in [0, 1]", self.significance)
        if isinstance(self.dp_radius, bool) or not (
                isinstance(self.dp_radius, (int, float)) and self.dp_radius < 1e300
                and self.dp_radius >= 1):
            raise ValidationError("dp_radius", "must be a finite number >= 1", self.dp_radius)
        if not isinstance(self.nlp_options, dict):
            raise ValidationError("nlp_options", "must be a mapping", self.nlp_options)
        for key in ("n_intervals", "init"):
            if key in self.nlp_options:
                raise ValidationError(f"nlp_options.{key}", "is set by auto itself; use the "
                                      "auto options", self.nlp_options[key])
        try:  # the NLP's own checks (unknown keys, IPOPT option names), before any work
            get_method("nlp").parse_options(self.nlp_options)
        except ValidationError as err:
            name = err.field.removeprefix("options.")
            raise ValidationError(f"nlp_options.{name}", err.rule, err.value) from None


#: Most seeds ``auto`` polishes (each costs one coarse NLP solve).
MAX_SEEDS = 2000


def _check_seed_counts(options: AutoOptions) -> None:
    """Refuse options that would make more than :data:`MAX_SEEDS` seeds."""
    for name, high in (("max_tour_stops", 8), ("tour_candidates", 64),
                       ("max_hover_seeds", MAX_SEEDS), ("n_random", MAX_SEEDS)):
        if getattr(options, name) > high:
            raise ValidationError(name, f"must be <= {high} (auto polishes at most "
                                  f"{MAX_SEEDS} seeds, one coarse NLP solve each)",
                                  getattr(options, name))
    best = min(options.tour_candidates, options.max_hover_seeds)
    tours = sum(math.perm(best, stops) for stops in range(2, options.max_tour_stops + 1))
    total = 2 + options.max_hover_seeds + tours + options.n_random + int(options.dp)
    if total > MAX_SEEDS:
        raise ValidationError("n_random" if options.n_random else "max_tour_stops",
                              f"would make up to {total:,} seeds; auto polishes at most "
                              f"{MAX_SEEDS} (one coarse NLP solve each)",
                              options.n_random if options.n_random else options.max_tour_stops)
