"""Figures. The only module that imports matplotlib (Agg backend when there is no display).

Every function draws into ``ax`` when given (a new figure otherwise), rejects unknown
keywords (they are explicit parameters) and returns its artists.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import matplotlib

if not os.environ.get("DISPLAY") and "MPLBACKEND" not in os.environ:
    matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backend_bases import FigureCanvasBase

from uavap.analysis.static import static_optimum
from uavap.errors import FileFormatError
from uavap.io.atomic import atomic_path
from uavap.model.channel import rates, sum_rate
from uavap.model.scenario import Scenario
from uavap.result import Result
from uavap.solvers.dp import stencil_moves

#: Figure formats matplotlib writes (by file suffix).
_FORMATS = frozenset(FigureCanvasBase.get_supported_filetypes())


@dataclass
class TrajectoryPlot:
    """Artists drawn by :func:`plot_trajectory`."""

    ax: Axes
    rate_map: Any = None
    users: Any = None
    static_optimum: Any = None
    endpoints: list[Any] = field(default_factory=list)
    paths: list[Any] = field(default_factory=list)
    time_ticks: list[Any] = field(default_factory=list)
    colorbar: Any = None


def _as_results(results: Result | Sequence[Result]) -> list[Result]:
    items = [results] if isinstance(results, Result) else list(results)
    if not items:
        raise ValueError("plot_trajectory needs at least one result")
    return items


def _extent(scenario: Scenario, results: list[Result], margin: float) -> tuple[float, ...]:
    pts = np.vstack(
        [scenario.user_positions, scenario.start, scenario.end]
        + [r.trajectory.waypoints for r in results]
    )
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def plot_trajectory(
    results: Result | Sequence[Result],
    ax: Axes | None = None,
    *,
    labels: Sequence[str] | None = None,
    rate_map: bool = True,
    resolution: int = 200,
    time_tick_every: float | None = None,
    colorbar: bool = True,
    title: str | None = None,
) -> TrajectoryPlot:
    """Trajectories over a heat map of C.

    Parameters
    ----------
    results : Result or sequence of Result
        Plans for the same scenario (the first one's scenario is drawn); overlaid with a
        legend.
    ax : Axes, optional
        Where to draw; a new figure by default.
    labels : sequence of str, optional
        Legend entries; default ``"<method> (<throughput>)"``.
    rate_map : bool
        Draw the heat map of C.
    resolution : int
        Heat-map grid points per side.
    time_tick_every : float, optional
        Mark the position every this many time units; default about T/12.
    colorbar : bool
        Add a colour bar for the heat map.
    title : str, optional
        Axes title; default names the scenario and horizon.

    Returns
    -------
    TrajectoryPlot
        The artists.
    """
    items = _as_results(results)
    scenario = items[0].scenario
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 5.6), layout="constrained")
    out = TrajectoryPlot(ax=ax)
    x0, x1, y0, y1 = _extent(scenario, items, margin=scenario.uav.altitude)
    if rate_map:
        gx, gy = np.meshgrid(np.linspace(x0, x1, resolution), np.linspace(y0, y1, resolution))
        values = sum_rate(scenario, np.stack([gx, gy], axis=-1))
        out.rate_map = ax.imshow(
            values, origin="lower", extent=(x0, x1, y0, y1), cmap="viridis", alpha=0.85,
            aspect="equal",
        )
        if colorbar:
            out.colorbar = ax.figure.colorbar(out.rate_map, ax=ax, label="C(s)  [bit/s/Hz]")
    weights = scenario.weights
    sizes = 30 + 120 * weights / max(float(weights.max()), 1e-300)
    out.users = ax.scatter(
        *scenario.user_positions.T, s=sizes, c="white", edgecolors="black", marker="o",
        zorder=4, label="users",
    )
    optimum = static_optimum(scenario)
    out.static_optimum = ax.scatter(
        *optimum.point, s=160, marker="*", c="gold", edgecolors="black", zorder=5, label="x*"
    )
    out.endpoints = [
        ax.scatter(*scenario.uav.start, marker="s", s=60, c="white", edgecolors="k", zorder=5),
        ax.scatter(*scenario.uav.end, marker="D", s=60, c="white", edgecolors="k", zorder=5),
    ]
    ax.annotate("start", scenario.uav.start, xytext=(6, -12), textcoords="offset points")
    ax.annotate("end", scenario.uav.end, xytext=(6, 4), textcoords="offset points")
    horizon = scenario.horizon
    every = time_tick_every or max(horizon / 12.0, 1e-9)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, result in enumerate(items):
        label = labels[index] if labels else f"{result.method} ({result.throughput:.3f})"
        color = colors[index % len(colors)] if len(items) > 1 else "tab:red"
        traj = result.trajectory
        (line,) = ax.plot(*traj.waypoints.T, "-", color=color, lw=2, label=label, zorder=3)
        out.paths.append(line)
        ticks = np.arange(every, traj.horizon - 1e-9, every)
        if ticks.size:
            at = traj.sample(ticks)
            out.time_ticks.append(
                ax.scatter(*at.T, s=14, color=color, edgecolors="white", linewidths=0.5, zorder=4)
            )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title if title is not None else f"{scenario.name or 'scenario'}, T = {horizon:g}"
                 f" (dots every {every:.3g})")
    ax.legend(loc="best", fontsize="small", framealpha=0.8)
    return out


def plot_speed(
    results: Result | Sequence[Result],
    ax: Axes | None = None,
    *,
    labels: Sequence[str] | None = None,
    normalised_time: bool = False,
) -> list[Any]:
    """Speed against time (or t/T) for each result, with the speed limit dashed.

    Returns
    -------
    list
        The line artists, the limit line last.
    """
    items = _as_results(results)
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    lines = []
    for index, result in enumerate(items):
        traj = result.trajectory
        scale = traj.horizon if normalised_time else 1.0
        label = labels[index] if labels else f"{result.method}, T = {traj.horizon:g}"
        (line,) = ax.step(traj.times / scale, np.append(traj.speeds, traj.speeds[-1]),
                          where="post", label=label)
        lines.append(line)
    limit = items[0].scenario.uav.max_speed
    lines.append(ax.axhline(limit, color="k", ls="--", lw=1, label="max speed"))
    ax.set_xlabel("t / T" if normalised_time else "t")
    ax.set_ylabel("speed")
    ax.set_ylim(-0.05 * limit, 1.15 * limit)
    ax.legend(loc="best", fontsize="small")
    return lines


def figure_format(path: str | os.PathLike[str]) -> str:
    """The figure format of ``path`` by its suffix (``png`` without one), if matplotlib has it.

    Raises
    ------
    FileFormatError
        For a suffix matplotlib cannot write (the message lists the ones it can).
    """
    suffix = os.path.splitext(os.fspath(path))[1].lstrip(".").lower() or "png"
    if suffix not in _FORMATS:
        raise FileFormatError(f"{os.fspath(path)}: cannot write a figure of type {suffix!r}; "
                              f"use one of {', '.join(sorted(_FORMATS))}")
    return suffix


def animation_format(path: str | os.PathLike[str]) -> str:
    """The animation format of ``path`` by its suffix, if Pillow writes animations of it.

    Raises
    ------
    FileFormatError
        For a suffix Pillow cannot write as an animation (``.gif``, ``.webp``, ``.png``
        can).
    """
    from PIL import Image

    suffix = os.path.splitext(os.fspath(path))[1].lower()
    registered = Image.registered_extensions()
    usable = sorted(ext for ext, fmt in registered.items() if fmt in Image.SAVE_ALL
                    and ext in (".gif", ".webp", ".png", ".apng"))
    if suffix not in usable:
        raise FileFormatError(f"{os.fspath(path)}: cannot write an animation of type "
                              f"{suffix or 'without a suffix'!r}; use {', '.join(usable)}")
    return registered[suffix]


def save_figure(figure: Any, path: str | os.PathLike[str], *, dpi: int = 130) -> None:
    """Save ``figure`` atomically (temporary file + rename); the format follows the suffix."""
    suffix = figure_format(path)
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format=suffix, dpi=dpi)


def close(figure: Any) -> None:
    """Release a figure's memory."""
    plt.close(figure)


def new_figure(
    rows: int = 1, cols: int = 1, *, figsize: tuple[float, float] | None = None
) -> tuple[Any, Any]:
    """A new figure with a ``rows`` x ``cols`` grid of axes (constrained layout).

    Returns
    -------
    figure, axes
        One Axes when ``rows == cols == 1``, else an array of them (as ``plt.subplots``).
    """
    return plt.subplots(rows, cols, figsize=figsize, layout="constrained", squeeze=True)


def plot_stencil(
    stencil: str | tuple = "paper", ax: Axes | None = None, *, grid_step: float = 1.0
) -> list[Any]:
    """The DP's action stencil (the paper's Fig. 5): the moves allowed from one state.

    Parameters
    ----------
    stencil : str or tuple
        ``"paper"`` (hover plus the 8 neighbours), ``("disk", r)`` or ``"disk:r"``.
    ax : Axes, optional
        Where to draw; a new figure by default.
    grid_step : float
        Lattice step used to scale the axes.

    Returns
    -------
    list
        The arrow artists, then the lattice and hover markers.
    """
    moves = stencil_moves(stencil).astype(float) * grid_step
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 4.2), layout="constrained")
    reach = float(np.abs(moves).max()) if moves.size else grid_step
    span = np.arange(-reach - grid_step, reach + 1.5 * grid_step, grid_step)
    gx, gy = np.meshgrid(span, span)
    handles: list[Any] = []
    for dx, dy in moves:
        if dx == 0 and dy == 0:
            continue
        handles.append(ax.annotate(
            "", xy=(dx, dy), xytext=(0, 0),
            arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 1.4},
        ))
    handles.append(ax.scatter(gx.ravel(), gy.ravel(), s=6, color="0.6", zorder=1))
    handles.append(ax.scatter([0], [0], s=80, c="tab:red", zorder=3, label="hover (stay)"))
    label = stencil if isinstance(stencil, str) else f"{stencil[0]}:{stencil[1]:g}"
    ax.set_title(f"DP actions: {label} ({len(moves)} moves incl. hover)")
    ax.set_aspect("equal")
    ax.set_xlabel("dx")
    ax.set_ylabel("dy")
    ax.legend(loc="upper right", fontsize="small")
    return handles


@dataclass
class UserRatesPlot:
    """Artists drawn by :func:`plot_user_rates`.

    Attributes
    ----------
    axes : list of Axes
        The axes drawn into: ``[rates]``, ``[bits]`` or ``[rates, bits]``.
    rate_lines : list
        One line per user (rate against time), then the weighted sum C(t) when drawn.
    bits_lines : list
        One line per user (cumulative bits against time).
    demand_lines : list
        One dotted horizontal line per user with a demand ``D_k``, in the user's colour.
    """

    axes: list[Axes]
    rate_lines: list[Any] = field(default_factory=list)
    bits_lines: list[Any] = field(default_factory=list)
    demand_lines: list[Any] = field(default_factory=list)


_RATE_KINDS = ("both", "rate", "bits")


def _dense_times(result: Result, samples: int) -> np.ndarray:
    """A uniform time grid plus the plan's own waypoint times (so corners are kept)."""
    traj = result.trajectory
    return np.union1d(np.linspace(0.0, traj.horizon, max(int(samples), 2)), traj.times)


def plot_user_rates(
    result: Result,
    ax: Axes | None = None,
    *,
    kind: str = "both",
    samples: int = 600,
    sum_rate_line: bool = True,
    title: str | None = None,
) -> UserRatesPlot:
    """Per-user rate ``R_k(t)`` and cumulative bits ``int_0^t R_k`` along a plan.

    Parameters
    ----------
    result : Result
        The plan to draw.
    ax : Axes, optional
        Where to draw; only with ``kind="rate"`` or ``kind="bits"`` (one axes). By default a
        new figure: two stacked axes for ``kind="both"``, one otherwise.
    kind : {"both", "rate", "bits"}
        What to draw.
    samples : int
        Uniform time samples (the waypoint times are added).
    sum_rate_line : bool
        Also draw the weighted sum-rate C(t) on the rate axes (black, dashed).
    title : str, optional
        Title of the top axes; default names the method, horizon and throughput.

    Returns
    -------
    UserRatesPlot
        The axes and the line artists.

    Notes
    -----
    The cumulative bits use the trapezoidal rule on the dense time grid (a drawing, not the
    evaluator); their end values agree with ``result.per_user_bits`` to plotting accuracy.
    Users with a demand (``users[k].demand``) get a dotted line at ``D_k`` on the bits axes.
    """
    if kind not in _RATE_KINDS:
        raise ValueError(f"kind must be one of {_RATE_KINDS}, got {kind!r}")
    if ax is not None and kind == "both":
        raise ValueError("kind='both' draws two axes; pass ax only with kind='rate' or 'bits'")
    scenario = result.scenario
    if ax is not None:
        axes = [ax]
    elif kind == "both":
        _, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True,
                                        layout="constrained")
        axes = [top, bottom]
    else:
        _, single = plt.subplots(figsize=(6.4, 3.4), layout="constrained")
        axes = [single]
    t = _dense_times(result, samples)
    r = rates(scenario, result.trajectory.sample(t))  # (M, K)
    out = UserRatesPlot(axes=axes)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    names = [
        f"user {k + 1} ({p[0]:g}, {p[1]:g})" for k, p in enumerate(scenario.user_positions)
    ]
    rate_ax = axes[0] if kind in ("both", "rate") else None
    bits_ax = axes[-1] if kind in ("both", "bits") else None
    if rate_ax is not None:
        for k in range(scenario.n_users):
            (line,) = rate_ax.plot(t, r[:, k], color=colors[k % len(colors)], lw=1.4,
                                   label=names[k])
            out.rate_lines.append(line)
        if sum_rate_line:
            (line,) = rate_ax.plot(t, r @ scenario.weights, "k--", lw=1.2, label="C(t)")
            out.rate_lines.append(line)
        rate_ax.set_ylabel("rate  [bit/s/Hz]")
        top = float(np.max(r @ scenario.weights if sum_rate_line else r))
        rate_ax.set_ylim(0.0, 1.4 * top)  # head room for the legend
        rate_ax.legend(loc="upper center", fontsize="x-small", ncol=3, framealpha=0.8)
    if bits_ax is not None:
        increments = 0.5 * (r[1:] + r[:-1]) * np.diff(t)[:, None]
        bits = np.vstack([np.zeros(scenario.n_users), np.cumsum(increments, axis=0)])
        for k in range(scenario.n_users):
            (line,) = bits_ax.plot(t, bits[:, k], color=colors[k % len(colors)], lw=1.4,
                                   label=names[k])
            out.bits_lines.append(line)
        for k, demand in enumerate(scenario.demands):
            if np.isfinite(demand):
                out.demand_lines.append(bits_ax.axhline(
                    demand, color=colors[k % len(colors)], ls=":", lw=1.1,
                    label=f"demand D_{k + 1} = {demand:g}"))
        bits_ax.set_ylabel("cumulative bits  [bit/Hz]")
        if rate_ax is None:
            bits_ax.legend(loc="upper left", fontsize="x-small", framealpha=0.8)
    axes[-1].set_xlabel("t")
    axes[0].set_title(
        title if title is not None
        else f"{result.method}, T = {scenario.horizon:g}, J = {result.throughput:.4f}"
    )
    return out


@dataclass
class AnimationHandles:
    """What :func:`animate` drew and wrote.

    Attributes
    ----------
    figure : Figure
        The figure the frames were drawn from (close it with :func:`close`).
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
    if ax is None:
        _, ax = plt.subplots(figsize=(5.0, 4.4), layout="constrained")
    traj = result.trajectory
    horizon = traj.horizon
    background = plot_trajectory(
        result, ax=ax, resolution=resolution, time_tick_every=horizon, colorbar=False,
        labels=[f"{result.method} ({result.throughput:.3f})"],
        title=title if title is not None else f"{result.method}, T = {horizon:g}",
    )
    for line in background.paths:
        line.set_alpha(0.3)
    times = np.linspace(0.0, horizon, frames)
    dense = _dense_times(result, 4 * frames)
    dense_xy = traj.sample(dense)
    (trail,) = ax.plot([], [], "-", color="tab:red", lw=2.4, zorder=6)
    (marker,) = ax.plot([], [], "o", ms=9, color="tab:red", markeredgecolor="white", zorder=7)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", ha="left",
                    fontsize="small", bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})

    def draw(index: int) -> None:
        now = times[index]
        here = traj.sample(now)
        upto = dense <= now
        trail.set_data(np.append(dense_xy[upto, 0], here[0]),
                       np.append(dense_xy[upto, 1], here[1]))
        marker.set_data([here[0]], [here[1]])
        segment = min(int(np.searchsorted(traj.times, now, side="right")) - 1,
                      traj.n_segments - 1)
        clock.set_text(f"t = {now:5.2f} / {horizon:g}, speed {traj.speeds[segment]:.2f}")

    figure = ax.figure
    # Lay the figure out once; re-running the layout engine (and the legend's "best"
    # placement) on every frame would cost several times the drawing itself.
    figure.canvas.draw()
    figure.set_layout_engine("none")
    if ax.get_legend() is not None:  # the title names the plan; a legend costs ~30 % a frame
        ax.get_legend().remove()
    writer = PillowWriter(fps=int(fps))
    with atomic_path(path) as tmp, writer.saving(figure, tmp, dpi):
        for index in range(frames):
            draw(index)
            writer.grab_frame()
    return AnimationHandles(figure=figure, background=background, marker=marker, trail=trail,
                            clock=clock, n_frames=frames, path=os.fspath(path))


def plot_time_away(
    horizons: Sequence[float],
    series: dict[str, Sequence[float]],
    ax: Axes | None = None,
    *,
    travel_time: float | None = None,
    ylabel: str = "time away from x*",
    title: str | None = None,
) -> list[Any]:
    """Time spent away from x* (or any per-horizon quantity) against the horizon T (Prop. 3).

    Parameters
    ----------
    horizons : sequence of float
        The horizons, shared by every series.
    series : dict of str to sequence of float
        Label -> one value per horizon (None or NaN: not drawn).
    ax : Axes, optional
        Where to draw; a new figure by default.
    travel_time : float, optional
        Draw the least possible time away of a plan through x*, ``(|x* - start| +
        |end - x*|) / V``, as a dotted line.
    ylabel : str
        Label of the y axis.
    title : str, optional
        Axes title; default "Prop. 3: time away from x* stays bounded".

    Returns
    -------
    list
        One line per series, then the travel-time line when drawn.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    t = np.asarray(horizons, dtype=float)
    lines = []
    markers = "osD^v<>"
    for index, (label, values) in enumerate(series.items()):
        y = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
        if y.shape != t.shape:
            raise ValueError(f"series {label!r} needs one value per horizon")
        (line,) = ax.plot(t, y, marker=markers[index % len(markers)], label=label)
        lines.append(line)
    if travel_time is not None:
        lines.append(ax.axhline(travel_time, color="k", ls=":", lw=1,
                                label=f"travel time via x* ({travel_time:.4g})"))
    ax.set_xlabel("horizon T")
    ax.set_ylabel(ylabel)
    ax.set_title(title if title is not None else "Prop. 3: time away from x* stays bounded")
    ax.legend(loc="upper left", fontsize="small")
    return lines


def plot_sweep(
    summary: Mapping[str, Mapping[str, Any]],
    x: str,
    *,
    y: str = "throughput",
    ax: Axes | None = None,
    level: float = 0.95,
) -> dict[str, Any]:
    """A sweep summary: ``y`` against the swept ``x``, one line per method.

    Each point is the mean over the rows sharing the method and the value of ``x`` (the
    user drops and any other axis); the band is the Student-t interval of that mean. The
    statistics are computed by the caller (:func:`uavap.sweeps.summarise`).

    Parameters
    ----------
    summary : mapping
        ``method -> {"x", "mean", "low", "high", "n"}`` (arrays sorted by x), as returned by
        ``uavap.sweeps.summarise(records, x, y, level)``.
    x : str
        The swept parameter (``"horizon"``, ``"n_users"``, ...), for the axis label.
    y : str
        ``"throughput"`` or ``"gap"`` (drawn in per cent): what ``summary`` summarises.
    ax : Axes, optional
        Where to draw; a new figure by default.
    level : float
        Confidence level the summary was computed at, in (0, 1), for the title.

    Returns
    -------
    dict
        ``{"ax": Axes, "lines": {method: Line2D}, "bands": {method: PolyCollection}}``.
    """
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if not summary:
        raise ValueError(f"plot_sweep: no rows with a value of {y!r}")
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    scale = 100.0 if y == "gap" else 1.0
    lines: dict[str, Any] = {}
    bands: dict[str, Any] = {}
    for method in sorted(summary):
        s = summary[method]
        (line,) = ax.plot(s["x"], scale * s["mean"], marker="o", ms=3, label=method)
        lines[method] = line
        bands[method] = ax.fill_between(s["x"], scale * s["low"], scale * s["high"],
                                        color=line.get_color(), alpha=0.2, lw=0)
    n_max = max(int(s["n"].max()) for s in summary.values())
    ax.set_xlabel(x.replace("_", " "))
    ax.set_ylabel("gap to the upper bound [%]" if y == "gap" else
                  "throughput [bit/Hz]" if y == "throughput" else y)
    ax.set_title(f"{y} vs {x}: mean and {100 * level:g} % interval (up to {n_max} rows/point)",
                 fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return {"ax": ax, "lines": lines, "bands": bands}
