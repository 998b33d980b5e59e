"""The animated GIF of a flight: the map drawn once, then the UAV's marker and trail per frame."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from uavap.io.atomic import atomic_path
from uavap.model import units
from uavap.plotting.figures import plt  # pyplot: the backend is set there
from uavap.plotting.labels import time_text
from uavap.plotting.maps import TrajectoryPlot, _extent, _map_figsize, plot_trajectory
from uavap.plotting.timeseries import _dense_times
from uavap.result import Result


@dataclass
class AnimationHandles:
    """What :func:`animate` drew and wrote.

    Attributes
    ----------
    figure : Figure
        The figure the frames were drawn from (close it with :func:`uavap.plotting.close`).
    background : TrajectoryPlot
        The static rate map, users, x* and the full path (faint).
    marker, trail, clock : Artist
        The UAV marker, the path flown so far and the time label, updated per frame.
    n_frames : int
        Frames written.
    path : str
        The GIF written.
    """

    figure: Any
    background: TrajectoryPlot
    marker: Any
    trail: Any
    clock: Any
    n_frames: int
    path: str


def animate(
    result: Result,
    path: str | os.PathLike[str],
    ax: Axes | None = None,
    *,
    frames: int = 60,
    fps: int = 12,
    dpi: int = 72,
    resolution: int = 120,
    title: str | None = None,
) -> AnimationHandles:
    """Write an animated GIF of the flight (pillow writer; written atomically).

    Parameters
    ----------
    result : Result
        The plan to animate.
    path : str or path-like
        The GIF to write (any previous file is replaced only once the GIF is complete).
    ax : Axes, optional
        Where to draw (its figure is the one saved); a new figure by default.
    frames : int
        Number of frames (>= 2), at equally spaced times from 0 to T.
    fps : int
        Frames per second of the GIF.
    dpi : int
        Resolution of the frames (keep it modest: a GIF stores every frame).
    resolution : int
        Heat-map grid points per side.
    title : str, optional
        Axes title; default names the method and horizon.

    Returns
    -------
    AnimationHandles
        The figure, the artists and the number of frames written.
    """
    from matplotlib.animation import PillowWriter

    frames = int(frames)
    if frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    if int(fps) < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    traj = result.trajectory
    horizon = traj.horizon
    scenario = result.scenario
    if ax is None:
        x0, x1, y0, y1 = _extent(scenario, [result], margin=scenario.uav.altitude)
        width, height = _map_figsize(x1 - x0, y1 - y0, 0)
        shrink = min(1.0, 5.0 / width)  # GIF frames: about 5 in wide at most
        _, ax = plt.subplots(figsize=(width * shrink, height * shrink), layout="constrained")
    head = title if title is not None else (
        f"{result.method}, T = {time_text(horizon, scenario)}, {result.objective_text()}")
    background = plot_trajectory(
        result, ax=ax, resolution=resolution, time_tick_every=horizon, colorbar=False,
        legend="none", title=head,
    )
    for line in background.paths:
        line.set_alpha(0.3)
    times = np.linspace(0.0, horizon, frames)
    dense = _dense_times(result, 4 * frames)
    dense_xy = traj.sample(dense)
    (trail,) = ax.plot([], [], "-", color="tab:red", lw=2.4, zorder=6)
    (marker,) = ax.plot([], [], "o", ms=9, color="tab:red", markeredgecolor="white", zorder=7)
    # The clock is the title's second line: above the map, never over the path.
    clock = ax.title
    limit = scenario.uav.max_speed
    speed_unit = (" V" if limit == 1.0 and not units.is_si(scenario)
                  else f" V (V = {units.format_speed(scenario, limit, 4)})")

    def draw(index: int) -> None:
        now = times[index]
        here = traj.sample(now)
        upto = dense <= now
        trail.set_data(np.append(dense_xy[upto, 0], here[0]),
                       np.append(dense_xy[upto, 1], here[1]))
        marker.set_data([here[0]], [here[1]])
        segment = min(int(np.searchsorted(traj.times, now, side="right")) - 1,
                      traj.n_segments - 1)
        clock.set_text(f"{head}\nt = {time_text(now, scenario, '5.2f')}, speed "
                       f"{traj.speeds[segment] / limit:.2f}{speed_unit}")

    figure = ax.figure
    # Lay the figure out once, with the two-line title; re-running the layout engine on
    # every frame would cost several times the drawing itself.
    draw(0)
    figure.canvas.draw()
    figure.set_layout_engine("none")
    writer = PillowWriter(fps=int(fps))
    with atomic_path(path) as tmp, writer.saving(figure, tmp, dpi):
        for index in range(frames):
            draw(index)
            writer.grab_frame()
    return AnimationHandles(figure=figure, background=background, marker=marker, trail=trail,
                            clock=clock, n_frames=frames, path=os.fspath(path))
