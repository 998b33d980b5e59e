"""``method="auto"``: near-global answers from many seeds polished by the NLP.

The problem is non-convex: the NLP from a naive start often lands in a poor local optimum
(on the default scenario the straight start detours to the secondary pair of users and
loses 11-20 % for T = 12..24). ``auto`` therefore

1. builds seeds: ``straight``; ``flyhover`` through x* and through every other significant
   local maximum of C that can be visited; tours through two or three of the best local
   maxima where the horizon allows (not for an additive objective whose DP seed already
   contains them); a DP solution on a coarse lattice sized to the
   reachable region (about ``dp_cells`` cells across, disk stencil of radius
   ``dp_radius``); and ``n_random`` random fly-hover-fly plans through random reachable
   points;
2. polishes every seed with one NLP built once on a coarse grid of ``coarse_intervals``;
3. re-solves the ``n_final`` best distinct coarse optima on the full grid of
   ``n_intervals``;
4. solves on the full grid from the starts that make ``auto`` never worse than they are:
   the NLP's own default start (so ``auto`` is at least plain ``nlp``; on the default
   scenario's proportional fairness the coarse stage had led elsewhere, 8.3432 against
   nlp's 8.3978 at T = 24) and, for max-min, the time-sharing tour (so ``auto`` is at least
   the NLP polish of the large-T plan), and for an objective that is not additive the
   straight line (the coarse ranking of kinked objectives can miss its optimum); and
   returns the best feasible answer, or the exact
   ``flyhover`` or ``straight`` plan (its own breakpoints, off the NLP's grid) when that is
   better.

For max-min fairness the seeds also include the fly-hover tour through the time-sharing
hover points (:func:`uavap.solvers.baselines.time_sharing_tour`).

A seed that fails is recorded in ``stats["candidates"]`` and skipped, never fatal.

Modules: :mod:`~uavap.solvers.auto.options` (``AutoOptions``), :mod:`~uavap.solvers.auto.seeds`
(the seeds), :mod:`~uavap.solvers.auto.solver` (the polish, the full-N solves, the bound's
threads; registers the method).
"""

from __future__ import annotations

from uavap.solvers.auto import seeds
from uavap.solvers.auto.options import MAX_SEEDS, AutoOptions
from uavap.solvers.auto.solver import solve_auto

__all__ = ["MAX_SEEDS", "AutoOptions", "seeds", "solve_auto"]
