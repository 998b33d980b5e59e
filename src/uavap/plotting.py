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
from matplotlib.lines import Line2D
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon as PolygonPatch

from uavap.analysis.static import static_optimum
from uavap.checks import DISTANCE_TOL_PER_ALTITUDE, time_within
from uavap.errors import FileFormatError
from uavap.io.atomic import atomic_path
from uavap.model import units
from uavap.model.airspace import Circle, area_of, zones_of
from uavap.model.channel import rates, sum_rate
from uavap.model.energy import cumulative_energy, power_model_summary, segment_powers
from uavap.model.energy_problems import energy_budgets
from uavap.model.scenario import Scenario
from uavap.result import Result
from uavap.solvers.dp import stencil_moves

#: Figure formats matplotlib writes (by file suffix).
_FORMATS = frozenset(FigureCanvasBase.get_supported_filetypes())


# --------------------------------------------------------------------------- units, labels

#: Speeds at most this fraction of V count as hovering (as in :mod:`uavap.checks`).
HOVER_SPEED = 1e-3


def _lengths_normalised(scenario: Scenario) -> bool:
    return scenario.uav.altitude == 1.0


def _times_normalised(scenario: Scenario) -> bool:
    return scenario.uav.altitude == 1.0 and scenario.uav.max_speed == 1.0


def length_label(scenario: Scenario, name: str = "x") -> str:
    """Axis label of a length: ``"x [m]"`` (physical), ``"x / h"`` (normalised, h = 1)."""
    if units.is_si(scenario):
        return units.length_label(scenario, name)
    if _lengths_normalised(scenario):
        return f"{name} / h"
    return f"{name}  (scenario units, h = {scenario.uav.altitude:g})"


def time_label(scenario: Scenario, name: str = "t") -> str:
    """Axis label of a time: ``"t [s]"`` (physical), ``"t / (h/V)"`` (h = V = 1)."""
    if units.is_si(scenario):
        return units.time_label(scenario, name)
    if _times_normalised(scenario):
        return f"{name} / (h/V)"
    return f"{name}  (scenario units)"


def time_text(value: float, scenario: Scenario, spec: str = ".3g") -> str:
    """A time with its unit for captions: ``"2 h/V"`` (normalised) or ``"2 s"`` (physical)."""
    unit = " s" if units.is_si(scenario) else " h/V" if _times_normalised(scenario) else ""
    return f"{value:{spec}}{unit}"


def _nice_step(value: float) -> float:
    """The largest 1, 2 or 5 times a power of ten that is at most ``value``."""
    if not np.isfinite(value) or value <= 0:
        return 1.0
    exponent = np.floor(np.log10(value))
    for mantissa in (5.0, 2.0, 1.0):
        if mantissa * 10.0**exponent <= value * (1 + 1e-12):
            return float(mantissa * 10.0**exponent)
    return float(10.0**exponent)  # pragma: no cover - mantissa 1 always fits


# --------------------------------------------------------------------------- trajectories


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


def side_colorbar(ax: Axes, mappable: Any, label: str) -> Any:
    """A colour bar exactly as tall as ``ax``, on any aspect ratio.

    An inset axes at the right of ``ax`` (constrained layout makes room for it), where
    ``figure.colorbar(ax=ax)`` would take the height of the axes' layout cell instead.
    """
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    ratio = abs((y1 - y0) / (x1 - x0)) if ax.get_aspect() == 1.0 and x1 != x0 else 1.0
    scale = np.sqrt(max(1.0, ratio))  # a tall axes: wider in its width, thin for its height
    cax = ax.inset_axes((1.0 + 0.03 * scale, 0.0, 0.045 * scale, 1.0))
    return ax.figure.colorbar(mappable, cax=cax, label=label)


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


def _legend_width(labels: Sequence[str]) -> float:
    """Inches a one-column legend of these labels takes (small font: ~0.05 in a char)."""
    return 0.05 * max((len(s) for s in labels), default=10) + 0.7


def _place_legend(ax: Axes, handles: list[Any], labels: list[str], where: str, *,
                  side: bool = True) -> Any:
    """The legend in the axes (``"inside"``) or outside its (sub)figure.

    Outside: at the right (``side``) or below, in as many columns as fit the width.
    """
    if where == "none" or not handles:
        return None
    if where == "auto":
        others = [a for a in ax.figure.axes if a is not ax and a not in ax.child_axes]
        where = "inside" if others else "outside"
    if where == "inside":
        return ax.legend(handles, labels, loc="best", fontsize="small", framealpha=0.85)
    figure = ax.figure
    # matplotlib places "outside right" legends of subfigures badly: below the map there
    if side and figure is ax.get_figure(root=True):
        return figure.legend(handles, labels, loc="outside right upper", fontsize="small",
                             frameon=False)
    width = figure.bbox.width / figure.dpi  # inches, also for a subfigure
    columns = int(max(1, min(len(labels), width // _legend_width(labels))))
    return figure.legend(handles, labels, loc="outside lower center", fontsize="small",
                         ncols=columns, frameon=False)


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


def _short_throughput(result: Result) -> str:
    """``"9.997 Gbit"`` with a bandwidth, else the bit/Hz to 3 decimals (as in legends)."""
    bits = result.throughput_bits
    return f"{result.throughput:.3f}" if bits is None else units.format_bits(bits)


def plot_speed(
    results: Result | Sequence[Result],
    ax: Axes | None = None,
    *,
    labels: Sequence[str] | None = None,
    normalised_time: bool = False,
    legend: bool = True,
    colors: Sequence[str] | None = None,
) -> list[Any]:
    """Speed / V against time (or t/T) for each result, with the speed limit V.

    Curves that stay at V longest are drawn last, thinner and dashed, so that a plan that
    never slows down (it lies on the others' full-speed parts) stays visible. ``colors``
    gives one colour per result (default: the colour cycle, in the order of ``results``);
    ``legend=False`` leaves the legend out.

    Returns
    -------
    list
        The line artists (in the order of ``results``), the limit line last.
    """
    items = _as_results(results)
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    at_speed = []
    for result in items:
        traj = result.trajectory
        fast = traj.speeds >= (1 - HOVER_SPEED) * result.scenario.uav.max_speed
        at_speed.append(float(traj.durations[fast].sum() / traj.horizon))
    order = np.argsort(at_speed, kind="stable")  # most time at V: drawn last, on top
    styles = ["-", "--", "-.", (0, (4, 1.5, 1, 1.5, 1, 1.5)), ":"]
    colors = list(colors) if colors else plt.rcParams["axes.prop_cycle"].by_key()["color"]
    lines: list[Any] = [None] * len(items)
    for rank, index in enumerate(order):
        result = items[index]
        traj = result.trajectory
        scale = traj.horizon if normalised_time else 1.0
        speed = traj.speeds / result.scenario.uav.max_speed
        label = (labels[index] if labels else
                 f"{result.method}, T = {time_text(traj.horizon, result.scenario)}")
        (line,) = ax.step(traj.times / scale, np.append(speed, speed[-1]), where="post",
                          label=label, color=colors[index % len(colors)],
                          ls=styles[rank % len(styles)] if rank else "-",
                          lw=2.6 - 1.4 * rank / max(len(items) - 1, 1), zorder=2 + rank)
        lines[index] = line
    limit = ax.axhline(1.0, color="0.45", ls="-", lw=0.8, zorder=1, label="V (speed limit)")
    scenario = items[0].scenario
    ax.set_xlabel("t / T" if normalised_time else time_label(scenario))
    ax.set_ylabel("speed / V")
    ax.set_ylim(-0.05, 1.15)
    if legend:  # in the order of ``results``, whatever the drawing order
        ax.legend([*lines, limit], [line.get_label() for line in [*lines, limit]],
                  loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small",
                  frameon=False)
    return [*lines, limit]


def settle_layout(figure: Any) -> None:
    """Run the layout engine to its fixed point before a figure is saved.

    Constrained layout with fixed-aspect maps needs a second pass: after a single draw a
    label can sit a few pixels off the figure.
    """
    if figure.get_layout_engine() is not None:
        figure.canvas.draw()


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
    """Save ``figure`` atomically (temporary file + rename); the format follows the suffix.

    The layout is settled first (:func:`settle_layout`), so what is saved is what the
    figure tests check.
    """
    suffix = figure_format(path)
    settle_layout(figure)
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
        One Axes when ``rows == cols == 1``, else an array of them (as ``plt.subplots``);
        no axes (None) when ``rows`` or ``cols`` is 0, for ``figure.subfigures``.
    """
    if rows == 0 or cols == 0:
        return plt.figure(figsize=figsize, layout="constrained"), None
    return plt.subplots(rows, cols, figsize=figsize, layout="constrained", squeeze=True)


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
        Also draw the weighted sum-rate C(t) on the rate axes (black, dashed). The
        per-user rates and bits are unweighted; C(t) is weighted (the labels say so).
    title : str, optional
        Title of the top axes; default names the method, horizon and objective.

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
        _, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 6.2), sharex=True,
                                        layout="constrained")
        axes = [top, bottom]
    else:
        _, single = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
        axes = [single]
    t = _dense_times(result, samples)
    r = rates(scenario, result.trajectory.sample(t))  # (M, K)
    out = UserRatesPlot(axes=axes)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    names = [
        f"user {k + 1} at ({p[0]:g}, {p[1]:g}), w = {w:g}"
        for k, (p, w) in enumerate(zip(scenario.user_positions, scenario.weights, strict=True))
    ]
    rate_ax = axes[0] if kind in ("both", "rate") else None
    bits_ax = axes[-1] if kind in ("both", "bits") else None
    handles: list[Any] = []
    # Physical units with a bandwidth: rates in bit/s and amounts in bits (readable prefixes).
    rate_factor, rate_unit = units.rate_scale(scenario)
    bits_factor, bits_unit = units.bits_scale(
        scenario, float(np.max(result.per_user_bits, initial=0.0)))
    if rate_ax is not None:
        for k in range(scenario.n_users):
            (line,) = rate_ax.plot(t, rate_factor * r[:, k], color=colors[k % len(colors)],
                                   lw=1.4, label=names[k])
            out.rate_lines.append(line)
        if sum_rate_line:
            (line,) = rate_ax.plot(t, rate_factor * (r @ scenario.weights), "k--", lw=1.2,
                                   label=r"$C(t) = \sum_k w_k R_k$ (weighted)")
            out.rate_lines.append(line)
        rate_ax.set_ylabel(f"rate $R_k$ [{rate_unit}]\n(unweighted)")
        rate_ax.set_ylim(0.0, None)
        handles = list(out.rate_lines)
    if bits_ax is not None:
        increments = 0.5 * (r[1:] + r[:-1]) * np.diff(t)[:, None]
        bits = np.vstack([np.zeros(scenario.n_users), np.cumsum(increments, axis=0)])
        for k in range(scenario.n_users):
            (line,) = bits_ax.plot(t, bits_factor * bits[:, k], color=colors[k % len(colors)],
                                   lw=1.4, label=names[k])
            out.bits_lines.append(line)
        for k, demand in enumerate(scenario.demands):
            if np.isfinite(demand):
                out.demand_lines.append(bits_ax.axhline(
                    bits_factor * demand, color=colors[k % len(colors)], ls=":", lw=1.1,
                    label=f"demand $D_{{{k + 1}}}$ = {bits_factor * demand:g} {bits_unit}"))
        bits_ax.set_ylabel(f"bits $b_k(t)$ [{bits_unit}]\n(unweighted)")
        if rate_ax is None:
            handles = list(out.bits_lines)
        handles += out.demand_lines
    axes[-1].set_xlabel(time_label(scenario))
    axes[0].set_title(
        title if title is not None
        else f"{result.method}, T = {time_text(scenario.horizon, scenario)}: "
             f"{result.objective_text(4)}", fontsize="medium")
    labels = [h.get_label() for h in handles]
    if ax is None:
        figure = axes[0].figure
        width = figure.bbox.width / figure.dpi
        columns = int(max(1, min(3, width // _legend_width(labels))))
        figure.legend(handles, labels, loc="outside lower center", fontsize="small",
                      ncols=columns, frameon=False)
    else:
        ax.legend(handles, labels, loc="best", fontsize="x-small", framealpha=0.8)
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


def plot_time_away(
    horizons: Sequence[float],
    series: dict[str, Sequence[float]],
    ax: Axes | None = None,
    *,
    travel_time: float | None = None,
    ylabel: str = "time away from x*",
    title: str | None = None,
    scenario: Scenario | None = None,
    ylim: tuple[float, float] | None = None,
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
        Label of the y axis (the time unit is appended).
    title : str, optional
        Axes title; default "Prop. 3: time away from x* stays bounded".
    scenario : Scenario, optional
        Whose units label the axes (``"T / (h/V)"``).
    ylim : (float, float), optional
        The y range; a series with no value inside it is left out, and the legend says so
        (instead of listing a curve that is off the scale).

    Returns
    -------
    list
        One line per drawn series, then the travel-time line when drawn.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    t = np.asarray(horizons, dtype=float)
    lines = []
    markers = "osD^v<>"
    off_scale = []
    unit = " / (h/V)" if scenario is not None and _times_normalised(scenario) else ""
    for index, (label, values) in enumerate(series.items()):
        y = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
        if y.shape != t.shape:
            raise ValueError(f"series {label!r} needs one value per horizon")
        if ylim is not None and not np.any((y >= ylim[0]) & (y <= ylim[1])):
            off_scale.append(label)
            continue
        (line,) = ax.plot(t, y, marker=markers[index % len(markers)], label=label,
                          color=f"C{index % 10}")  # the same colour with or without ylim
        lines.append(line)
    if travel_time is not None:
        shown = (f"{travel_time:.4g}" if scenario is None
                 else time_text(travel_time, scenario, ".4g"))
        lines.append(ax.axhline(travel_time, color="k", ls=":", lw=1,
                                label=f"travel time via x* ({shown})"))
    if off_scale:
        ax.plot([], [], ls="", label=f"off the scale: {', '.join(off_scale)}")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel(f"horizon T{unit}" if unit else "horizon T")
    ax.set_ylabel(f"{ylabel}{unit}")
    ax.set_title(title if title is not None else "Prop. 3: time away from x* stays bounded",
                 fontsize="medium")
    ax.legend(loc="best", fontsize="small")
    return lines


#: Axis labels of the swept parameters (in the units of the sweep's scenarios).
_SWEEP_AXES = {
    "horizon": "horizon T", "max_speed": "speed limit V", "altitude": "altitude h",
    "path_loss_exponent": "path-loss exponent alpha", "noise_power": "noise power sigma^2",
    "power": "transmit power P", "n_users": "number of users K",
}
_BIT_PREFIXES = ((1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k"))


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
    ylabel = ("gap to the upper bound [%]" if y == "gap" else
              "throughput [bit/Hz]" if y == "throughput" else y)
    if y == "throughput_bits":  # physical units: a readable prefix for the largest mean
        largest = max(float(np.max(np.abs(s["mean"]))) for s in summary.values())
        factor, prefix = next(((f, p) for f, p in _BIT_PREFIXES if largest >= f), (1.0, ""))
        scale, ylabel = 1.0 / factor, f"throughput [{prefix}bit]"
    lines: dict[str, Any] = {}
    bands: dict[str, Any] = {}
    for method in sorted(summary):
        s = summary[method]
        (line,) = ax.plot(s["x"], scale * s["mean"], marker="o", ms=3, label=method)
        lines[method] = line
        bands[method] = ax.fill_between(s["x"], scale * s["low"], scale * s["high"],
                                        color=line.get_color(), alpha=0.2, lw=0)
    n_max = max(int(s["n"].max()) for s in summary.values())
    ax.set_xlabel(_SWEEP_AXES.get(x, x.replace("_", " ")))
    ax.set_ylabel(ylabel)
    ax.set_title(f"{y.removesuffix('_bits')} vs {x}: mean and {100 * level:g} % interval "
                 f"(up to {n_max} rows/point)", fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return {"ax": ax, "lines": lines, "bands": bands}


# --------------------------------------------------------------------------- energy


def plot_power_model(propulsion: Any, max_speed: float | None = None,
                     ax: Axes | None = None) -> Axes:
    """P(v) of a propulsion model with the speeds of minimum power and maximum range.

    The energy per metre P(v) / v on a second axis; the maximum-range speed is where the
    line from the origin touches P(v). ``max_speed`` (V) is marked and bounds the drawn
    range at ``max(1.2 V, 1.3 v_mr)``.
    """
    summary = power_model_summary(propulsion, max_speed)
    v_mp, v_mr = summary["min_power_speed_m_s"], summary["max_range_speed_m_s"]
    top = max(1.3 * v_mr, 1.2 * max_speed if max_speed else 0.0)
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    v = np.linspace(0.0, top, 600)
    p = propulsion.power(v)
    ax.plot(v, p, color="C0", lw=2, label="P(v)")
    ax.plot([0.0, top], [0.0, top * summary["max_range_energy_j_per_m"]], color="C0", lw=0.8,
            ls=":", label="tangent from the origin")
    ax.plot([v_mp], [summary["min_power_w"]], "o", color="C2",
            label=f"min power: {v_mp:.3g} m/s, {summary['min_power_w']:.4g} W")
    ax.plot([v_mr], [propulsion.power(v_mr)], "s", color="C3",
            label=f"max range: {v_mr:.3g} m/s, {summary['max_range_energy_j_per_m']:.3g} J/m")
    if max_speed:
        ax.axvline(max_speed, color="0.45", lw=0.8, ls="--",
                   label=f"V = {max_speed:.3g} m/s, P(V) = {summary['power_at_max_speed_w']:.4g} W")
    ax.set_xlabel("speed v [m/s]")
    ax.set_ylabel("propulsion power P(v) [W]")
    ax.set_ylim(0.0, 1.1 * float(np.max(p)))
    ax.set_xlim(0.0, top)
    ax.grid(alpha=0.3)
    twin = ax.twinx()
    vv = v[v > 0.05 * top]
    twin.plot(vv, propulsion.energy_per_metre(vv), color="C1", lw=1.2, ls="--",
              label="P(v) / v")
    twin.set_ylabel("energy per metre P(v) / v [J/m]", color="C1")
    twin.set_ylim(0.0, 4.0 * summary["max_range_energy_j_per_m"])
    handles, labels = ax.get_legend_handles_labels()
    h2, l2 = twin.get_legend_handles_labels()
    ax.legend(handles + h2, labels + l2, fontsize="small", loc="upper center")
    ax.set_title(f"propulsion power ({propulsion.model.replace('_', ' ')})", fontsize="medium")
    return ax


def plot_power(results: Result | Sequence[Result], axes: Sequence[Axes] | None = None, *,
               labels: Sequence[str] | None = None) -> list[Axes]:
    """Propulsion power and cumulative energy against time (exact: constant per segment).

    Two stacked panels: the power P(v_i) of every segment (a step curve, W) and the energy
    spent so far (piecewise linear, kJ), with each result's energy budget, if any, dashed.

    Returns
    -------
    list of Axes
        ``[power axes, energy axes]``.
    """
    items = _as_results(results)
    if any(r.scenario.propulsion is None for r in items):
        raise ValueError("plot_power needs results whose scenario has a propulsion model")
    if axes is None:
        _, pair = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True, layout="constrained")
        axes = list(pair)
    top, bottom = axes[0], axes[1]
    for index, result in enumerate(items):
        traj = result.trajectory
        sc = result.scenario
        power = segment_powers(sc.propulsion, traj)
        label = labels[index] if labels else (
            f"{result.method}: {result.energy_j / 1e3:.4g} kJ")
        color = f"C{index % 10}"
        top.step(traj.times, np.append(power, power[-1]), where="post", color=color,
                 label=label)
        bottom.plot(traj.times, cumulative_energy(sc.propulsion, traj) / 1e3, color=color,
                    label=label)
        for budget in energy_budgets(sc):
            bottom.axhline(budget.joules / 1e3, color=color, ls="--", lw=0.8)
    sc = items[0].scenario
    hover = float(sc.propulsion.power(0.0))
    top.axhline(hover, color="0.45", lw=0.8, ls=":", label=f"hover {hover:.4g} W")
    top.set_ylabel("power [W]")
    bottom.set_ylabel("energy spent [kJ]")
    bottom.set_xlabel(units.time_label(sc))
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.legend(fontsize="small")
    top.set_title("propulsion power and cumulative energy (budgets dashed)",
                  fontsize="medium")
    return [top, bottom]
