"""Maps: plans over the heat map of C, the users, x* and the airspace; the DP's stencil (Fig. 5)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon as PolygonPatch

from uavap.analysis.static import static_optimum
from uavap.checks import DISTANCE_TOL_PER_ALTITUDE, time_within
from uavap.model.airspace import Circle, area_of, zones_of
from uavap.model.channel import sum_rate
from uavap.model.scenario import Scenario
from uavap.plotting.figures import _as_results, plt  # pyplot: the backend is set there
from uavap.plotting.labels import (
    HOVER_SPEED,
    _nice_step,
    _place_legend,
    length_label,
    side_colorbar,
    time_text,
)
from uavap.result import Result
from uavap.solvers.dp import stencil_moves


@dataclass
class TrajectoryPlot:
    """Artists drawn by :func:`plot_trajectory`.

    ``paths`` holds one line per *drawn* path: results whose paths coincide share one line
    (``groups[i]`` lists the indices of the results drawn by ``paths[i]``).
    """

    ax: Axes
    rate_map: Any = None
    users: Any = None
    static_optimum: Any = None
    endpoints: list[Any] = field(default_factory=list)
    paths: list[Any] = field(default_factory=list)
    time_ticks: list[Any] = field(default_factory=list)
    colorbar: Any = None
    legend: Any = None
    groups: list[list[int]] = field(default_factory=list)
    airspace: list[Any] = field(default_factory=list)


def draw_airspace(ax: Axes, scenario: Scenario) -> list[Any]:
    """Draw the no-fly zones (hatched red) and the area (dashed outline) of ``scenario``."""
    out: list[Any] = []
    for zone in zones_of(scenario):
        shape = zone.shape
        style = {"facecolor": (0.85, 0.1, 0.1, 0.35), "edgecolor": "darkred", "hatch": "//",
                 "lw": 1.2, "zorder": 2}
        patch = (CirclePatch(shape.center, shape.radius, **style) if isinstance(shape, Circle)
                 else PolygonPatch(shape.array, closed=True, **style))
        out.append(ax.add_patch(patch))
    area = area_of(scenario)
    if area is not None:
        out.append(ax.add_patch(PolygonPatch(area.shape.array, closed=True, fill=False,
                                             edgecolor="black", ls="--", lw=1.4, zorder=2)))
    return out


def _extent(scenario: Scenario, results: list[Result], margin: float) -> tuple[float, ...]:
    pts = np.vstack(
        [scenario.user_positions, scenario.start, scenario.end]
        + [r.trajectory.waypoints for r in results]
    )
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _map_figsize(width: float, height: float, n_legend_rows: int) -> tuple[float, float]:
    """A figure size that fits a map of this aspect ratio, its colour bar and legend."""
    ratio = height / width if width > 0 else 1.0
    axes_w = 4.8 if ratio <= 1.0 else max(1.6, 4.8 / ratio)
    axes_h = float(np.clip(axes_w * ratio, 1.2, 6.4))
    axes_w = axes_h / ratio if ratio > 0 else axes_w
    legend_h = 0.22 * n_legend_rows + 0.2
    return (max(axes_w + 1.9, 4.2), axes_h + 1.3 + legend_h)


def trajectory_figsize(results: Result | Sequence[Result],
                       legend_rows: int = 0) -> tuple[float, float]:
    """The figure size :func:`plot_trajectory` would give these plans, for one's own panels.

    It follows the map's aspect ratio and leaves room for a colour bar and ``legend_rows``
    rows of legend below the map.
    """
    items = _as_results(results)
    scenario = items[0].scenario
    x0, x1, y0, y1 = _extent(scenario, items, margin=scenario.uav.altitude)
    return _map_figsize(x1 - x0, y1 - y0, legend_rows)


#: Runs of segments slower than this fraction of V are the places where a plan lingers.
LINGER_SPEED = 0.5


def _linger_points(result: Result) -> list[np.ndarray]:
    """Mean point of every maximal run of segments slower than ``LINGER_SPEED`` V."""
    traj = result.trajectory
    slow = traj.speeds < LINGER_SPEED * result.scenario.uav.max_speed
    points, start = [], None
    for i, flag in enumerate([*slow.tolist(), False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            weights = traj.durations[start:i]
            mids = 0.5 * (traj.waypoints[start:i] + traj.waypoints[start + 1 : i + 1])
            points.append(np.average(mids, axis=0, weights=weights)
                          if weights.sum() > 0 else mids.mean(axis=0))
            start = None
    return points


def _path_samples(result: Result, samples: int = 256) -> tuple[np.ndarray, float]:
    """The path as a curve (hovers removed), at equal arc-length steps, and its length."""
    pts = result.trajectory.waypoints
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 0])
    pts, arc = pts[keep], np.concatenate([[0.0], np.cumsum(steps[steps > 0])])
    if arc[-1] == 0:
        return np.repeat(pts[:1], samples, axis=0), 0.0
    u = np.linspace(0.0, arc[-1], samples)
    return np.column_stack([np.interp(u, arc, pts[:, 0]), np.interp(u, arc, pts[:, 1])]), \
        float(arc[-1])


def _shared_groups(items: list[Result], tol: float) -> list[list[int]]:
    """Group the results whose paths coincide; a group is drawn once.

    Two paths coincide when their curves (hovers removed) agree within ``tol`` and they
    slow down (below ``LINGER_SPEED`` V) at the same places, within ``altitude / 20``; the
    groups keep the order of ``items``.
    """
    shapes = [_path_samples(r) for r in items]
    spots = [_linger_points(r) for r in items]
    near = DISTANCE_TOL_PER_ALTITUDE * items[0].scenario.uav.altitude
    groups: list[list[int]] = []
    for i in range(len(items)):
        for group in groups:
            j = group[0]
            same_curve = (abs(shapes[i][1] - shapes[j][1]) <= tol
                          and float(np.max(np.abs(shapes[i][0] - shapes[j][0]))) <= tol)
            same_spots = len(spots[i]) == len(spots[j]) and all(
                np.linalg.norm(a - b) <= near for a, b in zip(spots[i], spots[j], strict=True))
            if same_curve and same_spots:
                group.append(i)
                break
        else:
            groups.append([i])
    return groups


def _stay_text(result: Result, optimum_point: np.ndarray) -> str:
    """", 2.98 h/V at x*": the time within altitude/20 of each place the plan lingers."""
    scenario = result.scenario
    radius = DISTANCE_TOL_PER_ALTITUDE * scenario.uav.altitude
    parts = []
    for point in _linger_points(result):
        at_star = np.linalg.norm(point - optimum_point) <= radius
        where = "x*" if at_star else f"({point[0]:.3g}, {point[1]:.3g})"
        spent = time_within(result.trajectory, optimum_point if at_star else point, radius)
        parts.append(f"{time_text(spent, scenario, '.2f')} at {where}")
    return (", " + ", ".join(parts)) if parts else ", no stop"


def _flight_tick_points(result: Result, every: float) -> np.ndarray:
    """Positions after every ``every`` time units of flight (hover time not counted)."""
    traj = result.trajectory
    moving = traj.speeds > HOVER_SPEED * result.scenario.uav.max_speed
    flown = np.concatenate([[0.0], np.cumsum(np.where(moving, traj.durations, 0.0))])
    marks = np.arange(every, flown[-1] - 1e-9, every)
    out = []
    for mark in marks:
        i = int(np.searchsorted(flown, mark, side="left")) - 1
        i = min(max(i, 0), traj.n_segments - 1)
        frac = (mark - flown[i]) / (flown[i + 1] - flown[i]) if flown[i + 1] > flown[i] else 0.0
        out.append(traj.waypoints[i] + frac * (traj.waypoints[i + 1] - traj.waypoints[i]))
    return np.array(out).reshape(-1, 2)


#: Users' marker areas (pt^2); the star of x* is smaller and on top, so a user at x* shows.
_USER_SIZE_MIN, _USER_SIZE_EQUAL, _USER_SIZE_MAX, _STAR_SIZE = 90.0, 130.0, 260.0, 70.0


def _user_sizes(weights: np.ndarray) -> np.ndarray:
    """Marker areas (pt^2) growing with the weight; all equal for equal weights."""
    top = max(float(weights.max()), 1e-300)
    if np.all(weights == weights[0]):
        return np.full(weights.shape, _USER_SIZE_EQUAL)
    return _USER_SIZE_MIN + (_USER_SIZE_MAX - _USER_SIZE_MIN) * weights / top


def _user_legend(scenario: Scenario) -> list[tuple[Any, str]]:
    """Legend entries for the users: one, or the marker size of up to three weights."""
    weights = scenario.weights
    sizes = _user_sizes(weights)
    style = {"marker": "o", "ls": "", "mfc": "white", "mec": "black"}
    if np.all(weights == weights[0]):
        return [(Line2D([], [], ms=np.sqrt(sizes[0]), **style),
                 f"users (equal weights w = {weights[0]:g})")]
    distinct = np.unique(weights)
    shown = distinct if distinct.size <= 3 else distinct[[0, distinct.size // 2, -1]]
    return [(Line2D([], [], ms=np.sqrt(_user_sizes(np.append(weights, w))[-1]), **style),
             f"user, w = {w:g}" + (" (marker area grows with w)" if i == 0 else ""))
            for i, w in enumerate(shown)]


def plot_trajectory(
    results: Result | Sequence[Result],
    ax: Axes | None = None,
    *,
    labels: Sequence[str] | None = None,
    rate_map: bool = True,
    resolution: int = 200,
    time_tick_every: float | None = None,
    time_ticks: str = "clock",
    merge_shared: bool = True,
    colorbar: bool = True,
    legend: str = "auto",
    title: str | None = None,
) -> TrajectoryPlot:
    """Trajectories over a heat map of C.

    Parameters
    ----------
    results : Result or sequence of Result
        Plans for the same scenario (the first one's scenario is drawn); overlaid with a
        legend.
    ax : Axes, optional
        Where to draw; a new figure (sized to the map's aspect ratio) by default.
    labels : sequence of str, optional
        Legend entries; default ``"<method>: J = <objective> <unit>"``.
    rate_map : bool
        Draw the heat map of C.
    resolution : int
        Heat-map grid points per side.
    time_tick_every : float, optional
        Mark the position every this many time units; default a round number near T/12.
    time_ticks : {"clock", "flight"}
        Mark clock time (``"clock"``) or flying time, hover time not counted (``"flight"``:
        plans that share a path then share their marks).
    merge_shared : bool
        Draw once the plans whose paths coincide (same curve and hover points, within
        1/500 of the map); the legend lists each plan with its hover time.
    colorbar : bool
        Add a colour bar (as tall as the axes) for the heat map.
    legend : {"auto", "outside", "inside", "none"}
        ``"outside"``: a legend below the axes' (sub)figure, which must hold only this
        axes; ``"inside"``: in the axes; ``"auto"``: outside when the axes is alone.
    title : str, optional
        Axes title; default names the scenario, the horizon and the time marks with units.

    Returns
    -------
    TrajectoryPlot
        The artists.
    """
    if time_ticks not in ("clock", "flight"):
        raise ValueError(f"time_ticks must be 'clock' or 'flight', got {time_ticks!r}")
    if legend not in ("auto", "outside", "inside", "none"):
        raise ValueError(f"legend must be 'auto', 'outside', 'inside' or 'none', got {legend!r}")
    items = _as_results(results)
    scenario = items[0].scenario
    x0, x1, y0, y1 = _extent(scenario, items, margin=scenario.uav.altitude)
    tol = 2e-3 * max(x1 - x0, y1 - y0)
    groups = _shared_groups(items, tol) if merge_shared else [[i] for i in range(len(items))]
    optimum = static_optimum(scenario)
    # Legend texts first: the figure is sized for them.
    names = [name for _, name in _user_legend(scenario)]
    names += [f"x*: best hover point (C* = {optimum.value:.4g} bit/s/Hz)", "start", "end"]
    path_names: list[list[str]] = []
    for members in groups:
        texts = [labels[i] if labels else f"{items[i].method}: {items[i].objective_text()}"
                 for i in members]
        if len(members) > 1:
            stays = [_stay_text(items[i], optimum.array) for i in members]
            head = ("same path:" if len(set(stays)) == 1 else
                    "same path (only the time spent differs):")
            texts = [head] + [text + stay for text, stay in zip(texts, stays, strict=True)]
        path_names.append(texts)
        names += texts
    side = (y1 - y0) >= 0.6 * (x1 - x0)  # legend right of a squarish map, below a wide one
    own_figure = ax is None
    if ax is None:
        width, height = _map_figsize(x1 - x0, y1 - y0, 0 if side else (len(names) + 1) // 2)
        if side:
            height = max(height, 0.22 * len(names) + 0.8)
        # "compressed": constrained layout for fixed-aspect axes (the map), no slack left
        _, ax = plt.subplots(figsize=(width, height), layout="compressed")
    out = TrajectoryPlot(ax=ax, groups=groups)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    if rate_map:
        gx, gy = np.meshgrid(np.linspace(x0, x1, resolution), np.linspace(y0, y1, resolution))
        values = sum_rate(scenario, np.stack([gx, gy], axis=-1))
        out.rate_map = ax.imshow(
            values, origin="lower", extent=(x0, x1, y0, y1), cmap="viridis", alpha=0.85,
            aspect="equal", zorder=0,
        )
        if colorbar:
            out.colorbar = side_colorbar(ax, out.rate_map,
                                         r"$C(s) = \sum_k w_k R_k(s)$  [bit/s/Hz]")
    out.airspace = draw_airspace(ax, scenario)
    handles: list[Any] = [handle for handle, _ in _user_legend(scenario)]
    out.users = ax.scatter(*scenario.user_positions.T, s=_user_sizes(scenario.weights),
                           c="white", edgecolors="black", marker="o", zorder=4)
    out.static_optimum = ax.scatter(*optimum.point, s=_STAR_SIZE, marker="*", c="gold",
                                    edgecolors="black", linewidths=0.8, zorder=6)
    handles.append(Line2D([], [], marker="*", ls="", ms=np.sqrt(_STAR_SIZE) + 2, mfc="gold",
                          mec="black"))
    for point, marker in ((scenario.uav.start, "s"), (scenario.uav.end, "D")):
        out.endpoints.append(ax.scatter(*point, marker=marker, s=50, c="white",
                                        edgecolors="k", zorder=5))
        handles.append(Line2D([], [], marker=marker, ls="", ms=7, mfc="white", mec="k"))
    horizon = scenario.horizon
    every = time_tick_every or _nice_step(horizon / 12.0)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, members in enumerate(groups):
        color = colors[index % len(colors)] if len(items) > 1 else "tab:red"
        first = items[members[0]]
        # Earlier paths wider: where two nearly coincide, the lower one shows as a border.
        width = 2.0 + 1.3 * min(len(groups) - 1 - index, 3)
        (line,) = ax.plot(*first.trajectory.waypoints.T, "-", color=color, lw=width, zorder=3)
        out.paths.append(line)
        if time_ticks == "flight":
            marks = [_flight_tick_points(first, every)]
        else:
            marks = [items[i].trajectory.sample(np.arange(every, items[i].trajectory.horizon
                                                          - 1e-9, every)) for i in members]
        for at in marks:
            at = np.reshape(at, (-1, 2))
            if at.size:
                out.time_ticks.append(ax.scatter(*at.T, s=14, color=color, edgecolors="white",
                                                 linewidths=0.5, zorder=3.5))
        handles.append(line)
        handles += [Line2D([], [], ls="", marker="")] * (len(path_names[index]) - 1)
    ax.set_xlabel(length_label(scenario, "x"))
    ax.set_ylabel(length_label(scenario, "y"))
    marks_of = " of flight (hovering not counted)" if time_ticks == "flight" else ""
    ax.set_title(title if title is not None else
                 f"{scenario.name or 'scenario'}: T = {time_text(horizon, scenario)}; dots "
                 f"every {time_text(every, scenario)}{marks_of}", fontsize="medium",
                 pad=9)  # clear of a top y tick label that pokes above the axes
    out.legend = _place_legend(ax, handles, names, legend, side=side)
    if own_figure and out.legend is not None and side:  # widen the figure by the legend
        figure = ax.figure
        extent = out.legend.get_window_extent(figure.canvas.get_renderer())
        size = figure.get_size_inches()
        figure.set_size_inches(size[0] + extent.width / figure.dpi + 0.15, size[1])
    return out


def plot_stencil(
    stencil: str | tuple = "paper", ax: Axes | None = None, *, grid_step: float = 1.0,
    scenario: Scenario | None = None,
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
    scenario : Scenario, optional
        Whose units label the axes (``"dx / h"``); default: in lattice steps when
        ``grid_step`` is 1.

    Returns
    -------
    list
        The arrow artists, then the lattice and hover markers.
    """
    moves = stencil_moves(stencil).astype(float) * grid_step
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 4.8), layout="constrained")
    reach = float(np.abs(moves).max()) if moves.size else grid_step
    longest = float(np.hypot(moves[:, 0], moves[:, 1]).max()) if moves.size else grid_step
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
    handles.append(ax.scatter(gx.ravel(), gy.ravel(), s=6, color="0.6", zorder=1,
                              label=f"lattice (step {grid_step:g})"))
    handles.append(ax.scatter([0], [0], s=80, c="tab:red", zorder=3, label="hover (stay)"))
    label = stencil if isinstance(stencil, str) else f"{stencil[0]}:{stencil[1]:g}"
    ax.set_title(f"DP actions: {label} ({len(moves)} moves incl. hover)", fontsize="medium")
    ax.set_aspect("equal")
    if scenario is not None:
        ax.set_xlabel(length_label(scenario, "dx"))
        ax.set_ylabel(length_label(scenario, "dy"))
    else:
        unit = " / lattice step" if grid_step == 1.0 else ""
        ax.set_xlabel(f"dx{unit}")
        ax.set_ylabel(f"dy{unit}")
    arrow = Line2D([], [], color="tab:blue", lw=1.4, marker=">", ms=5, markevery=[-1])
    every = ["hover (stay)", f"lattice (step {grid_step:g})",
             f"a move; each takes {longest:.3g} / V (the longest flown at V)"]
    _place_legend(ax, [handles[-1], handles[-2], arrow], every, "auto", side=False)
    return handles
