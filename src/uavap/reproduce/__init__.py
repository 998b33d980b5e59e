"""Reproduce the paper's results with one call: Figs. 3-6, the large-T properties, a summary.

:func:`reproduce` (``uavap reproduce [--out DIR] [--quick]``) works on the default scenario
(:func:`uavap.io.default_scenario`, shipped as ``uavap/data/default.toml``: the paper's
Section VI setting with uavap's own user coordinates, which the paper does not give) and
writes into ``out_dir``:

``fig3_trajectories.png``
    Optimal trajectories (method ``auto``) for T in :data:`HORIZONS` on the rate map.
``fig4_speed.png``
    Speed along each of them against t and against t / T.
``fig5_stencil.png``
    The DP's action stencil (hover plus the 8 neighbours, our reading of Fig. 5).
``fig6_dp.png``
    The DP trajectory (lattice step 0.1, paper stencil) for T = 20 (the paper's text) and
    T = 24 (its caption), each with the NLP polish of it (``nlp`` with ``init`` = the DP
    result).
``large_T.png``
    Time away from x* against T (Prop. 3) for auto, fly-hover-fly and the straight line.
``rates_T24.png``, ``flight.gif``
    Per-user rates and cumulative bits, and an animation, of the auto plan for T = 24.
``summary.md``, ``summary.json``
    Per horizon: throughput of every method, the upper bound and gap, the hover point's
    distance to x*, the time away from x*, the share of non-hover time at max speed, and
    the Props. 1-3 and Pontryagin checks (PASS/FAIL/n/a); the Prop. 3 verdict over T; the
    Fig. 6 numbers; the stage timings.
``results/<method>-T<T>.json``
    Every result, readable with :func:`uavap.io.load_result` (``uavap plot``, ``uavap
    animate``, ``uavap check``).

Every file is written atomically. ``quick=True`` uses coarser grids (N = 2.5 T time steps,
lattice step 0.2, fewer animation frames, lower resolution) for tests (about 10 s); the full
run takes about 20 s on two idle cores (``auto`` for seven horizons is most of it).

The default scenario is package data, so this works from any installation and any working
directory; another scenario is passed as ``scenario=`` (``--scenario``).

Modules: :mod:`~uavap.reproduce.config` (horizons, methods, settings),
:mod:`~uavap.reproduce.measures` (solving a horizon, the numbers kept per plan),
:mod:`~uavap.reproduce.runner` (:func:`reproduce`), :mod:`~uavap.reproduce.report` (stages
and the returned :class:`Reproduction`) and :mod:`~uavap.reproduce.summary` (``summary.md``).
"""

from uavap.reproduce.config import BASE_METHODS as BASE_METHODS
from uavap.reproduce.config import DP_HORIZONS, EXTRA_HORIZON, HORIZONS, Settings
from uavap.reproduce.config import SHOWCASE_HORIZON as SHOWCASE_HORIZON
from uavap.reproduce.report import Reproduction, Stage
from uavap.reproduce.runner import reproduce
from uavap.reproduce.summary import summary_markdown

__all__ = [
    "DP_HORIZONS",
    "EXTRA_HORIZON",
    "HORIZONS",
    "Reproduction",
    "Settings",
    "Stage",
    "reproduce",
    "summary_markdown",
]
