"""Figures. The only module that imports matplotlib (Agg backend when there is no display).

Every function draws into ``ax`` when given (a new figure otherwise), rejects unknown
keywords (they are explicit parameters) and returns its artists.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import matplotlib

if not os.environ.get("DISPLAY") and "MPLBACKEND" not in os.environ:
    matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from uavap.analysis.static import static_optimum
from uavap.io.atomic import atomic_path
from uavap.model.channel import sum_rate
from uavap.model.scenario import Scenario
from uavap.solvers.base import Result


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


def save_figure(figure: Any, path: str | os.PathLike[str], *, dpi: int = 130) -> None:
    """Save ``figure`` atomically (temporary file + rename); the format follows the suffix."""
    suffix = os.path.splitext(os.fspath(path))[1].lstrip(".") or "png"
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format=suffix, dpi=dpi)


def close(figure: Any) -> None:
    """Release a figure's memory."""
    plt.close(figure)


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
    from uavap.solvers.dp import stencil_moves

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


def plot_sweep(
    records: Sequence[Any],
    x: str,
    *,
    y: str = "throughput",
    ax: Axes | None = None,
    level: float = 0.95,
) -> dict[str, Any]:
    """A sweep summary: ``y`` against the swept ``x``, one line per method.

    Each point is the mean over the rows sharing the method and the value of ``x`` (the
    user drops and any other axis); the band is the ``level`` Student-t interval of that
    mean (see :func:`uavap.sweeps.summarise`).

    Parameters
    ----------
    records : sequence of mapping
        Rows with keys ``"method"``, ``x`` and ``y`` (e.g. from
        :func:`uavap.sweeps.summary_records`); rows whose ``y`` is None are skipped.
    x : str
        The swept parameter (``"horizon"``, ``"n_users"``, ...).
    y : str
        ``"throughput"`` or ``"gap"`` (drawn in per cent).
    ax : Axes, optional
        Where to draw; a new figure by default.
    level : float
        Confidence level of the band, in (0, 1).

    Returns
    -------
    dict
        ``{"ax": Axes, "lines": {method: Line2D}, "bands": {method: PolyCollection}}``.
    """
    from uavap.sweeps import summarise

    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    summary = summarise(records, x, y, level)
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
