"""Figures. The only package that imports matplotlib (Agg backend when there is no display).

Every function draws into ``ax`` when given (a new figure otherwise), rejects unknown
keywords (they are explicit parameters) and returns its artists.

Modules: :mod:`~uavap.plotting.figures` (backend, new figures, formats, saving),
:mod:`~uavap.plotting.labels` (units, labels, legends), :mod:`~uavap.plotting.maps`
(trajectories on the rate map, the DP stencil), :mod:`~uavap.plotting.timeseries` (speed,
per-user rates and bits), :mod:`~uavap.plotting.animation` (the GIF),
:mod:`~uavap.plotting.sweeps` (time away over T, sweep summaries) and
:mod:`~uavap.plotting.energy` (power models, power and energy along plans). Every name is
used from here, ``plotting.save_figure`` and ``plotting.new_figure`` too: callers look them
up on this package, so patching them here intercepts every figure created or saved.
"""

from __future__ import annotations

# figures first: it chooses the backend before anything imports pyplot
from uavap.plotting.figures import (  # isort: skip
    animation_format,
    close,
    figure_format,
    new_figure,
    plt,
    save_figure,
    settle_layout,
)
from uavap.plotting.animation import AnimationHandles, animate
from uavap.plotting.energy import plot_power, plot_power_model
from uavap.plotting.labels import HOVER_SPEED, length_label, side_colorbar, time_label, time_text
from uavap.plotting.maps import (
    LINGER_SPEED,
    TrajectoryPlot,
    draw_airspace,
    plot_stencil,
    plot_trajectory,
    trajectory_figsize,
)
from uavap.plotting.sweeps import plot_sweep, plot_time_away
from uavap.plotting.timeseries import UserRatesPlot, plot_speed, plot_user_rates

__all__ = [
    "HOVER_SPEED",
    "LINGER_SPEED",
    "AnimationHandles",
    "TrajectoryPlot",
    "UserRatesPlot",
    "animate",
    "animation_format",
    "close",
    "draw_airspace",
    "figure_format",
    "length_label",
    "new_figure",
    "plot_power",
    "plot_power_model",
    "plot_speed",
    "plot_stencil",
    "plot_sweep",
    "plot_time_away",
    "plot_trajectory",
    "plot_user_rates",
    "plt",
    "save_figure",
    "settle_layout",
    "side_colorbar",
    "time_label",
    "time_text",
    "trajectory_figsize",
]
